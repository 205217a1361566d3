//! Integration tests of the plant model (SPEC §1–§2): linearization, forced equilibria,
//! energy conservation, the W_* energies and the physical → θ map.
//!
//! Every expectation below is computed independently of the code under test (SPEC figures,
//! closed forms, finite differences or first-principles formulas).

use pendubot_core::model::dynamics::{accelerations, derivative};
use pendubot_core::model::energy::{kinetic, mechanical, w};
use pendubot_core::model::integrate::{integrate_adaptive, rk4_step};
use pendubot_core::model::linearize::{holding_torque, linearize, Linear};
use pendubot_core::model::{Energies, Equilibrium, Link, Params, ShoulderFriction, State};
use pendubot_core::rng::Rng;
use std::f64::consts::{FRAC_PI_4, PI};

const G: f64 = 9.81;

fn rel_close(actual: f64, expected: f64, rel: f64) -> bool {
    (actual - expected).abs() <= rel * expected.abs()
}

fn random_state(rng: &mut Rng) -> State {
    [
        rng.range(-PI, PI),
        rng.range(-8.0, 8.0),
        rng.range(-PI, PI),
        rng.range(-8.0, 8.0),
    ]
}

/// Central finite-difference Jacobians of `derivative` at `x` with input `u`.
fn fd_jacobian(p: &Params, x: &State, u: f64) -> ([[f64; 4]; 4], [f64; 4]) {
    let mut a = [[0.0; 4]; 4];
    let h = 1e-6;
    for j in 0..4 {
        let mut xp = *x;
        let mut xm = *x;
        xp[j] += h;
        xm[j] -= h;
        let fp = derivative(p, &xp, u, [0.0; 2]);
        let fm = derivative(p, &xm, u, [0.0; 2]);
        for i in 0..4 {
            a[i][j] = (fp[i] - fm[i]) / (2.0 * h);
        }
    }
    let hu = 1e-5;
    let fp = derivative(p, x, u + hu, [0.0; 2]);
    let fm = derivative(p, x, u - hu, [0.0; 2]);
    let mut b = [0.0; 4];
    for i in 0..4 {
        b[i] = (fp[i] - fm[i]) / (2.0 * hu);
    }
    (a, b)
}

fn assert_matches_fd(p: &Params, lin: &Linear, label: &str) {
    let x = lin.x_eq;
    let (a_fd, b_fd) = fd_jacobian(p, &x, lin.u_eq);
    for i in 0..4 {
        for j in 0..4 {
            let an = lin.a[(i, j)];
            let fd = a_fd[i][j];
            assert!(
                (an - fd).abs() <= 1e-6 * (1.0 + fd.abs()),
                "{label}: A[{i}][{j}] analytic {an} vs finite difference {fd}"
            );
        }
        let an = lin.b[i];
        let fd = b_fd[i];
        assert!(
            (an - fd).abs() <= 1e-6 * (1.0 + fd.abs()),
            "{label}: B[{i}] analytic {an} vs finite difference {fd}"
        );
    }
}

// ---------------------------------------------------------------------------------------------
// 1. Linearization
// ---------------------------------------------------------------------------------------------

#[test]
fn linearization_at_upright_matches_spec_figures() {
    let lin = linearize(&Params::p1(), 0.0, 0.0).expect("A_u is an equilibrium");
    #[rustfmt::skip]
    let a_spec = [
        [0.0, 1.0, 0.0, 0.0],
        [60.07, -0.159, -23.21, 0.117],
        [0.0, 0.0, 0.0, 1.0],
        [-38.61, 0.285, 110.57, -0.364],
    ];
    let b_spec = [0.0, 46.72, 0.0, -83.69];
    for i in 0..4 {
        for j in 0..4 {
            let got = lin.a[(i, j)];
            let want = a_spec[i][j];
            if want == 0.0 {
                assert!(got.abs() < 1e-12, "A[{i}][{j}] = {got}, expected 0");
            } else {
                assert!(
                    rel_close(got, want, 0.005),
                    "A[{i}][{j}] = {got}, SPEC {want} (0.5 %)"
                );
            }
        }
        let got = lin.b[i];
        let want = b_spec[i];
        if want == 0.0 {
            assert!(got.abs() < 1e-12, "B[{i}] = {got}, expected 0");
        } else {
            assert!(
                rel_close(got, want, 0.005),
                "B[{i}] = {got}, SPEC {want} (0.5 %)"
            );
        }
    }
    assert_eq!(lin.x_eq, [0.0; 4]);
    assert!(lin.u_eq.abs() < 1e-15, "u_eq at A_u = {}", lin.u_eq);
}

#[test]
fn linearization_matches_finite_difference_jacobian_at_the_four_equilibria() {
    let p = Params::p1();
    for (label, phi1, phi2) in [
        ("A_u", 0.0, 0.0),
        ("A_r", PI, 0.0),
        ("A_r(-pi)", -PI, 0.0),
        ("A_ur", 0.0, PI),
        ("A_ru", -PI, PI),
    ] {
        let lin = linearize(&p, phi1, phi2).unwrap_or_else(|| panic!("{label} is an equilibrium"));
        assert!(lin.u_eq.abs() < 1e-12, "{label}: u_eq = {}", lin.u_eq);
        assert_matches_fd(&p, &lin, label);
    }
}

#[test]
fn linearization_matches_finite_difference_jacobian_at_a_forced_equilibrium() {
    let p = Params::p1();
    let (phi1, phi2) = (FRAC_PI_4, -FRAC_PI_4);
    let u = holding_torque(&p, phi1, phi2, 1e-9).expect("link 2 is vertical");
    let lin = linearize(&p, phi1, phi2).expect("forced equilibrium");
    assert!(rel_close(lin.u_eq, u, 1e-14));
    assert_matches_fd(&p, &lin, "forced (pi/4, -pi/4)");
}

#[test]
fn linearization_with_seed004_friction_matches_finite_difference() {
    let mut p = Params::p1();
    p.shoulder_friction = ShoulderFriction::Seed004 {
        gamma: [0.476, 2.098, 0.649, 0.006, 0.727, 0.076],
    };
    for (phi1, phi2) in [(0.0, 0.0), (PI, 0.0)] {
        let lin = linearize(&p, phi1, phi2).unwrap();
        assert_matches_fd(&p, &lin, "seed-004 friction");
    }
}

#[test]
fn linearize_rejects_non_equilibria() {
    let p = Params::p1();
    assert!(linearize(&p, 0.3, 0.0).is_none());
    assert!(linearize(&p, 0.0, 0.5).is_none());
    assert!(linearize(&p, FRAC_PI_4, 0.0).is_none());
    assert!(holding_torque(&p, 0.3, 0.0, 1e-9).is_none());
}

// ---------------------------------------------------------------------------------------------
// 2. Forced equilibrium
// ---------------------------------------------------------------------------------------------

#[test]
fn holding_torque_makes_a_forced_equilibrium() {
    let p = Params::p1();
    let (phi1, phi2) = (FRAC_PI_4, -FRAC_PI_4);
    let u = holding_torque(&p, phi1, phi2, 1e-9).expect("link 2 vertical");
    let expected = -0.1817 * G * (PI / 4.0).sin();
    assert!(
        (u - expected).abs() < 1e-12,
        "holding torque {u}, expected -theta4 g sin(pi/4) = {expected}"
    );
    let x = [phi1, 0.0, phi2, 0.0];
    let acc = accelerations(&p, &x, u, [0.0; 2]);
    assert!(acc[0].abs() < 1e-12 && acc[1].abs() < 1e-12, "{acc:?}");
    // Without the holding torque it is not an equilibrium.
    let acc0 = accelerations(&p, &x, 0.0, [0.0; 2]);
    assert!(acc0[0].abs() > 1.0, "{acc0:?}");

    // Link 2 hanging down from the other side: φ1 = -π/3, φ1 + φ2 = π.
    let (phi1, phi2) = (-PI / 3.0, PI + PI / 3.0);
    let u = holding_torque(&p, phi1, phi2, 1e-9).expect("link 2 vertical");
    assert!((u - 0.1817 * G * (PI / 3.0).sin()).abs() < 1e-12);
    let acc = accelerations(&p, &[phi1, 0.0, phi2, 0.0], u, [0.0; 2]);
    assert!(acc[0].abs() < 1e-12 && acc[1].abs() < 1e-12, "{acc:?}");
}

// ---------------------------------------------------------------------------------------------
// 3. Energy conservation and dissipation
// ---------------------------------------------------------------------------------------------

fn frictionless() -> Params {
    let mut p = Params::p1();
    p.theta[5] = 0.0;
    p.theta[6] = 0.0;
    p
}

#[test]
fn adaptive_integrator_conserves_energy_without_friction() {
    let p = frictionless();
    let x0 = [1.0, 5.0, -2.0, -3.0];
    let e0 = mechanical(&p, &x0);
    assert!(e0 > 0.5, "large-energy start expected, E0 = {e0}");
    let (x1, stats) = integrate_adaptive(&p, &x0, 0.0, [0.0; 2], 10.0, 1e-12);
    assert!(stats.accepted > 100, "{stats:?}");
    let e1 = mechanical(&p, &x1);
    let rel = (e1 - e0).abs() / e0;
    assert!(rel < 1e-8, "|dE|/E = {rel:e} (E0 = {e0}, E1 = {e1})");
    // The motion is not trivial: the arm really moved.
    assert!((x1[0] - x0[0]).abs() + (x1[2] - x0[2]).abs() > 0.1);
}

#[test]
fn rk4_conserves_energy_without_friction() {
    let p = frictionless();
    let x0 = [1.0, 5.0, -2.0, -3.0];
    let e0 = mechanical(&p, &x0);
    let mut x = x0;
    let mut worst: f64 = 0.0;
    for _ in 0..20_000 {
        x = rk4_step(&p, &x, 0.0, [0.0; 2], 0.0005);
        worst = worst.max((mechanical(&p, &x) - e0).abs() / e0);
    }
    assert!(worst < 1e-6, "max |dE|/E over 10 s = {worst:e}");
}

#[test]
fn rk4_and_adaptive_integrators_agree() {
    let p = Params::p1();
    let x0 = [0.5, 2.0, -1.0, 1.0];
    let (xa, _) = integrate_adaptive(&p, &x0, 0.3, [0.0, 0.01], 2.0, 1e-12);
    let mut x = x0;
    for _ in 0..4000 {
        x = rk4_step(&p, &x, 0.3, [0.0, 0.01], 0.0005);
    }
    for i in 0..4 {
        assert!((x[i] - xa[i]).abs() < 1e-6, "{x:?} vs {xa:?}");
    }
}

#[test]
fn energy_decreases_monotonically_with_friction() {
    let p = Params::p1();
    let mut x = [1.0, 5.0, -2.0, -3.0];
    let mut e_prev = mechanical(&p, &x);
    let e_start = e_prev;
    for k in 0..100 {
        for _ in 0..200 {
            x = rk4_step(&p, &x, 0.0, [0.0; 2], 0.0005);
        }
        let e = mechanical(&p, &x);
        assert!(
            e < e_prev,
            "energy rose between samples {k} and {}: {e_prev} -> {e}",
            k + 1
        );
        e_prev = e;
    }
    assert!(e_prev < 0.99 * e_start, "{e_start} -> {e_prev}");
}

/// Power balance dE/dt = u φ̇1 + τ_d·φ̇ − θ6 φ̇1² − θ7 φ̇2²: checks the Coriolis and friction
/// terms of the equations of motion against the energy function.
#[test]
fn power_balance_of_the_equations_of_motion() {
    let p = Params::p1();
    let mut rng = Rng::new(7);
    for _ in 0..50 {
        let x = random_state(&mut rng);
        let u = rng.range(-5.0, 5.0);
        let tau = [rng.range(-1.0, 1.0), rng.range(-1.0, 1.0)];
        let f = derivative(&p, &x, u, tau);
        let h = 1e-6;
        let mut de = 0.0;
        for j in 0..4 {
            let mut xp = x;
            let mut xm = x;
            xp[j] += h;
            xm[j] -= h;
            de += (mechanical(&p, &xp) - mechanical(&p, &xm)) / (2.0 * h) * f[j];
        }
        let power = (u + tau[0]) * x[1] + tau[1] * x[3]
            - p.theta[5] * x[1] * x[1]
            - p.theta[6] * x[3] * x[3];
        assert!(
            (de - power).abs() < 1e-6 * (1.0 + power.abs()),
            "x = {x:?}: dE/dt = {de}, power = {power}"
        );
    }
}

// ---------------------------------------------------------------------------------------------
// 4. Energies
// ---------------------------------------------------------------------------------------------

const EQUILIBRIA: [Equilibrium; 4] = [
    Equilibrium::Upright,
    Equilibrium::Rest,
    Equilibrium::UprightRest,
    Equilibrium::RestUpright,
];

#[test]
fn each_w_is_zero_at_its_equilibrium_and_positive_at_the_others() {
    let p = Params::p1();
    let a = 0.1817 * G; // θ4 g
    let b = 0.0640 * G; // θ5 g
                        // W_target(at) from the SPEC formulas: each link that is "wrong" contributes 2·θ g.
    let expected = |target: Equilibrium, at: Equilibrium| -> f64 {
        let up = |e: Equilibrium| match e {
            Equilibrium::Upright => (true, true),
            Equilibrium::Rest => (false, false),
            Equilibrium::UprightRest => (true, false),
            Equilibrium::RestUpright => (false, true),
        };
        let (t1, t2) = up(target);
        let (a1, a2) = up(at);
        (if t1 != a1 { 2.0 * a } else { 0.0 }) + (if t2 != a2 { 2.0 * b } else { 0.0 })
    };
    for target in EQUILIBRIA {
        for at in EQUILIBRIA {
            let x = at.state();
            let v = w(&p, target, &x);
            let want = expected(target, at);
            assert!(
                (v - want).abs() < 1e-12,
                "W_{target:?} at {at:?} = {v}, expected {want}"
            );
            if target == at {
                assert!(v.abs() < 1e-12);
            } else {
                assert!(v > 1.0, "W_{target:?} at {at:?} = {v} should be positive");
            }
        }
    }
    // Equivalent angles (mod 2π) of an equilibrium give the same zero.
    assert!(w(&p, Equilibrium::Rest, &[-PI, 0.0, 2.0 * PI, 0.0]).abs() < 1e-12);
    assert!(w(&p, Equilibrium::Upright, &[2.0 * PI, 0.0, -2.0 * PI, 0.0]).abs() < 1e-12);
}

#[test]
fn w_functions_are_nonnegative_everywhere() {
    let p = Params::p1();
    let mut rng = Rng::new(11);
    for _ in 0..1000 {
        let x = random_state(&mut rng);
        for eq in EQUILIBRIA {
            assert!(w(&p, eq, &x) >= 0.0, "W_{eq:?}({x:?}) < 0");
        }
    }
}

#[test]
fn w_r_is_the_mechanical_energy_above_rest() {
    let p = Params::p1();
    let t = p.theta;
    let mut rng = Rng::new(3);
    for _ in 0..200 {
        let x = random_state(&mut rng);
        // Independent: K = ½ φ̇ᵀ N φ̇ written out, U = height of the centres of mass above rest.
        let c2 = x[2].cos();
        let n11 = t[0] + t[1] + 2.0 * t[2] * c2;
        let n12 = t[1] + t[2] * c2;
        let n22 = t[1];
        let k = 0.5 * (n11 * x[1] * x[1] + 2.0 * n12 * x[1] * x[3] + n22 * x[3] * x[3]);
        let u = t[3] * G * (1.0 + x[0].cos()) + t[4] * G * (1.0 + (x[0] + x[2]).cos());
        let e = k + u;
        assert!((kinetic(&p, &x) - k).abs() < 1e-12 * (1.0 + k));
        assert!((mechanical(&p, &x) - e).abs() < 1e-12 * (1.0 + e));
        assert!((w(&p, Equilibrium::Rest, &x) - e).abs() < 1e-12 * (1.0 + e));
        assert!((Energies::of(&p, &x).w_r - e).abs() < 1e-12 * (1.0 + e));
    }
}

#[test]
fn energies_of_agrees_with_w_for_each_equilibrium() {
    let p = Params::p1();
    let mut rng = Rng::new(5);
    for _ in 0..500 {
        let x = random_state(&mut rng);
        let e = Energies::of(&p, &x);
        let tol = 1e-12 * (1.0 + e.w_r.abs());
        assert!((e.w_u - w(&p, Equilibrium::Upright, &x)).abs() < tol);
        assert!((e.w_r - w(&p, Equilibrium::Rest, &x)).abs() < tol);
        assert!((e.w_ur - w(&p, Equilibrium::UprightRest, &x)).abs() < tol);
        assert!((e.w_ru - w(&p, Equilibrium::RestUpright, &x)).abs() < tol);
    }
}

// ---------------------------------------------------------------------------------------------
// 5. Physical parameters → θ
// ---------------------------------------------------------------------------------------------

fn example_links() -> (Link, Link) {
    (
        Link {
            mass: 0.5,
            length: 0.2,
            com: 0.1,
            inertia: 0.002,
            friction: 0.003,
        },
        Link {
            mass: 0.3,
            length: 0.25,
            com: 0.12,
            inertia: 0.001,
            friction: 0.001,
        },
    )
}

#[test]
fn theta_from_physical_links_hand_computed() {
    let (l1, l2) = example_links();
    let p = Params::from_links(&l1, &l2, 9.81);
    // θ1 = 0.5·0.1² + 0.3·0.2² + 0.002 = 0.019
    // θ2 = 0.3·0.12² + 0.001        = 0.00532
    // θ3 = 0.3·0.2·0.12             = 0.0072
    // θ4 = 0.5·0.1 + 0.3·0.2        = 0.11
    // θ5 = 0.3·0.12                 = 0.036
    let want = [0.019, 0.00532, 0.0072, 0.11, 0.036, 0.003, 0.001];
    for i in 0..7 {
        assert!(
            (p.theta[i] - want[i]).abs() < 1e-15,
            "theta{} = {}, expected {}",
            i + 1,
            p.theta[i],
            want[i]
        );
    }
    assert_eq!(p.g, 9.81);
    assert_eq!(p.shoulder_friction, ShoulderFriction::Viscous);
    assert!(p.check().is_ok());
}

/// K from the link kinematics (point masses at the centres of mass plus rotational inertia) must
/// equal ½ φ̇ᵀ N(φ) φ̇ with the derived θ; the potential must match the centre-of-mass heights.
#[test]
fn physical_kinetic_and_potential_energy_match_the_model() {
    let (l1, l2) = example_links();
    let p = Params::from_links(&l1, &l2, G);
    let mut rng = Rng::new(21);
    for _ in 0..100 {
        let x = random_state(&mut rng);
        let (q1, w1, q2, w2) = (x[0], x[1], x[2], x[3]);
        // Centre-of-mass velocities (x horizontal, y up; φ from the upward vertical).
        let v1 = [l1.com * q1.cos() * w1, -l1.com * q1.sin() * w1];
        let v2 = [
            l1.length * q1.cos() * w1 + l2.com * (q1 + q2).cos() * (w1 + w2),
            -l1.length * q1.sin() * w1 - l2.com * (q1 + q2).sin() * (w1 + w2),
        ];
        let k = 0.5 * l1.mass * (v1[0] * v1[0] + v1[1] * v1[1])
            + 0.5 * l1.inertia * w1 * w1
            + 0.5 * l2.mass * (v2[0] * v2[0] + v2[1] * v2[1])
            + 0.5 * l2.inertia * (w1 + w2) * (w1 + w2);
        assert!(
            (kinetic(&p, &x) - k).abs() < 1e-12 * (1.0 + k),
            "kinetic {} vs physical {k}",
            kinetic(&p, &x)
        );
        // Height above the rest configuration.
        let h1 = l1.com * (q1.cos() + 1.0);
        let h2 = l1.length * (q1.cos() + 1.0) + l2.com * ((q1 + q2).cos() + 1.0);
        let u = G * (l1.mass * h1 + l2.mass * h2);
        assert!((mechanical(&p, &x) - (k + u)).abs() < 1e-12 * (1.0 + k + u));
    }
}

#[test]
fn params_check_rejects_singular_inertia() {
    assert!(Params::p1().check().is_ok());
    // θ1·θ2 = θ3² exactly (binary fractions): the inertia matrix is singular at φ2 = 0.
    let mut p = Params::p1();
    p.theta[0] = 0.25;
    p.theta[1] = 0.0625;
    p.theta[2] = 0.125;
    assert!(
        p.check().is_err(),
        "theta1*theta2 == theta3^2 must be rejected"
    );
    // θ1·θ2 < θ3².
    let mut p = Params::p1();
    p.theta[2] = 0.02; // 0.0271·0.0091 = 2.47e-4 < 4e-4
    let e = p
        .check()
        .expect_err("theta1*theta2 < theta3^2 must be rejected");
    assert!(e.message.contains("theta"), "{e}");
    // Just above the limit is accepted.
    let mut p = Params::p1();
    p.theta[2] = (0.0271f64 * 0.0091).sqrt() * 0.999;
    assert!(p.check().is_ok());
    // Other rejections.
    let mut p = Params::p1();
    p.theta[3] = f64::NAN;
    assert!(p.check().is_err());
    let mut p = Params::p1();
    p.g = 0.0;
    assert!(p.check().is_err());
}
