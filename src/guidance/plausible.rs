//! Bounds on what a flight stack may report, beyond finiteness: a state or an obstacle past them
//! is no measurement of a multirotor (a velocity of 1e300 m/s is finite), and feeding it to the
//! filters and differentiators would only poison a session. Every caller of the library's
//! session and the service's solve request goes through these checks; each names the field.
//!
//! | quantity | bound |
//! | --- | --- |
//! | position (vehicle, obstacle, reference r̄) | ‖r‖ ≤ [`MAX_POSITION`] = 1e6 m |
//! | speed (vehicle, obstacle, reference r̄') | ‖v‖ ≤ [`SPEED_FACTOR`] × v_max (100 × 5 m/s for the defaults) |
//! | angular velocity ω_b | ‖ω‖ ≤ [`MAX_ANGULAR_RATE`] = 1e3 rad/s |
//! | attitude quaternion | |‖q‖ − 1| ≤ [`QUATERNION_NORM_TOLERANCE`] = 1e-3 before normalization |
//! | higher reference rows r̄'' … r̄^(h+1) | each ≤ [`MAX_REFERENCE_DERIVATIVE`] = 1e6 (SI) |
//! | heading rows ψ̄' … ψ̄^(h−1) | each ≤ [`MAX_REFERENCE_DERIVATIVE`] = 1e6 (SI) |
//! | heading ψ̄, ψ* | ≤ [`MAX_HEADING`] = 1e6 rad |
//! | obstacle radius | ≤ [`MAX_OBSTACLE_RADIUS`] = 1e3 m |
//! | obstacle acceleration bound | ≤ [`MAX_ACCEL_BOUND`] = 1e3 m/s² |

use nalgebra::Vector3;

use crate::error::ParamError;

/// Largest position norm accepted \[m\].
pub const MAX_POSITION: f64 = 1e6;
/// Largest speed accepted, as a multiple of the guidance's v_max.
pub const SPEED_FACTOR: f64 = 100.0;
/// Largest angular velocity norm accepted [rad/s].
pub const MAX_ANGULAR_RATE: f64 = 1e3;
/// Largest deviation of a reported attitude quaternion's norm from 1.
pub const QUATERNION_NORM_TOLERANCE: f64 = 1e-3;
/// Largest norm of a reference row above the velocity (acceleration, jerk, …) [SI].
pub const MAX_REFERENCE_DERIVATIVE: f64 = 1e6;
/// Largest |heading| \[rad\].
pub const MAX_HEADING: f64 = 1e6;
/// Largest obstacle radius \[m\].
pub const MAX_OBSTACLE_RADIUS: f64 = 1e3;
/// Largest obstacle acceleration bound [m/s²].
pub const MAX_ACCEL_BOUND: f64 = 1e3;

fn norm_at_most(
    field: &str,
    v: &Vector3<f64>,
    bound: f64,
    unit: &str,
    what: &str,
) -> Result<(), ParamError> {
    let n = v.norm();
    if v.iter().all(|x| x.is_finite()) && n <= bound {
        Ok(())
    } else {
        Err(ParamError::invalid(
            field,
            format!("{what} {n:e} {unit}, at most {bound:e} {unit} is plausible"),
        ))
    }
}

/// ‖r‖ ≤ [`MAX_POSITION`].
pub fn position(field: &str, r: &Vector3<f64>) -> Result<(), ParamError> {
    norm_at_most(field, r, MAX_POSITION, "m", "has norm")
}

/// ‖v‖ ≤ [`SPEED_FACTOR`] × `v_max` [m/s].
pub fn speed(field: &str, v: &Vector3<f64>, v_max: f64) -> Result<(), ParamError> {
    norm_at_most(field, v, SPEED_FACTOR * v_max, "m/s", "has speed")
}

/// ‖ω‖ ≤ [`MAX_ANGULAR_RATE`].
pub fn angular_rate(field: &str, omega: &Vector3<f64>) -> Result<(), ParamError> {
    norm_at_most(field, omega, MAX_ANGULAR_RATE, "rad/s", "has norm")
}

/// A reference row above the velocity: norm ≤ [`MAX_REFERENCE_DERIVATIVE`].
pub fn reference_derivative(field: &str, d: &Vector3<f64>) -> Result<(), ParamError> {
    norm_at_most(field, d, MAX_REFERENCE_DERIVATIVE, "(SI)", "has norm")
}

/// |x| ≤ `bound` for a scalar (heading rows, radii, bounds).
pub fn scalar(field: &str, x: f64, bound: f64) -> Result<(), ParamError> {
    if x.is_finite() && x.abs() <= bound {
        Ok(())
    } else {
        Err(ParamError::invalid(
            field,
            format!("is {x:e}, at most {bound:e} in magnitude is plausible"),
        ))
    }
}

/// |‖q‖ − 1| ≤ [`QUATERNION_NORM_TOLERANCE`] for a quaternion [w, x, y, z].
pub fn unit_quaternion(field: &str, q: &[f64; 4]) -> Result<(), ParamError> {
    let norm = q.iter().map(|x| x * x).sum::<f64>().sqrt();
    if q.iter().all(|x| x.is_finite()) && (norm - 1.0).abs() <= QUATERNION_NORM_TOLERANCE {
        Ok(())
    } else {
        Err(ParamError::invalid(
            field,
            format!(
                "has norm {norm}, must be a unit quaternion [w, x, y, z] (to {QUATERNION_NORM_TOLERANCE})"
            ),
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_bound_names_the_field_and_admits_what_flies() {
        assert!(speed("state.velocity", &Vector3::new(4.9, 0.0, 0.0), 5.0).is_ok());
        let e = speed("state.velocity", &Vector3::new(1e300, 0.0, 0.0), 5.0).unwrap_err();
        assert!(e.to_string().starts_with("state.velocity"), "{e}");
        assert!(position("p", &Vector3::new(1e6, 0.0, 0.0)).is_ok());
        assert!(position("p", &Vector3::new(1.1e6, 0.0, 0.0)).is_err());
        assert!(angular_rate("w", &Vector3::new(0.0, 0.0, 1e3)).is_ok());
        assert!(angular_rate("w", &Vector3::new(0.0, 0.0, 1.01e3)).is_err());
        // An f32 quaternion's norm is off by ~1e-7: accepted; off by 2e-3: refused.
        assert!(unit_quaternion("q", &[1.0 + 1e-7, 0.0, 0.0, 0.0]).is_ok());
        assert!(unit_quaternion("q", &[1.002, 0.0, 0.0, 0.0]).is_err());
        assert!(scalar("r", f64::NAN, 1.0).is_err());
    }
}
