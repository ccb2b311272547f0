//! The kernels' shape per adapter type: workgroup size and samples per invocation, both
//! pipeline-overridable constants of the one WGSL source (`WORKGROUP`, `SAMPLES`), and how many
//! invocations the exhaustive `thrust_rest` pass strides with.
//!
//! Why each choice:
//!
//! - **CPU driver** (Mesa's lavapipe: [`ShapeKind::CpuDriver`]). It runs a workgroup as SIMD
//!   groups of 8 lanes (256-bit registers) on one thread of a pool of one thread per core,
//!   predicates every branch (a loop runs until its slowest lane is done) and turns a storage
//!   access inside control flow into a scalar loop over the lanes. So: workgroups of one SIMD
//!   group (8), which spreads even a small problem over every core; 16 samples per invocation
//!   of the early exit, so that the CCO test loads each table row once for 16 samples (four vec4
//!   groups), the thrust test's grid step 0 shares each heading row across four samples in
//!   phase 1 (which stops at its first feasible one) and all 16 in phase 2, and
//!   a workgroup covers 128 consecutive ranks (fewer workgroups to return early);
//!   256 `thrust_rest` invocations striding over the survivors keep both cores busy.
//! - **Hardware GPU** ([`ShapeKind::Hardware`]). Thousands of lanes in flight: one sample per
//!   invocation of the early exit (a 9 225-sample `dense` tick is 9 225 invocations; the CCO
//!   test's vec4 group then repeats its one sample, a small cost: 19 flops per
//!   sample-obstacle-interval against 88 per pair-step; the thrust test then takes four
//!   headings of the one sample per test), workgroups of 64 (two warps of 32,
//!   one wave of 64), and 65 536 `thrust_rest` invocations. Not measured yet: no hardware GPU
//!   was lent to this project's sessions (README, *The GPU sampler*).
//!
//! `CCOGUIDE_GPU_SHAPE=WORKGROUP,SAMPLES` (e.g. `64,4`) overrides the early exit's shape on any
//! adapter, for measuring another one.

use serde::Serialize;

/// Which shape family an adapter gets.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ShapeKind {
    /// A CPU driver (lavapipe).
    CpuDriver,
    /// A hardware (or virtual) GPU.
    Hardware,
}

/// The kernels' shape on one adapter.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct Shape {
    /// The family (by adapter type).
    pub kind: ShapeKind,
    /// Invocations per workgroup (`WORKGROUP`).
    pub workgroup: u32,
    /// Velocity samples per invocation of the early exit (`SAMPLES`, 1 to 16).
    pub samples: u32,
    /// Invocations of the exhaustive `thrust_rest` pass.
    pub rest_invocations: u32,
}

/// The most samples per invocation the early exit takes (four vec4 groups).
pub const MAX_SAMPLES: u32 = 16;

impl Shape {
    /// The shape for an adapter of `device_type`, or the one `CCOGUIDE_GPU_SHAPE` names.
    #[must_use]
    pub fn for_adapter(device_type: wgpu::DeviceType) -> Self {
        let mut shape = if device_type == wgpu::DeviceType::Cpu {
            Self {
                kind: ShapeKind::CpuDriver,
                workgroup: 8,
                samples: 16,
                rest_invocations: 256,
            }
        } else {
            Self {
                kind: ShapeKind::Hardware,
                workgroup: 64,
                samples: 1,
                rest_invocations: 65_536,
            }
        };
        if let Ok(v) = std::env::var("CCOGUIDE_GPU_SHAPE") {
            match parse(&v) {
                Some((w, s)) => {
                    shape.workgroup = w;
                    shape.samples = s;
                }
                None => tracing::warn!(
                    "CCOGUIDE_GPU_SHAPE={v:?} ignored: expected WORKGROUP,SAMPLES with WORKGROUP in 1..=256 and SAMPLES in 1..={MAX_SAMPLES}"
                ),
            }
        }
        shape
    }

    /// Consecutive ranks one workgroup of the early exit covers.
    #[must_use]
    pub fn ranks_per_group(&self) -> u32 {
        self.workgroup * self.samples
    }
}

fn parse(v: &str) -> Option<(u32, u32)> {
    let (w, s) = v.split_once(',')?;
    let (w, s): (u32, u32) = (w.trim().parse().ok()?, s.trim().parse().ok()?);
    ((1..=256).contains(&w) && (1..=MAX_SAMPLES).contains(&s)).then_some((w, s))
}
