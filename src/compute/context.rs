//! The wgpu context of the sampler: the instance, the adapters it finds and the one the sampler
//! opens (reported by `ccoguide info`), and why the GPU path could not answer ([`GpuError`]).
//!
//! Adapter choice: the `CCOGUIDE_ADAPTER` environment variable (a case-insensitive substring of
//! the adapter name) if set, else a hardware adapter (discrete, integrated or virtual GPU), else
//! a CPU adapter (Mesa's lavapipe). The backends searched are Vulkan, Metal and DX12, or those
//! `WGPU_BACKEND` names (e.g. `gl`).

use serde::{Deserialize, Serialize};

/// Why the GPU path could not answer.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum GpuError {
    /// No adapter was found (or none matched `CCOGUIDE_ADAPTER`).
    #[error(
        "no GPU adapter found{0}: install a Vulkan driver (on Debian/Ubuntu, Mesa's lavapipe: apt-get install mesa-vulkan-drivers libvulkan1)"
    )]
    NoAdapter(String),
    /// The device could not be created.
    #[error("cannot open the GPU device: {0}")]
    Device(String),
    /// A dispatch or readback failed (device lost, validation, mapping).
    #[error("GPU dispatch failed: {0}")]
    Dispatch(String),
    /// The problem is outside what the kernels take (more than
    /// [`MAX_ROTORS`](super::layout::MAX_ROTORS) rotors, tables past the adapter's buffer
    /// limits); the CPU path answers it.
    #[error("problem outside the GPU path: {0}")]
    Unsupported(String),
}

/// What an adapter is, as `ccoguide info` reports it.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct AdapterReport {
    /// Adapter name (e.g. `llvmpipe (LLVM 15.0.7, 256 bits)`).
    pub name: String,
    /// Graphics API backend.
    pub backend: String,
    /// Device type (DiscreteGpu, IntegratedGpu, Cpu, …).
    pub device_type: String,
    /// Driver name.
    pub driver: String,
    /// Driver details.
    pub driver_info: String,
}

impl AdapterReport {
    pub(super) fn of(info: &wgpu::AdapterInfo) -> Self {
        Self {
            name: info.name.clone(),
            backend: format!("{:?}", info.backend),
            device_type: format!("{:?}", info.device_type),
            driver: info.driver.clone(),
            driver_info: info.driver_info.clone(),
        }
    }
}

pub(super) fn instance() -> wgpu::Instance {
    let mut desc = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
    if std::env::var_os("WGPU_BACKEND").is_none() {
        // Vulkan, Metal, DX12 (and WebGPU); GL only when WGPU_BACKEND asks for it (its probing
        // prints EGL noise on machines without a display).
        desc.backends = wgpu::Backends::PRIMARY;
    }
    desc.flags = without_indirect_check(desc.flags, std::env::var_os(INDIRECT_CHECK_VAR).is_some());
    wgpu::Instance::new(desc)
}

/// The environment variable that turns wgpu's check of indirect arguments back on (`1`).
const INDIRECT_CHECK_VAR: &str = "WGPU_VALIDATION_INDIRECT_CALL";

/// The instance flags less wgpu's check of indirect dispatch arguments, unless the environment
/// asked for it (`WGPU_VALIDATION_INDIRECT_CALL`, which `flags` then already reflects).
///
/// wgpu (release builds) runs that check as a one-workgroup dispatch of its own before each
/// indirect dispatch, with barriers and a rebinding around it; the early exit makes two
/// (fallback_order, phase2) every tick, and on lavapipe the check cost about 190 µs of a
/// `default` closed-loop tick (`WGPU_VALIDATION_INDIRECT_CALL=0 cargo run --release --example
/// tick_work`, alternating with the check on, two runs each, 2026-12-17: GPU tick p50 1 318 and
/// 1 335 µs against 1 515 and 1 520). The arguments are the device's own, and early.wgsl
/// (`PLAN_X`) says why they always keep to the rules the check enforces.
fn without_indirect_check(flags: wgpu::InstanceFlags, asked: bool) -> wgpu::InstanceFlags {
    if asked {
        flags
    } else {
        flags - wgpu::InstanceFlags::VALIDATION_INDIRECT_CALL
    }
}

/// Every adapter the instance finds, with the one `auto` would pick (index), if any.
#[must_use]
pub fn adapters() -> (Vec<AdapterReport>, Option<usize>) {
    let inst = instance();
    let list = pollster::block_on(inst.enumerate_adapters(wgpu::Backends::all()));
    let chosen = choose(&list);
    (
        list.iter()
            .map(|a| AdapterReport::of(&a.get_info()))
            .collect(),
        chosen,
    )
}

/// What `ccoguide info` prints.
#[derive(Clone, Debug, Serialize)]
pub struct Info {
    /// Every adapter found.
    pub adapters: Vec<AdapterReport>,
    /// The adapter `auto` and `gpu` would open (index into `adapters`), if any.
    pub chosen: Option<usize>,
    /// The backend `auto` would use: `gpu` for a hardware GPU (or an adapter named by
    /// `CCOGUIDE_ADAPTER`), else `cpu`.
    pub auto_backend: &'static str,
    /// Selected limits of the chosen adapter.
    pub limits: Option<LimitsReport>,
    /// The kernels' shape on the chosen adapter (workgroup size, samples per invocation).
    pub shape: Option<super::Shape>,
    /// `auto`'s GPU/CPU crossover on a hardware GPU (measured at start-up, by
    /// `guidance::backend::measure_crossover`; null where `auto` answers on the CPU).
    pub auto_crossover: Option<Crossover>,
}

/// `auto`'s GPU/CPU crossover: the early exit timed on both paths over synthetic ticks of
/// growing size when the evaluator opens a hardware GPU; each backend call of at least `pairs`
/// velocity × heading pairs goes to the GPU, smaller ones to the CPU.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct Crossover {
    /// Pairs per backend call from which the GPU answers; null when the GPU was slower at every
    /// measured size (then every call goes to the CPU).
    pub pairs: Option<u64>,
    /// The synthetic ticks measured, smallest first.
    pub measured: Vec<CrossoverPoint>,
}

/// One size of the crossover measurement.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct CrossoverPoint {
    /// Velocity samples (v_pref included).
    pub velocity_samples: usize,
    /// Heading samples.
    pub heading_samples: usize,
    /// velocity × heading samples.
    pub pairs: u64,
    /// The CPU's early exit, median tick \[µs\].
    pub cpu_us: f64,
    /// The GPU's early exit, median tick \[µs\].
    pub gpu_us: f64,
}

impl Crossover {
    /// The crossover of measured points (by growing size): the smallest size from which the GPU
    /// was at least as fast at every larger size.
    #[must_use]
    pub fn from_points(measured: Vec<CrossoverPoint>) -> Self {
        let mut pairs = None;
        for p in measured.iter().rev() {
            if p.gpu_us <= p.cpu_us {
                pairs = Some(p.pairs);
            } else {
                break;
            }
        }
        Self { pairs, measured }
    }

    /// Whether a backend call of `pairs` pairs goes to the GPU.
    #[must_use]
    pub fn takes_gpu(&self, pairs: u64) -> bool {
        self.pairs.is_some_and(|c| pairs >= c)
    }
}

/// The adapter limits that bound the sampler's problem sizes.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct LimitsReport {
    /// Largest storage buffer binding \[bytes\].
    pub max_storage_buffer_binding_size: u64,
    /// Largest buffer \[bytes\].
    pub max_buffer_size: u64,
    /// Workgroups per dispatch dimension.
    pub max_compute_workgroups_per_dimension: u32,
    /// Storage buffers per shader stage.
    pub max_storage_buffers_per_shader_stage: u32,
}

/// The adapters, the choice and its limits.
#[must_use]
pub fn info() -> Info {
    let inst = instance();
    let list = pollster::block_on(inst.enumerate_adapters(wgpu::Backends::all()));
    let chosen = choose(&list);
    let limits = chosen.map(|i| {
        let l = list[i].limits();
        LimitsReport {
            max_storage_buffer_binding_size: l.max_storage_buffer_binding_size,
            max_buffer_size: l.max_buffer_size,
            max_compute_workgroups_per_dimension: l.max_compute_workgroups_per_dimension,
            max_storage_buffers_per_shader_stage: l.max_storage_buffers_per_shader_stage,
        }
    });
    Info {
        shape: chosen.map(|i| super::Shape::for_adapter(list[i].get_info().device_type)),
        auto_crossover: None,
        adapters: list
            .iter()
            .map(|a| AdapterReport::of(&a.get_info()))
            .collect(),
        auto_backend: if chosen.is_some_and(|i| auto_takes(&list[i].get_info())) {
            "gpu"
        } else {
            "cpu"
        },
        chosen,
        limits,
    }
}

/// Whether `auto` takes this adapter: a hardware (or virtual) GPU, or any adapter named by
/// `CCOGUIDE_ADAPTER`. A CPU driver (Mesa's lavapipe) runs the kernels on the cores the CPU path
/// would use (README, *The GPU sampler*): `auto` answers on the CPU then, and `gpu` still
/// opens it.
fn auto_takes(info: &wgpu::AdapterInfo) -> bool {
    std::env::var_os("CCOGUIDE_ADAPTER").is_some() || info.device_type != wgpu::DeviceType::Cpu
}

/// The adapter `auto` would open, if any (see [`Info::auto_backend`]).
#[must_use]
pub fn auto_adapter() -> Option<AdapterReport> {
    let inst = instance();
    let list = pollster::block_on(inst.enumerate_adapters(wgpu::Backends::all()));
    let i = choose(&list)?;
    let info = list[i].get_info();
    auto_takes(&info).then(|| AdapterReport::of(&info))
}

/// The adapter the GPU sampler opens (the choice these docs describe), if any.
#[must_use]
pub fn chosen_adapter() -> Option<wgpu::Adapter> {
    let mut list = pollster::block_on(instance().enumerate_adapters(wgpu::Backends::all()));
    let i = choose(&list)?;
    Some(list.swap_remove(i))
}

/// The adapter choice of the module docs.
pub(super) fn choose(list: &[wgpu::Adapter]) -> Option<usize> {
    if let Ok(want) = std::env::var("CCOGUIDE_ADAPTER") {
        let want = want.to_lowercase();
        return list
            .iter()
            .position(|a| a.get_info().name.to_lowercase().contains(&want));
    }
    let hardware = list.iter().position(|a| {
        matches!(
            a.get_info().device_type,
            wgpu::DeviceType::DiscreteGpu
                | wgpu::DeviceType::IntegratedGpu
                | wgpu::DeviceType::VirtualGpu
        )
    });
    hardware
        .or_else(|| {
            list.iter()
                .position(|a| a.get_info().device_type == wgpu::DeviceType::Cpu)
        })
        .or(if list.is_empty() { None } else { Some(0) })
}

#[cfg(test)]
mod tests {
    use super::without_indirect_check;
    use wgpu::InstanceFlags as F;

    #[test]
    fn the_indirect_check_is_off_unless_the_environment_asks_for_it() {
        let with = F::VALIDATION_INDIRECT_CALL | F::VALIDATION;
        assert_eq!(without_indirect_check(with, false), F::VALIDATION);
        assert_eq!(without_indirect_check(with, true), with);
        assert_eq!(without_indirect_check(F::empty(), false), F::empty());
    }
}
