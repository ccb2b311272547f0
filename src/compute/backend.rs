//! Backend choice for the sampler: `auto` (the GPU when an adapter exists, else the CPU), `cpu`
//! or `gpu`. A failed GPU dispatch (device lost, validation) falls back to the CPU for that tick
//! with a warning, and the GPU is tried again after [`RETRY_AFTER`] ticks; a problem outside the
//! kernels (more rotors than they take, tables past the adapter's limits) is answered on the
//! CPU with a warning the first time. The caller always gets an answer.

use serde::{Deserialize, Serialize};
use tracing::warn;

use super::gpu::{GpuError, GpuSampler};
use crate::guidance::{Guidance, Problem, Solution, solve_batch, solve_gpu_batch};

/// Ticks on the CPU after a GPU failure before the GPU is tried again.
pub const RETRY_AFTER: u32 = 50;

/// Which evaluator a caller asks for.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum BackendKind {
    /// The GPU when an adapter exists, else the CPU.
    #[default]
    Auto,
    /// The CPU path.
    Cpu,
    /// The GPU path (an error when no adapter exists).
    Gpu,
}

/// The backend that answered a tick.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct Used {
    /// `cpu` or `gpu`.
    pub backend: &'static str,
    /// The GPU adapter's name, when the GPU answered.
    pub adapter: Option<String>,
}

/// The sampler's evaluator: the GPU (kept open across ticks) and the CPU fallback.
#[derive(Debug)]
pub struct Evaluator {
    gpu: Option<GpuSampler>,
    /// Ticks left on the CPU before the GPU is tried again.
    cooldown: u32,
    /// Whether the GPU failed and must be reopened before it is tried again (a lost device).
    reopen: bool,
    /// Whether a problem outside the GPU path was reported already.
    warned_unsupported: bool,
}

impl Evaluator {
    /// The evaluator for `kind`: `gpu` fails without an adapter, `auto` falls back to the CPU
    /// (logging why).
    pub fn new(kind: BackendKind) -> Result<Self, GpuError> {
        let gpu = match kind {
            BackendKind::Cpu => None,
            BackendKind::Gpu => Some(GpuSampler::new()?),
            BackendKind::Auto => match GpuSampler::new() {
                Ok(g) => Some(g),
                Err(e) => {
                    tracing::info!("auto backend: using the CPU ({e})");
                    None
                }
            },
        };
        Ok(Self {
            gpu,
            cooldown: 0,
            reopen: false,
            warned_unsupported: false,
        })
    }

    /// A CPU-only evaluator.
    #[must_use]
    pub fn cpu() -> Self {
        Self {
            gpu: None,
            cooldown: 0,
            reopen: false,
            warned_unsupported: false,
        }
    }

    /// The GPU adapter, when a GPU is in use.
    #[must_use]
    pub fn adapter(&self) -> Option<&str> {
        self.gpu.as_ref().map(|g| g.adapter().name.as_str())
    }

    /// Solves one tick: on the GPU (every pair) when one is in use and not cooling down after a
    /// failure, else on the CPU (early exit, or every pair with `exhaustive`).
    pub fn solve(&mut self, g: &mut Guidance, p: &Problem, exhaustive: bool) -> (Solution, Used) {
        let mut jobs = [(g, *p)];
        let (mut s, used) = self.solve_batch(&mut jobs, exhaustive);
        (s.remove(0), used)
    }

    /// Solves a batch of independent ticks (several vehicles, several Monte Carlo runs): on the
    /// GPU in one submission ([`solve_gpu_batch`]) when one is in use and not cooling down, else
    /// on the CPU ([`solve_batch`]); the solutions come in `jobs` order.
    pub fn solve_batch(
        &mut self,
        jobs: &mut [(&mut Guidance, Problem<'_>)],
        exhaustive: bool,
    ) -> (Vec<Solution>, Used) {
        if self.gpu.is_some() && self.cooldown == 0 && self.reopen {
            match GpuSampler::new() {
                Ok(fresh) => {
                    self.gpu = Some(fresh);
                    self.reopen = false;
                }
                Err(e) => {
                    warn!("cannot reopen the GPU, staying on the CPU for {RETRY_AFTER} ticks: {e}");
                    self.cooldown = RETRY_AFTER;
                }
            }
        }
        if let Some(gpu) = &mut self.gpu {
            if self.cooldown == 0 {
                match solve_gpu_batch(jobs, gpu) {
                    Ok(s) => {
                        let adapter = Some(gpu.adapter().name.clone());
                        return (
                            s,
                            Used {
                                backend: "gpu",
                                adapter,
                            },
                        );
                    }
                    Err(GpuError::Unsupported(why)) => {
                        if !self.warned_unsupported {
                            warn!("answering on the CPU: {why}");
                            self.warned_unsupported = true;
                        }
                    }
                    Err(e) => {
                        warn!(
                            "GPU tick failed, answering on the CPU and retrying the GPU in {RETRY_AFTER} ticks: {e}"
                        );
                        self.cooldown = RETRY_AFTER;
                        self.reopen = true;
                    }
                }
            } else {
                self.cooldown -= 1;
            }
        }
        (
            solve_batch(jobs, exhaustive),
            Used {
                backend: "cpu",
                adapter: None,
            },
        )
    }
}
