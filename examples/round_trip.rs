//! The adapter's own floor: what one submission costs with nothing to compute, apart from the
//! sampler. Each round trip encodes `d` dispatches of a one-invocation kernel (one `u32`
//! incremented in a storage buffer) in one compute pass, copies 4 bytes to a mappable buffer,
//! submits, maps it and waits (with `--copies c`, after c small copies between two other
//! buffers, as the sampler's upload makes), as the GPU sampler's tick does (`compute::GpuSampler`, whose
//! early exit has three or four dispatches and about ten copies; it also makes one dispatch
//! indirect and re-maps its upload buffer, so its own floor is higher). Prints one
//! JSON line per (d, c) with the median and p90 round trip over the iterations (after 50
//! warm-up ones), on the adapter the sampler would open (`compute::context::chosen_adapter`).
//!
//! Compare with the sampler bench's `floor_1x1/0obs/gpu` (the sampler's whole tick on a problem
//! of one sample and one heading) to see how much of a GPU tick's fixed cost is the driver's.
//!
//! ```sh
//! cargo run --release --example round_trip -- [--iterations 1000] [--dispatches 0,1,4] [--copies 0,10]
//! ```

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use ccoguide::compute::context::chosen_adapter;
use clap::Parser;
use serde_json::json;

#[derive(Parser)]
struct Args {
    /// Timed round trips per (dispatches, copies).
    #[arg(long, default_value_t = 1000, value_parser = clap::value_parser!(u32).range(1..))]
    iterations: u32,
    /// Dispatches per round trip, comma-separated (0: the copy and the map alone).
    #[arg(long, value_delimiter = ',', default_value = "0,1,4")]
    dispatches: Vec<u32>,
    /// Extra buffer-to-buffer copies per round trip (4 bytes each, before the pass; the
    /// sampler's upload makes about ten), comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "0")]
    copies: Vec<u32>,
}

const KERNEL: &str = "
@group(0) @binding(0) var<storage, read_write> counter: array<u32>;
@compute @workgroup_size(1)
fn main() {
    counter[0] = counter[0] + 1u;
}
";

fn main() {
    let args = Args::parse();
    let adapter = chosen_adapter().expect("a GPU adapter (lavapipe: mesa-vulkan-drivers)");
    let info = adapter.get_info();
    eprintln!("adapter: {} ({:?})", info.name, info.device_type);
    let (device, queue) =
        pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor::default()))
            .expect("a device");
    let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some("round trip"),
        source: wgpu::ShaderSource::Wgsl(KERNEL.into()),
    });
    let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label: Some("round trip"),
        layout: None,
        module: &module,
        entry_point: Some("main"),
        compilation_options: wgpu::PipelineCompilationOptions::default(),
        cache: None,
    });
    let counter = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("counter"),
        size: 4,
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
        mapped_at_creation: false,
    });
    let readback = device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("readback"),
        size: 4,
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let bind = device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("round trip"),
        layout: &pipeline.get_bind_group_layout(0),
        entries: &[wgpu::BindGroupEntry {
            binding: 0,
            resource: counter.as_entire_binding(),
        }],
    });
    let (source, target) = [wgpu::BufferUsages::COPY_SRC, wgpu::BufferUsages::COPY_DST]
        .map(|usage| {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("copies"),
                size: 4 * 64,
                usage,
                mapped_at_creation: false,
            })
        })
        .into();
    let mut seen = 0u32;
    for (&d, &c) in args
        .dispatches
        .iter()
        .flat_map(|d| args.copies.iter().map(move |c| (d, c)))
    {
        let mut us = Vec::new();
        for i in 0..args.iterations + 50 {
            let t0 = Instant::now();
            let mut enc = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("round trip"),
            });
            for k in 0..u64::from(c) {
                let at = 4 * (k % 64);
                enc.copy_buffer_to_buffer(&source, at, &target, at, 4);
            }
            if d > 0 {
                let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor::default());
                pass.set_pipeline(&pipeline);
                pass.set_bind_group(0, &bind, &[]);
                for _ in 0..d {
                    pass.dispatch_workgroups(1, 1, 1);
                }
            }
            enc.copy_buffer_to_buffer(&counter, 0, &readback, 0, 4);
            queue.submit(Some(enc.finish()));
            let mapped = Arc::new(AtomicBool::new(false));
            let flag = Arc::clone(&mapped);
            let slice = readback.slice(..);
            slice.map_async(wgpu::MapMode::Read, move |r| {
                flag.store(r.is_ok(), Ordering::Release);
            });
            device
                .poll(wgpu::PollType::wait_indefinitely())
                .expect("the device answers");
            assert!(mapped.load(Ordering::Acquire), "the readback mapped");
            let value =
                bytemuck::cast_slice::<u8, u32>(&slice.get_mapped_range().expect("mapped"))[0];
            readback.unmap();
            if i >= 50 {
                us.push(t0.elapsed().as_secs_f64() * 1e6);
            }
            // Every dispatch ran: the counter moved by d (a check that the work was done).
            assert_eq!(value, seen + d, "the counter after {d} dispatches");
            seen = value;
        }
        us.sort_by(f64::total_cmp);
        let at = |q: f64| us[((us.len() - 1) as f64 * q).round() as usize];
        println!(
            "{}",
            json!({
                "adapter": info.name,
                "dispatches": d,
                "copies": c,
                "iterations": args.iterations,
                "round_trip_p50_us": at(0.5),
                "round_trip_p90_us": at(0.9),
            })
        );
    }
}
