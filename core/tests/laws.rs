//! Integration tests of the catch (LQR) and PFL laws against seed 002's figures and the model.

use pendubot_core::laws::energy_removal;
use pendubot_core::laws::lqr::{Lqr, LqrError, LqrWeights};
use pendubot_core::laws::pfl::{collocated_torque, pfl_torque, PflGains};
use pendubot_core::model::dynamics::accelerations;
use pendubot_core::model::integrate::rk4_step;
use pendubot_core::model::linearize::holding_torque;
use pendubot_core::model::{Params, ShoulderFriction, State};
use pendubot_core::rng::Rng;
use std::f64::consts::{FRAC_PI_4, PI, TAU};

const TS: f64 = 0.0005;

fn assert_gain_within_1pct(k: &[f64; 4], seed: &[f64; 4], label: &str) {
    for i in 0..4 {
        assert!(
            (k[i] - seed[i]).abs() <= 0.01 * seed[i].abs(),
            "{label}: K[{i}] = {} vs seed 002 {} (1 %); K = {k:?}",
            k[i],
            seed[i]
        );
    }
}

// ---------------------------------------------------------------------------------------------
// 8. LQR gains
// ---------------------------------------------------------------------------------------------

#[test]
fn lqr_upright_gain_matches_seed_002() {
    let lqr = Lqr::design(&Params::p1(), 0.0, 0.0, TS, &LqrWeights::default()).unwrap();
    assert_gain_within_1pct(&lqr.k, &[-88.06, -14.44, -85.46, -10.27], "K_u");
    for m in lqr.closed_loop_moduli {
        assert!(m < 1.0 && m > 0.0, "closed-loop modulus {m}");
    }
    assert_eq!(lqr.x_eq, [0.0; 4]);
    assert!(lqr.u_eq.abs() < 1e-15);
}

#[test]
fn lqr_rest_gain_matches_seed_002() {
    let lqr = Lqr::design(&Params::p1(), PI, 0.0, TS, &LqrWeights::default()).unwrap();
    assert_gain_within_1pct(&lqr.k, &[-7.41, 1.90, -10.02, -1.01], "K_r");
    for m in lqr.closed_loop_moduli {
        assert!(m < 1.0 && m > 0.0, "closed-loop modulus {m}");
    }
    assert!(lqr.u_eq.abs() < 1e-12);
}

#[test]
fn default_weights_are_the_seed_weights() {
    let w = LqrWeights::default();
    assert_eq!(w.q, [13.0, 5.0, 5.0, 3.0]);
    assert_eq!(w.r, 1.0);
}

#[test]
fn lqr_sign_convention_u_eq_minus_k_dx() {
    let lqr = Lqr::design(&Params::p1(), 0.0, 0.0, TS, &LqrWeights::default()).unwrap();
    // δx = 0.01 e1: u = −K1·0.01 ≈ +0.8806 (link 1 pushed back towards the top).
    let u = lqr.torque(&[0.01, 0.0, 0.0, 0.0]);
    assert!((u - 0.8806).abs() < 0.01 * 0.8806, "u = {u}");
    let dx = [0.02, -0.1, 0.03, 0.2];
    let expected = -(lqr.k[0] * dx[0] + lqr.k[1] * dx[1] + lqr.k[2] * dx[2] + lqr.k[3] * dx[3]);
    assert!((lqr.torque(&dx) - expected).abs() < 1e-12);
    assert_eq!(lqr.torque(&[0.0; 4]), 0.0);
}

#[test]
fn riccati_matrix_is_symmetric_positive() {
    let lqr = Lqr::design(&Params::p1(), 0.0, 0.0, TS, &LqrWeights::default()).unwrap();
    for i in 0..4 {
        assert!(lqr.p[i][i] > 0.0);
        for j in 0..4 {
            assert!((lqr.p[i][j] - lqr.p[j][i]).abs() <= 1e-12 * lqr.p[i][i].abs().max(1.0));
        }
    }
}

#[test]
fn lqr_at_forced_equilibrium_holds_the_torque() {
    let p = Params::p1();
    let (phi1, phi2) = (FRAC_PI_4, -FRAC_PI_4);
    let lqr = Lqr::design(&p, phi1, phi2, TS, &LqrWeights::default()).unwrap();
    let u_hold = holding_torque(&p, phi1, phi2, 1e-9).unwrap();
    assert!((lqr.u_eq - u_hold).abs() < 1e-12);
    assert!((lqr.torque(&[phi1, 0.0, phi2, 0.0]) - u_hold).abs() < 1e-12);
    for m in lqr.closed_loop_moduli {
        assert!(m < 1.0, "closed-loop modulus {m}");
    }
    // The nonlinear plant is held near the forced equilibrium from a small offset.
    let mut x: State = [phi1 + 0.03, 0.0, phi2 - 0.03, 0.0];
    for _ in 0..20_000 {
        let u = lqr.torque(&x).clamp(-10.0, 10.0);
        x = rk4_step(&p, &x, u, [0.0; 2], TS);
    }
    assert!(
        (x[0] - phi1).abs() < 1e-5 && (x[2] - phi2).abs() < 1e-5,
        "final state {x:?}"
    );
}

#[test]
fn lqr_design_rejects_non_equilibria() {
    let r = Lqr::design(&Params::p1(), 0.4, 0.0, TS, &LqrWeights::default());
    assert!(matches!(r, Err(LqrError::NotAnEquilibrium { .. })), "{r:?}");
}

#[test]
fn upright_lqr_stabilizes_the_nonlinear_plant() {
    let p = Params::p1();
    let lqr = Lqr::design(&p, 0.0, 0.0, TS, &LqrWeights::default()).unwrap();
    // The slowest closed-loop mode has a time constant of about 0.6 s (modulus ≈ 0.9992 at
    // 0.5 ms), so 10 s shrink a 0.05 rad offset far below 1e-5.
    let mut x: State = [0.05, 0.0, -0.05, 0.1];
    for _ in 0..20_000 {
        let u = lqr.torque(&x).clamp(-10.0, 10.0);
        x = rk4_step(&p, &x, u, [0.0; 2], TS);
    }
    for v in x {
        assert!(v.abs() < 1e-5, "not stabilized after 10 s: {x:?}");
    }
}

// ---------------------------------------------------------------------------------------------
// 9. Angle wrapping
// ---------------------------------------------------------------------------------------------

#[test]
fn lqr_torque_is_invariant_to_full_turns() {
    let p = Params::p1();
    let w = LqrWeights::default();
    let lqr_u = Lqr::design(&p, 0.0, 0.0, TS, &w).unwrap();
    let lqr_r = Lqr::design(&p, PI, 0.0, TS, &w).unwrap();
    let mut rng = Rng::new(99);
    for _ in 0..200 {
        let x: State = [
            rng.range(-0.5, 0.5),
            rng.range(-2.0, 2.0),
            rng.range(-0.5, 0.5),
            rng.range(-2.0, 2.0),
        ];
        let shifted = [x[0] + TAU, x[1], x[2] - 2.0 * TAU, x[3]];
        let a = lqr_u.torque(&x);
        let b = lqr_u.torque(&shifted);
        assert!(
            (a - b).abs() < 1e-9 * (1.0 + a.abs()),
            "{a} vs {b} at {x:?}"
        );
        // κ_r near φ1 = π and near φ1 = −π are the same law.
        let xr = [PI + x[0], x[1], x[2], x[3]];
        let xr2 = [-PI + x[0], x[1], x[2] + TAU, x[3]];
        let a = lqr_r.torque(&xr);
        let b = lqr_r.torque(&xr2);
        assert!(
            (a - b).abs() < 1e-9 * (1.0 + a.abs()),
            "{a} vs {b} at {xr:?}"
        );
    }
    // The wrapped deviation is the small one, not the raw difference.
    let u_small = lqr_u.torque(&[0.01, 0.0, 0.0, 0.0]);
    let u_wrapped = lqr_u.torque(&[0.01 + TAU, 0.0, 0.0, 0.0]);
    assert!((u_small - u_wrapped).abs() < 1e-9);
    assert!(u_small.abs() < 1.0);
}

// ---------------------------------------------------------------------------------------------
// 10. PFL
// ---------------------------------------------------------------------------------------------

#[test]
fn collocated_pfl_imposes_the_shoulder_acceleration() {
    let mut rng = Rng::new(1234);
    let mut p4 = Params::p1();
    p4.shoulder_friction = ShoulderFriction::Seed004 {
        gamma: [0.476, 2.098, 0.649, 0.006, 0.727, 0.076],
    };
    for p in [Params::p1(), p4] {
        for _ in 0..300 {
            let x: State = [
                rng.range(-PI, PI),
                rng.range(-10.0, 10.0),
                rng.range(-PI, PI),
                rng.range(-10.0, 10.0),
            ];
            let v = rng.range(-200.0, 200.0);
            let u = collocated_torque(&p, &x, v);
            let acc = accelerations(&p, &x, u, [0.0; 2]);
            assert!(
                (acc[0] - v).abs() < 1e-9 * (1.0 + v.abs()),
                "x = {x:?}, v = {v}: phi1'' = {}",
                acc[0]
            );
        }
    }
}

#[test]
fn pfl_outer_loop() {
    let p = Params::p1();
    let gains = PflGains { jp: 80.0, jd: 10.0 };
    let x: State = [PI, 0.5, 0.2, -1.0];
    let u = pfl_torque(&p, &x, &gains, 0.0);
    let v = 10.0 * (0.0 - 0.5) + 80.0 * (0.0 - PI);
    let acc = accelerations(&p, &x, u, [0.0; 2]);
    assert!(
        (acc[0] - v).abs() < 1e-9 * (1.0 + v.abs()),
        "{} vs {v}",
        acc[0]
    );
}

#[test]
fn energy_removal_is_damping_injection() {
    assert!((energy_removal(0.2, &[1.0, 3.0, -2.0, 5.0]) + 0.6).abs() < 1e-15);
    assert!((energy_removal(0.2, &[1.0, -1.5, 0.0, 0.0]) - 0.3).abs() < 1e-15);
}
