//! The hierarchical sliding-mode controller of paper §3: position law (32)–(36), (43) →
//! attitude command generator (25)–(27) → integral sliding-mode attitude law (13)–(24) →
//! control allocation (44). It reads the reference filters' state and never the guidance:
//! the guidance only sets the filter inputs v* and ψ*.

pub mod attitude;
pub mod command;
pub mod params;
pub mod position;

use nalgebra::Vector3;

use crate::error::ParamError;
use crate::math::filter::{ReferenceFilters, ReferenceState};
use crate::math::so3::{Euler123, euler_rates_from_body_rates};
use crate::model::plant::PlantState;
use crate::model::vehicle::Vehicle;
use attitude::{AttitudeController, AttitudeOutput};
use command::{AttitudeCommand, CommandError, HeadingCommand, attitude_command};
pub use params::{ControlGains, ControlParams};
use position::{PositionController, PositionOutput, PositionReference, body_z_rate_r};

/// The reference signals at one instant: the filter states' rows, their highest derivative
/// (driven by the input), and the inputs themselves.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ReferenceSignals {
    /// r̄ … r̄'''' [m … m/s⁴].
    pub position: PositionReference,
    /// ψ̄, ψ̄', ψ̄'' [rad …].
    pub heading: HeadingCommand,
    /// Target velocity v* the position filter is driven by [m/s].
    pub v_star_r: Vector3<f64>,
    /// Target heading ψ* the heading filter is driven by \[rad\].
    pub psi_star: f64,
}

impl ReferenceSignals {
    /// Reads the derivatives the controller needs from the filter state (rows) and the filter's
    /// highest derivative for the held inputs.
    #[must_use]
    pub fn from_state(
        filters: &ReferenceFilters,
        state: &ReferenceState,
        v_star_r: Vector3<f64>,
        psi_star: f64,
    ) -> Self {
        let top_p = filters.position_top(state, v_star_r);
        let p = |k: usize| match k.cmp(&state.position.len()) {
            std::cmp::Ordering::Less => state.position[k],
            std::cmp::Ordering::Equal => top_p,
            std::cmp::Ordering::Greater => Vector3::zeros(),
        };
        let top_h = filters.heading_top(state, psi_star);
        let hd = |k: usize| match k.cmp(&state.heading.len()) {
            std::cmp::Ordering::Less => state.heading[k],
            std::cmp::Ordering::Equal => top_h,
            std::cmp::Ordering::Greater => 0.0,
        };
        Self {
            position: PositionReference {
                r: p(0),
                v: p(1),
                a: p(2),
                j: p(3),
                s: p(4),
            },
            heading: HeadingCommand {
                psi: hd(0),
                psi_dot: hd(1),
                psi_ddot: hd(2),
            },
            v_star_r,
            psi_star,
        }
    }
}

/// Initial filter state that makes Assumption 2 hold at t = 0 (D̄(0) = D(0), ω̄(0) = ω(0)):
///
/// - eqs (46), (48): ψ̄(0) = ψ(0), ψ̄'(0) = e3ᵀ A_α(α(0)) ω(0) (39), r̄(0) = r(0), v̄(0) = v(0);
/// - eq. (38): ā(0) = f(0) n(0)/m − g e3, with `thrust0` = f(0) the initial total thrust
///   (m g at hover);
/// - eq. (42), corrected: as printed, (42) inverts Φ(0), which is singular (Φ(0) n = 0). With
///   ṽ(0) = 0, K3(0) = 0 and f̂_d'(0) = 0, f̄'(0) = m j̄(0), and n̄'(0) = Φ(0) f̄'(0) must equal the
///   measured n'(0) = D^{r/b}(ω × e3), which is orthogonal to n(0); the least-norm solution is
///   j̄(0) = f(0) n'(0)/m (zero when starting at rest, as (48) sets it).
///
/// Higher rows start at zero.
#[must_use]
pub fn initial_reference(
    h: usize,
    x0: &PlantState,
    mass: f64,
    gravity: f64,
    thrust0: f64,
) -> ReferenceState {
    let euler = Euler123::from_dcm(&x0.d_br());
    let psi_dot0 = (euler_rates_from_body_rates(euler.theta, euler.psi) * x0.omega_b).z;
    let mut state = ReferenceState::initial(h, x0.r_r, x0.v_r, euler.psi, psi_dot0);
    let n0 = x0.n_r();
    state.position[2] = thrust0 * n0 / mass - gravity * Vector3::z();
    state.position[3] = thrust0 * body_z_rate_r(&x0.q_rb, &x0.omega_b) / mass;
    state
}

/// Everything the controller computed at one control instant.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ControlOutput {
    /// Position law output (f̄_c and derivatives, f̂_d, errors).
    pub position: PositionOutput,
    /// Attitude command (D̄, ω̄, ω̄̇ as computed at this instant, before extrapolation).
    pub command: AttitudeCommand,
    /// Attitude law output (τ̄, s, g̃).
    pub attitude: AttitudeOutput,
    /// The ω̄̇ fed to the attitude law (after the zero-order-hold extrapolation) [rad/s²].
    pub omega_dot_fed_b: Vector3<f64>,
}

/// The full controller for one vehicle; call [`Controller::command`] once per control step
/// and [`Controller::applied`] after the plant step.
#[derive(Clone, Debug)]
pub struct Controller {
    params: ControlParams,
    vehicle: Vehicle,
    position: PositionController,
    attitude: AttitudeController,
    t0: f64,
    dt: f64,
    /// ω̄̇ of the previous step and the inputs it was computed with (for the extrapolation).
    previous: Option<(Vector3<f64>, Vector3<f64>, f64)>,
    rotor: Vec<f64>,
}

impl Controller {
    /// A controller for `vehicle` stepped every `dt` \[s\], started at `t0` with the plant at
    /// `x0` and the reference at `reference0` (see [`initial_reference`]).
    pub fn new(
        params: ControlParams,
        vehicle: Vehicle,
        dt: f64,
        t0: f64,
        x0: &PlantState,
        reference0: &ReferenceState,
    ) -> Result<Self, ParamError> {
        params.validate()?;
        ParamError::check_positive("dt", dt)?;
        if reference0.h() != params.gains.h {
            return Err(ParamError::invalid(
                "reference",
                format!(
                    "has h = {} but the controller h = {}",
                    reference0.h(),
                    params.gains.h
                ),
            ));
        }
        let attitude = AttitudeController::from_params(&params, &vehicle)?;
        let position =
            PositionController::new(&params, vehicle.mass(), x0.v_r - reference0.position[1])?;
        let rotor = vec![0.0; vehicle.rotor_count()];
        Ok(Self {
            params,
            vehicle,
            position,
            attitude,
            t0,
            dt,
            previous: None,
            rotor,
        })
    }

    /// The parameters.
    #[must_use]
    pub fn params(&self) -> &ControlParams {
        &self.params
    }

    /// The attitude law (for its β).
    #[must_use]
    pub fn attitude_law(&self) -> &AttitudeController {
        &self.attitude
    }

    /// The control step \[s\].
    #[must_use]
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// Computes the rotor thrust commands for state `x` at time `t` \[s\] against `reference`;
    /// read them with [`Self::rotor_commands`]. Fails where no attitude command exists (the
    /// force command points down or the pitch command reaches the Euler singularity).
    ///
    /// The torque is held over the following step (zero-order hold), so the ω̄̇ fed to (23) is
    /// extrapolated by `omega_dot_lead` of a step from the previous one (`ω̄̇ + lead·Δω̄̇`),
    /// except on the first step and on steps where the filter inputs changed (ω̄̇ jumps then).
    pub fn command(
        &mut self,
        t: f64,
        x: &PlantState,
        reference: &ReferenceSignals,
    ) -> Result<ControlOutput, CommandError> {
        let position = self.position.command(t - self.t0, x, &reference.position);
        let command = attitude_command(&position.force, &reference.heading)?;
        let mut lead = command;
        if let Some((w_dot_prev, v_prev, psi_prev)) = self.previous
            && v_prev == reference.v_star_r
            && psi_prev == reference.psi_star
        {
            lead.omega_dot_b += (command.omega_dot_b - w_dot_prev) * self.params.omega_dot_lead;
        }
        self.previous = Some((command.omega_dot_b, reference.v_star_r, reference.psi_star));
        let attitude = self.attitude.torque(&x.d_br(), &x.omega_b, &lead);
        self.vehicle
            .allocate(command.thrust, &attitude.torque_b, &mut self.rotor); // (44)
        Ok(ControlOutput {
            position,
            command,
            attitude,
            omega_dot_fed_b: lead.omega_dot_b,
        })
    }

    /// Rotor thrust commands f̄^r \[N\] of the last [`Self::command`].
    #[must_use]
    pub fn rotor_commands(&self) -> &[f64] {
        &self.rotor
    }

    /// Tells the observer the total thrust \[N\] the plant actually produced over the last step.
    pub fn applied(&mut self, thrust: f64) {
        self.position.applied(thrust);
    }
}
