//! The wgpu host side of the sampler: one context created once (adapter choice logged and
//! reported), both pipelines created once, buffers created once and grown when a larger problem
//! arrives, one submission per evaluation (upload, CCO kernel, thrust kernel, copy to a staging
//! buffer), then a compact readback (two u32 per velocity sample and one counter).
//!
//! Adapter choice: the `CCOGUIDE_ADAPTER` environment variable (a case-insensitive substring of
//! the adapter name) if set, else a hardware adapter (discrete, integrated or virtual GPU), else
//! a CPU adapter (Mesa's lavapipe). The backends searched are Vulkan, Metal and DX12, or those
//! `WGPU_BACKEND` names (e.g. `gl`).

use std::sync::mpsc;

use bytemuck::Pod;
use serde::Serialize;
use tracing::info;
use wgpu::util::DeviceExt;

use super::layout::{GpuParams, NONE, ObstacleRow, PredRow, RotorRow};
use super::{CCO_WGSL, THRUST_WGSL};

/// Grid steps whose heading-independent part the first thrust pass computes once per velocity
/// (`EARLY_STEPS` in `shaders/thrust.wgsl`).
const EARLY_STEPS: u32 = 4;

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
    fn of(info: &wgpu::AdapterInfo) -> Self {
        Self {
            name: info.name.clone(),
            backend: format!("{:?}", info.backend),
            device_type: format!("{:?}", info.device_type),
            driver: info.driver.clone(),
            driver_info: info.driver_info.clone(),
        }
    }
}

fn instance() -> wgpu::Instance {
    let mut desc = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
    if std::env::var_os("WGPU_BACKEND").is_none() {
        // Vulkan, Metal, DX12 (and WebGPU); GL only when WGPU_BACKEND asks for it (its probing
        // prints EGL noise on machines without a display).
        desc.backends = wgpu::Backends::PRIMARY;
    }
    wgpu::Instance::new(desc)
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
    /// The backend `auto` would use: `gpu` or `cpu`.
    pub auto_backend: &'static str,
    /// Selected limits of the chosen adapter.
    pub limits: Option<LimitsReport>,
}

/// The adapter limits that bound the sampler's problem sizes.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct LimitsReport {
    /// Largest storage buffer binding [bytes].
    pub max_storage_buffer_binding_size: u64,
    /// Largest buffer [bytes].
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
        adapters: list
            .iter()
            .map(|a| AdapterReport::of(&a.get_info()))
            .collect(),
        chosen,
        auto_backend: if chosen.is_some() { "gpu" } else { "cpu" },
        limits,
    }
}

/// The adapter choice of the module docs.
fn choose(list: &[wgpu::Adapter]) -> Option<usize> {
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

/// One input of an evaluation: the per-tick tables in f32.
#[derive(Clone, Copy, Debug)]
pub struct GpuInput<'a> {
    /// Constants.
    pub params: GpuParams,
    /// Velocity samples (v, ‖v‖).
    pub velocity: &'a [[f32; 4]],
    /// (g0, g1, 0, 0) per grid point.
    pub grid: &'a [[f32; 4]],
    /// Obstacle rows, obstacle-major.
    pub obstacles: &'a [ObstacleRow],
    /// First interval any sample can flag, per obstacle.
    pub obstacle_start: &'a [u32],
    /// Prediction rows per grid point.
    pub pred: &'a [PredRow],
    /// Heading rows (cos, sin, rate, accel), rank-major (rank · n_steps + k).
    pub heading: &'a [[f32; 4]],
    /// Rotor rows.
    pub rotors: &'a [RotorRow],
    /// Whether to run the thrust kernel (else every pair counts as feasible).
    pub check_thrust: bool,
}

/// What an evaluation returns.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct GpuOutput {
    /// Per velocity sample: the first flagged interval k, [`NONE`] outside the CCO.
    pub first_interval: Vec<u32>,
    /// Per velocity sample: the smallest feasible heading rank, [`NONE`] if none.
    pub first_heading_rank: Vec<u32>,
    /// Feasible pairs.
    pub feasible_pairs: u32,
}

/// A storage buffer that grows when a larger problem arrives.
struct Grown {
    buffer: wgpu::Buffer,
    capacity: u64,
    usage: wgpu::BufferUsages,
    label: &'static str,
}

impl Grown {
    fn new(device: &wgpu::Device, label: &'static str, usage: wgpu::BufferUsages) -> Self {
        let capacity = 256;
        Self {
            buffer: device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: capacity,
                usage,
                mapped_at_creation: false,
            }),
            capacity,
            usage,
            label,
        }
    }

    /// Makes room for `bytes` (at least 16) and returns whether the buffer was replaced.
    fn ensure(&mut self, device: &wgpu::Device, bytes: u64) -> bool {
        let need = bytes.max(16);
        if need <= self.capacity {
            return false;
        }
        let capacity = need.next_power_of_two();
        self.buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(self.label),
            size: capacity,
            usage: self.usage,
            mapped_at_creation: false,
        });
        self.capacity = capacity;
        true
    }

    fn write<T: Pod>(&mut self, device: &wgpu::Device, queue: &wgpu::Queue, data: &[T]) {
        let bytes: &[u8] = bytemuck::cast_slice(data);
        self.ensure(device, bytes.len() as u64);
        if !bytes.is_empty() {
            queue.write_buffer(&self.buffer, 0, bytes);
        }
    }
}

/// The GPU sampler: context, pipelines and buffers, kept across evaluations.
pub struct GpuSampler {
    device: wgpu::Device,
    queue: wgpu::Queue,
    report: AdapterReport,
    cco: wgpu::ComputePipeline,
    steps: wgpu::ComputePipeline,
    thrust: wgpu::ComputePipeline,
    params: wgpu::Buffer,
    velocity: Grown,
    grid: Grown,
    obstacles: Grown,
    obstacle_start: Grown,
    pred: Grown,
    heading: Grown,
    rotors: Grown,
    first_interval: Grown,
    first_heading: Grown,
    feasible: Grown,
    early_steps: Grown,
    staging: Grown,
}

impl std::fmt::Debug for GpuSampler {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GpuSampler")
            .field("adapter", &self.report)
            .finish_non_exhaustive()
    }
}

fn pipeline(device: &wgpu::Device, src: &str, entry: &str) -> wgpu::ComputePipeline {
    let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some(entry),
        source: wgpu::ShaderSource::Wgsl(src.into()),
    });
    device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label: Some(entry),
        layout: None,
        module: &module,
        entry_point: Some(entry),
        compilation_options: wgpu::PipelineCompilationOptions::default(),
        cache: None,
    })
}

/// Workgroups of 64 for `n` invocations, split over x and y (x ≤ 65 535).
fn groups(n: u64) -> (u32, u32) {
    let g = n.div_ceil(64).max(1);
    let x = g.min(65_535);
    let y = g.div_ceil(x);
    (x as u32, y as u32)
}

impl GpuSampler {
    /// Opens the adapter of the module docs' choice and builds the pipelines.
    pub fn new() -> Result<Self, GpuError> {
        let inst = instance();
        let list = pollster::block_on(inst.enumerate_adapters(wgpu::Backends::all()));
        let Some(i) = choose(&list) else {
            let why = match std::env::var("CCOGUIDE_ADAPTER") {
                Ok(w) => format!(" matching CCOGUIDE_ADAPTER={w:?}"),
                Err(_) => String::new(),
            };
            return Err(GpuError::NoAdapter(why));
        };
        let adapter = &list[i];
        let report = AdapterReport::of(&adapter.get_info());
        let limits = adapter.limits();
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("ccoguide"),
            required_features: wgpu::Features::empty(),
            // The kernels bind up to 6 storage buffers and large sample tables.
            required_limits: limits,
            ..Default::default()
        }))
        .map_err(|e| GpuError::Device(e.to_string()))?;
        info!(adapter = %report.name, backend = %report.backend, device_type = %report.device_type, driver = %report.driver, "GPU sampler");
        let storage = wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST;
        let output = wgpu::BufferUsages::STORAGE
            | wgpu::BufferUsages::COPY_SRC
            | wgpu::BufferUsages::COPY_DST;
        let params = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("params"),
            contents: bytemuck::bytes_of(&GpuParams::default()),
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
        });
        Ok(Self {
            cco: pipeline(&device, CCO_WGSL, "cco"),
            steps: pipeline(&device, THRUST_WGSL, "velocity_steps"),
            thrust: pipeline(&device, THRUST_WGSL, "thrust"),
            params,
            velocity: Grown::new(&device, "velocity", storage),
            grid: Grown::new(&device, "grid", storage),
            obstacles: Grown::new(&device, "obstacles", storage),
            obstacle_start: Grown::new(&device, "obstacle_start", storage),
            pred: Grown::new(&device, "pred", storage),
            heading: Grown::new(&device, "heading", storage),
            rotors: Grown::new(&device, "rotors", storage),
            first_interval: Grown::new(&device, "first_interval", output),
            first_heading: Grown::new(&device, "first_heading", output),
            feasible: Grown::new(&device, "feasible", output),
            early_steps: Grown::new(&device, "early_steps", wgpu::BufferUsages::STORAGE),
            staging: Grown::new(
                &device,
                "staging",
                wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            ),
            device,
            queue,
            report,
        })
    }

    /// The adapter in use.
    #[must_use]
    pub fn adapter(&self) -> &AdapterReport {
        &self.report
    }

    /// Evaluates every sample's CCO membership and every pair's thrust feasibility in one
    /// submission.
    pub fn evaluate(&mut self, input: &GpuInput) -> Result<GpuOutput, GpuError> {
        let d = &self.device;
        let q = &self.queue;
        let n_v = input.velocity.len();
        let n_pairs = (n_v as u64) * u64::from(input.params.n_heading);
        q.write_buffer(&self.params, 0, bytemuck::bytes_of(&input.params));
        self.velocity.write(d, q, input.velocity);
        self.grid.write(d, q, input.grid);
        self.obstacles.write(d, q, input.obstacles);
        self.obstacle_start.write(d, q, input.obstacle_start);
        self.pred.write(d, q, input.pred);
        self.heading.write(d, q, input.heading);
        self.rotors.write(d, q, input.rotors);
        self.first_interval.ensure(d, 4 * n_v as u64);
        self.first_heading.write(d, q, &vec![NONE; n_v.max(1)]);
        self.feasible.write(d, q, &[0u32; 4]);
        let early = u64::from(input.params.n_steps.min(EARLY_STEPS));
        self.early_steps.ensure(d, 32 * n_v as u64 * early);
        let out_bytes = 4 * (2 * n_v as u64 + 1);
        self.staging.ensure(d, out_bytes);

        fn entries<'a>(bufs: &[&'a wgpu::Buffer]) -> Vec<wgpu::BindGroupEntry<'a>> {
            bufs.iter()
                .enumerate()
                .map(|(i, b)| wgpu::BindGroupEntry {
                    binding: i as u32,
                    resource: b.as_entire_binding(),
                })
                .collect()
        }
        let cco_bg = d.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("cco"),
            layout: &self.cco.get_bind_group_layout(0),
            entries: &entries(&[
                &self.params,
                &self.velocity.buffer,
                &self.grid.buffer,
                &self.obstacles.buffer,
                &self.obstacle_start.buffer,
                &self.first_interval.buffer,
            ]),
        });
        let thrust_bgs = input.check_thrust.then(|| {
            let steps = d.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("velocity_steps"),
                layout: &self.steps.get_bind_group_layout(0),
                entries: &[
                    wgpu::BindGroupEntry {
                        binding: 0,
                        resource: self.params.as_entire_binding(),
                    },
                    wgpu::BindGroupEntry {
                        binding: 1,
                        resource: self.velocity.buffer.as_entire_binding(),
                    },
                    wgpu::BindGroupEntry {
                        binding: 2,
                        resource: self.pred.buffer.as_entire_binding(),
                    },
                    wgpu::BindGroupEntry {
                        binding: 7,
                        resource: self.early_steps.buffer.as_entire_binding(),
                    },
                ],
            });
            let pairs = d.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("thrust"),
                layout: &self.thrust.get_bind_group_layout(0),
                entries: &entries(&[
                    &self.params,
                    &self.velocity.buffer,
                    &self.pred.buffer,
                    &self.heading.buffer,
                    &self.rotors.buffer,
                    &self.first_heading.buffer,
                    &self.feasible.buffer,
                    &self.early_steps.buffer,
                ]),
            });
            (steps, pairs)
        });
        let mut enc = d.create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("tick"),
        });
        {
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("sampler"),
                timestamp_writes: None,
            });
            if n_v > 0 {
                pass.set_pipeline(&self.cco);
                pass.set_bind_group(0, &cco_bg, &[]);
                let (x, y) = groups(n_v as u64);
                pass.dispatch_workgroups(x, y, 1);
            }
            if let Some((steps_bg, pairs_bg)) = &thrust_bgs
                && n_pairs > 0
            {
                pass.set_pipeline(&self.steps);
                pass.set_bind_group(0, steps_bg, &[]);
                let (x, y) = groups(n_v as u64 * early);
                pass.dispatch_workgroups(x, y, 1);
                pass.set_pipeline(&self.thrust);
                pass.set_bind_group(0, pairs_bg, &[]);
                let (x, y) = groups(n_pairs);
                pass.dispatch_workgroups(x, y, 1);
            }
        }
        let v_bytes = 4 * n_v as u64;
        if n_v > 0 {
            enc.copy_buffer_to_buffer(
                &self.first_interval.buffer,
                0,
                &self.staging.buffer,
                0,
                v_bytes,
            );
            enc.copy_buffer_to_buffer(
                &self.first_heading.buffer,
                0,
                &self.staging.buffer,
                v_bytes,
                v_bytes,
            );
        }
        enc.copy_buffer_to_buffer(
            &self.feasible.buffer,
            0,
            &self.staging.buffer,
            2 * v_bytes,
            4,
        );
        q.submit(Some(enc.finish()));

        let slice = self.staging.buffer.slice(0..out_bytes);
        let (tx, rx) = mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        d.poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| GpuError::Dispatch(e.to_string()))?;
        rx.recv()
            .map_err(|e| GpuError::Dispatch(e.to_string()))?
            .map_err(|e| GpuError::Dispatch(e.to_string()))?;
        let out = {
            let view = slice
                .get_mapped_range()
                .map_err(|e| GpuError::Dispatch(e.to_string()))?;
            let words: &[u32] = bytemuck::cast_slice(&view);
            let (first_interval, rest) = words.split_at(n_v);
            let (first_heading, feasible) = rest.split_at(n_v);
            let first_heading_rank = if input.check_thrust {
                first_heading.to_vec()
            } else {
                vec![if input.params.n_heading > 0 { 0 } else { NONE }; n_v]
            };
            GpuOutput {
                first_interval: first_interval.to_vec(),
                first_heading_rank,
                feasible_pairs: if input.check_thrust {
                    feasible[0]
                } else {
                    u32::try_from(n_pairs).unwrap_or(u32::MAX)
                },
            }
        };
        self.staging.buffer.unmap();
        Ok(out)
    }
}
