//! The preferred velocity v_pref of (76) (SPEC §4) and the unwrapping of target headings.

use nalgebra::Vector3;
use std::f64::consts::{PI, TAU};

/// v_pref from the position command `r_cmd_r` toward the goal `goal_r` \[m\]: direction to the
/// goal, magnitude `min(speed_max, gain · distance)` with `speed_max = v_max − ε^v` [m/s] and
/// `gain` [1/s] (SPEC §4: 0.5 /s; above ≈ 0.75 /s the loop with the filter overshoots the goal).
/// Zero at the goal.
#[must_use]
pub fn preferred_velocity(
    r_cmd_r: &Vector3<f64>,
    goal_r: &Vector3<f64>,
    speed_max: f64,
    gain: f64,
) -> Vector3<f64> {
    let d = goal_r - r_cmd_r;
    let dist = d.norm();
    if dist == 0.0 {
        return Vector3::zeros();
    }
    d * (speed_max.min(gain * dist) / dist)
}

/// Wraps an angle to (−π, π] \[rad\].
#[must_use]
pub fn wrap_angle(a: f64) -> f64 {
    let w = (a + PI).rem_euclid(TAU) - PI;
    if w == -PI { PI } else { w }
}

/// The representative of heading `psi` \[rad\] nearest the current heading command `psi_cmd`
/// \[rad\] (SPEC §2): the heading filter is linear in ψ, so a wrapped target would command a
/// spin of 2π.
#[must_use]
pub fn unwrap_near(psi: f64, psi_cmd: f64) -> f64 {
    psi_cmd + wrap_angle(psi - psi_cmd)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn preferred_velocity_saturates_and_slows_near_the_goal() {
        let goal = Vector3::new(20.0, 20.0, 10.0);
        let far = preferred_velocity(&Vector3::zeros(), &goal, 4.9, 0.5);
        assert!((far.norm() - 4.9).abs() < 1e-12);
        assert!((far.normalize() - goal.normalize()).norm() < 1e-12);
        let near = preferred_velocity(&(goal - Vector3::new(1.0, 0.0, 0.0)), &goal, 4.9, 0.5);
        assert!((near - Vector3::new(0.5, 0.0, 0.0)).norm() < 1e-12);
        assert_eq!(preferred_velocity(&goal, &goal, 4.9, 0.5), Vector3::zeros());
    }

    #[test]
    fn unwrap_picks_the_nearest_representative() {
        // Tolerance 1e-12: a few roundings of sums of multiples of π.
        assert!((unwrap_near(-3.0, 3.0) - (TAU - 3.0)).abs() < 1e-12);
        assert!((unwrap_near(0.5, 4.0 * PI) - (4.0 * PI + 0.5)).abs() < 1e-12);
        assert!((wrap_angle(-PI) - PI).abs() < 1e-15);
        assert!((wrap_angle(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-12);
    }
}
