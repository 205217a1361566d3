//! NMPC: targets, RTI vs full SQP, closed-loop swing-up and setpoint sequences on the RK4
//! plant (no supervisor, no estimator), config validation.

use super::*;
use crate::model::dynamics::derivative;
use crate::model::integrate::rk4_step;
use crate::model::{wrap_pi, Params, State};
use std::f64::consts::{FRAC_PI_4, PI};

const TS: f64 = 0.01;

/// Closed loop: feedback → plant RK4 over Ts (ZOH) → prepare. Returns the states after each
/// sample and the largest |u| sent.
fn closed_loop(
    mpc: &mut Nmpc,
    x0: State,
    schedule: &[(f64, Target)],
    secs: f64,
) -> (Vec<State>, f64) {
    let p = Params::p1();
    let mut x = x0;
    let mut umax: f64 = 0.0;
    let mut traj = Vec::new();
    let steps = (secs / TS).round() as usize;
    for k in 0..steps {
        let t = k as f64 * TS;
        if let Some((_, tgt)) = schedule.iter().rev().find(|(at, _)| t + 1e-9 >= *at) {
            mpc.set_target(*tgt);
        }
        let plan = mpc.feedback(&x);
        if let Some(e) = &plan.error {
            eprintln!("{} t={t:.2}: {e}", mpc.solver_name());
        }
        assert!(plan.u.is_finite());
        umax = umax.max(plan.u.abs());
        x = rk4_step(&p, &x, plan.u, [0.0; 2], TS);
        traj.push(x);
        mpc.prepare();
    }
    (traj, umax)
}

fn near(x: &State, t: &Target) -> bool {
    wrap_pi(x[0] - t.phi1).abs() < 0.05
        && wrap_pi(x[0] + x[2] - t.phi1 - t.phi2).abs() < 0.05
        && x[1].abs() < 0.5
        && x[3].abs() < 0.5
}

/// First sample index in `[from, to)` after which the state stays near the target.
fn reached_and_held(traj: &[State], t: &Target, from: usize, to: usize) -> Option<usize> {
    let mut first = None;
    for (k, x) in traj.iter().enumerate().take(to).skip(from) {
        if near(x, t) {
            first.get_or_insert(k);
        } else {
            first = None;
        }
    }
    first
}

fn rest() -> State {
    [PI, 0.0, 0.0, 0.0]
}

#[test]
fn forced_targets_are_equilibria_with_their_feed_forward() {
    let p = Params::p1();
    for phi1 in [FRAC_PI_4, -FRAC_PI_4, PI - FRAC_PI_4, -PI + FRAC_PI_4] {
        for abs2 in [0.0, PI] {
            let t = Target::equilibrium(&p, phi1, abs2 - phi1).expect("equilibrium");
            let f = derivative(&p, &[t.phi1, 0.0, t.phi2, 0.0], t.u_ref, [0.0; 2]);
            assert!(
                f.iter().all(|v| v.abs() < 1e-12),
                "{t:?} is not at rest: {f:?}"
            );
            assert!((t.u_ref.abs() - p.theta[3] * p.g * FRAC_PI_4.sin()).abs() < 1e-12);
        }
    }
    // Shoulder to the right of the vertical (φ1 > 0) needs negative torque: u = −θ4 g sin φ1.
    assert!(
        Target::equilibrium(&p, FRAC_PI_4, -FRAC_PI_4)
            .unwrap()
            .u_ref
            < 0.0
    );
    assert!(Target::equilibrium(&p, 0.3, 0.0).is_err());
}

#[test]
fn rti_on_a_fixed_problem_converges_to_the_full_sqp_solution() {
    let p = Params::p1();
    // A state mid-swing, target upright, tight torque so bounds are active.
    let x: State = [1.2, -4.0, 1.5, 3.0];
    let cfg = NmpcConfig {
        horizon: 60,
        torque_limit: 1.0,
        ..NmpcConfig::default()
    };
    let mut sqp = Nmpc::new(
        p,
        NmpcConfig {
            qp_solver: QpSolverKind::Clarabel,
            ..cfg
        },
    )
    .unwrap();
    sqp.set_applied_torque(0.2);
    let iters = sqp.solve_sqp(&x, 100, 1e-10).expect("SQP converges");
    assert!(
        iters > 3,
        "SQP took {iters} iterations: not a nonlinear problem?"
    );
    // RTI: one SQP step per call, no shift, same estimate, Riccati solver.
    let mut rti = Nmpc::new(p, cfg).unwrap();
    let mut dist = Vec::new();
    for _ in 0..60 {
        rti.set_applied_torque(0.2);
        rti.prepare_in_place();
        rti.feedback(&x);
        let d = rti
            .trajectory()
            .iter()
            .zip(sqp.trajectory())
            .flat_map(|(a, b)| a.iter().zip(b).map(|(u, v)| (u - v).abs()))
            .fold(0.0, f64::max);
        dist.push(d);
    }
    assert!(
        dist[0] > 1e-3,
        "first RTI iterate already at the solution ({})",
        dist[0]
    );
    assert!(
        *dist.last().unwrap() < 1e-6,
        "RTI did not converge to SQP: {:?}",
        &dist[50..]
    );
    let active = sqp
        .trajectory()
        .iter()
        .filter(|z| (z[4].abs() - 1.0).abs() < 1e-6)
        .count();
    assert!(active > 0, "torque bound never active");
}

#[test]
fn swings_up_from_rest_and_holds_at_10_and_at_1_5_nm() {
    for (limit, solver) in [
        (10.0, QpSolverKind::Riccati),
        (1.5, QpSolverKind::Riccati),
        (1.5, QpSolverKind::Clarabel),
    ] {
        let cfg = NmpcConfig {
            torque_limit: limit,
            qp_solver: solver,
            ..NmpcConfig::default()
        };
        let mut mpc = Nmpc::new(Params::p1(), cfg).unwrap();
        let up = Target::upright();
        let (traj, umax) = closed_loop(&mut mpc, rest(), &[(0.0, up)], 5.0);
        assert!(umax <= limit + 1e-12, "|u| = {umax} > {limit}");
        let k = reached_and_held(&traj, &up, 0, traj.len()).unwrap_or_else(|| {
            panic!(
                "{limit} N·m {solver:?}: not held upright, end {:?}",
                traj.last()
            )
        });
        assert!(
            k < 300,
            "{limit} N·m: upright only after {} s",
            k as f64 * TS
        );
        assert_eq!(mpc.stats().failures, 0);
        if limit < 2.0 {
            // The tight limit binds during the swing.
            assert!(
                umax > limit - 1e-6,
                "limit {limit} never reached (max {umax})"
            );
        }
    }
}

#[test]
fn setpoint_sequence_unforced_and_forced() {
    let p = Params::p1();
    let t = |a: f64, b: f64| Target::equilibrium(&p, a, b).unwrap();
    let unforced = [
        (0.0, t(PI, PI)),   // ↓↑
        (5.0, t(0.0, 0.0)), // ↑↑
        (10.0, t(PI, 0.0)), // ↓↓
    ];
    let forced = [
        (0.0, t(PI - FRAC_PI_4, -PI + FRAC_PI_4)), // link 1 down, right of the vertical (φ1 = 3π/4), link 2 up
        (5.0, t(FRAC_PI_4, -FRAC_PI_4)),           // link 1 up-right, link 2 up
        (10.0, t(-FRAC_PI_4, FRAC_PI_4)),          // up-left, link 2 up
        (15.0, t(-PI + FRAC_PI_4, PI - FRAC_PI_4)), // down-left, link 2 up
        (20.0, t(PI, 0.0)),                        // rest
    ];
    for (name, sched, limit) in [
        ("unforced", &unforced[..], 6.0),
        ("unforced", &unforced[..], 10.0),
        ("forced", &forced[..], 6.0),
        ("forced", &forced[..], 10.0),
    ] {
        let cfg = NmpcConfig {
            torque_limit: limit,
            ..NmpcConfig::default()
        };
        let mut mpc = Nmpc::new(p, cfg).unwrap();
        // 5 s per setpoint; the last (rest, the slowest to settle) gets 8 s.
        let secs = sched.last().unwrap().0 + 8.0;
        let (traj, umax) = closed_loop(&mut mpc, rest(), sched, secs);
        assert!(umax <= limit + 1e-12);
        for (i, (at, tgt)) in sched.iter().enumerate() {
            let from = (at / TS).round() as usize;
            let to = sched
                .get(i + 1)
                .map_or(traj.len(), |(b, _)| (b / TS).round() as usize);
            let k = reached_and_held(&traj, tgt, from, to);
            eprintln!(
                "{name} {tgt:?}: reached at {:?}",
                k.map(|k| k as f64 * TS - at)
            );
            assert!(
                k.is_some_and(|k| k + 50 < to),
                "{name}: setpoint {i} {tgt:?} not reached and held (end {:?})",
                traj[to - 1]
            );
        }
    }
}

#[test]
fn malformed_config_rejected_with_key_path() {
    let bad: Result<NmpcConfig, _> = serde_yaml::from_str("horizon: 50\nweights: 1\n");
    assert!(bad.unwrap_err().to_string().contains("weights"));
    let cfg: NmpcConfig = serde_yaml::from_str("swing: {q: [1,1,1,1,1,1,-1], r: 0.5}\n").unwrap();
    let e = cfg.validate("controller.mpc").unwrap_err();
    assert_eq!(e.path, "controller.mpc.swing.q[6]");
    let cfg = NmpcConfig {
        switch_exit_radius: 0.1,
        ..NmpcConfig::default()
    };
    assert_eq!(cfg.validate("m").unwrap_err().path, "m.switch_exit_radius");
    let cfg = NmpcConfig {
        phi1_bounds: Some([1.0, -1.0]),
        ..NmpcConfig::default()
    };
    assert!(Nmpc::new(Params::p1(), cfg).is_err());
    let cfg: NmheConfig =
        serde_yaml::from_str("arrival: {kind: fixed, weights: [1, 1, 0, 1]}\n").unwrap();
    assert_eq!(
        cfg.validate("observer").unwrap_err().path,
        "observer.arrival.weights[2]"
    );
}

#[test]
fn non_finite_estimate_gives_a_finite_bounded_torque() {
    let mut mpc = Nmpc::new(Params::p1(), NmpcConfig::default()).unwrap();
    let plan = mpc.feedback(&[PI, 0.1, 0.0, 0.0]);
    assert!(plan.error.is_none());
    mpc.prepare();
    let plan = mpc.feedback(&[f64::NAN, 0.0, 0.0, 0.0]);
    assert!(plan.error.is_some() && plan.u.is_finite() && plan.u.abs() <= 10.0);
    assert_eq!(mpc.stats().failures, 1);
}

#[test]
fn real_nmpc_qps_solved_by_both_solvers_agree() {
    use super::clarabel_qp::ClarabelQp;
    use super::qp::{QpSolution, QpSolver};
    use super::riccati::{IpmSettings, RiccatiIpm};
    let p = Params::p1();
    let cfg = NmpcConfig {
        torque_limit: 1.5,
        rate_limit: Some(60.0),
        ..NmpcConfig::default()
    };
    let mut mpc = Nmpc::new(p, cfg).unwrap();
    let mut x = rest();
    let mut ric = RiccatiIpm::<5, 1>::new(100, IpmSettings::default());
    let mut cla = ClarabelQp::<5, 1>::new();
    let (mut s1, mut s2) = (QpSolution::new(100), QpSolution::new(100));
    let mut compared = 0;
    let mut active = 0;
    for k in 0..150 {
        let plan = mpc.feedback(&x);
        if k % 10 == 0 {
            let qp = mpc.last_qp().clone();
            ric.solve(&qp, &mut s1).expect("riccati");
            cla.solve(&qp, &mut s2).expect("clarabel");
            let mut d: f64 = 0.0;
            for (a, b) in s1.x.iter().zip(&s2.x) {
                d = d.max((a - b).amax());
            }
            for (a, b) in s1.u.iter().zip(&s2.u) {
                d = d.max((a - b).amax());
            }
            assert!(d < 1e-6, "sample {k}: solvers differ by {d}");
            assert!(qp.max_violation(&s1) < 1e-8);
            active += (1..=100)
                .filter(|&i| {
                    let lb = qp.stages[i].x_lb[4];
                    let ub = qp.stages[i].x_ub[4];
                    (s1.x[i][4] - lb).abs() < 1e-7 || (s1.x[i][4] - ub).abs() < 1e-7
                })
                .count();
            compared += 1;
        }
        x = rk4_step(&p, &x, plan.u, [0.0; 2], TS);
        mpc.prepare();
    }
    assert_eq!(compared, 15);
    assert!(active > 0, "no QP had an active torque bound");
}

#[test]
fn first_stage_feedback_gain_matches_the_qp_sensitivity() {
    use super::qp::{QpSolution, QpSolver};
    use super::riccati::{IpmSettings, RiccatiIpm};
    let cfg = NmpcConfig {
        horizon: 60,
        torque_limit: 50.0,
        phi1_bounds: None,
        ..NmpcConfig::default()
    };
    let mut mpc = Nmpc::new(Params::p1(), cfg).unwrap();
    let x: State = [0.4, -1.0, -0.3, 2.0];
    mpc.set_applied_torque(0.3);
    mpc.feedback(&x);
    mpc.prepare();
    mpc.feedback(&[0.38, -1.1, -0.28, 2.1]);
    let gain = mpc.feedback_gain();
    let qp0 = mpc.last_qp().clone();
    let mut ipm = RiccatiIpm::<5, 1>::new(60, IpmSettings::default());
    let mut sol = QpSolution::new(60);
    let u_of =
        |qp: &super::qp::StageQp<5, 1>, ipm: &mut RiccatiIpm<5, 1>, sol: &mut QpSolution<5, 1>| {
            ipm.solve(qp, sol).expect("qp");
            sol.x[0][4] + 0.01 * sol.u[0][0]
        };
    let base = u_of(&qp0, &mut ipm, &mut sol);
    for (i, g) in gain.iter().enumerate() {
        let mut qp = qp0.clone();
        let h = 1e-5;
        if let Some(x0) = qp.x0.as_mut() {
            x0[i] += h;
        }
        let du = (u_of(&qp, &mut ipm, &mut sol) - base) / h;
        assert!(
            (du - g).abs() < 1e-4 * (1.0 + g.abs()),
            "dU/dz{i}: gain {g} vs QP {du}"
        );
    }
    assert!(
        gain[..4].iter().all(|g| g.abs() > 0.05),
        "degenerate gain {gain:?}"
    );
}

#[test]
fn property_torque_is_finite_and_within_the_limit_for_any_estimate() {
    use crate::rng::Rng;
    let p = Params::p1();
    let mut rng = Rng::new(2024);
    let targets = [
        Target::upright(),
        Target::equilibrium(&p, PI, PI).unwrap(),
        Target::equilibrium(&p, FRAC_PI_4, -FRAC_PI_4).unwrap(),
    ];
    for (case, limit) in [(0, 10.0), (1, 2.0), (2, 0.5)] {
        let cfg = NmpcConfig {
            torque_limit: limit,
            initial_push: limit.min(1.0),
            rate_limit: if case == 1 { Some(30.0) } else { None },
            ..NmpcConfig::default()
        };
        let mut mpc = Nmpc::new(p, cfg).unwrap();
        for k in 0..400 {
            let mut x: State = [
                rng.range(-12.0, 12.0),
                rng.range(-40.0, 40.0),
                rng.range(-12.0, 12.0),
                rng.range(-60.0, 60.0),
            ];
            match k % 23 {
                0 => x[1] = f64::NAN,
                1 => x[3] = f64::INFINITY,
                2 => x[0] = 1e12,
                _ => {}
            }
            if k % 50 == 0 {
                mpc.set_target(targets[(k / 50) % 3]);
            }
            if k % 37 == 0 {
                mpc.set_applied_torque(rng.range(-3.0 * limit, 3.0 * limit));
            }
            let plan = mpc.feedback(&x);
            assert!(
                plan.u.is_finite(),
                "case {case} sample {k}: non-finite torque"
            );
            assert!(
                plan.u.abs() <= limit,
                "case {case} sample {k}: |u| = {} > {limit}",
                plan.u
            );
            assert!(mpc.feedback_gain().iter().all(|g| g.is_finite()));
            mpc.prepare();
        }
        eprintln!("case {case}: {:?}", mpc.stats());
    }
}

#[test]
fn estimate_beyond_the_shoulder_bounds_is_recovered_without_failures() {
    let p = Params::p1();
    let cfg = NmpcConfig {
        phi1_bounds: Some([-1.0, 4.0]),
        ..NmpcConfig::default()
    };
    let mut mpc = Nmpc::new(p, cfg).unwrap();
    // Link 1 beyond the upper bound, moving further out.
    let mut x: State = [4.3, 1.0, 0.0, 0.0];
    for _ in 0..300 {
        let plan = mpc.feedback(&x);
        assert!(plan.error.is_none(), "{:?}", plan.error);
        x = rk4_step(&p, &x, plan.u, [0.0; 2], TS);
        mpc.prepare();
    }
    assert!(
        x[0] <= 4.0 + 0.01,
        "not brought back within the bound: {x:?}"
    );
}

#[test]
fn rate_and_shoulder_bounds_hold_in_closed_loop() {
    let p = Params::p1();
    // Shoulder kept to φ1 ≥ −0.2 rad (no swinging through the left side), |u̇| ≤ 40 N·m/s.
    let cfg = NmpcConfig {
        torque_limit: 3.0,
        rate_limit: Some(40.0),
        phi1_bounds: Some([-0.2, 2.0 * PI]),
        ..NmpcConfig::default()
    };
    let mut mpc = Nmpc::new(p, cfg).unwrap();
    let mut x = rest();
    let mut u_prev = 0.0;
    let mut max_rate: f64 = 0.0;
    let mut min_phi1 = f64::INFINITY;
    let mut held = 0;
    for _ in 0..500 {
        let plan = mpc.feedback(&x);
        assert!(plan.error.is_none(), "{:?}", plan.error);
        max_rate = max_rate.max((plan.u - u_prev).abs() / TS);
        u_prev = plan.u;
        x = rk4_step(&p, &x, plan.u, [0.0; 2], TS);
        min_phi1 = min_phi1.min(x[0]);
        held = if near(&x, &Target::upright()) {
            held + 1
        } else {
            0
        };
        mpc.prepare();
    }
    assert!(max_rate <= 40.0 + 1e-6, "rate {max_rate} > 40 N·m/s");
    assert!(max_rate > 30.0, "rate bound never approached ({max_rate})");
    assert!(min_phi1 >= -0.2 - 0.01, "φ1 went to {min_phi1} < −0.2");
    assert!(held > 100, "not upright at the end: {x:?}");
}

#[test]
fn swings_up_with_the_seed004_friction_model() {
    let mut p = Params::p1();
    p.shoulder_friction = crate::model::ShoulderFriction::Seed004 {
        gamma: crate::model::params::SEED004_FRICTION_GAMMA,
    };
    let mut mpc = Nmpc::new(p, NmpcConfig::default()).unwrap();
    let mut x = rest();
    let mut held = 0;
    for _ in 0..600 {
        let plan = mpc.feedback(&x);
        x = rk4_step(&p, &x, plan.u, [0.0; 2], TS);
        held = if near(&x, &Target::upright()) {
            held + 1
        } else {
            0
        };
        mpc.prepare();
    }
    assert!(held > 100, "not upright with seed-004 friction: {x:?}");
}

/// Issue 15: a live reconfiguration swaps in a controller built for the new configuration,
/// warm-started from the running plan. To the same values it changes nothing (bit for bit);
/// a shorter horizon keeps the plan's first intervals, a longer one keeps all of them and rolls
/// the held torque out over the new tail; neither re-seeds, and the loop still swings up.
#[test]
fn reconfiguration_warm_starts_from_the_running_plan() {
    let p = Params::p1();
    let cfg = NmpcConfig::default();
    let run = |swap: Option<NmpcConfig>| {
        let mut mpc = Nmpc::new(p, cfg).unwrap();
        let mut x = rest();
        let mut us = Vec::new();
        let mut at_swap = None;
        for k in 0..400 {
            if k == 150 {
                if let Some(c) = swap {
                    let old_z = mpc.trajectory().to_vec();
                    let old_stats = mpc.stats();
                    let mut fresh = Nmpc::new(p, c).unwrap();
                    fresh.warm_from(&mpc);
                    let keep = c.horizon.min(cfg.horizon);
                    assert_eq!(&fresh.trajectory()[..=keep], &old_z[..=keep]);
                    assert_eq!(fresh.trajectory().len(), c.horizon + 1);
                    assert!(fresh.rates()[keep..].iter().all(|w| *w == 0.0));
                    assert_eq!(fresh.stats(), old_stats);
                    at_swap = Some(old_stats.reseeds);
                    mpc = fresh;
                }
            }
            let plan = mpc.feedback(&x);
            us.push(plan.u);
            x = rk4_step(&p, &x, plan.u, [0.0; 2], TS);
            mpc.prepare();
        }
        (us, x, mpc.stats().reseeds, at_swap)
    };
    let (base, _, _, _) = run(None);
    let (same, _, _, _) = run(Some(cfg));
    assert_eq!(base, same, "a reconfiguration to the same values must change nothing");
    for horizon in [60, 140] {
        let c = NmpcConfig { horizon, ..cfg };
        let (us, x, reseeds, at_swap) = run(Some(c));
        assert_eq!(us[..150], base[..150]);
        assert_ne!(us[150..], base[150..], "horizon {horizon} made no difference");
        assert_eq!(Some(reseeds), at_swap, "horizon {horizon}: the swap re-seeded the plan");
        assert!(us.iter().all(|u| u.is_finite() && u.abs() <= cfg.torque_limit));
        assert!(near(&x, &Target::upright()), "horizon {horizon}: not up at 4 s: {x:?}");
    }
    // A cold controller stays cold (it seeds at its next feedback).
    let mut fresh = Nmpc::new(p, NmpcConfig { horizon: 30, ..cfg }).unwrap();
    fresh.warm_from(&Nmpc::new(p, cfg).unwrap());
    let plan = fresh.feedback(&rest());
    assert!(plan.u.is_finite() && plan.error.is_none());
}

/// Zero cos or sin weight of an angle: the cost is not positive definite there: refused with
/// the key path (a negative weight already was).
#[test]
fn weights_not_positive_definite_in_an_angle_are_refused() {
    let mut cfg = NmpcConfig::default();
    cfg.balance.q[4] = 0.0;
    let e = cfg.validate("controller.nmpc").unwrap_err();
    assert_eq!(e.path, "controller.nmpc.balance.q");
    assert!(e.message.starts_with("q[3] = 100, q[4] = 0: expected both > 0"), "{}", e.message);
    let mut cfg = NmpcConfig::default();
    cfg.swing.q[0] = 0.0;
    let e = cfg.validate("n").unwrap_err();
    assert_eq!(e.path, "n.swing.q");
}
