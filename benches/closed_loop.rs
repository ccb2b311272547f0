//! Closed-loop speed: the `track` scenario (20 s simulated, 20 000 control steps at 1 kHz,
//! 1 000 guidance ticks at 50 Hz) on one core, nothing recorded. Throughput is reported in control
//! steps per second; at 1 kHz, steps/s ÷ 1000 = simulated seconds per wall second
//! (target ≥ 1 000× real time).
//!
//! Also the parts of one control step: the controller (position law, command generator,
//! attitude law, allocation), the plant's RK4 step and the filters' exact step.
//!
//! Results log (`cargo bench --bench closed_loop`, medians):
//! - 2026-12-13, 2-core x86_64 sandbox (this project's CI kind), rustc 1.95, first version:
//!   track_20s 10.0 ms (2 000× real time), controller 233 ns, plant_rk4 124 ns,
//!   filters_exact 28 ns.
//! - 2026-12-13, same machine, with δω̄ and collision bookkeeping in every step: track_20s
//!   13.5 ms (1 480× real time), controller 259 ns, plant_rk4 120 ns, filters_exact 28 ns.

use std::hint::black_box;

use ccoguide::control::{Controller, ReferenceSignals, initial_reference};
use ccoguide::math::filter::ReferenceFilters;
use ccoguide::model::plant::{Plant, PlantState};
use ccoguide::sim::closed_loop::{SimConfig, SimMode, run};
use ccoguide::sim::scenario::ScenarioKind;
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use nalgebra::Vector3;

fn track(c: &mut Criterion) {
    let mut config = SimConfig::new(ScenarioKind::Track, 0, SimMode::Direct);
    config.record_every = 0;
    let steps = (config.scenario.duration * f64::from(config.control_rate_hz)).round() as u64;
    let mut group = c.benchmark_group("closed_loop");
    group.sample_size(30);
    group.throughput(Throughput::Elements(steps));
    group.bench_function("track_20s", |b| {
        b.iter(|| black_box(run(black_box(&config)).unwrap().summary.final_distance_m));
    });
    group.finish();
}

fn parts(c: &mut Criterion) {
    let config = SimConfig::new(ScenarioKind::Track, 0, SimMode::Direct);
    let vehicle = config.vehicle.clone();
    let p = config.control.clone();
    let dt = 1e-3;
    let x = PlantState::at_rest(Vector3::zeros(), 0.0);
    let reference = initial_reference(
        p.gains.h,
        &x,
        vehicle.mass(),
        p.gains.gravity,
        vehicle.mass() * p.gains.gravity,
    );
    let mut filters = ReferenceFilters::new(p.gains.h, 0.15, 0.2, dt).unwrap();
    let mut controller = Controller::new(p, vehicle.clone(), dt, 0.0, &x, &reference).unwrap();
    let plant = Plant::new(vehicle, 9.81, config.disturbance.clone(), false);
    let v_star = Vector3::new(2.8, 2.8, 1.4);
    let signals = ReferenceSignals::from_state(&filters, &reference, v_star, 0.3);

    let mut group = c.benchmark_group("control_step");
    group.bench_function("controller", |b| {
        b.iter(|| {
            let out = controller
                .command(black_box(0.1), black_box(&x), black_box(&signals))
                .unwrap();
            controller.applied(out.command.thrust);
            black_box(controller.rotor_commands()[0])
        });
    });
    let rotor = [2.6, 2.4, 2.6, 2.4];
    let mut scratch = Vec::new();
    group.bench_function("plant_rk4", |b| {
        b.iter(|| {
            black_box(
                plant
                    .step(0.1, black_box(&x), black_box(&rotor), dt, &mut scratch)
                    .0,
            )
        })
    });
    let mut state = reference.clone();
    group.bench_function("filters_exact", |b| {
        b.iter(|| {
            filters.step(black_box(&mut state), black_box(v_star), 0.3);
            black_box(state.position[0].x)
        })
    });
    group.finish();
}

criterion_group!(benches, track, parts);
criterion_main!(benches);
