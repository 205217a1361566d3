//! The real-time loss tolerance of the stages (issue 10): a controller's predicted horizon, the
//! observer predicting through missing measurements, the supervisor's timers on the sample clock
//! through lost estimates and its starved-loop fault (rule 12). None of it runs in a loss-free
//! sequence: `step_after_gap(.., 0, ..)` is `step` exactly.

use pendubot_core::config::Scenario;
use pendubot_core::design::Design;
use pendubot_core::laws::throw::ThrowKind;
use pendubot_core::laws::Law;
use pendubot_core::model::integrate::rk4_step;
use pendubot_core::model::{Params, State};
use pendubot_core::observers::FiniteDifference;
use pendubot_core::stages::{Bridge, ControlStack, EstimatorStage, HORIZON};
use pendubot_core::supervisor::{Mode, Rule};

const ROOT: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../launch-configs");

fn stack() -> (ControlStack, Scenario) {
    let design: Design = serde_yaml::from_str(
        &std::fs::read_to_string(format!("{ROOT}/designs/p1.design.yaml")).unwrap(),
    )
    .unwrap();
    let sc: Scenario = serde_yaml::from_str(
        &std::fs::read_to_string(format!("{ROOT}/scenarios/swing-up-from-rest.yaml")).unwrap(),
    )
    .unwrap();
    sc.validate().unwrap();
    (design.assemble(&sc).unwrap(), sc)
}

/// A decision of the supervisor for estimate `x` (the stack's supervisor at its first sample).
fn decision(stack: &mut ControlStack, x: State) -> pendubot_core::stages::Decision {
    stack.supervision.step(0.0, x)
}

/// With the plant equal to the model and the estimate exact, the horizon is exactly what the
/// controller would command at the next samples (same arithmetic: bit for bit).
#[test]
fn the_horizon_is_the_model_closed_loop_of_the_active_law() {
    let (mut st, sc) = stack();
    let p = sc.plant.params();
    let limit = sc.plant.hardware.torque_limit;
    let mut d = decision(&mut st, [0.0, 0.0, 0.0, 0.0]);
    // κ_u near the upright (φ1 = φ2 = 0).
    d.law = Law::KappaU;
    d.x_hat = [0.05, 0.1, -0.04, -0.2];
    let u0 = st.controller.step(&d);
    let mut h = [f64::NAN; HORIZON];
    assert_eq!(st.controller.horizon(&d, u0, &mut h), HORIZON);
    let mut x = d.x_hat;
    let mut u = u0;
    for (i, hi) in h.iter().enumerate() {
        x = rk4_step(&p, &x, u, [0.0; 2], sc.ts);
        u = st.controller.laws.catch_upright.torque(&x).clamp(-limit, limit);
        assert_eq!(*hi, u, "horizon entry {i}");
    }
    assert!(h.iter().any(|v| *v != u0), "not a ZOH: {h:?}");

    // A throw, in the middle of its schedule: the next steps of its schedule and gains.
    let law = Law::Throw(ThrowKind::Up);
    d.law = law;
    d.steps_in_mode = 40;
    d.law_entered = true;
    d.x_hat = st.controller.laws.throw(ThrowKind::Up).nominal()[40];
    let u0 = st.controller.step(&d);
    let mut laws = st.controller.laws.clone();
    st.controller.horizon(&d, u0, &mut h);
    let mut x = d.x_hat;
    let mut u = u0;
    for (i, hi) in h.iter().enumerate() {
        x = rk4_step(&p, &x, u, [0.0; 2], sc.ts);
        u = laws.torque(law, 41 + i, &x).clamp(-limit, limit);
        assert_eq!(*hi, u, "throw horizon entry {i}");
    }
}

#[test]
fn the_horizon_is_empty_without_a_model_and_ends_at_a_non_finite_state() {
    let (mut st, _) = stack();
    let mut d = decision(&mut st, [0.0; 4]);
    d.law = Law::KappaE;
    d.x_hat = [f64::NAN, 0.0, 0.0, 0.0];
    let mut h = [0.0; HORIZON];
    assert_eq!(st.controller.horizon(&d, 0.0, &mut h), 0);
    assert!(h.iter().all(|v| v.is_nan()));
}

/// The supervisor's τ counts the samples whose estimate never came (the throw's schedule stays
/// on the sample clock), a long gap is the starved-loop fault, and a gap-free sequence is
/// `step` exactly.
#[test]
fn missed_estimates_advance_the_timer_and_a_long_gap_starves_the_loop() {
    let (st, _) = stack();
    let mut a = st.supervision;
    let (st2, _) = stack();
    let mut b = st2.supervision;
    let x = [0.3, 0.0, 0.1, 0.0];
    for k in 0..50u64 {
        let t = k as f64 * 0.0005;
        assert_eq!(a.step(t, x), b.step_after_gap(t, x, 0, 200));
    }
    let before = b.supervisor.steps_in_mode();
    let d = b.step_after_gap(0.1, x, 7, 200);
    assert_eq!(d.mode_jump.map(|j| j.rule), None);
    assert_eq!(d.steps_in_mode, before + 8, "7 missed + this one");
    let n = b.starved_samples();
    assert_eq!(n, 200, "0.1 s at 0.5 ms");
    // In recovery already (the swing-up's start): nothing to abandon, no jump.
    assert_eq!(b.supervisor.mode(), Mode::Recovery);
    assert_eq!(b.step_after_gap(0.2, x, n, n).mode_jump, None);
}

#[test]
fn the_starved_loop_abandons_a_catch_for_recovery_and_the_upright_is_caught_again() {
    let (mut st, sc) = stack();
    // Catch the upright first (rule 4 from recovery).
    let up = [0.0; 4];
    let d = st.supervision.step(0.0, up);
    assert_eq!(d.mode_jump.map(|j| (j.rule, j.to)), Some((Rule::CatchAtUpright, Mode::CatchUpright)));
    let n = st.supervision.starved_samples();
    let d = st.supervision.step_after_gap(0.5, up, n, n);
    let j = d.mode_jump.expect("rule 12");
    assert_eq!((j.rule.number(), j.from, j.to), (12, Mode::CatchUpright, Mode::Recovery));
    assert_eq!((d.law, d.law_entered, d.steps_in_mode), (Law::KappaE, true, 0));
    assert_eq!(Rule::describe_number(12), "starved: no estimate for the loop, recover");
    // Traffic back, still upright: rule 4 at the next sample.
    let d = st.supervision.step(0.5 + sc.ts, up);
    assert_eq!(d.mode_jump.map(|j| j.rule), Some(Rule::CatchAtUpright));
    // A gap just under the threshold is not a fault.
    let d = st.supervision.step_after_gap(0.6, up, n - 1, n);
    assert_eq!(d.mode_jump, None);
    assert_eq!(st.supervisor().mode(), Mode::CatchUpright);
}

/// Truth of a swing about the rest position (φ1 = π) with a constant torque.
fn truth(p: &Params, ts: f64, n: usize) -> Vec<State> {
    let mut x: State = [std::f64::consts::PI + 0.4, 0.0, -0.2, 0.0];
    let mut out = vec![x];
    for _ in 0..n {
        x = rk4_step(p, &x, 0.3, [0.0; 2], ts);
        out.push(x);
    }
    out
}

#[test]
fn the_observer_predicts_through_missing_measurements() {
    let p = Params::p1();
    let ts = 0.001;
    let xs = truth(&p, ts, 400);
    // `lost`: whether measurements 300..330 are lost; `bridge`: whether the gap is bridged.
    let run = |lost: bool, bridge: bool| -> (State, Bridge) {
        let mut e = EstimatorStage::new(Box::new(FiniteDifference::new(200.0, ts)), ts);
        e.set_model(p);
        let mut last = Bridge::None;
        let mut x_hat = [0.0; 4];
        for (k, x) in xs.iter().enumerate() {
            if lost && (300..330).contains(&k) {
                continue; // 30 measurements lost
            }
            if lost && k == 330 && bridge {
                last = e.bridge(30, 0.3);
            }
            x_hat = e.step([x[0], x[2]], 0.3);
            // (The difference is one sample old: the gap shows in the estimate of 331.)
            if k == 331 {
                break;
            }
        }
        (x_hat, last)
    };
    let (bridged, how) = run(true, true);
    let (plain, _) = run(true, false);
    let (lossless, _) = run(false, false);
    assert_eq!(how, Bridge::Predicted(30));
    let err = |e: &State| (e[1] - lossless[1]).abs() + (e[3] - lossless[3]).abs();
    eprintln!("bridged {bridged:?} plain {plain:?} loss-free {lossless:?} truth {:?}", xs[331]);
    assert!(
        err(&bridged) < 0.1 * err(&plain),
        "bridged {bridged:?} plain {plain:?} loss-free {lossless:?}"
    );
    // (What is left is the drift of the prediction from an estimate with the FD's lag.)
    assert!(err(&bridged) < 1.0, "{bridged:?} vs {lossless:?}");

    // Too long a stretch: restart from the next measurement (velocities unknown: 0).
    let mut e = EstimatorStage::new(Box::new(FiniteDifference::new(200.0, ts)), ts);
    e.set_model(p);
    e.step([0.4, -0.2], 0.0);
    assert_eq!(e.bridge(51, 0.0), Bridge::Restarted(51));
    assert_eq!(e.step([1.0, 1.0], 0.0), [1.0, 0.0, 1.0, 0.0]);
    // No model: always a restart.
    let mut e = EstimatorStage::new(Box::new(FiniteDifference::new(200.0, ts)), ts);
    e.step([0.4, -0.2], 0.0);
    assert_eq!(e.bridge(1, 0.0), Bridge::Restarted(1));
    assert_eq!(e.bridge(0, 0.0), Bridge::None);
}
