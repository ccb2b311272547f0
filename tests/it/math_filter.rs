//! Reference filters (45)–(48): exact propagation against Appendix A's augmented matrix
//! exponential and a fine RK4 integration; step response without overshoot; G1 = g0·I3.

use crate::common;

use approx::assert_relative_eq;
use ccoguide::math::filter::{ChainFilter, ChainKind, ReferenceFilters, ReferenceState};
use nalgebra::{DMatrix, DVector, Vector3};

/// The chains of every kind and h = 2…4 with the paper's time constants.
fn chains() -> Vec<ChainFilter> {
    let mut v = Vec::new();
    for h in 2..=4 {
        v.push(ChainFilter::new(ChainKind::Position, h, 0.15).unwrap());
        v.push(ChainFilter::new(ChainKind::Heading, h, 0.2).unwrap());
    }
    v
}

/// Appendix A: e^{Ā δt} with Ā = [[A, b], [0, 0]], by nalgebra's Padé `Matrix::exp`.
fn augmented_exp(a: &DMatrix<f64>, b: &DVector<f64>, dt: f64) -> DMatrix<f64> {
    let n = a.nrows();
    let mut aug = DMatrix::zeros(n + 1, n + 1);
    aug.view_mut((0, 0), (n, n)).copy_from(a);
    aug.view_mut((0, n), (n, 1)).copy_from(b);
    (aug * dt).exp()
}

#[test]
fn closed_form_equals_the_augmented_matrix_exponential() {
    // Φ and γ of the closed form (module docs of math::filter) equal the blocks of e^{Ā δt}.
    // Tolerance 1e-11 absolute: entries reach τ^{−(h+1)}·δt ~ 1e3 for h = 4 at δt = 5 s, where
    // the Padé exponential (scaling and squaring) keeps ~1e-14 relative.
    for chain in chains() {
        let a = chain.state_matrix();
        let b = chain.input_vector();
        let n = chain.len();
        for &dt in &[1e-4, 1e-3, 0.02, 0.05, 0.3, 1.0, 5.0] {
            let e = augmented_exp(&a, &b, dt);
            let tr = chain.transition(dt);
            let scale = e.abs().max().max(1.0);
            for i in 0..n {
                for j in 0..n {
                    assert!(
                        (tr.phi[i * n + j] - e[(i, j)]).abs() <= 1e-11 * scale,
                        "{:?} h={} dt={dt}: phi[{i},{j}] {} vs {}",
                        chain.kind(),
                        chain.h(),
                        tr.phi[i * n + j],
                        e[(i, j)]
                    );
                }
                assert!(
                    (tr.gamma[i] - e[(i, n)]).abs() <= 1e-11 * scale,
                    "{:?} h={} dt={dt}: gamma[{i}]",
                    chain.kind(),
                    chain.h()
                );
            }
        }
    }
}

#[test]
fn exact_propagation_equals_a_fine_rk4_integration() {
    // From a nonzero state with a constant input, Φ y0 + γ u equals RK4 with 20 000 steps over
    // 2 s (h = 1e-4 s, h/τ ≤ 7e-4: RK4's global error ~ (h/τ)^4 ~ 1e-13 times the state scale).
    // Tolerance 1e-9 (the bound).
    for chain in chains() {
        let n = chain.len();
        let y0 = DVector::from_fn(n, |i, _| 0.7 - 0.3 * i as f64);
        let u = 2.5;
        let t = 2.0;
        let tr = chain.transition(t);
        let mut exact = y0.iter().copied().collect::<Vec<_>>();
        let mut scratch = vec![0.0; n];
        tr.apply(&mut exact, u, &mut scratch);
        let fine = common::rk4_linear(
            &chain.state_matrix(),
            &chain.input_vector(),
            &y0,
            u,
            t,
            20_000,
        );
        for i in 0..n {
            assert!(
                (exact[i] - fine[i]).abs() < 1e-9,
                "{:?} h={} row {i}: exact {} vs rk4 {}",
                chain.kind(),
                chain.h(),
                exact[i],
                fine[i]
            );
        }
    }
}

#[test]
fn transitions_compose() {
    // Φ(a + b) = Φ(a) Φ(b): a check of the closed form that needs no reference implementation.
    // Tolerance 1e-12 relative to the entry scale.
    for chain in chains() {
        let n = chain.len();
        let (ta, tb) = (0.013, 0.37);
        let pa = DMatrix::from_row_slice(n, n, &chain.transition(ta).phi);
        let pb = DMatrix::from_row_slice(n, n, &chain.transition(tb).phi);
        let pab = DMatrix::from_row_slice(n, n, &chain.transition(ta + tb).phi);
        let scale = pab.abs().max().max(1.0);
        assert!((pa * pb - &pab).abs().max() < 1e-12 * scale);
    }
}

#[test]
fn step_response_has_no_overshoot() {
    // From rest, a unit step of the input: the filtered velocity (position filter) and the
    // heading (heading filter) rise monotonically to 1 without exceeding it, the reason for the
    // overdamped design (§4, before eq. 62). Checked on a 1 ms grid over 20 τ, with 1e-12 slack
    // for roundoff.
    for chain in chains() {
        let n = chain.len();
        let row = if chain.kind() == ChainKind::Position {
            1
        } else {
            0
        };
        let step = chain.transition(1e-3);
        let mut y = vec![0.0; n];
        let mut scratch = vec![0.0; n];
        let mut prev = 0.0;
        let steps = (20.0 * chain.tau() / 1e-3) as usize;
        for _ in 0..steps {
            step.apply(&mut y, 1.0, &mut scratch);
            assert!(
                y[row] <= 1.0 + 1e-12,
                "overshoot {} for {:?} h={}",
                y[row],
                chain.kind(),
                chain.h()
            );
            assert!(
                y[row] >= prev - 1e-12,
                "not monotone for {:?} h={}",
                chain.kind(),
                chain.h()
            );
            prev = y[row];
        }
        assert!(prev > 0.999, "settles to the input: {prev}");
    }
}

#[test]
fn g1_is_g0_times_identity() {
    // The 3-D position filter (47) is A_s ⊗ I3, B = b ⊗ I3. Build it literally from (47)'s
    // blocks, take the augmented exponential, and check that G1(δt) = C1 G(δt) = g0(δt)·I3
    // (SPEC §2). Tolerance 1e-12 (Padé exponential of a 15×15 matrix with entries ≤ 300).
    for h in 2..=3 {
        let tau: f64 = 0.15;
        let n = h + 2;
        let mut a = DMatrix::zeros(3 * n, 3 * n);
        for i in 0..3 * (h + 1) {
            a[(i, i + 3)] = 1.0;
        }
        for k in 0..=h {
            let binom = (0..k).fold(1.0, |acc, i| acc * (h + 1 - i) as f64 / (i + 1) as f64);
            let ak = -binom * tau.powi(-((h + 1 - k) as i32));
            for ax in 0..3 {
                a[(3 * (h + 1) + ax, 3 * (k + 1) + ax)] = ak;
            }
        }
        let mut b = DMatrix::zeros(3 * n, 3);
        for ax in 0..3 {
            b[(3 * (h + 1) + ax, ax)] = tau.powi(-((h + 1) as i32));
        }
        let mut aug = DMatrix::zeros(3 * n + 3, 3 * n + 3);
        aug.view_mut((0, 0), (3 * n, 3 * n)).copy_from(&a);
        aug.view_mut((0, 3 * n), (3 * n, 3)).copy_from(&b);
        let chain = ChainFilter::new(ChainKind::Position, h, tau).unwrap();
        for &dt in &[0.05, 0.8, 5.0] {
            let e = (&aug * dt).exp();
            let g1 = e.view((0, 3 * n), (3, 3)).into_owned();
            let g0 = chain.transition(dt).g0();
            assert_relative_eq!(g1, DMatrix::identity(3, 3) * g0, epsilon = 1e-12);
            // Scalar chain and 3-D filter agree on every block.
            let tr = chain.transition(dt);
            for i in 0..n {
                for j in 0..n {
                    let blk = e.view((3 * i, 3 * j), (3, 3)).into_owned();
                    assert_relative_eq!(
                        blk,
                        DMatrix::identity(3, 3) * tr.phi[i * n + j],
                        epsilon = 1e-11
                    );
                }
            }
        }
    }
}

#[test]
fn filters_step_both_chains_and_report_the_jumping_derivatives() {
    // Starting from (46)/(48) at rest, one step with a target: the snap and ψ̈ right after the
    // switch are the input gains times the inputs (they depend on the input directly, SPEC §2).
    let h = 2;
    let mut f = ReferenceFilters::new(h, 0.15, 0.2, 1e-3).unwrap();
    let mut s = ReferenceState::initial(h, Vector3::zeros(), Vector3::zeros(), 0.0, 0.0);
    let v_star = Vector3::new(3.0, 3.0, 1.5);
    let snap0 = f.position_top(&s, v_star);
    assert_relative_eq!(snap0, v_star / 0.15_f64.powi(3), epsilon = 1e-9);
    assert_relative_eq!(f.heading_top(&s, 0.5), 0.5 / 0.04, epsilon = 1e-12);
    for _ in 0..5000 {
        f.step(&mut s, v_star, 0.5);
    }
    // After 5 s (33 τ_p, 25 τ_ψ) both have settled: v̄ = v*, ψ̄ = ψ* to 1e-9.
    assert_relative_eq!(s.position[1], v_star, epsilon = 1e-9);
    assert_relative_eq!(s.heading[0], 0.5, epsilon = 1e-9);
}

#[test]
fn invalid_parameters_name_the_field_and_range() {
    let e = ChainFilter::new(ChainKind::Position, 1, 0.15)
        .unwrap_err()
        .to_string();
    assert!(e.contains("h = 1") && e.contains("[2, 8]"), "{e}");
    let e = ChainFilter::new(ChainKind::Heading, 2, -0.2)
        .unwrap_err()
        .to_string();
    assert!(e.contains("tau_psi") && e.contains("> 0"), "{e}");
    let e = ReferenceFilters::new(2, 0.15, 0.2, f64::NAN)
        .unwrap_err()
        .to_string();
    assert!(e.contains("dt"), "{e}");
}
