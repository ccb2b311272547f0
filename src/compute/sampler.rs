//! The wgpu device side of the sampler: the device opened once on the adapter of the
//! [`context`](super::context) choice (logged and reported), the pipelines created once per rotor
//! count, buffers created once and grown when a larger batch arrives (bind groups rebuilt only
//! then), and one submission per evaluation of a [`batch`](super::batch) of problems: the upload,
//! the `evaluate` kernel (CCO test and thrust step 0), the `thrust_rest` kernel (the survivors'
//! remaining steps), and one copy of the results buffer to a staging buffer; then a compact
//! readback: two u32 per velocity sample (first flagged interval, first feasible heading rank)
//! and a pair count per problem.
//!
//! The selection runs on the CPU from that readback (`guidance::solver::select`, a minimum over
//! the samples, about 0.1 ms for 65 536 in `cargo bench --bench sampler -- select`); the
//! per-sample results are part of the answer anyway, so a GPU reduction would save at most the
//! selection, for a third dispatch.

use std::sync::mpsc;

use bytemuck::Pod;
use tracing::info;
use wgpu::util::DeviceExt;

use super::SAMPLER_WGSL;
use super::batch::{Batch, GpuInput, GpuOutput};
use super::context::{AdapterReport, GpuError, choose, instance};
use super::layout::{
    GpuParams, INVOCATION_SAMPLES, MAX_ROTORS, NONE, ObstacleRow, PredRow, ProblemRow,
    RESULTS_HEAD, RotorRow,
};

/// A storage buffer that grows when a larger batch arrives.
struct Grown {
    buffer: wgpu::Buffer,
    capacity: u64,
    usage: wgpu::BufferUsages,
    label: &'static str,
    /// The largest size it may take (the adapter's binding and buffer limits) [bytes].
    limit: u64,
}

impl Grown {
    fn new(
        device: &wgpu::Device,
        label: &'static str,
        usage: wgpu::BufferUsages,
        limit: u64,
    ) -> Self {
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
            limit,
        }
    }

    /// Makes room for `bytes` (at least 16; at most `limit`, checked by the caller); whether
    /// the buffer was replaced.
    fn ensure(&mut self, device: &wgpu::Device, bytes: u64) -> bool {
        let need = bytes.max(16);
        if need <= self.capacity {
            return false;
        }
        // Doubling, but never past the limit (a binding covers the whole buffer).
        let capacity = need
            .next_power_of_two()
            .min(self.limit.max(need).next_multiple_of(4));
        self.buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(self.label),
            size: capacity,
            usage: self.usage,
            mapped_at_creation: false,
        });
        self.capacity = capacity;
        true
    }

    /// Uploads `data`; whether the buffer was replaced.
    fn write<T: Pod>(&mut self, device: &wgpu::Device, queue: &wgpu::Queue, data: &[T]) -> bool {
        let bytes: &[u8] = bytemuck::cast_slice(data);
        let replaced = self.ensure(device, bytes.len() as u64);
        if !bytes.is_empty() {
            queue.write_buffer(&self.buffer, 0, bytes);
        }
        replaced
    }
}

/// The GPU sampler: context, pipelines and buffers, kept across evaluations.
pub struct GpuSampler {
    device: wgpu::Device,
    queue: wgpu::Queue,
    report: AdapterReport,
    /// The largest buffer a binding may cover [bytes].
    max_binding: u64,
    /// Invocations per workgroup (`WORKGROUP`).
    workgroup: u32,
    /// Invocations of `thrust_rest` (they stride over the survivor entries).
    rest_invocations: u64,
    /// The pipelines (`evaluate`, `thrust_rest`) per rotor count (index `ROTORS − 1`), created
    /// on first use.
    pipelines: [Option<Pipelines>; MAX_ROTORS],
    params: wgpu::Buffer,
    problems: Grown,
    sample_problem: Grown,
    velocity: Grown,
    grid: Grown,
    obstacles: Grown,
    obstacle_start: Grown,
    pred: Grown,
    heading: Grown,
    rotors: Grown,
    survivors: Grown,
    results: Grown,
    staging: Grown,
}

/// The two pipelines of one rotor count, with their bind groups over the current buffers.
struct Pipelines {
    evaluate: wgpu::ComputePipeline,
    rest: wgpu::ComputePipeline,
    /// (evaluate, thrust_rest) bind groups, rebuilt when a buffer is replaced.
    bound: Option<(wgpu::BindGroup, wgpu::BindGroup)>,
}

impl std::fmt::Debug for GpuSampler {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GpuSampler")
            .field("adapter", &self.report)
            .finish_non_exhaustive()
    }
}

/// Storage buffers per shader stage the `evaluate` kernel binds.
const STORAGE_BUFFERS: u32 = 11;

fn pipeline(
    device: &wgpu::Device,
    entry: &str,
    constants: &[(&str, f64)],
) -> wgpu::ComputePipeline {
    let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some(entry),
        source: wgpu::ShaderSource::Wgsl(SAMPLER_WGSL.into()),
    });
    device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label: Some(entry),
        layout: None,
        module: &module,
        entry_point: Some(entry),
        compilation_options: wgpu::PipelineCompilationOptions {
            constants,
            ..Default::default()
        },
        cache: None,
    })
}

/// A bind group for `pipeline`'s (automatic) layout from (binding, buffer) pairs.
fn bind(
    device: &wgpu::Device,
    pipeline: &wgpu::ComputePipeline,
    buffers: &[(u32, &wgpu::Buffer)],
) -> wgpu::BindGroup {
    let entries: Vec<wgpu::BindGroupEntry> = buffers
        .iter()
        .map(|&(binding, b)| wgpu::BindGroupEntry {
            binding,
            resource: b.as_entire_binding(),
        })
        .collect();
    device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: None,
        layout: &pipeline.get_bind_group_layout(0),
        entries: &entries,
    })
}

/// Workgroups of `workgroup` for `n` invocations, split over x and y (x ≤ 65 535).
fn groups(n: u64, workgroup: u32) -> (u32, u32) {
    let g = n.div_ceil(u64::from(workgroup)).max(1);
    let x = g.min(65_535);
    let y = g.div_ceil(x);
    (x as u32, y as u32)
}

impl GpuSampler {
    /// Opens the adapter of the [`context`](super::context) docs' choice and builds the
    /// pipelines.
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
        if limits.max_storage_buffers_per_shader_stage < STORAGE_BUFFERS {
            return Err(GpuError::Device(format!(
                "{} offers {} storage buffers per shader stage, the sampler binds {STORAGE_BUFFERS}",
                report.name, limits.max_storage_buffers_per_shader_stage
            )));
        }
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("ccoguide"),
            required_features: wgpu::Features::empty(),
            // The kernels bind 11 storage buffers, and large sample tables.
            required_limits: limits.clone(),
            ..Default::default()
        }))
        .map_err(|e| GpuError::Device(e.to_string()))?;
        info!(adapter = %report.name, backend = %report.backend, device_type = %report.device_type, driver = %report.driver, "GPU sampler");
        // A CPU driver runs a workgroup as SIMD groups of 8 (256-bit lanes) on one thread:
        // workgroups of one SIMD group spread small problems over every core, and a few
        // invocations striding over the survivors keep both cores busy without idle ones.
        let cpu = report.device_type == "Cpu";
        let workgroup: u32 = if cpu { 8 } else { 64 };
        let storage = wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST;
        // The largest buffer any binding may cover, rounded down to whole words.
        let limit = (limits
            .max_storage_buffer_binding_size
            .min(limits.max_buffer_size))
            & !3;
        let params = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("params"),
            contents: bytemuck::bytes_of(&GpuParams::default()),
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
        });
        Ok(Self {
            max_binding: limit,
            workgroup,
            rest_invocations: if cpu { 256 } else { 65_536 },
            pipelines: Default::default(),
            params,
            problems: Grown::new(&device, "problems", storage, limit),
            sample_problem: Grown::new(&device, "sample_problem", storage, limit),
            velocity: Grown::new(&device, "velocity", storage, limit),
            grid: Grown::new(&device, "grid", storage, limit),
            obstacles: Grown::new(&device, "obstacles", storage, limit),
            obstacle_start: Grown::new(&device, "obstacle_start", storage, limit),
            pred: Grown::new(&device, "pred", storage, limit),
            heading: Grown::new(&device, "heading", storage, limit),
            rotors: Grown::new(&device, "rotors", storage, limit),
            survivors: Grown::new(&device, "survivors", wgpu::BufferUsages::STORAGE, limit),
            results: Grown::new(
                &device,
                "results",
                wgpu::BufferUsages::STORAGE
                    | wgpu::BufferUsages::COPY_SRC
                    | wgpu::BufferUsages::COPY_DST,
                limit,
            ),
            staging: Grown::new(
                &device,
                "staging",
                wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                limit,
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

    /// The largest table a problem batch may bind \[bytes\] (the adapter's storage-binding
    /// and buffer limits); past it a batch is refused with [`GpuError::Unsupported`].
    #[must_use]
    pub fn max_buffer_bytes(&self) -> u64 {
        self.max_binding
    }

    /// Evaluates one problem: every sample's CCO membership and every pair's thrust
    /// feasibility, in one submission.
    pub fn evaluate(&mut self, input: &GpuInput) -> Result<GpuOutput, GpuError> {
        let mut out = self.evaluate_batch(std::slice::from_ref(input))?;
        Ok(out.remove(0))
    }

    /// Evaluates a batch of independent problems (several vehicles, several Monte Carlo runs)
    /// in one submission: two dispatches for the whole batch.
    pub fn evaluate_batch(&mut self, inputs: &[GpuInput]) -> Result<Vec<GpuOutput>, GpuError> {
        let b = Batch::new(inputs)?;
        let n_s = b.velocity.len() as u64;
        let n_p = b.problems.len() as u64;
        let survivor_bytes = 16 * b.chunks;
        let result_bytes = 4 * (RESULTS_HEAD + 2 * n_s + n_p);
        let bytes = |n: usize, each: usize| (n * each) as u64;
        for (what, size) in [
            ("velocity samples", bytes(b.velocity.len(), 16)),
            ("sample problem indices", bytes(b.sample_problem.len(), 4)),
            (
                "problem rows",
                bytes(b.problems.len(), size_of::<ProblemRow>()),
            ),
            ("grid rows", bytes(b.grid.len(), 16)),
            (
                "obstacle rows",
                bytes(b.obstacles.len(), size_of::<ObstacleRow>()),
            ),
            ("obstacle starts", bytes(b.obstacle_start.len(), 4)),
            ("prediction rows", bytes(b.pred.len(), size_of::<PredRow>())),
            ("heading rows", bytes(b.heading.len(), 16)),
            ("rotor rows", bytes(b.rotors.len(), size_of::<RotorRow>())),
            ("survivor entries", survivor_bytes),
            ("results", result_bytes),
        ] {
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
            unused: 0,
        };
        // Validation errors (a limit missed above, a driver refusal) become a GpuError, so the
        // caller answers on the CPU, instead of wgpu's default handler panicking.
        let scope = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let outputs = self.dispatch(&b, inputs, &params, survivor_bytes, result_bytes);
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(GpuError::Dispatch(e.to_string()));
        }
        outputs
    }

    /// Uploads the batch, runs the kernels and reads the results back.
    fn dispatch(
        &mut self,
        b: &Batch,
        inputs: &[GpuInput],
        params: &GpuParams,
        survivor_bytes: u64,
        result_bytes: u64,
    ) -> Result<Vec<GpuOutput>, GpuError> {
        let n_s = b.velocity.len() as u64;
        let rotors = b.rotor_rows.max(1);
        let (d, q) = (&self.device, &self.queue);
        q.write_buffer(&self.params, 0, bytemuck::bytes_of(params));
        // Any replaced buffer invalidates every bind group.
        let replaced = [
            self.problems.write(d, q, &b.problems),
            self.sample_problem.write(d, q, &b.sample_problem),
            self.velocity.write(d, q, &b.velocity),
            self.grid.write(d, q, &b.grid),
            self.obstacles.write(d, q, &b.obstacles),
            self.obstacle_start.write(d, q, &b.obstacle_start),
            self.pred.write(d, q, &b.pred),
            self.heading.write(d, q, &b.heading),
            self.rotors.write(d, q, &b.rotors),
            self.survivors.ensure(d, survivor_bytes),
            self.results.ensure(d, result_bytes),
        ]
        .contains(&true);
        if replaced {
            for p in self.pipelines.iter_mut().flatten() {
                p.bound = None;
            }
        }
        self.staging.ensure(d, result_bytes);
        let constants = [
            ("ROTORS", rotors as f64),
            ("WORKGROUP", f64::from(self.workgroup)),
        ];
        let pipes = self.pipelines[rotors - 1].get_or_insert_with(|| Pipelines {
            evaluate: pipeline(d, "evaluate", &constants),
            rest: pipeline(d, "thrust_rest", &constants),
            bound: None,
        });
        let shared = [
            (0, &self.params),
            (1, &self.problems.buffer),
            (2, &self.sample_problem.buffer),
            (3, &self.velocity.buffer),
            (7, &self.pred.buffer),
            (8, &self.heading.buffer),
            (9, &self.rotors.buffer),
            (10, &self.survivors.buffer),
            (11, &self.results.buffer),
        ];
        let (eval_bg, rest_bg) = pipes.bound.get_or_insert_with(|| {
            let mut all = shared.to_vec();
            all.extend([
                (4, &self.grid.buffer),
                (5, &self.obstacles.buffer),
                (6, &self.obstacle_start.buffer),
            ]);
            (
                bind(d, &pipes.evaluate, &all),
                bind(d, &pipes.rest, &shared),
            )
        });

        let mut enc = d.create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("tick"),
        });
        enc.clear_buffer(&self.results.buffer, 0, Some(result_bytes));
        if n_s > 0 {
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("sampler"),
                timestamp_writes: None,
            });
            pass.set_pipeline(&pipes.evaluate);
            pass.set_bind_group(0, &*eval_bg, &[]);
            let (x, y) = groups(n_s / INVOCATION_SAMPLES as u64, self.workgroup);
            pass.dispatch_workgroups(x, y, 1);
            if b.chunks > 0 {
                pass.set_pipeline(&pipes.rest);
                pass.set_bind_group(0, &*rest_bg, &[]);
                let (x, y) = groups(self.rest_invocations.min(b.chunks), self.workgroup);
                pass.dispatch_workgroups(x, y, 1);
            }
        }
        enc.copy_buffer_to_buffer(
            &self.results.buffer,
            0,
            &self.staging.buffer,
            0,
            result_bytes,
        );
        q.submit(Some(enc.finish()));

        let slice = self.staging.buffer.slice(0..result_bytes);
        let (tx, rx) = mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        d.poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| GpuError::Dispatch(e.to_string()))?;
        rx.recv()
            .map_err(|e| GpuError::Dispatch(e.to_string()))?
            .map_err(|e| GpuError::Dispatch(e.to_string()))?;
        let outputs = {
            let view = slice
                .get_mapped_range()
                .map_err(|e| GpuError::Dispatch(e.to_string()))?;
            let words: &[u32] = bytemuck::cast_slice(&view);
            let (first_interval, rest) = words[RESULTS_HEAD as usize..].split_at(n_s as usize);
            let (first_heading, feasible) = rest.split_at(n_s as usize);
            inputs
                .iter()
                .zip(&b.problems)
                .enumerate()
                .map(|(p, (inp, row))| {
                    let base = row.samples[0] as usize;
                    let n_pairs = inp.velocity.len() as u64 * u64::from(inp.n_heading);
                    // Back from the spatial order to the input's.
                    let unsort = |uploaded: &[u32], decode: fn(u32) -> u32| {
                        let mut out = vec![NONE; inp.velocity.len()];
                        for (pos, &i) in b.order[p].iter().enumerate() {
                            out[i as usize] = decode(uploaded[base + pos]);
                        }
                        out
                    };
                    GpuOutput {
                        first_interval: unsort(first_interval, |k| k),
                        // Stored as NONE − rank (a maximum over the feasible ranks; 0: none).
                        first_heading_rank: if inp.check_thrust {
                            unsort(first_heading, |w| NONE - w)
                        } else {
                            vec![if inp.n_heading > 0 { 0 } else { NONE }; inp.velocity.len()]
                        },
                        feasible_pairs: if inp.check_thrust {
                            feasible[p]
                        } else {
                            u32::try_from(n_pairs).unwrap_or(u32::MAX)
                        },
                    }
                })
                .collect()
        };
        self.staging.buffer.unmap();
        Ok(outputs)
    }
}
