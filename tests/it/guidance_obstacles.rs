//! Obstacle acceleration-bound estimation (56)–(58) on the `paper-mc` obstacles, observed at
//! the guidance rate and integrated at the control rate with the measurement held.

use ccoguide::guidance::obstacles::ObstacleTracker;
use ccoguide::guidance::params::ObstacleTracking;
use ccoguide::sim::scenario::{Scenario, ScenarioKind};

/// Tracks obstacle `ob` observed every `obs_dt` for 20 s; returns (convergence time, largest z₁
/// error after convergence + 1 s, largest shortfall of â_max below the true max ‖a‖ since t_c).
fn track(ob: &ccoguide::sim::scenario::MovingObstacle, obs_dt: f64) -> (Option<f64>, f64, f64) {
    let cfg = ObstacleTracking::default();
    let mut tr = ObstacleTracker::new(&cfg, 0.0, ob.velocity(0.0)).unwrap();
    let (mut t_c, mut err, mut shortfall, mut true_max) = (None, 0.0_f64, 0.0_f64, 0.0_f64);
    let n = (20.0 / obs_dt).round() as usize;
    for k in 1..=n {
        let t = k as f64 * obs_dt;
        tr.observe(t, ob.velocity(t), 1e-3);
        if tr.converged() && t_c.is_none() {
            t_c = Some(t);
        }
        if let Some(tc) = t_c {
            true_max = true_max.max(ob.acceleration(t).norm());
            shortfall = shortfall.max(true_max - tr.accel_bound());
            if t > tc + 1.0 {
                err = err.max((tr.accel_estimate() - ob.acceleration(t)).norm());
            }
        }
    }
    (t_c, err, shortfall)
}

#[test]
fn acceleration_bounds_converge_on_the_paper_mc_obstacles() {
    // Given the obstacles of five paper-mc seeds (|a| up to 4√3 m/s², jerk Lipschitz ≤ 1.44 <
    // γ = 1.5), observed at 50 Hz with the measurement held between observations, the
    // differentiator converges by (58) within 3 s; afterwards z₁ tracks the acceleration within
    // 0.05 m/s² and â_max (57) falls short of the true running max by less than 0.05 m/s²
    // (measured: t_c ≤ 2.36 s, 0.012 m/s², 0.004 m/s²). Observing at 1 kHz (no hold) is
    // reported for comparison.
    let (mut worst_err, mut worst_short, mut worst_tc) = (0.0_f64, 0.0_f64, 0.0_f64);
    let mut fine_err = 0.0_f64;
    for seed in 0..5 {
        for ob in Scenario::new(ScenarioKind::PaperMc, seed).obstacles {
            let (tc, err, short) = track(&ob, 0.02);
            let tc = tc.expect("converges");
            worst_tc = worst_tc.max(tc);
            worst_err = worst_err.max(err);
            worst_short = worst_short.max(short);
            fine_err = fine_err.max(track(&ob, 1e-3).1);
        }
    }
    eprintln!(
        "t_c ≤ {worst_tc:.2} s; z1 error ≤ {worst_err:.3} m/s² (1 kHz observations: {fine_err:.3}); â_max shortfall ≤ {worst_short:.3} m/s²"
    );
    assert!(worst_tc <= 3.0, "convergence time {worst_tc}");
    assert!(worst_err <= 0.05, "z1 error {worst_err}");
    assert!(worst_short <= 0.05, "shortfall {worst_short}");
}
