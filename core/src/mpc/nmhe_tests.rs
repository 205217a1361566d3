//! NMHE on a simulated swing-up with 5000-count encoders: velocity error with and without
//! an arrival cost, against a plain finite difference; and in closed loop with the NMPC.

use super::*;
use crate::model::integrate::rk4_step;
use crate::model::{Params, State};
use std::f64::consts::{PI, TAU};

const TS: f64 = 0.01;

fn quantize(a: f64) -> f64 {
    let q = TAU / 5000.0;
    (a / q).round() * q
}

/// A swing-up to the upright under the NMPC on the true state: states and torques.
fn reference_run(secs: f64) -> (Vec<State>, Vec<f64>) {
    let p = Params::p1();
    let mut mpc = Nmpc::new(p, NmpcConfig::default()).unwrap();
    let mut x: State = [PI, 0.0, 0.0, 0.0];
    let (mut xs, mut us) = (vec![x], Vec::new());
    for _ in 0..(secs / TS) as usize {
        let u = mpc.feedback(&x).u;
        x = rk4_step(&p, &x, u, [0.0; 2], TS);
        xs.push(x);
        us.push(u);
        mpc.prepare();
    }
    (xs, us)
}

/// (RMS, max) velocity error over samples from 0.3 s on, and the QP failures.
fn run_mhe(arrival: ArrivalCost, xs: &[State], us: &[f64]) -> (f64, f64, u64) {
    run_mhe_n(arrival, 50, xs, us)
}

fn run_mhe_n(arrival: ArrivalCost, horizon: usize, xs: &[State], us: &[f64]) -> (f64, f64, u64) {
    let cfg = NmheConfig {
        arrival,
        horizon,
        ..NmheConfig::default()
    };
    let mut mhe = Nmhe::new(Params::p1(), cfg, &xs[0]).unwrap();
    let (mut se, mut mx, mut cnt) = (0.0, 0.0f64, 0);
    for k in 1..xs.len() {
        let y = [quantize(xs[k][0]), quantize(xs[k][2])];
        let xh = mhe.update(y, us[k - 1]);
        assert!(xh.iter().all(|v| v.is_finite()));
        if k as f64 * TS >= 0.3 {
            for (i, j) in [(1, 1), (3, 3)] {
                let e = xh[i] - xs[k][j];
                se += e * e;
                mx = mx.max(e.abs());
                cnt += 1;
            }
        }
    }
    ((se / cnt as f64).sqrt(), mx, mhe.stats().failures)
}

fn finite_difference(xs: &[State]) -> (f64, f64) {
    let (mut se, mut mx, mut cnt) = (0.0, 0.0f64, 0);
    for k in 1..xs.len() {
        if k as f64 * TS >= 0.3 {
            for j in [0, 2] {
                let v = (quantize(xs[k][j]) - quantize(xs[k - 1][j])) / TS;
                let e = v - xs[k][j + 1];
                se += e * e;
                mx = mx.max(e.abs());
                cnt += 1;
            }
        }
    }
    ((se / cnt as f64).sqrt(), mx)
}

#[test]
fn velocity_estimate_on_a_quantized_swing_up_with_and_without_arrival_cost() {
    let (xs, us) = reference_run(3.0);
    let peak = xs
        .iter()
        .map(|x| x[1].abs().max(x[3].abs()))
        .fold(0.0, f64::max);
    assert!(peak > 5.0, "not a swing-up (peak velocity {peak})");
    let (fd_rms, fd_max) = finite_difference(&xs);
    let none = run_mhe(ArrivalCost::None, &xs, &us);
    let fixed = run_mhe(
        ArrivalCost::Fixed {
            weights: [100.0, 1.0, 100.0, 1.0],
        },
        &xs,
        &us,
    );
    let ekf = run_mhe(ArrivalCost::Ekf, &xs, &us);
    eprintln!("velocity error RMS / max [rad/s]: FD {fd_rms:.4} / {fd_max:.4}");
    for (name, r) in [("none", none), ("fixed", fixed), ("ekf", ekf)] {
        eprintln!(
            "  mhe arrival {name}: {:.4} / {:.4}, QP failures {}",
            r.0, r.1, r.2
        );
        assert_eq!(r.2, 0, "{name}: QP failures");
        assert!(
            r.0 < 0.5 * fd_rms,
            "{name}: RMS {} not better than half the FD's {fd_rms}",
            r.0
        );
        assert!(r.0 < 0.05, "{name}: velocity RMS error {} rad/s", r.0);
    }
}

#[test]
fn nmpc_on_the_nmhe_estimate_swings_up_with_quantized_encoders() {
    let p = Params::p1();
    let mut mpc = Nmpc::new(p, NmpcConfig::default()).unwrap();
    let x0: State = [PI, 0.0, 0.0, 0.0];
    let mut mhe = Nmhe::new(p, NmheConfig::default(), &x0).unwrap();
    let mut x = x0;
    let mut u_prev = 0.0;
    let mut held = 0;
    for k in 0..500 {
        let xh = if k == 0 {
            mhe.estimate([quantize(x[0]), quantize(x[2])])
        } else {
            mhe.update([quantize(x[0]), quantize(x[2])], u_prev)
        };
        let u = mpc.feedback(&xh).u;
        assert!(u.is_finite() && u.abs() <= 10.0);
        x = rk4_step(&p, &x, u, [0.0; 2], TS);
        u_prev = u;
        mpc.prepare();
        let up = crate::model::wrap_pi(x[0]).abs() < 0.05
            && crate::model::wrap_pi(x[0] + x[2]).abs() < 0.05
            && x[1].abs() < 0.5
            && x[3].abs() < 0.5;
        held = if up { held + 1 } else { 0 };
    }
    assert!(
        held > 200,
        "not held upright for the last 2 s (held {held} samples, end {x:?})"
    );
    assert_eq!(mhe.stats().failures + mpc.stats().failures, 0);
}

#[test]
fn arrival_cost_matters_for_short_windows() {
    let (xs, us) = reference_run(3.0);
    let fixed = ArrivalCost::Fixed {
        weights: [100.0, 1.0, 100.0, 1.0],
    };
    let mut rows = Vec::new();
    for n in [50, 20, 10, 5, 3] {
        let none = run_mhe_n(ArrivalCost::None, n, &xs, &us);
        let fx = run_mhe_n(fixed, n, &xs, &us);
        let ekf = run_mhe_n(ArrivalCost::Ekf, n, &xs, &us);
        eprintln!(
            "N={n:2}: RMS none {:.4}  fixed {:.4}  ekf {:.4}  (max {:.3} / {:.3} / {:.3})",
            none.0, fx.0, ekf.0, none.1, fx.1, ekf.1
        );
        rows.push((n, none, fx, ekf));
    }
    let (_, none3, _, ekf3) = rows[4];
    assert!(
        ekf3.0 < 0.7 * none3.0,
        "N=3: EKF arrival cost {} not clearly better than none {}",
        ekf3.0,
        none3.0
    );
    let (_, none50, _, ekf50) = rows[0];
    assert!(
        (ekf50.0 - none50.0).abs() < 0.1 * none50.0,
        "N=50: arrival cost should hardly matter"
    );
}

#[test]
fn real_nmhe_qps_solved_by_both_solvers_agree() {
    use super::clarabel_qp::ClarabelQp;
    use super::qp::{QpSolution, QpSolver};
    use super::riccati::{IpmSettings, RiccatiIpm};
    let (xs, us) = reference_run(1.5);
    let cfg = NmheConfig {
        torque_bound: 2.5,
        ..NmheConfig::default()
    };
    let mut mhe = Nmhe::new(Params::p1(), cfg, &xs[0]).unwrap();
    let mut ric = RiccatiIpm::<4, 1>::new(50, IpmSettings::default());
    let mut cla = ClarabelQp::<4, 1>::new();
    let (mut s1, mut s2) = (QpSolution::new(50), QpSolution::new(50));
    let mut compared = 0;
    for k in 1..xs.len() {
        let y = [quantize(xs[k][0]), quantize(xs[k][2])];
        mhe.update(y, us[k - 1]);
        if k % 15 == 0 {
            let qp = mhe.last_qp().clone();
            assert!(qp.x0.is_none(), "the MHE's first node is free");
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
            compared += 1;
        }
    }
    assert!(compared >= 9);
}

#[test]
fn reset_on_a_moving_state_and_angle_shift_keep_the_velocity_estimate() {
    let (xs, us) = reference_run(2.0);
    let k0 = 60; // mid-swing
    assert!(
        xs[k0][1].abs() > 1.0,
        "not moving at the reset: {:?}",
        xs[k0]
    );
    let mut mhe = Nmhe::new(Params::p1(), NmheConfig::default(), &xs[0]).unwrap();
    mhe.reset(&xs[k0]);
    let mut worst: f64 = 0.0;
    for k in k0 + 1..k0 + 40 {
        let mut y = [quantize(xs[k][0]), quantize(xs[k][2])];
        if k >= k0 + 20 {
            y[0] += 2.0 * PI;
            y[1] -= 2.0 * PI;
        }
        if k == k0 + 20 {
            mhe.shift_angles([2.0 * PI, -2.0 * PI]);
        }
        let xh = mhe.update(y, us[k - 1]);
        worst = worst
            .max((xh[1] - xs[k][1]).abs())
            .max((xh[3] - xs[k][3]).abs());
    }
    assert!(
        worst < 0.2,
        "velocity error after a moving reset / angle shift: {worst}"
    );
    assert_eq!(mhe.stats().failures, 0);
}
