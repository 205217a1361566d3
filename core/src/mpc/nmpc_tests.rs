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
        ("forced", &forced[..], 10.0),
    ] {
        let cfg = NmpcConfig {
            torque_limit: limit,
            ..NmpcConfig::default()
        };
        let mut mpc = Nmpc::new(p, cfg).unwrap();
        let secs = sched.last().unwrap().0 + 5.0;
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
