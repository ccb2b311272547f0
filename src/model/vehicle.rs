//! Vehicle parameters (paper §2.1, eq. (8)) and presets (SPEC §4).
//!
//! A vehicle is its mass, inertia tensor J_b, control allocation matrix Γ (eq. 8: rows f, τx,
//! τy, τz; one column per rotor), rotor thrust limits F and its enclosing radius ρ_b. The
//! presets `quad-x` and `hex-x` build Γ from the rotor geometry; a full parameter object can
//! give Γ directly (SPEC §5). Everything is validated once, in [`Vehicle::new`].

use nalgebra::{DMatrix, Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use crate::error::ParamError;

/// Most rotors a vehicle may have.
pub const MAX_ROTORS: usize = 16;

/// Names of the built-in presets.
pub const PRESETS: &[&str] = &["quad-x", "hex-x"];

/// One rotor of a flat multirotor with rotors parallel to z_b.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rotor {
    /// Rotor position in the body x–y plane \[m\].
    pub position_b: [f64; 2],
    /// Sign of the yaw torque the rotor's thrust produces about z_b: τz = yaw_sign · c · f_i
    /// (a rotor spinning clockwise seen from above, i.e. about −z_b, has yaw_sign = +1: its
    /// drag reaction acts about +z_b).
    pub yaw_sign: f64,
}

/// Eq. (8) for a flat rotor set: column i of Γ is `(1, y_i, −x_i, s_i c)` — unit thrust along
/// z_b at `(x_i, y_i, 0)` gives the torque `(x_i, y_i, 0) × (0, 0, 1) = (y_i, −x_i, 0)`, and
/// the drag torque `s_i c f_i` about z_b, with `c = k_τ/k_f` \[m\].
#[must_use]
pub fn allocation_from_geometry(rotors: &[Rotor], yaw_coefficient: f64) -> DMatrix<f64> {
    DMatrix::from_fn(4, rotors.len(), |row, i| {
        let r = &rotors[i];
        match row {
            0 => 1.0,
            1 => r.position_b[1],
            2 => -r.position_b[0],
            _ => r.yaw_sign * yaw_coefficient,
        }
    })
}

/// The parameters of a flat multirotor with rotors `(x, y, yaw sign)` in the body x–y plane
/// \[m\], yaw coefficient `c` \[m\] and the thrust band [`f_min`, `f_max`] \[N\] of every
/// rotor (eq. (8) through [`allocation_from_geometry`]); mass, inertia and radius are the
/// caller's to set (here 1 kg, unit diagonal, 1 m).
fn flat_multirotor(rotors: &[(f64, f64, f64)], c: f64, f_min: f64, f_max: f64) -> VehicleParams {
    let rotors: Vec<Rotor> = rotors
        .iter()
        .map(|&(x, y, s)| Rotor {
            position_b: [x, y],
            yaw_sign: s,
        })
        .collect();
    let gamma = allocation_from_geometry(&rotors, c);
    VehicleParams {
        mass: 1.0,
        inertia: Inertia::Diagonal([1.0, 1.0, 1.0]),
        allocation: (0..4)
            .map(|i| gamma.row(i).iter().copied().collect())
            .collect(),
        rotor_min: PerRotor::All(f_min),
        rotor_max: PerRotor::All(f_max),
        radius: 1.0,
    }
}

/// A validated vehicle model.
#[derive(Clone, Debug, PartialEq)]
pub struct Vehicle {
    mass: f64,
    inertia_b: Matrix3<f64>,
    inertia_inv_b: Matrix3<f64>,
    allocation: DMatrix<f64>,
    /// Γ⁻¹ (n_r = 4) or the Moore–Penrose pseudo-inverse Γᵀ(ΓΓᵀ)⁻¹ (n_r > 4), `n_r × 4`.
    allocation_inv: DMatrix<f64>,
    rotor_min: Vec<f64>,
    rotor_max: Vec<f64>,
    radius: f64,
}

/// Parameters of [`Vehicle::new`] (and the JSON form of SPEC §5).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VehicleParams {
    /// Mass m \[kg\].
    pub mass: f64,
    /// Inertia tensor J_b about the centre of mass in body axes [kg·m²]: three diagonal entries
    /// or a 3×3 matrix.
    pub inertia: Inertia,
    /// Control allocation matrix Γ of eq. (8): 4 rows (f \[N\], τx, τy, τz [N·m]) of n_r columns.
    pub allocation: Vec<Vec<f64>>,
    /// Lower rotor thrust bound f_i⁻ \[N\]: one number for all rotors or one per rotor.
    pub rotor_min: PerRotor,
    /// Upper rotor thrust bound f_i⁺ \[N\]: one number for all rotors or one per rotor.
    pub rotor_max: PerRotor,
    /// Radius ρ_b of the sphere enclosing the vehicle \[m\].
    pub radius: f64,
}

/// Inertia as its diagonal or a full matrix.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Inertia {
    /// `[Jxx, Jyy, Jzz]` [kg·m²].
    Diagonal([f64; 3]),
    /// Full symmetric matrix, rows [kg·m²].
    Matrix([[f64; 3]; 3]),
}

/// A rotor limit shared by all rotors or given per rotor.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum PerRotor {
    /// The same value for every rotor \[N\].
    All(f64),
    /// One value per rotor \[N\].
    Each(Vec<f64>),
}

impl PerRotor {
    fn expand(&self, name: &str, n_r: usize) -> Result<Vec<f64>, ParamError> {
        match self {
            Self::All(x) => Ok(vec![*x; n_r]),
            Self::Each(v) => {
                ParamError::check_len(name, v.len(), n_r)?;
                Ok(v.clone())
            }
        }
    }
}

impl Vehicle {
    /// Validates `p` and builds the vehicle.
    ///
    /// Allowed: mass in (0, 1000] kg; J_b symmetric (to 1e-9 relative) and positive definite;
    /// Γ with 4 rows and 4…16 columns, full row rank (σ_min/σ_max > 1e-9), positive thrust row;
    /// 0 < f_i⁻ < f_i⁺ finite; radius in (0, 100] m.
    pub fn new(p: &VehicleParams) -> Result<Self, ParamError> {
        ParamError::check_positive_at_most("mass", p.mass, 1000.0)?;
        let inertia_b = match &p.inertia {
            Inertia::Diagonal(d) => Matrix3::from_diagonal(&Vector3::from(*d)),
            Inertia::Matrix(m) => Matrix3::from_fn(|i, j| m[i][j]),
        };
        if inertia_b.iter().any(|x| !x.is_finite()) {
            return Err(ParamError::invalid("inertia", "entries must be finite"));
        }
        let asym = (inertia_b - inertia_b.transpose()).norm();
        if asym > 1e-9 * inertia_b.norm() {
            return Err(ParamError::invalid("inertia", "must be symmetric"));
        }
        let Some(chol) = inertia_b.cholesky() else {
            return Err(ParamError::invalid("inertia", "must be positive definite"));
        };
        let inertia_inv_b = chol.inverse();

        ParamError::check_len("allocation", p.allocation.len(), 4)?;
        let n_r = p.allocation[0].len();
        ParamError::check_range(
            "allocation columns (rotors)",
            n_r as f64,
            4.0,
            MAX_ROTORS as f64,
        )?;
        for (i, row) in p.allocation.iter().enumerate() {
            ParamError::check_len(&format!("allocation[{i}]"), row.len(), n_r)?;
            if row.iter().any(|x| !x.is_finite()) {
                return Err(ParamError::invalid(
                    &format!("allocation[{i}]"),
                    "entries must be finite",
                ));
            }
        }
        let allocation = DMatrix::from_fn(4, n_r, |i, j| p.allocation[i][j]);
        if allocation.row(0).iter().any(|&x| x <= 0.0) {
            return Err(ParamError::invalid(
                "allocation[0]",
                "every rotor must add positive thrust (row f of eq. 8)",
            ));
        }
        let sv = allocation.singular_values();
        let (smax, smin) = (sv.max(), sv.min());
        if smin <= 1e-9 * smax {
            return Err(ParamError::invalid(
                "allocation",
                format!("must have full row rank 4 (singular values {sv:?})"),
            ));
        }
        let allocation_inv = if n_r == 4 {
            allocation
                .clone()
                .try_inverse()
                .ok_or_else(|| ParamError::invalid("allocation", "is singular"))?
        } else {
            let ggt = &allocation * allocation.transpose();
            let ggt_inv = ggt
                .try_inverse()
                .ok_or_else(|| ParamError::invalid("allocation", "Γ Γᵀ is singular"))?;
            allocation.transpose() * ggt_inv
        };

        let rotor_min = p.rotor_min.expand("rotor_min", n_r)?;
        let rotor_max = p.rotor_max.expand("rotor_max", n_r)?;
        for i in 0..n_r {
            // The paper's F has f_i⁻ ∈ R_{>0} (§2.2): rotors do not stop or reverse.
            ParamError::check_positive(&format!("rotor_min[{i}]"), rotor_min[i])?;
            if !(rotor_max[i].is_finite() && rotor_max[i] > rotor_min[i]) {
                return Err(ParamError::OutOfRange {
                    name: format!("rotor_max[{i}]"),
                    value: rotor_max[i],
                    allowed: format!("finite, > rotor_min[{i}] = {}", rotor_min[i]),
                });
            }
        }
        ParamError::check_positive_at_most("radius", p.radius, 100.0)?;
        Ok(Self {
            mass: p.mass,
            inertia_b,
            inertia_inv_b,
            allocation,
            allocation_inv,
            rotor_min,
            rotor_max,
            radius: p.radius,
        })
    }

    /// The `quad-x` preset of SPEC §4: 1 kg, J_b = diag(0.015, 0.015, 0.03) kg·m², X layout
    /// with arm 0.25 m and rotors at 45°, 135°, 225°, 315° from x_b with yaw-torque signs
    /// +, −, +, − (SPEC's "spins +, −, +, −", read as the sign of each rotor's yaw torque),
    /// c = 0.024 m, F = [1.25, 4] N, ρ_b = 0.5 m.
    #[must_use]
    pub fn quad_x() -> Self {
        Self::new(&Self::quad_x_params()).expect("the quad-x preset is valid")
    }

    /// Parameters of the `quad-x` preset.
    #[must_use]
    pub fn quad_x_params() -> VehicleParams {
        // Rotors at 45°, 135°, 225°, 315° from x_b on an arm of 0.25 m: (±a, ±a) with
        // a = 0.25/√2, written with exact signs so that equal thrusts give exactly zero torque.
        let a = 0.25 * std::f64::consts::FRAC_1_SQRT_2;
        let rotors = [(a, a, 1.0), (-a, a, -1.0), (-a, -a, 1.0), (a, -a, -1.0)];
        let mut p = flat_multirotor(&rotors, 0.024, 1.25, 4.0);
        p.mass = 1.0;
        p.inertia = Inertia::Diagonal([0.015, 0.015, 0.03]);
        p.radius = 0.5;
        p
    }

    /// The `hex-x` preset: a flat hexarotor of 1.5 kg, J_b = diag(0.024, 0.024, 0.045) kg·m²,
    /// rotors on a 0.275 m arm at 30°, 90°, …, 330° from x_b (no rotor on the x axis: the
    /// "X" layout) with yaw-torque signs +, −, +, −, +, −, c = 0.024 m, F = [1, 5] N per rotor
    /// (thrust-to-weight 2.04, hover 2.45 N per rotor as on quad-x), ρ_b = 0.6 m. The
    /// controller allocates with the pseudo-inverse Γ⁺ (44).
    #[must_use]
    pub fn hex_x() -> Self {
        Self::new(&Self::hex_x_params()).expect("the hex-x preset is valid")
    }

    /// Parameters of the `hex-x` preset.
    #[must_use]
    pub fn hex_x_params() -> VehicleParams {
        // (l cos θ, l sin θ) for θ = 30°, 90°, …, 330° with l = 0.275 m, written with exact
        // symmetric values (x = ±l√3/2 or 0, y = ±l/2 or ±l) so that equal thrusts give
        // exactly zero torque.
        let (l, c30) = (0.275, 0.275 * 3f64.sqrt() / 2.0);
        let rotors = [
            (c30, l / 2.0, 1.0),
            (0.0, l, -1.0),
            (-c30, l / 2.0, 1.0),
            (-c30, -l / 2.0, -1.0),
            (0.0, -l, 1.0),
            (c30, -l / 2.0, -1.0),
        ];
        let mut p = flat_multirotor(&rotors, 0.024, 1.0, 5.0);
        p.mass = 1.5;
        p.inertia = Inertia::Diagonal([0.024, 0.024, 0.045]);
        p.radius = 0.6;
        p
    }

    /// A preset by name (see [`PRESETS`]).
    pub fn preset(name: &str) -> Result<Self, ParamError> {
        match name {
            "quad-x" => Ok(Self::quad_x()),
            "hex-x" => Ok(Self::hex_x()),
            _ => Err(ParamError::invalid(
                "vehicle",
                format!("unknown preset {name:?}; presets: {}", PRESETS.join(", ")),
            )),
        }
    }

    /// The parameter object this vehicle was built from (JSON form of SPEC §5).
    #[must_use]
    pub fn params(&self) -> VehicleParams {
        let j = &self.inertia_b;
        let is_diag = (0..3).all(|i| (0..3).all(|k| i == k || j[(i, k)] == 0.0));
        let per_rotor = |v: &[f64]| {
            if v.iter().all(|&x| x == v[0]) {
                PerRotor::All(v[0])
            } else {
                PerRotor::Each(v.to_vec())
            }
        };
        VehicleParams {
            mass: self.mass,
            inertia: if is_diag {
                Inertia::Diagonal([j[(0, 0)], j[(1, 1)], j[(2, 2)]])
            } else {
                Inertia::Matrix([0, 1, 2].map(|i| [0, 1, 2].map(|k| j[(i, k)])))
            },
            allocation: (0..4)
                .map(|i| self.allocation.row(i).iter().copied().collect())
                .collect(),
            rotor_min: per_rotor(&self.rotor_min),
            rotor_max: per_rotor(&self.rotor_max),
            radius: self.radius,
        }
    }

    /// Mass m \[kg\].
    #[must_use]
    pub fn mass(&self) -> f64 {
        self.mass
    }

    /// Inertia tensor J_b [kg·m²].
    #[must_use]
    pub fn inertia_b(&self) -> &Matrix3<f64> {
        &self.inertia_b
    }

    /// J_b⁻¹ [1/(kg·m²)].
    #[must_use]
    pub fn inertia_inv_b(&self) -> &Matrix3<f64> {
        &self.inertia_inv_b
    }

    /// Γ of eq. (8), 4 × n_r.
    #[must_use]
    pub fn allocation(&self) -> &DMatrix<f64> {
        &self.allocation
    }

    /// Γ⁻¹ or its pseudo-inverse, n_r × 4.
    #[must_use]
    pub fn allocation_inv(&self) -> &DMatrix<f64> {
        &self.allocation_inv
    }

    /// Number of rotors n_r.
    #[must_use]
    pub fn rotor_count(&self) -> usize {
        self.allocation.ncols()
    }

    /// f_i⁻ \[N\].
    #[must_use]
    pub fn rotor_min(&self) -> &[f64] {
        &self.rotor_min
    }

    /// f_i⁺ \[N\].
    #[must_use]
    pub fn rotor_max(&self) -> &[f64] {
        &self.rotor_max
    }

    /// ρ_b \[m\].
    #[must_use]
    pub fn radius(&self) -> f64 {
        self.radius
    }

    /// Eq. (44): rotor thrusts `f^r = Γ⁻¹ (f, τ_b)` (least-norm for n_r > 4) into `out` \[N\].
    pub fn allocate(&self, thrust: f64, torque_b: &Vector3<f64>, out: &mut [f64]) {
        let u = [thrust, torque_b.x, torque_b.y, torque_b.z];
        for (i, o) in out.iter_mut().enumerate() {
            *o = (0..4).map(|k| self.allocation_inv[(i, k)] * u[k]).sum();
        }
    }

    /// Eq. (8): total thrust f \[N\] and control torque τ_b [N·m] of rotor thrusts `rotor` \[N\].
    #[must_use]
    pub fn wrench(&self, rotor: &[f64]) -> (f64, Vector3<f64>) {
        let mut u = [0.0; 4];
        for (k, uk) in u.iter_mut().enumerate() {
            *uk = rotor
                .iter()
                .enumerate()
                .map(|(i, f)| self.allocation[(k, i)] * f)
                .sum();
        }
        (u[0], Vector3::new(u[1], u[2], u[3]))
    }

    /// Whether every rotor thrust lies in F = [f_i⁻, f_i⁺].
    #[must_use]
    pub fn thrusts_in_bounds(&self, rotor: &[f64]) -> bool {
        rotor
            .iter()
            .zip(self.rotor_min.iter().zip(&self.rotor_max))
            .all(|(f, (lo, hi))| f >= lo && f <= hi)
    }
}

impl Serialize for Vehicle {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        self.params().serialize(s)
    }
}

impl<'de> Deserialize<'de> for Vehicle {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let p = VehicleParams::deserialize(d)?;
        Self::new(&p).map_err(serde::de::Error::custom)
    }
}
