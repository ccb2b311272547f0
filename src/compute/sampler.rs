//! The wgpu device side of the sampler: the device opened once on the adapter of the
//! [`context`](super::context) choice (logged and reported), the pipelines created once per rotor
//! count with the adapter's [`Shape`], buffers created once and grown when a larger batch
//! arrives (the one bind group rebuilt only then), and one submission per evaluation of a
//! [`batch`](super::batch) of problems.
//!
//! Host work per submission: the batch is laid out ([`Packed`], into vectors kept between
//! ticks), its tables written once into a persistently mapped upload buffer (one upload; heading
//! rows a problem slot already holds are skipped), copied into the storage buffers by the
//! command encoder, the kernels dispatched, and the answer copied into a persistent readback
//! buffer; after the wait both buffers are mapped again for the next tick.
//!
//! - [`GpuSampler::select_batch`], the early exit (`shaders/early.wgsl`): `cco_first` where a
//!   problem has a CCO-first list, phase 1, the plan, `fallback_order` and phase 2 by indirect
//!   dispatches the plan wrote, and `finish` where headings do not pack; the readback is
//!   [`STATE_WORDS`] words per problem.
//! - [`GpuSampler::evaluate_batch`], every pair (diagnostics, and the tests that compare every
//!   sample): `evaluate` (CCO test and thrust step 0) and `thrust_rest` (the survivors'
//!   remaining steps); the readback is two u32 per velocity sample and three per problem.

use std::sync::Arc;
use std::sync::atomic::{AtomicU8, Ordering};
use std::time::Instant;

use bytemuck::Pod;
use tracing::info;
use wgpu::util::DeviceExt;

use super::SAMPLER_WGSL;
use super::batch::{EarlyAnswer, GpuInput, GpuOutput, Packed, Path};
use super::context::{AdapterReport, GpuError, chosen_adapter};
use super::layout::{
    CACHE_BUDGET, CACHE_STEPS, EarlyState, GpuParams, HEADING_UNPACKED, INVOCATION_SAMPLES,
    MAX_ROTORS, NONE, ObstacleRow, PLAN_ENTRY, PLAN_LIST, PredRow, ProblemRow, RESULTS_HEAD,
    RotorRow, STATE_WORDS,
};
use super::shape::Shape;

/// A buffer that grows when a larger batch arrives.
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

    /// Makes room for `bytes` (at least 16; at most `limit`, checked by the caller); whether
    /// the buffer was replaced.
    fn ensure(&mut self, device: &wgpu::Device, bytes: u64, limit: u64) -> bool {
        let need = bytes.max(16).next_multiple_of(4);
        if need <= self.capacity {
            return false;
        }
        // Doubling, but never past the limit (a binding covers the whole buffer).
        let capacity = need.next_power_of_two().min(limit.max(need));
        self.buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(self.label),
            size: capacity,
            usage: self.usage,
            mapped_at_creation: false,
        });
        self.capacity = capacity;
        true
    }
}

/// The persistently mapped upload buffer: mapped for writing between submissions.
struct Upload {
    buffer: wgpu::Buffer,
    capacity: u64,
    /// 0: unmapped, 1: a mapping is pending, 2: mapped, 3: the mapping failed.
    mapped: Arc<AtomicU8>,
}

const UNMAPPED: u8 = 0;
const PENDING: u8 = 1;
const MAPPED: u8 = 2;
const FAILED: u8 = 3;

impl Upload {
    fn new(device: &wgpu::Device, capacity: u64) -> Self {
        let capacity = capacity.max(256).next_power_of_two();
        Self {
            buffer: device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("upload"),
                size: capacity,
                usage: wgpu::BufferUsages::MAP_WRITE | wgpu::BufferUsages::COPY_SRC,
                mapped_at_creation: true,
            }),
            capacity,
            mapped: Arc::new(AtomicU8::new(MAPPED)),
        }
    }

    /// Asks for the mapping of the next submission (resolved by the next poll).
    fn remap(&self) {
        self.mapped.store(PENDING, Ordering::Release);
        let flag = Arc::clone(&self.mapped);
        self.buffer
            .slice(..)
            .map_async(wgpu::MapMode::Write, move |r| {
                flag.store(if r.is_ok() { MAPPED } else { FAILED }, Ordering::Release);
            });
    }
}

/// The storage buffers of the tables, in the order of the upload regions.
#[derive(Clone, Copy)]
enum Table {
    Problems,
    SampleProblem,
    Velocity,
    Grid,
    Obstacles,
    ObstacleStart,
    Pred,
    Heading,
    Rotors,
    State,
}

const TABLES: usize = 10;

const TABLE_NAMES: [&str; TABLES] = [
    "problem rows",
    "sample indices",
    "velocity samples",
    "grid rows",
    "obstacle rows",
    "obstacle starts",
    "prediction rows",
    "heading rows",
    "rotor rows",
    "problem states",
];

/// Host time of the last submission, and the device's time for its kernels when the adapter
/// has timestamp queries and [`GpuSampler::set_timing`] asked for them.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Timing {
    /// Laying out the batch and writing the upload buffer \[µs\].
    pub upload_us: f64,
    /// Encoding and submitting \[µs\].
    pub submit_us: f64,
    /// Waiting for the device and the mappings \[µs\].
    pub wait_us: f64,
    /// Decoding the readback \[µs\].
    pub read_us: f64,
    /// The compute pass on the device (timestamps), when measured \[µs\].
    pub kernels_us: Option<f64>,
}

impl Timing {
    /// Where a GPU tick of `total_us` went, when the kernels were timed: [upload, submit, wait
    /// beyond the kernels, readback, the rest of the tick (the tables and the selection)] \[µs\].
    #[must_use]
    pub fn split(&self, total_us: f64) -> Option<[f64; 5]> {
        let k = self.kernels_us?;
        let parts = self.upload_us + self.submit_us + self.wait_us + self.read_us;
        Some([
            self.upload_us,
            self.submit_us,
            self.wait_us - k,
            self.read_us,
            total_us - parts,
        ])
    }
}

/// Timestamp queries of the compute pass.
struct Timestamps {
    set: wgpu::QuerySet,
    resolve: wgpu::Buffer,
    period_ns: f64,
}

/// The GPU sampler: context, pipelines and buffers, kept across evaluations.
pub struct GpuSampler {
    device: wgpu::Device,
    queue: wgpu::Queue,
    report: AdapterReport,
    shape: Shape,
    /// The largest buffer a binding may cover [bytes].
    max_binding: u64,
    /// The pipelines per rotor count (index `ROTORS − 1`), created on first use.
    pipelines: [Option<Pipelines>; MAX_ROTORS],
    /// The one bind group layout every pipeline shares.
    layout: wgpu::BindGroupLayout,
    pipeline_layout: wgpu::PipelineLayout,
    module: wgpu::ShaderModule,
    /// The bind groups over the current buffers (rebuilt when one is replaced): every kernel's,
    /// and the fallback's (`fallback_order` and phase 2 read their indirect dispatch buffer, so
    /// that buffer may not be bound for writing: a placeholder takes its binding).
    bound: Option<(wgpu::BindGroup, wgpu::BindGroup)>,
    /// The fallback's indirect dispatch (x, y, z), written by the plan kernel.
    dispatch: wgpu::Buffer,
    placeholder: wgpu::Buffer,
    params: wgpu::Buffer,
    tables: [Grown; TABLES],
    survivors: Grown,
    results: Grown,
    scratch: Grown,
    plan: Grown,
    vcache: Grown,
    readback: Grown,
    upload: Upload,
    /// The last batch's layout and host-side rows (kept: no allocation per tick once warm).
    packed: Packed,
    sample_problem: Vec<u32>,
    gathered: Vec<[f32; 4]>,
    rotor_pad: Vec<RotorRow>,
    states: Vec<EarlyState>,
    answers: Vec<EarlyAnswer>,
    /// The exhaustive kernels' read-back words.
    words: Vec<u32>,
    /// Per problem slot of the last batch: (heading token, first row, rows) its heading rows
    /// hold on the device.
    heading_slots: Vec<(u64, u32, u32)>,
    copies: Vec<(u64, u64, u64)>,
    timestamps: Option<Timestamps>,
    timing_on: bool,
    timing: Timing,
}

/// The pipelines of one rotor count.
struct Pipelines {
    evaluate: wgpu::ComputePipeline,
    rest: wgpu::ComputePipeline,
    cco_first: wgpu::ComputePipeline,
    phase1: wgpu::ComputePipeline,
    plan: wgpu::ComputePipeline,
    order: wgpu::ComputePipeline,
    phase2: wgpu::ComputePipeline,
    finish: wgpu::ComputePipeline,
}

impl std::fmt::Debug for GpuSampler {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GpuSampler")
            .field("adapter", &self.report)
            .field("shape", &self.shape)
            .finish_non_exhaustive()
    }
}

/// Storage buffers the shared bind group layout holds (bindings 1 … 16).
const STORAGE_BUFFERS: u32 = 16;

/// The shared bind group layout: binding 0 the parameters, 1 … 9 the tables (read-only), 10 …
/// 16 what the kernels write (survivors, results, states, per-sample scratch, the plan, phase
/// 2's dispatch, the velocity-step cache).
fn layout_entries() -> Vec<wgpu::BindGroupLayoutEntry> {
    (0..=STORAGE_BUFFERS)
        .map(|binding| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty: wgpu::BindingType::Buffer {
                ty: if binding == 0 {
                    wgpu::BufferBindingType::Uniform
                } else {
                    wgpu::BufferBindingType::Storage {
                        read_only: binding <= 9,
                    }
                },
                has_dynamic_offset: false,
                min_binding_size: None,
            },
            count: None,
        })
        .collect()
}

/// Workgroups of `workgroup` for `n` invocations, split over x and y (x ≤ 65 535).
fn groups(n: u64, workgroup: u32) -> (u32, u32) {
    split(n.div_ceil(u64::from(workgroup)).max(1))
}

/// `g` workgroups split over x and y (x ≤ 65 535).
fn split(g: u64) -> (u32, u32) {
    let x = g.clamp(1, 65_535);
    let y = g.div_ceil(x);
    (x as u32, y as u32)
}

fn bytes_of<T: Pod>(rows: &[T]) -> &[u8] {
    bytemuck::cast_slice(rows)
}

impl GpuSampler {
    /// Opens the adapter of the [`context`](super::context) docs' choice and builds the
    /// pipelines' shared parts.
    pub fn new() -> Result<Self, GpuError> {
        let Some(adapter) = chosen_adapter() else {
            let why = match std::env::var("CCOGUIDE_ADAPTER") {
                Ok(w) => format!(" matching CCOGUIDE_ADAPTER={w:?}"),
                Err(_) => String::new(),
            };
            return Err(GpuError::NoAdapter(why));
        };
        let adapter_info = adapter.get_info();
        let report = AdapterReport::of(&adapter_info);
        let limits = adapter.limits();
        if limits.max_storage_buffers_per_shader_stage < STORAGE_BUFFERS {
            return Err(GpuError::Device(format!(
                "{} offers {} storage buffers per shader stage, the sampler binds {STORAGE_BUFFERS}",
                report.name, limits.max_storage_buffers_per_shader_stage
            )));
        }
        let timestamp = adapter.features().contains(wgpu::Features::TIMESTAMP_QUERY);
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("ccoguide"),
            required_features: if timestamp {
                wgpu::Features::TIMESTAMP_QUERY
            } else {
                wgpu::Features::empty()
            },
            // The kernels bind 16 storage buffers, and large sample tables.
            required_limits: limits.clone(),
            ..Default::default()
        }))
        .map_err(|e| GpuError::Device(e.to_string()))?;
        let shape = Shape::for_adapter(adapter_info.device_type);
        info!(adapter = %report.name, backend = %report.backend, device_type = %report.device_type, driver = %report.driver, ?shape, "GPU sampler");
        let storage = wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST;
        // The largest buffer any binding may cover, rounded down to whole words.
        let max_binding = (limits
            .max_storage_buffer_binding_size
            .min(limits.max_buffer_size))
            & !3;
        let params = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("params"),
            contents: bytemuck::bytes_of(&GpuParams::default()),
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
        });
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("sampler"),
            entries: &layout_entries(),
        });
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("sampler"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("sampler"),
            source: wgpu::ShaderSource::Wgsl(SAMPLER_WGSL.into()),
        });
        let tables = TABLE_NAMES.map(|name| {
            let usage = if name == "problem states" {
                storage | wgpu::BufferUsages::COPY_SRC
            } else {
                storage
            };
            Grown::new(&device, name, usage)
        });
        let timestamps = timestamp.then(|| Timestamps {
            set: device.create_query_set(&wgpu::QuerySetDescriptor {
                label: Some("pass"),
                ty: wgpu::QueryType::Timestamp,
                count: 2,
            }),
            resolve: device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("timestamps"),
                size: 16,
                usage: wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
                mapped_at_creation: false,
            }),
            period_ns: f64::from(queue.get_timestamp_period()),
        });
        Ok(Self {
            max_binding,
            shape,
            pipelines: Default::default(),
            bound: None,
            params,
            tables,
            survivors: Grown::new(&device, "survivors", wgpu::BufferUsages::STORAGE),
            results: Grown::new(
                &device,
                "results",
                wgpu::BufferUsages::STORAGE
                    | wgpu::BufferUsages::COPY_SRC
                    | wgpu::BufferUsages::COPY_DST,
            ),
            scratch: Grown::new(&device, "scratch", wgpu::BufferUsages::STORAGE),
            plan: Grown::new(&device, "plan", wgpu::BufferUsages::STORAGE),
            vcache: Grown::new(&device, "velocity-step cache", wgpu::BufferUsages::STORAGE),
            readback: Grown::new(
                &device,
                "readback",
                wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            ),
            upload: Upload::new(&device, 1 << 16),
            dispatch: device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("phase 2 dispatch"),
                size: 16,
                usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::INDIRECT,
                mapped_at_creation: false,
            }),
            placeholder: device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("placeholder"),
                size: 16,
                usage: wgpu::BufferUsages::STORAGE,
                mapped_at_creation: false,
            }),
            packed: Packed::default(),
            sample_problem: Vec::new(),
            gathered: Vec::new(),
            rotor_pad: Vec::new(),
            states: Vec::new(),
            answers: Vec::new(),
            words: Vec::new(),
            heading_slots: Vec::new(),
            copies: Vec::new(),
            timestamps,
            timing_on: false,
            timing: Timing::default(),
            layout,
            pipeline_layout,
            module,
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

    /// The kernels' shape on this adapter.
    #[must_use]
    pub fn shape(&self) -> Shape {
        self.shape
    }

    /// The largest table a problem batch may bind \[bytes\] (the adapter's storage-binding
    /// and buffer limits); past it a batch is refused with [`GpuError::Unsupported`].
    #[must_use]
    pub fn max_buffer_bytes(&self) -> u64 {
        self.max_binding
    }

    /// Whether the compute pass's device time is measured (timestamp queries, when the adapter
    /// has them) and reported in [`Self::timing`].
    pub fn set_timing(&mut self, on: bool) {
        self.timing_on = on;
    }

    /// Host and device time of the last submission.
    #[must_use]
    pub fn timing(&self) -> Timing {
        self.timing
    }

    /// Evaluates one problem: every sample's CCO membership and every pair's thrust
    /// feasibility, in one submission.
    pub fn evaluate(&mut self, input: &GpuInput) -> Result<GpuOutput, GpuError> {
        let mut out = self.evaluate_batch(std::slice::from_ref(input))?;
        Ok(out.remove(0))
    }

    /// Evaluates a batch of independent problems (several vehicles, several Monte Carlo runs)
    /// in one submission: every pair, two dispatches for the whole batch.
    pub fn evaluate_batch(&mut self, inputs: &[GpuInput]) -> Result<Vec<GpuOutput>, GpuError> {
        self.guarded(inputs, Path::Exhaustive)?;
        Ok(self.decode_exhaustive(inputs))
    }

    /// The early exit of a batch of problems whose velocity samples are in cost order, in one
    /// submission: each problem's choice and work (in `inputs` order).
    pub fn select_batch(&mut self, inputs: &[GpuInput]) -> Result<&[EarlyAnswer], GpuError> {
        self.guarded(inputs, Path::Early(self.shape))?;
        Ok(&self.answers)
    }

    /// [`Self::submit`] inside an error scope: validation errors (a limit missed, a driver
    /// refusal) become a [`GpuError`], so the caller answers on the CPU, instead of wgpu's
    /// default handler panicking. After any error no heading rows are taken as uploaded.
    fn guarded(&mut self, inputs: &[GpuInput], path: Path) -> Result<(), GpuError> {
        let scope = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let mut out = self.submit(inputs, path);
        if let Some(e) = pollster::block_on(scope.pop()) {
            out = Err(GpuError::Dispatch(e.to_string()));
        }
        if out.is_err() {
            self.heading_slots.clear();
        }
        out
    }

    /// Lays out, uploads, dispatches and reads back one batch.
    fn submit(&mut self, inputs: &[GpuInput], path: Path) -> Result<(), GpuError> {
        let t0 = Instant::now();
        let exhaustive = matches!(path, Path::Exhaustive);
        self.packed.pack(inputs, path)?;
        let b = &self.packed;
        let n_p = b.problems.len() as u64;
        let n_s = b.rows.velocity as u64;
        if !exhaustive && n_p > 65_535 * u64::from(self.shape.workgroup) {
            return Err(GpuError::Unsupported(format!(
                "{n_p} problems in one batch, past the finish kernel's dispatch"
            )));
        }
        let sizes: [u64; TABLES] = [
            n_p * size_of::<ProblemRow>() as u64,
            if exhaustive {
                4 * n_s
            } else {
                4 * b.rows.cco as u64
            },
            16 * n_s,
            16 * b.rows.grid as u64,
            (b.rows.obstacles * size_of::<ObstacleRow>()) as u64,
            4 * b.rows.obstacle_start as u64,
            (b.rows.grid * size_of::<PredRow>()) as u64,
            16 * b.rows.heading as u64,
            (b.rows.rotors * size_of::<RotorRow>()) as u64,
            // The states, then the histograms of first flagged intervals (one word per grid
            // point of each problem).
            if exhaustive {
                0
            } else {
                n_p * size_of::<EarlyState>() as u64 + 4 * b.rows.grid as u64
            },
        ];
        let survivor_bytes = 16 * b.chunks;
        let result_bytes = if exhaustive {
            4 * (RESULTS_HEAD + 2 * n_s + 3 * n_p)
        } else {
            0
        };
        let scratch_bytes = if exhaustive { 0 } else { 16 * n_s };
        let plan_bytes = if exhaustive {
            0
        } else {
            4 * (PLAN_LIST + PLAN_ENTRY * n_p as usize) as u64
        };
        // The velocity-step cache: per phase-1 invocation, up to the batch's grid points, within
        // the budget.
        let invocations = u64::from(b.groups) * u64::from(self.shape.workgroup);
        let cache_steps = if exhaustive || invocations == 0 {
            0
        } else {
            let most = b.problems.iter().map(|r| r.counts[2]).max().unwrap_or(0);
            u64::from(most)
                .min(CACHE_STEPS as u64)
                .min(CACHE_BUDGET.min(self.max_binding) / (32 * invocations))
        };
        let cache_bytes = 32 * invocations * cache_steps;
        let answer_bytes = if exhaustive {
            result_bytes
        } else {
            n_p * size_of::<EarlyState>() as u64
        };
        for (what, size) in TABLE_NAMES.iter().zip(sizes).chain([
            (&"survivor entries", survivor_bytes),
            (&"results", result_bytes),
            (&"per-sample scratch", scratch_bytes),
        ]) {
            if size > self.max_binding {
                return Err(GpuError::Unsupported(format!(
                    "the {what} take {size} bytes, past the adapter's {} byte buffers",
                    self.max_binding
                )));
            }
        }
        let params = GpuParams {
            n_samples: n_s as u32,
            n_problems: n_p as u32,
            capacity: u32::try_from(b.chunks)
                .map_err(|_| GpuError::Unsupported("survivor entries past u32".into()))?,
            groups: b.groups,
            cache_steps: cache_steps as u32,
            cco_rows: b.rows.cco as u32,
            ..GpuParams::default()
        };

        // Buffers: any replaced one invalidates the bind group; a replaced heading buffer
        // holds no rows any more.
        let (d, limit) = (&self.device, self.max_binding);
        let mut replaced = false;
        for (i, (t, size)) in self.tables.iter_mut().zip(sizes).enumerate() {
            let new = t.ensure(d, size, limit);
            if new && i == Table::Heading as usize {
                self.heading_slots.clear();
            }
            replaced |= new;
        }
        replaced |= self.survivors.ensure(d, survivor_bytes, limit);
        replaced |= self.results.ensure(d, result_bytes, limit);
        replaced |= self.scratch.ensure(d, scratch_bytes, limit);
        replaced |= self.plan.ensure(d, plan_bytes, limit);
        replaced |= self.vcache.ensure(d, cache_bytes, limit);
        if replaced {
            self.bound = None;
        }
        let timed = self.timing_on && self.timestamps.is_some();
        let ts_bytes = if timed { 16 } else { 0 };
        self.readback
            .ensure(d, answer_bytes.next_multiple_of(8) + ts_bytes, u64::MAX);

        // The upload: every region at its offset, then the parameters, in one mapped buffer
        // (no `write_buffer`, whose staging would add a command buffer to the submission).
        let mut offsets = [0u64; TABLES];
        let mut total = 0;
        for (o, size) in offsets.iter_mut().zip(sizes) {
            *o = total;
            total += size;
        }
        let params_at = total;
        let params_bytes = size_of::<GpuParams>() as u64;
        self.write_upload(inputs, path, &offsets, &params, params_at)?;
        let upload_us = t0.elapsed().as_secs_f64() * 1e6;

        // Encode: the copies, the pass, the readback copy.
        let t1 = Instant::now();
        let rotors = self.packed.rotor_rows.max(1);
        self.ensure_pipelines(rotors);
        let (bind, bind_phase2) = self.bind_groups();
        let pipes = self.pipelines[rotors - 1].as_ref().expect("created above");
        let mut enc = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("tick"),
            });
        enc.copy_buffer_to_buffer(
            &self.upload.buffer,
            params_at,
            &self.params,
            0,
            params_bytes,
        );
        for (i, (off, size)) in offsets.iter().zip(sizes).enumerate() {
            if size == 0 {
                continue;
            }
            if i == Table::Heading as usize {
                for &(src, dst, len) in &self.copies {
                    enc.copy_buffer_to_buffer(
                        &self.upload.buffer,
                        off + src,
                        &self.tables[i].buffer,
                        dst,
                        len,
                    );
                }
            } else {
                enc.copy_buffer_to_buffer(
                    &self.upload.buffer,
                    *off,
                    &self.tables[i].buffer,
                    0,
                    size,
                );
            }
        }
        if exhaustive {
            enc.clear_buffer(&self.results.buffer, 0, Some(result_bytes));
        }
        let stamps = self.timestamps.as_ref().filter(|_| timed);
        {
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("sampler"),
                timestamp_writes: stamps.map(|t| wgpu::ComputePassTimestampWrites {
                    query_set: &t.set,
                    beginning_of_pass_write_index: Some(0),
                    end_of_pass_write_index: Some(1),
                }),
            });
            pass.set_bind_group(0, &bind, &[]);
            if n_s > 0 {
                let w = self.shape.workgroup;
                if exhaustive {
                    pass.set_pipeline(&pipes.evaluate);
                    let (x, y) = groups(n_s / INVOCATION_SAMPLES as u64, w);
                    pass.dispatch_workgroups(x, y, 1);
                    if self.packed.chunks > 0 {
                        pass.set_pipeline(&pipes.rest);
                        let n = u64::from(self.shape.rest_invocations).min(self.packed.chunks);
                        let (x, y) = groups(n, w);
                        pass.dispatch_workgroups(x, y, 1);
                    }
                } else {
                    // The CCO-first lists, where the batch has any (each invocation takes
                    // `SAMPLES` rows).
                    if self.packed.rows.cco > 0 {
                        pass.set_pipeline(&pipes.cco_first);
                        let n = (self.packed.rows.cco / self.shape.samples as usize) as u64;
                        let (x, y) = groups(n, w);
                        pass.dispatch_workgroups(x, y, 1);
                    }
                    pass.set_pipeline(&pipes.phase1);
                    let (x, y) = split(u64::from(self.packed.groups));
                    pass.dispatch_workgroups(x, y, 1);
                    pass.set_pipeline(&pipes.plan);
                    pass.dispatch_workgroups(1, 1, 1);
                    // The fallback's key order, then phase 2 in it, over the same workgroups.
                    pass.set_bind_group(0, &bind_phase2, &[]);
                    pass.set_pipeline(&pipes.order);
                    pass.dispatch_workgroups_indirect(&self.dispatch, 0);
                    pass.set_pipeline(&pipes.phase2);
                    pass.dispatch_workgroups_indirect(&self.dispatch, 0);
                    // Only problems whose heading bits do not fit need `finish`: the others
                    // carry their headings in their BEST words (a dispatch saved per tick).
                    let unpacked = self
                        .packed
                        .problems
                        .iter()
                        .any(|r| r.early[3] == HEADING_UNPACKED);
                    if unpacked {
                        pass.set_bind_group(0, &bind, &[]);
                        pass.set_pipeline(&pipes.finish);
                        pass.dispatch_workgroups(n_p.div_ceil(u64::from(w)) as u32, 1, 1);
                    }
                }
            }
        }
        let answers = if exhaustive {
            &self.results.buffer
        } else {
            &self.tables[Table::State as usize].buffer
        };
        enc.copy_buffer_to_buffer(answers, 0, &self.readback.buffer, 0, answer_bytes);
        let ts_at = answer_bytes.next_multiple_of(8);
        if let Some(t) = stamps {
            enc.resolve_query_set(&t.set, 0..2, &t.resolve, 0);
            enc.copy_buffer_to_buffer(&t.resolve, 0, &self.readback.buffer, ts_at, 16);
        }
        self.queue.submit(Some(enc.finish()));
        let read_len = (ts_at + ts_bytes).max(8);
        let slice = self.readback.buffer.slice(0..read_len);
        let read_state = Arc::new(AtomicU8::new(PENDING));
        {
            let flag = Arc::clone(&read_state);
            slice.map_async(wgpu::MapMode::Read, move |r| {
                flag.store(if r.is_ok() { MAPPED } else { FAILED }, Ordering::Release);
            });
        }
        self.upload.remap();
        let submit_us = t1.elapsed().as_secs_f64() * 1e6;

        let t2 = Instant::now();
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| GpuError::Dispatch(e.to_string()))?;
        if read_state.load(Ordering::Acquire) != MAPPED {
            return Err(GpuError::Dispatch(
                "the readback could not be mapped".into(),
            ));
        }
        let wait_us = t2.elapsed().as_secs_f64() * 1e6;

        let t3 = Instant::now();
        let mut kernels_us = None;
        {
            let view = slice
                .get_mapped_range()
                .map_err(|e| GpuError::Dispatch(e.to_string()))?;
            if timed {
                let ts: &[u64] = bytemuck::cast_slice(&view[ts_at as usize..(ts_at + 16) as usize]);
                let period = self.timestamps.as_ref().map_or(1.0, |t| t.period_ns);
                kernels_us = Some(ts[1].saturating_sub(ts[0]) as f64 * period * 1e-3);
            }
            if exhaustive {
                self.words.clear();
                self.words
                    .extend_from_slice(bytemuck::cast_slice::<u8, u32>(
                        &view[..answer_bytes as usize],
                    ));
            } else {
                let states: &[EarlyState] = bytemuck::cast_slice(&view[..answer_bytes as usize]);
                self.answers.clear();
                self.answers.extend(
                    states
                        .iter()
                        .zip(&self.packed.problems)
                        .map(|(st, row)| EarlyAnswer::decode(st, row.early[2], row.early[3])),
                );
            }
        }
        self.readback.buffer.unmap();
        self.timing = Timing {
            upload_us,
            submit_us,
            wait_us,
            read_us: t3.elapsed().as_secs_f64() * 1e6,
            kernels_us,
        };
        Ok(())
    }

    /// Writes every region of the batch into the upload buffer (mapped), from `offsets`, and
    /// the parameters at `params_at` (past every region).
    fn write_upload(
        &mut self,
        inputs: &[GpuInput],
        path: Path,
        offsets: &[u64; TABLES],
        params: &GpuParams,
        params_at: u64,
    ) -> Result<(), GpuError> {
        let exhaustive = matches!(path, Path::Exhaustive);
        let total = params_at + size_of::<GpuParams>() as u64;
        if total > self.upload.capacity {
            // A larger one, mapped at creation (the old one is dropped).
            self.upload = Upload::new(&self.device, total);
        }
        if self.upload.mapped.load(Ordering::Acquire) != MAPPED {
            // After a failed submission (or before the first remap resolved): map it now.
            self.upload.remap();
            self.device
                .poll(wgpu::PollType::wait_indefinitely())
                .map_err(|e| GpuError::Dispatch(e.to_string()))?;
            if self.upload.mapped.load(Ordering::Acquire) != MAPPED {
                return Err(GpuError::Dispatch(
                    "the upload buffer could not be mapped".into(),
                ));
            }
        }
        let mut view = self
            .upload
            .buffer
            .slice(..)
            .get_mapped_range_mut()
            .map_err(|e| GpuError::Dispatch(e.to_string()))?;
        let mut put = |at: u64, bytes: &[u8]| {
            if !bytes.is_empty() {
                let at = at as usize;
                view.slice(at..at + bytes.len()).copy_from_slice(bytes);
            }
        };
        let b = &self.packed;
        put(offsets[Table::Problems as usize], bytes_of(&b.problems));
        self.sample_problem.clear();
        self.copies.clear();
        let old_slots = std::mem::take(&mut self.heading_slots);
        for (p, (inp, row)) in inputs.iter().zip(&b.problems).enumerate() {
            let [grid_base, obstacle_base, heading_base, rotor_base] = row.bases.map(u64::from);
            let sample_base = u64::from(row.samples[0]);
            // Velocity samples: in a spatial order, padded, for every pair; as given (the cost
            // order) for the early exit.
            if exhaustive {
                let padded = inp.velocity.len().next_multiple_of(INVOCATION_SAMPLES);
                self.gathered.clear();
                self.gathered
                    .extend(b.order[p].iter().map(|&i| inp.velocity[i as usize]));
                if let Some(&last) = self.gathered.last() {
                    self.gathered.resize(padded, last);
                }
                put(
                    offsets[Table::Velocity as usize] + 16 * sample_base,
                    bytes_of(&self.gathered),
                );
                self.sample_problem
                    .resize(self.sample_problem.len() + padded, p as u32);
            } else {
                put(
                    offsets[Table::Velocity as usize] + 16 * sample_base,
                    bytes_of(inp.velocity),
                );
                // The CCO-first list, padded to the rows its problem row counts.
                let listed = &b.order[p];
                if !listed.is_empty() {
                    self.sample_problem.extend_from_slice(listed);
                    let end = (row.cco[0] + row.cco[1]) as usize;
                    self.sample_problem.resize(end, NONE);
                }
            }
            put(
                offsets[Table::Grid as usize] + 16 * grid_base,
                bytes_of(inp.grid),
            );
            put(
                offsets[Table::Obstacles as usize] + 32 * obstacle_base,
                bytes_of(inp.obstacles),
            );
            put(
                offsets[Table::ObstacleStart as usize] + 4 * u64::from(row.samples[3]),
                bytes_of(inp.obstacle_start),
            );
            if !inp.thrust.has_tables() {
                self.heading_slots.push((0, 0, 0));
                continue;
            }
            put(
                offsets[Table::Pred as usize] + 48 * grid_base,
                bytes_of(inp.pred),
            );
            // Heading rows: skipped where this slot holds them already.
            let slot = (inp.heading_token, row.bases[2], inp.heading.len() as u32);
            self.heading_slots.push(slot);
            if inp.heading_token == 0 || old_slots.get(p) != Some(&slot) {
                put(
                    offsets[Table::Heading as usize] + 16 * heading_base,
                    bytes_of(inp.heading),
                );
                let (src, len) = (16 * heading_base, 16 * inp.heading.len() as u64);
                match self.copies.last_mut() {
                    Some(last) if last.0 + last.2 == src => last.2 += len,
                    _ => self.copies.push((src, src, len)),
                }
            }
            // Rotor rows, then rows that always pass up to the batch's most rotors
            // (f = 0 within ±f32::MAX).
            self.rotor_pad.clear();
            self.rotor_pad.extend_from_slice(inp.rotors);
            self.rotor_pad.resize(
                b.rotor_rows,
                RotorRow {
                    alloc: [0.0; 4],
                    bounds: [-f32::MAX, f32::MAX, 0.0, 0.0],
                },
            );
            put(
                offsets[Table::Rotors as usize] + 32 * rotor_base,
                bytes_of(&self.rotor_pad),
            );
        }
        put(
            offsets[Table::SampleProblem as usize],
            bytes_of(&self.sample_problem),
        );
        if !exhaustive {
            self.states.clear();
            self.states.resize(b.problems.len(), EarlyState::INITIAL);
            put(offsets[Table::State as usize], bytes_of(&self.states));
        }
        put(params_at, bytemuck::bytes_of(params));
        if !exhaustive {
            // The histograms after the states, zero.
            let at = offsets[Table::State as usize] as usize + 4 * STATE_WORDS * b.problems.len();
            view.slice(at..at + 4 * b.rows.grid).fill(0);
        }
        drop(view);
        self.upload.buffer.unmap();
        self.upload.mapped.store(UNMAPPED, Ordering::Release);
        Ok(())
    }

    /// Creates the pipelines of `rotors` rotor rows on first use.
    fn ensure_pipelines(&mut self, rotors: usize) {
        let (d, module, layout, shape) = (
            &self.device,
            &self.module,
            &self.pipeline_layout,
            self.shape,
        );
        self.pipelines[rotors - 1].get_or_insert_with(|| {
            let constants = [
                ("ROTORS", rotors as f64),
                ("WORKGROUP", f64::from(shape.workgroup)),
                ("SAMPLES", f64::from(shape.samples)),
            ];
            let pipeline = |entry: &str| {
                d.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                    label: Some(entry),
                    layout: Some(layout),
                    module,
                    entry_point: Some(entry),
                    compilation_options: wgpu::PipelineCompilationOptions {
                        constants: &constants,
                        ..Default::default()
                    },
                    cache: None,
                })
            };
            Pipelines {
                evaluate: pipeline("evaluate"),
                rest: pipeline("thrust_rest"),
                cco_first: pipeline("cco_first"),
                phase1: pipeline("phase1"),
                plan: pipeline("plan_fallback"),
                order: pipeline("fallback_order"),
                phase2: pipeline("phase2"),
                finish: pipeline("finish"),
            }
        });
    }

    /// The bind groups over the current buffers (see [`Self::bound`]).
    fn bind_groups(&mut self) -> (wgpu::BindGroup, wgpu::BindGroup) {
        if let Some(b) = &self.bound {
            return b.clone();
        }
        let t = &self.tables;
        let mut buffers: [&wgpu::Buffer; 17] = [
            &self.params,
            &t[Table::Problems as usize].buffer,
            &t[Table::SampleProblem as usize].buffer,
            &t[Table::Velocity as usize].buffer,
            &t[Table::Grid as usize].buffer,
            &t[Table::Obstacles as usize].buffer,
            &t[Table::ObstacleStart as usize].buffer,
            &t[Table::Pred as usize].buffer,
            &t[Table::Heading as usize].buffer,
            &t[Table::Rotors as usize].buffer,
            &self.survivors.buffer,
            &self.results.buffer,
            &t[Table::State as usize].buffer,
            &self.scratch.buffer,
            &self.plan.buffer,
            &self.dispatch,
            &self.vcache.buffer,
        ];
        let group = |buffers: &[&wgpu::Buffer; 17]| {
            let entries: Vec<wgpu::BindGroupEntry> = buffers
                .iter()
                .enumerate()
                .map(|(binding, b)| wgpu::BindGroupEntry {
                    binding: binding as u32,
                    resource: b.as_entire_binding(),
                })
                .collect();
            self.device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("sampler"),
                layout: &self.layout,
                entries: &entries,
            })
        };
        let all = group(&buffers);
        buffers[15] = &self.placeholder;
        let phase2 = group(&buffers);
        self.bound = Some((all.clone(), phase2.clone()));
        (all, phase2)
    }

    /// The exhaustive outputs from the results words (back from the spatial order).
    fn decode_exhaustive(&self, inputs: &[GpuInput]) -> Vec<GpuOutput> {
        let words = &self.words;
        let b = &self.packed;
        let n_s = b.rows.velocity;
        let n_p = b.problems.len();
        let (collision_key, rest) = words[RESULTS_HEAD as usize..].split_at(n_s);
        let (first_heading, rest) = rest.split_at(n_s);
        let (feasible, steps) = rest.split_at(n_p);
        inputs
            .iter()
            .zip(&b.problems)
            .enumerate()
            .map(|(p, (inp, row))| {
                let base = row.samples[0] as usize;
                let n_pairs = inp.velocity.len() as u64 * u64::from(inp.n_heading);
                let unsort = |uploaded: &[u32], decode: fn(u32) -> u32| {
                    let mut out = vec![NONE; inp.velocity.len()];
                    for (pos, &i) in b.order[p].iter().enumerate() {
                        out[i as usize] = decode(uploaded[base + pos]);
                    }
                    out
                };
                let thrust = inp.thrust == super::batch::ThrustTest::Run;
                GpuOutput {
                    collision_key: unsort(collision_key, |k| k),
                    // Stored as NONE − rank (a maximum over the feasible ranks; 0: none).
                    first_heading_rank: if inp.thrust.has_tables() {
                        unsort(first_heading, |w| NONE - w)
                    } else {
                        vec![if inp.n_heading > 0 { 0 } else { NONE }; inp.velocity.len()]
                    },
                    feasible_pairs: if inp.thrust.has_tables() {
                        feasible[p]
                    } else {
                        u32::try_from(n_pairs).unwrap_or(u32::MAX)
                    },
                    // Step 0 of every pair, then the survivors' steps.
                    pairs_evaluated: if thrust { n_pairs } else { 0 },
                    pair_steps: if thrust {
                        n_pairs + (u64::from(steps[2 * p]) | (u64::from(steps[2 * p + 1]) << 32))
                    } else {
                        0
                    },
                }
            })
            .collect()
    }
}
