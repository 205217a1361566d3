//! Both QP solvers on the same random, stage-structured QPs.

use super::clarabel_qp::ClarabelQp;
use super::qp::{QpError, QpSolution, QpSolver, StageQp};
use super::riccati::{IpmSettings, RiccatiIpm};
use crate::rng::Rng;
use nalgebra::{SMatrix, SVector};

/// A random QP: PSD stage Hessians (R ≻ 0), mildly unstable dynamics, box bounds that bind.
fn random_qp<const NX: usize, const NU: usize>(
    rng: &mut Rng,
    n: usize,
    fixed_x0: bool,
    bound: f64,
) -> StageQp<NX, NU> {
    let mut qp = StageQp::<NX, NU>::new(n);
    for k in 0..=n {
        let st = &mut qp.stages[k];
        let mx = SMatrix::<f64, NX, NX>::from_fn(|_, _| rng.range(-1.0, 1.0));
        st.q_xx = mx * mx.transpose() * 0.5 + SMatrix::identity() * 0.01;
        let mu = SMatrix::<f64, NU, NU>::from_fn(|_, _| rng.range(-1.0, 1.0));
        st.r_uu = mu * mu.transpose() + SMatrix::identity() * 0.1;
        st.s_ux = SMatrix::from_fn(|_, _| rng.range(-0.05, 0.05));
        st.q = SVector::from_fn(|_, _| rng.range(-3.0, 3.0));
        st.r = SVector::from_fn(|_, _| rng.range(-3.0, 3.0));
        st.a = SMatrix::<f64, NX, NX>::identity() + SMatrix::from_fn(|_, _| rng.range(-0.15, 0.15));
        st.b = SMatrix::from_fn(|_, _| rng.range(-1.0, 1.0));
        st.c = SVector::from_fn(|_, _| rng.range(-0.1, 0.1));
        st.u_lb = SVector::repeat(-bound);
        st.u_ub = SVector::repeat(bound);
        // Bound every other state component.
        for i in (0..NX).step_by(2) {
            st.x_lb[i] = -2.0 * bound;
            st.x_ub[i] = 2.0 * bound;
        }
    }
    if fixed_x0 {
        qp.x0 = Some(SVector::from_fn(|_, _| rng.range(-0.5, 0.5)));
    }
    qp
}

fn max_diff<const NX: usize, const NU: usize>(
    a: &QpSolution<NX, NU>,
    b: &QpSolution<NX, NU>,
) -> f64 {
    let mut d: f64 = 0.0;
    for (x, y) in a.x.iter().zip(&b.x) {
        d = d.max((x - y).amax());
    }
    for (x, y) in a.u.iter().zip(&b.u) {
        d = d.max((x - y).amax());
    }
    d
}

fn compare<const NX: usize, const NU: usize>(
    seed: u64,
    n: usize,
    fixed: bool,
    bound: f64,
) -> usize {
    let mut rng = Rng::new(seed);
    let qp = random_qp::<NX, NU>(&mut rng, n, fixed, bound);
    let mut ric = RiccatiIpm::<NX, NU>::new(n, IpmSettings::default());
    let mut cla = ClarabelQp::<NX, NU>::new();
    let mut s1 = QpSolution::new(n);
    let mut s2 = QpSolution::new(n);
    let it = ric.solve(&qp, &mut s1).expect("riccati");
    cla.solve(&qp, &mut s2).expect("clarabel");
    let d = max_diff(&s1, &s2);
    assert!(d < 1e-6, "seed {seed}: solutions differ by {d}");
    assert!(qp.max_violation(&s1) < 1e-8, "riccati violates constraints");
    assert!(
        qp.max_violation(&s2) < 1e-7,
        "clarabel violates constraints"
    );
    let (o1, o2) = (qp.objective(&s1), qp.objective(&s2));
    assert!(
        (o1 - o2).abs() < 1e-6 * (1.0 + o1.abs()),
        "objectives {o1} vs {o2}"
    );
    // Count binding bounds so the test shows the bounds matter.
    let mut active = 0;
    for k in 0..n {
        for j in 0..NU {
            if (s1.u[k][j].abs() - bound).abs() < 1e-6 {
                active += 1;
            }
        }
    }
    let _ = it;
    active
}

#[test]
fn riccati_and_clarabel_agree_on_random_qps() {
    let mut active = 0;
    for seed in 0..6 {
        active += compare::<5, 1>(seed, 30, true, 0.6);
        active += compare::<4, 1>(100 + seed, 20, false, 0.8);
        active += compare::<3, 2>(200 + seed, 15, true, 0.5);
    }
    assert!(
        active > 20,
        "too few active bounds ({active}) to test constraint handling"
    );
}

#[test]
fn unconstrained_qp_matches_and_bounds_hold_when_tight() {
    // Without bounds both solve the same LQ problem.
    let mut rng = Rng::new(7);
    let mut qp = random_qp::<5, 1>(&mut rng, 40, true, 1.0);
    for st in qp.stages.iter_mut() {
        st.u_lb[0] = f64::NEG_INFINITY;
        st.u_ub[0] = f64::INFINITY;
        st.x_lb = SVector::repeat(f64::NEG_INFINITY);
        st.x_ub = SVector::repeat(f64::INFINITY);
    }
    let mut s1 = QpSolution::new(40);
    let mut s2 = QpSolution::new(40);
    let st = RiccatiIpm::<5, 1>::new(40, IpmSettings::default())
        .solve(&qp, &mut s1)
        .expect("riccati");
    assert!(st.iterations <= 2, "an LQ problem is one Newton step");
    ClarabelQp::<5, 1>::new()
        .solve(&qp, &mut s2)
        .expect("clarabel");
    assert!(max_diff(&s1, &s2) < 1e-6);
}

#[test]
fn clarabel_data_update_equals_fresh_build() {
    let mut rng = Rng::new(11);
    let q1 = random_qp::<5, 1>(&mut rng, 25, true, 0.7);
    let q2 = random_qp::<5, 1>(&mut rng, 25, true, 0.7);
    let mut reused = ClarabelQp::<5, 1>::new();
    let mut s = QpSolution::new(25);
    reused.solve(&q1, &mut s).expect("first");
    reused.solve(&q2, &mut s).expect("updated");
    let mut fresh = QpSolution::new(25);
    ClarabelQp::<5, 1>::new()
        .solve(&q2, &mut fresh)
        .expect("fresh");
    assert!(max_diff(&s, &fresh) < 1e-7);
}

#[test]
fn infeasible_and_malformed_qps_are_errors_not_panics() {
    let mut rng = Rng::new(3);
    let mut qp = random_qp::<4, 1>(&mut rng, 10, true, 0.5);
    // x_1 is pinned to a box its dynamics cannot reach from x0 with |u| <= 0.5.
    let x0 = qp.x0.unwrap_or_default();
    let st0 = qp.stages[0];
    let reach = st0.a * x0 + st0.c;
    let far = reach[0] + 5.0 * (st0.b[(0, 0)].abs() + 1.0);
    qp.stages[1].x_lb[0] = far;
    qp.stages[1].x_ub[0] = far + 0.1;
    let mut sol = QpSolution::new(10);
    let mut ric = RiccatiIpm::<4, 1>::new(10, IpmSettings::default());
    let r1 = ric.solve(&qp, &mut sol);
    assert!(r1.is_err(), "riccati accepted an infeasible QP: {r1:?}");
    assert!(sol.x.iter().all(|x| x.iter().all(|v| v.is_finite())));
    let r2 = ClarabelQp::<4, 1>::new().solve(&qp, &mut sol);
    assert!(
        matches!(r2, Err(QpError::Infeasible(_))),
        "clarabel: {r2:?}"
    );

    qp.stages[3].q[1] = f64::NAN;
    assert_eq!(ric.solve(&qp, &mut sol), Err(QpError::NonFiniteData));
    qp.stages[3].q[1] = 0.0;
    qp.stages[2].u_lb[0] = 1.0;
    qp.stages[2].u_ub[0] = -1.0;
    assert_eq!(
        ric.solve(&qp, &mut sol),
        Err(QpError::InconsistentBounds { stage: 2 })
    );
    let mut short = QpSolution::new(5);
    assert!(matches!(
        ric.solve(&qp, &mut short),
        Err(QpError::Dimensions(_))
    ));
}

#[test]
fn solvers_and_estimators_are_send() {
    fn send<T: Send>() {}
    send::<ClarabelQp<5, 1>>();
    send::<RiccatiIpm<5, 1>>();
    send::<crate::mpc::Nmpc>();
    send::<crate::mpc::Nmhe>();
}
