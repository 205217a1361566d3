use super::*;
use crate::laws::throw::ThrowKind;
use crate::laws::Law;
use crate::model::Energies;

const TS: f64 = 0.0005;
/// Energies far from every threshold: no rule fires on them.
const FAR: Energies = Energies {
    w_u: 10.0,
    w_r: 10.0,
    w_ur: 10.0,
    w_ru: 10.0,
};

fn en(w_u: f64, w_r: f64, w_ur: f64, w_ru: f64) -> Energies {
    Energies {
        w_u,
        w_r,
        w_ur,
        w_ru,
    }
}

fn sup(q: Mode, p: Path) -> Supervisor {
    Supervisor::new(SupervisorConfig::default(), TS, q, p)
}

/// Steps `n` samples, asserting that neither q nor p jumps.
fn hold(s: &mut Supervisor, e: &Energies, n: u64) {
    let (q, p) = (s.mode(), s.path());
    for i in 0..n {
        let out = s.step(i as f64 * TS, e);
        assert_eq!(
            out,
            StepOutcome::default(),
            "unexpected jump at sample {i} in {q:?}/{p:?}"
        );
    }
    assert_eq!((s.mode(), s.path()), (q, p));
}

/// One sample that must produce exactly the q-jump `from → to` by `rule` (and no p-jump).
fn expect_jump(s: &mut Supervisor, e: &Energies, from: Mode, to: Mode, rule: u8) -> Jump {
    let p = s.path();
    let out = s.step(1.25, e);
    assert_eq!(out.path_jump, None);
    let j = out.mode_jump.expect("expected a mode jump");
    assert_eq!((j.from, j.to, j.rule.number()), (from, to, rule));
    assert_eq!((j.from_path, j.to_path, j.t), (p, p, 1.25));
    assert_eq!(out.rezero, rule == 9);
    assert_eq!((s.mode(), s.path()), (to, p));
    assert_eq!((s.steps_in_mode(), s.timer()), (0, 0.0));
    j
}

/// Timer rule: the sample evaluating τ = limit must not jump, the next one (τ = limit + Ts) must.
fn expect_timeout(s: &mut Supervisor, e: &Energies, limit: f64, to: Mode, rule: u8) {
    let from = s.mode();
    let n = (limit / TS).round() as u64;
    // The sample n samples after the mode began sees τ = n·Ts: up to τ = limit no jump ...
    while s.steps_in_mode() < n {
        hold(s, e, 1);
    }
    assert_eq!(s.steps_in_mode(), n);
    assert!((s.timer() - limit).abs() < 1e-9);
    // ... the next sample sees τ = limit + Ts > limit and jumps.
    expect_jump(s, e, from, to, rule);
}

// ---- one test per rule ----

#[test]
fn rule1_throw_down_near_a_ur_from_recovery() {
    let mut s = sup(Mode::Recovery, Path::FromUprightRest);
    expect_jump(
        &mut s,
        &en(10.0, 10.0, 0.05, 10.0),
        Mode::Recovery,
        Mode::ThrowDown,
        1,
    );
    assert_eq!(s.law(), Law::Throw(ThrowKind::DownFromUr));
}

#[test]
fn rule1_throw_down_near_a_ru_from_catch_rest_uses_new_path() {
    let mut s = sup(Mode::CatchRest, Path::FromUprightRest);
    let out = s.step(0.0, &en(10.0, 1.0, 10.0, 0.05));
    let j = out.mode_jump.unwrap();
    assert_eq!(
        (j.from, j.to, j.rule),
        (
            Mode::CatchRest,
            Mode::ThrowDown,
            Rule::NearUnstableThrowDown
        )
    );
    // rule 11 ran first, so the throw down already uses p = 2
    assert_eq!(
        (j.from_path, j.to_path),
        (Path::FromRestUpright, Path::FromRestUpright)
    );
    assert_eq!(out.path_jump.unwrap().rule, Rule::PathUpdate);
    assert_eq!(s.law(), Law::Throw(ThrowKind::DownFromRu));
}

#[test]
fn rule2_catch_at_rest_from_recovery_and_throw_down() {
    let e = en(10.0, 0.1, 10.0, 10.0);
    expect_jump(
        &mut sup(Mode::Recovery, Path::FromUprightRest),
        &e,
        Mode::Recovery,
        Mode::CatchRest,
        2,
    );
    expect_jump(
        &mut sup(Mode::ThrowDown, Path::FromUprightRest),
        &e,
        Mode::ThrowDown,
        Mode::CatchRest,
        2,
    );
}

#[test]
fn rule3_throw_up_from_catch_rest() {
    let mut s = sup(Mode::CatchRest, Path::FromUprightRest);
    expect_jump(
        &mut s,
        &en(10.0, 0.005, 10.0, 10.0),
        Mode::CatchRest,
        Mode::ThrowUp,
        3,
    );
    assert_eq!(s.law(), Law::Throw(ThrowKind::Up));
}

#[test]
fn rule4_catch_at_upright_from_recovery() {
    let mut s = sup(Mode::Recovery, Path::FromUprightRest);
    expect_jump(
        &mut s,
        &en(0.05, 10.0, 10.0, 10.0),
        Mode::Recovery,
        Mode::CatchUpright,
        4,
    );
    assert_eq!(s.law(), Law::KappaU);
}

#[test]
fn rule5_throw_down_timeout_uses_the_limit_of_path_1() {
    let mut cfg = SupervisorConfig::default();
    cfg.timers.t_ur_to_r = 1.0;
    cfg.timers.t_ru_to_r = 1.5;
    let mut s = Supervisor::new(cfg, TS, Mode::ThrowDown, Path::FromUprightRest);
    expect_timeout(&mut s, &FAR, 1.0, Mode::Recovery, 5);
}

#[test]
fn rule5_throw_down_timeout_uses_the_limit_of_path_2() {
    let mut cfg = SupervisorConfig::default();
    cfg.timers.t_ur_to_r = 1.0;
    cfg.timers.t_ru_to_r = 1.5;
    let mut s = Supervisor::new(cfg, TS, Mode::ThrowDown, Path::FromRestUpright);
    expect_timeout(&mut s, &FAR, 1.5, Mode::Recovery, 5);
}

#[test]
fn rule6_leave_catch_rest_above_c_r_exit() {
    let mut s = sup(Mode::CatchRest, Path::FromUprightRest);
    expect_jump(
        &mut s,
        &en(10.0, 2.5, 10.0, 10.0),
        Mode::CatchRest,
        Mode::Recovery,
        6,
    );
}

#[test]
fn rule7_throw_up_timeout() {
    let mut s = sup(Mode::ThrowUp, Path::FromUprightRest);
    expect_timeout(&mut s, &FAR, Timers::default().t_r_to_u, Mode::Recovery, 7);
}

#[test]
fn rule8_leave_catch_upright_above_c_u_exit() {
    let mut s = sup(Mode::CatchUpright, Path::FromUprightRest);
    expect_jump(
        &mut s,
        &en(0.6, 10.0, 10.0, 10.0),
        Mode::CatchUpright,
        Mode::Recovery,
        8,
    );
}

#[test]
fn rule9_calibration_end_requests_rezero() {
    let mut s = sup(Mode::Reset, Path::FromUprightRest);
    // expect_jump asserts rezero == true for rule 9 (and false for every other rule)
    expect_timeout(&mut s, &FAR, Timers::default().t_calib, Mode::Recovery, 9);
}

#[test]
fn rule10_stuck_in_recovery_goes_to_reset() {
    let mut s = sup(Mode::Recovery, Path::FromUprightRest);
    expect_timeout(&mut s, &FAR, Timers::default().t_reset, Mode::Reset, 10);
    assert_eq!(s.law(), Law::Kappa0);
}

#[test]
fn rule10_stuck_in_catch_rest_goes_to_reset() {
    let mut s = sup(Mode::CatchRest, Path::FromUprightRest);
    // c_r_to_u < W_r < c_r_exit: stays at rest, neither throws up nor leaves
    expect_timeout(
        &mut s,
        &en(10.0, 1.0, 10.0, 10.0),
        Timers::default().t_reset,
        Mode::Reset,
        10,
    );
}

#[test]
fn rule11_path_2_when_w_ru_below_threshold_q_unchanged() {
    // in q = 1 rule 1 cannot fire, so only p jumps
    let mut s = sup(Mode::ThrowDown, Path::FromUprightRest);
    hold(&mut s, &FAR, 10);
    let out = s.step(0.5, &en(10.0, 10.0, 10.0, 0.05));
    assert_eq!(out.mode_jump, None);
    assert!(!out.rezero);
    let j = out.path_jump.unwrap();
    assert_eq!(
        j,
        Jump {
            t: 0.5,
            from: Mode::ThrowDown,
            to: Mode::ThrowDown,
            from_path: Path::FromUprightRest,
            to_path: Path::FromRestUpright,
            rule: Rule::PathUpdate,
        }
    );
    assert_eq!(
        (s.mode(), s.path(), s.law()),
        (
            Mode::ThrowDown,
            Path::FromRestUpright,
            Law::Throw(ThrowKind::DownFromRu)
        )
    );
}

#[test]
fn rule11_path_1_when_w_ur_below_threshold() {
    let mut s = sup(Mode::ThrowDown, Path::FromRestUpright);
    let j = s.step(0.0, &en(10.0, 10.0, 0.05, 10.0)).path_jump.unwrap();
    assert_eq!(
        (j.from_path, j.to_path, j.rule),
        (
            Path::FromRestUpright,
            Path::FromUprightRest,
            Rule::PathUpdate
        )
    );
    assert_eq!(s.path(), Path::FromUprightRest);
}

#[test]
fn rule11_no_report_when_path_already_right() {
    let mut s = sup(Mode::ThrowDown, Path::FromRestUpright);
    hold(&mut s, &en(10.0, 10.0, 10.0, 0.05), 5);
}

// ---- priorities ----

#[test]
fn priority_rule4_beats_rule2() {
    let mut s = sup(Mode::Recovery, Path::FromUprightRest);
    expect_jump(
        &mut s,
        &en(0.05, 0.1, 10.0, 10.0),
        Mode::Recovery,
        Mode::CatchUpright,
        4,
    );
}

#[test]
fn priority_rule2_beats_rule1() {
    let mut s = sup(Mode::Recovery, Path::FromUprightRest);
    expect_jump(
        &mut s,
        &en(10.0, 0.1, 0.05, 10.0),
        Mode::Recovery,
        Mode::CatchRest,
        2,
    );
}

#[test]
fn priority_catch_beats_throw_down_timeout() {
    let mut s = sup(Mode::ThrowDown, Path::FromUprightRest);
    let n = (Timers::default().t_ur_to_r / TS) as u64;
    hold(&mut s, &FAR, n + 1);
    assert!(s.timer() >= Timers::default().t_ur_to_r); // rule 5 would fire on FAR at the next sample
    expect_jump(
        &mut s,
        &en(10.0, 0.1, 10.0, 10.0),
        Mode::ThrowDown,
        Mode::CatchRest,
        2,
    );
}

#[test]
fn priority_rule3_beats_rule10() {
    let mut s = sup(Mode::CatchRest, Path::FromUprightRest);
    let n = (Timers::default().t_reset / TS) as u64;
    hold(&mut s, &en(10.0, 1.0, 10.0, 10.0), n + 1);
    assert!(s.timer() >= Timers::default().t_reset); // rule 10 would fire at the next sample
    expect_jump(
        &mut s,
        &en(10.0, 0.005, 10.0, 10.0),
        Mode::CatchRest,
        Mode::ThrowUp,
        3,
    );
}

#[test]
fn priority_rule1_beats_rule6() {
    let mut s = sup(Mode::CatchRest, Path::FromUprightRest);
    expect_jump(
        &mut s,
        &en(10.0, 2.5, 0.05, 10.0),
        Mode::CatchRest,
        Mode::ThrowDown,
        1,
    );
}

#[test]
fn priority_rule4_interrupts_calibration() {
    // seed's literal guard q ≠ −3 includes q = 4
    let mut s = sup(Mode::Reset, Path::FromUprightRest);
    hold(&mut s, &FAR, 100);
    expect_jump(
        &mut s,
        &en(0.05, 10.0, 10.0, 10.0),
        Mode::Reset,
        Mode::CatchUpright,
        4,
    );
}

#[test]
fn at_most_one_mode_jump_per_sample() {
    // W_r < c_r_to_u < c_r: rule 2 now, rule 3 only on the next sample
    let e = en(10.0, 0.005, 10.0, 10.0);
    let mut s = sup(Mode::Recovery, Path::FromUprightRest);
    expect_jump(&mut s, &e, Mode::Recovery, Mode::CatchRest, 2);
    expect_jump(&mut s, &e, Mode::CatchRest, Mode::ThrowUp, 3);
}

// ---- hysteresis ----

#[test]
fn hysteresis_catch_upright_holds_until_above_c_u_exit() {
    let c = Thresholds::default();
    let mut s = sup(Mode::CatchUpright, Path::FromUprightRest);
    // longer than every timer; W_u below c_u, between c_u and c̄_u, and exactly c̄_u
    for w_u in [0.01, c.c_u, 0.3, c.c_u_exit] {
        hold(&mut s, &en(w_u, 10.0, 10.0, 10.0), 5_000);
    }
    // the first sample of a fresh supervisor is τ = 0
    assert_eq!(s.steps_in_mode(), 19_999);
    expect_jump(
        &mut s,
        &en(c.c_u_exit + 0.01, 10.0, 10.0, 10.0),
        Mode::CatchUpright,
        Mode::Recovery,
        8,
    );
}

#[test]
fn hysteresis_catch_rest_holds_until_above_c_r_exit() {
    let c = Thresholds::default();
    let mut s = sup(Mode::CatchRest, Path::FromUprightRest);
    // W_r below c_r (rule 2 not in q = −2), between c_r and c̄_r, and exactly c̄_r; under T_reset
    for w_r in [0.1, c.c_r, 1.0, c.c_r_exit] {
        hold(&mut s, &en(10.0, w_r, 10.0, 10.0), 3_000);
    }
    expect_jump(
        &mut s,
        &en(10.0, c.c_r_exit + 0.01, 10.0, 10.0),
        Mode::CatchRest,
        Mode::Recovery,
        6,
    );
}

// ---- timer reset ----

#[test]
fn timer_resets_after_a_mode_jump() {
    let mut s = sup(Mode::Recovery, Path::FromUprightRest);
    hold(&mut s, &FAR, 1235);
    assert_eq!(s.steps_in_mode(), 1234);
    assert!((s.timer() - 1234.0 * TS).abs() < 1e-12);
    expect_jump(
        &mut s,
        &en(10.0, 0.1, 10.0, 10.0),
        Mode::Recovery,
        Mode::CatchRest,
        2,
    ); // asserts τ = 0
    hold(&mut s, &en(10.0, 1.0, 10.0, 10.0), 1);
    assert_eq!(s.steps_in_mode(), 1);
}

#[test]
fn p_only_jump_resets_timer() {
    let mut s = sup(Mode::ThrowDown, Path::FromUprightRest);
    hold(&mut s, &FAR, 1000);
    let out = s.step(0.5, &en(10.0, 10.0, 10.0, 0.05));
    assert!(out.path_jump.is_some() && out.mode_jump.is_none());
    // like after a q-jump: τ = 0 after the jump sample
    assert_eq!((s.steps_in_mode(), s.timer()), (0, 0.0));
}

#[test]
fn timeout_counts_alike_from_p_only_and_mode_jumps() {
    let t_limit = Timers::default().t_ur_to_r;
    // samples after the jump sample until rule 5 fires
    let count = |s: &mut Supervisor| {
        (1u64..)
            .find(|_| {
                s.step(0.0, &FAR)
                    .mode_jump
                    .is_some_and(|j| j.rule == Rule::ThrowDownTimeout)
            })
            .unwrap()
    };
    // entered q = 1 by rule 1 (p unchanged)
    let mut a = sup(Mode::Recovery, Path::FromUprightRest);
    expect_jump(
        &mut a,
        &en(10.0, 10.0, 0.05, 10.0),
        Mode::Recovery,
        Mode::ThrowDown,
        1,
    );
    // already in q = 1, timer restarted by a p-only jump
    let mut b = sup(Mode::ThrowDown, Path::FromRestUpright);
    hold(&mut b, &FAR, 100);
    assert!(b.step(0.0, &en(10.0, 10.0, 0.05, 10.0)).path_jump.is_some());
    let (na, nb) = (count(&mut a), count(&mut b));
    // the jump sample is τ = 0; the first sample with τ > T is T/Ts + 1 samples later
    assert_eq!(na, (t_limit / TS) as u64 + 1, "after a q-jump");
    assert_eq!(
        nb, na,
        "a p-only jump must restart the throw-down timer the same way"
    );
}

// ---- rules stay in their modes ----

#[test]
fn rule3_does_not_fire_in_recovery() {
    let mut s = sup(Mode::Recovery, Path::FromUprightRest);
    expect_jump(
        &mut s,
        &en(10.0, 0.005, 10.0, 10.0),
        Mode::Recovery,
        Mode::CatchRest,
        2,
    );
}

#[test]
fn rule7_does_not_fire_in_throw_down() {
    let mut s = sup(Mode::ThrowDown, Path::FromUprightRest);
    // past T_r_to_u = 1.5 s, still under T_ur_to_r = 2 s: no jump; then rule 5, not 7
    expect_timeout(&mut s, &FAR, Timers::default().t_ur_to_r, Mode::Recovery, 5);
}

#[test]
fn rules_do_not_fire_in_foreign_modes() {
    use Mode::*;
    let p = Path::FromUprightRest;
    // rule 1 not in q = 1 (p already 1)
    hold(&mut sup(ThrowDown, p), &en(10.0, 10.0, 0.05, 10.0), 10);
    // rules 2, 3 not in q = 2, 4, −3 (W_u = 0.3 keeps q = −3 inside its hysteresis band)
    for w_r in [0.1, 0.005] {
        for q in [ThrowUp, Reset, CatchUpright] {
            hold(&mut sup(q, p), &en(0.3, w_r, 10.0, 10.0), 10);
        }
    }
    // rule 4 not in q = −3
    hold(&mut sup(CatchUpright, p), &en(0.01, 10.0, 10.0, 10.0), 10);
    // rules 6, 8 (large W_r / W_u) never fire outside q = −2 / −3: FAR holds in 0, 1, 2, 4
    for q in [Recovery, ThrowDown, ThrowUp, Reset] {
        hold(&mut sup(q, p), &FAR, 10);
    }
    // rules 9, 10 not in q = −3: held past T_calib and T_reset
    hold(
        &mut sup(CatchUpright, p),
        &en(0.3, 10.0, 10.0, 10.0),
        20_000,
    );
}

#[test]
fn rule9_does_not_fire_in_recovery() {
    // in q = 0 past T_calib (7 s) but before T_reset (8 s): no jump
    let mut s = sup(Mode::Recovery, Path::FromUprightRest);
    hold(&mut s, &FAR, (Timers::default().t_calib / TS) as u64 + 10);
}

// ---- codes and laws ----

#[test]
fn mode_codes_round_trip_and_reject_invalid() {
    for m in Mode::ALL {
        assert_eq!(Mode::try_from(m.q()), Ok(m));
        assert_eq!(i8::from(m), m.q());
    }
    let codes: Vec<i8> = Mode::ALL.iter().map(|m| m.q()).collect();
    // q = 3 is the re-swing (controller.reswing, rules 13–15).
    assert_eq!(codes, vec![-3, -2, 0, 1, 2, 4, 3]);
    for bad in [i8::MIN, -4, -1, 5, i8::MAX] {
        assert!(Mode::try_from(bad).is_err(), "q = {bad}");
    }
}

#[test]
fn path_codes_round_trip_and_reject_invalid() {
    for p in [Path::FromUprightRest, Path::FromRestUpright] {
        assert_eq!(Path::try_from(p.p()), Ok(p));
        assert_eq!(u8::from(p), p.p());
    }
    assert_eq!(
        (Path::FromUprightRest.p(), Path::FromRestUpright.p()),
        (1, 2)
    );
    for bad in [0u8, 3, u8::MAX] {
        assert!(Path::try_from(bad).is_err(), "p = {bad}");
    }
}

#[test]
fn mode_law_mapping_for_every_q_and_p() {
    use Law::*;
    let expect = [
        (-3, KappaU, KappaU),
        (-2, KappaR, KappaR),
        (0, KappaE, KappaE),
        (
            1,
            Throw(ThrowKind::DownFromUr),
            Throw(ThrowKind::DownFromRu),
        ),
        (2, Throw(ThrowKind::Up), Throw(ThrowKind::Up)),
        (4, Kappa0, Kappa0),
        (3, Reswing, Reswing),
    ];
    for (q, l1, l2) in expect {
        let m = Mode::try_from(q).unwrap();
        assert_eq!(m.law(Path::FromUprightRest), l1, "q = {q}, p = 1");
        assert_eq!(m.law(Path::FromRestUpright), l2, "q = {q}, p = 2");
        assert_eq!(sup(m, Path::FromRestUpright).law(), l2);
    }
}

// ---- rule 16: the operator's calibrate request ----

#[test]
fn rule16_operator_calibrate_enters_reset_then_rule9_resumes_the_cycle() {
    let mut s = sup(Mode::CatchUpright, Path::FromRestUpright);
    // Inside the upright basin: nothing fires on its own.
    let inside = en(0.01, 10.0, 10.0, 10.0);
    hold(&mut s, &inside, 3);
    s.request_calibration();
    s.request_calibration(); // several requests before a step are one
    assert!(s.calibration_requested());
    // The very next sample jumps q = −3 → 4 by rule 16, whatever the energies say.
    let j = expect_jump(&mut s, &inside, Mode::CatchUpright, Mode::Reset, 16);
    assert_eq!(j.rule, Rule::OperatorCalibrate);
    assert!(!s.calibration_requested());
    assert_eq!(s.law(), Law::Kappa0);
    // κ_0 until T_calib whatever the energies (still upright: rule 4 would re-catch; near
    // A_ur: rules 1 and 11 would fire), then rule 9 re-zeroes and the cycle resumes from q = 0.
    let t_calib = s.cfg.timers.t_calib;
    hold(&mut s, &en(0.01, 10.0, 0.01, 0.01), 10);
    expect_timeout(&mut s, &inside, t_calib, Mode::Recovery, 9);
    // Back to the SPEC's rules: rule 4 at once.
    expect_jump(&mut s, &inside, Mode::Recovery, Mode::CatchUpright, 4);
}

#[test]
fn a_reset_entered_by_rule10_keeps_the_spec_rules() {
    let mut s = sup(Mode::Reset, Path::FromRestUpright);
    expect_jump(&mut s, &en(0.01, 10.0, 10.0, 10.0), Mode::Reset, Mode::CatchUpright, 4);
}

#[test]
fn rule16_takes_priority_over_the_energy_rules_but_not_over_rule11() {
    // W_u < c_u would fire rule 4 from recovery: the request wins.
    let mut s = sup(Mode::Recovery, Path::FromRestUpright);
    s.request_calibration();
    expect_jump(&mut s, &en(0.01, 10.0, 10.0, 10.0), Mode::Recovery, Mode::Reset, 16);
    // Near A_ur: rule 11 updates p in the same sample, then rule 16 jumps q.
    let mut s = sup(Mode::ThrowUp, Path::FromRestUpright);
    s.request_calibration();
    let out = s.step(0.0, &en(10.0, 10.0, 0.01, 10.0));
    assert_eq!(out.path_jump.map(|j| j.rule), Some(Rule::PathUpdate));
    let j = out.mode_jump.expect("rule 16");
    assert_eq!((j.rule.number(), j.from, j.to), (16, Mode::ThrowUp, Mode::Reset));
    assert_eq!(s.path(), Path::FromUprightRest);
}

#[test]
fn rule16_during_a_calibration_is_dropped() {
    let mut s = sup(Mode::Reset, Path::FromRestUpright);
    hold(&mut s, &FAR, 10);
    s.request_calibration();
    hold(&mut s, &FAR, 1);
    assert!(!s.calibration_requested());
    assert_eq!(s.steps_in_mode(), 10, "τ runs on: the calibration under way is not restarted");
}

// ---- the re-swing (controller.reswing): q = 3, rules 13–15 ----

fn sup_reswing(q: Mode) -> Supervisor {
    let mut s = sup(q, Path::FromUprightRest);
    s.set_reswing(Some(ReswingRules {
        timeout: 3.0,
        c_catch: 0.4,
    }));
    s
}

#[test]
fn rule13_lost_upright_catch_reswings_instead_of_rule8() {
    let mut s = sup_reswing(Mode::CatchUpright);
    // W_u just at c_u_exit: no jump; above it: rule 13 to q = 3 (not rule 8 to recovery).
    hold(&mut s, &en(0.55, 10.0, 10.0, 10.0), 5);
    expect_jump(&mut s, &en(0.6, 10.0, 10.0, 10.0), Mode::CatchUpright, Mode::Reswing, 13);
    assert_eq!(s.law(), Law::Reswing);
    // Off: rule 8 as before.
    let mut s = sup(Mode::CatchUpright, Path::FromUprightRest);
    expect_jump(&mut s, &en(0.6, 10.0, 10.0, 10.0), Mode::CatchUpright, Mode::Recovery, 8);
}

#[test]
fn rule14_missed_throw_up_reswings_instead_of_rule7() {
    let mut s = sup_reswing(Mode::ThrowUp);
    expect_timeout(&mut s, &FAR, Timers::default().t_r_to_u, Mode::Reswing, 14);
}

#[test]
fn rule15_reswing_timeout_goes_to_recovery() {
    let mut s = sup_reswing(Mode::Reswing);
    expect_timeout(&mut s, &FAR, 3.0, Mode::Recovery, 15);
}

#[test]
fn rule4_from_reswing_catches_at_its_own_threshold() {
    // Above max(c_u, c_catch) = 0.4: no catch; below: rule 4 to the upright catch.
    let mut s = sup_reswing(Mode::Reswing);
    hold(&mut s, &en(0.41, 10.0, 10.0, 10.0), 20);
    expect_jump(&mut s, &en(0.39, 10.0, 10.0, 10.0), Mode::Reswing, Mode::CatchUpright, 4);
    // Elsewhere rule 4 keeps c_u (0.08): recovery at W_u = 0.39 does not catch.
    let mut s = sup_reswing(Mode::Recovery);
    hold(&mut s, &en(0.39, 10.0, 10.0, 10.0), 20);
    expect_jump(&mut s, &en(0.07, 10.0, 10.0, 10.0), Mode::Recovery, Mode::CatchUpright, 4);
}

#[test]
fn reswing_passes_near_a_ur_and_a_ru_without_throwing_down_nor_catching_at_rest() {
    // Rules 1 and 2 do not interrupt the re-swing (it swings through A_ur / A_ru and low W_r).
    let mut s = sup_reswing(Mode::Reswing);
    hold(&mut s, &en(10.0, 0.05, 0.01, 10.0), 20);
    let mut s = sup_reswing(Mode::Reswing);
    hold(&mut s, &en(10.0, 10.0, 10.0, 10.0), 1);
    // Near A_ru only the path follows (rule 11), q stays.
    let out = s.step(0.5, &en(10.0, 10.0, 10.0, 0.01));
    assert_eq!(out.mode_jump, None);
    assert_eq!(out.path_jump.map(|j| j.rule.number()), Some(11));
    hold(&mut s, &en(10.0, 10.0, 10.0, 0.01), 20);
    // The starved-loop fault abandons it like any catch or throw (rule 12).
    let j = s.starve(2.0).expect("rule 12");
    assert_eq!((j.from, j.to, j.rule.number()), (Mode::Reswing, Mode::Recovery, 12));
}
