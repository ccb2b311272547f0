//! The sliding-mode differentiator (35)/(56): finite-time convergence on known signals.

use ccoguide::math::differentiator::{Differentiator, DifferentiatorGains};
use nalgebra::Vector3;

/// Runs a differentiator on `f(t)` sampled at `rate` Hz for `t_end` seconds; returns the
/// largest errors of z₀, z₁, z₂ over t ∈ [t_check, t_end] against `df(k, t)`.
fn track(
    gains: &DifferentiatorGains,
    rate: f64,
    t_end: f64,
    t_check: f64,
    f: impl Fn(f64) -> Vector3<f64>,
    df: impl Fn(usize, f64) -> Vector3<f64>,
) -> [f64; 3] {
    let dt = 1.0 / rate;
    let mut d = Differentiator::new(gains, f(0.0)).unwrap();
    let mut worst = [0.0_f64; 3];
    let steps = (t_end * rate) as usize;
    for k in 0..=steps {
        let t = k as f64 * dt;
        d.evaluate(&f(t));
        if t >= t_check {
            for (i, w) in worst.iter_mut().enumerate() {
                *w = w.max((d.z(i) - df(i, t)).norm());
            }
        }
        d.advance(dt);
    }
    worst
}

fn sines(t: f64) -> Vector3<f64> {
    Vector3::new(t.sin(), (t + 1.0).sin(), -(0.5 * t).sin())
}

fn sines_derivative(k: usize, t: f64) -> Vector3<f64> {
    // d^k/dt^k sin(a t + b) = a^k sin(a t + b + kπ/2).
    let phase = k as f64 * std::f64::consts::FRAC_PI_2;
    Vector3::new(
        (t + phase).sin(),
        (t + 1.0 + phase).sin(),
        -(0.5f64.powi(k as i32)) * (0.5 * t + phase).sin(),
    )
}

#[test]
fn obstacle_differentiator_converges_on_sines_within_two_seconds() {
    // Given Table 1's obstacle differentiator (n = 2, Λ = (4, 3, 2), γ = 1.5 > |f'''| = 1) fed
    // sin(t) at 1 kHz from z = (f(0), 0, 0), when 2 s have passed, then z₁ (the acceleration
    // estimate the guidance uses, eq. 57) is within 1e-3 of cos(t) (the bound; measured
    // 2.4e-5 with the Livne–Levant Taylor terms, 6.4e-4 with plain Euler, whose z₁ lags by δ/2).
    let gains = DifferentiatorGains::uniform(&[4.0, 3.0, 2.0], 1.5);
    let err = track(&gains, 1000.0, 10.0, 2.0, sines, sines_derivative);
    assert!(err[0] < 1e-6, "z0 error {}", err[0]);
    assert!(err[1] < 1e-3, "z1 error {}", err[1]);
    assert!(err[2] < 5e-2, "z2 error {}", err[2]);
}

#[test]
fn observer_differentiator_recovers_the_paper_disturbance_force() {
    // The position observer (Table 1: Λ^p = (4, 2, 1), γ_p = 1) on σ with σ' = f_d, the paper's
    // f_d = 0.25 [1, −1, −1] sin(0.5 t) N (so σ'' = f_d' has Lipschitz constant
    // max |f_d''| = 0.0625 < γ_p, as (35) with h = 2 needs),
    // sampled at 1 kHz: z₁ = f̂_d within 1e-4 N after 2 s (chattering of order γ_p δ²).
    let gains = DifferentiatorGains::uniform(&[4.0, 2.0, 1.0], 1.0);
    let a = Vector3::new(1.0, -1.0, -1.0) * 0.25;
    let sigma = |t: f64| a * (2.0 * (1.0 - (0.5 * t).cos()));
    let df = |k: usize, t: f64| match k {
        0 => sigma(t),
        1 => a * (0.5 * t).sin(),
        _ => a * (0.5 * (0.5 * t).cos()),
    };
    let err = track(&gains, 1000.0, 20.0, 2.0, sigma, df);
    assert!(err[1] < 1e-4, "z1 error {}", err[1]);
}

#[test]
fn differentiator_is_exact_on_a_quadratic_after_convergence() {
    // f = (t²/2, −t², 3 + t): f''' = 0, so once on the sliding manifold the discrete
    // differentiator reproduces f' and f'' up to its chattering (δ = 1e-3 s): measured 1.9e-5 on
    // z₁ and 5.9e-3 on z₂ after 1 s; bounds 1e-4 and 2e-2. (Plain Euler leaves a bias f''·δ/2 =
    // 1.1e-3 on z₁, which this test would catch.)
    let gains = DifferentiatorGains::uniform(&[4.0, 3.0, 2.0], 1.5);
    let f = |t: f64| Vector3::new(0.5 * t * t, -t * t, 3.0 + t);
    let df = |k: usize, t: f64| match k {
        0 => f(t),
        1 => Vector3::new(t, -2.0 * t, 1.0),
        _ => Vector3::new(1.0, -2.0, 0.0),
    };
    let err = track(&gains, 1000.0, 6.0, 3.0, f, df);
    assert!(err[1] < 1e-4, "z1 error {}", err[1]);
    assert!(err[2] < 2e-2, "z2 error {}", err[2]);
}

#[test]
fn convergence_measure_falls_below_alpha() {
    // Eq. (58)'s measure is zero at the initial condition itself (z₀ = f makes every η vanish
    // although z₁ = 0 ≠ f'), so a convergence test must not read it at the first sample; it then
    // rises while the differentiator converges and stays below α = 0.05 once converged.
    let gains = DifferentiatorGains::uniform(&[4.0, 3.0, 2.0], 1.5);
    let mut d = Differentiator::new(&gains, sines(0.0)).unwrap();
    d.evaluate(&sines(0.0));
    assert_eq!(d.convergence_measure(), 0.0, "z0 = f and z1 = w0 at t = 0");
    let dt = 1e-3;
    let (mut early_max, mut late_max): (f64, f64) = (0.0, 0.0);
    for k in 1..=6000 {
        d.advance(dt);
        d.evaluate(&sines(k as f64 * dt));
        if k >= 3000 {
            late_max = late_max.max(d.convergence_measure());
        } else {
            early_max = early_max.max(d.convergence_measure());
        }
    }
    assert!(early_max > 0.05, "measure while converging: {early_max}");
    assert!(late_max < 0.05, "measure after 3 s: {late_max}");
}

#[test]
fn gains_are_validated() {
    let bad = DifferentiatorGains::uniform(&[4.0, 3.0, 0.5], 1.5);
    let e = Differentiator::new(&bad, Vector3::zeros())
        .unwrap_err()
        .to_string();
    assert!(e.contains("lambda[n]"), "{e}");
    let bad = DifferentiatorGains::uniform(&[4.0, -3.0, 2.0], 1.5);
    assert!(Differentiator::new(&bad, Vector3::zeros()).is_err());
    let bad = DifferentiatorGains::uniform(&[4.0, 3.0, 2.0], 0.0);
    assert!(Differentiator::new(&bad, Vector3::zeros()).is_err());
}
