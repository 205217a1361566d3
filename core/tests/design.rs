//! The design file as the single source of the runtime stack: `Design::assemble` uses what the
//! design stored (no DARE re-solved), refuses scenarios it was not made for, and refuses design
//! files of another format or with unusable values, with errors that say what to do.

use pendubot_core::config::{check_domain_id, check_duration, check_ts, Scenario};
use pendubot_core::design::{Design, DesignError, DESIGN_FORMAT};
use pendubot_core::laws::lqr::{Lqr, LqrWeights};
use pendubot_core::laws::throw::ThrowKind;
use pendubot_core::laws::Law;
use pendubot_core::sim::{run, StopRule};
use pendubot_core::supervisor::{Mode, Path, Rule};

const ROOT: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../launch-configs");

fn design_text() -> String {
    std::fs::read_to_string(format!("{ROOT}/designs/p1.design.yaml")).unwrap()
}

fn design() -> Design {
    serde_yaml::from_str(&design_text()).unwrap()
}

fn scenario() -> Scenario {
    let text =
        std::fs::read_to_string(format!("{ROOT}/scenarios/swing-up-from-rest.yaml")).unwrap();
    let sc: Scenario = serde_yaml::from_str(&text).unwrap();
    sc.validate().unwrap();
    sc
}

fn assemble_err(d: &Design, sc: &Scenario) -> DesignError {
    match d.assemble(sc) {
        Ok(_) => panic!("the design was accepted for {sc:?}"),
        Err(e) => e,
    }
}

#[test]
fn committed_design_is_format_2_with_its_catch_laws() {
    let d = design();
    assert_eq!(d.format, DESIGN_FORMAT);
    assert_eq!(DESIGN_FORMAT, 2);
    assert_eq!(d.catch.weights, LqrWeights::default());
    // What was stored is what the DARE gives for the stored weights and plant.
    let params = scenario().plant.params();
    let up = Lqr::design(&params, 0.0, 0.0, d.plant.ts, &d.catch.weights).unwrap();
    let rest = Lqr::design(
        &params,
        std::f64::consts::PI,
        0.0,
        d.plant.ts,
        &d.catch.weights,
    )
    .unwrap();
    for (stored, fresh) in [(d.catch.upright, up), (d.catch.rest, rest)] {
        for i in 0..4 {
            assert!((stored.k[i] - fresh.k[i]).abs() <= 1e-9 * fresh.k[i].abs().max(1.0));
            for j in 0..4 {
                let (a, b) = (stored.p[i][j], fresh.p[i][j]);
                assert!((a - b).abs() <= 1e-9 * b.abs().max(1.0), "P[{i}][{j}]");
            }
        }
    }
    // The evidence reports the gains the runtime uses.
    let ev = d.evidence.as_ref().unwrap();
    assert_eq!(ev.catch_upright_gain, d.catch.upright.k);
    assert_eq!(ev.catch_rest_gain, d.catch.rest.k);
}

#[test]
fn assembling_uses_the_stored_gains_without_resolving_the_dare() {
    let mut d = design();
    let sc = scenario();
    let solved = d.catch.upright;
    // Edit the stored gains: the assembled catch law must use them exactly as stored.
    let edited = [-50.0, -7.5, -40.0, -5.25];
    d.catch.upright.k = edited;
    d.catch.rest.k[0] = 3.0;
    let mut stack = d.assemble(&sc).unwrap();
    let laws = &stack.controller.laws;
    assert_eq!(laws.catch_upright.k, edited);
    assert_ne!(laws.catch_upright.k, solved.k);
    assert_eq!(laws.catch_rest.k[0], 3.0);
    assert_eq!(laws.catch_upright.p, solved.p);
    // The torque of κ_u is u_eq − K δx with the edited K.
    let x = [0.01, -0.02, 0.03, 0.04];
    let want = -(edited[0] * x[0] + edited[1] * x[1] + edited[2] * x[2] + edited[3] * x[3]);
    let u = stack.controller.laws.torque(Law::KappaU, 0, &x);
    assert!((u - want).abs() < 1e-12, "{u} vs {want}");
    // The same edit changes the closed loop (the runtime did not re-solve the gains).
    let mut short = sc.clone();
    short.duration = 3.0;
    let a = run(
        &short,
        design().assemble(&short).unwrap(),
        StopRule::FullDuration,
        |_| {},
    );
    let mut b_design = design();
    b_design.catch.rest.k = [0.0; 4];
    let b = run(
        &short,
        b_design.assemble(&short).unwrap(),
        StopRule::FullDuration,
        |_| {},
    );
    assert_ne!(a.final_state, b.final_state);
    // The stack is still usable for a step.
    let mut jumps = Vec::new();
    stack.step(0.0, [std::f64::consts::PI, 0.0], &mut jumps);
}

#[test]
fn scenario_catch_weights_other_than_the_designs_are_refused_naming_the_key() {
    let d = design();
    let mut sc = scenario();
    sc.controller.catch_weights.q[0] = 14.0;
    let e = assemble_err(&d, &sc);
    assert!(matches!(e, DesignError::CatchWeights { .. }), "{e:?}");
    let msg = e.to_string();
    assert!(msg.contains("controller.catch_weights.q[0]"), "{msg}");
    assert!(msg.contains("14") && msg.contains("13"), "{msg}");
    assert!(msg.contains("pendubot design"), "{msg}");
    let mut sc = scenario();
    sc.controller.catch_weights.r = 2.0;
    let msg = assemble_err(&d, &sc).to_string();
    assert!(msg.contains("controller.catch_weights.r"), "{msg}");
    // The check alone, as the loaders use it.
    assert!(d
        .fits(&sc.plant, &sc.controller, sc.ts)
        .unwrap_err()
        .to_string()
        .contains("catch_weights.r"));
    assert_eq!(
        d.fits(&scenario().plant, &scenario().controller, scenario().ts),
        Ok(())
    );
}

#[test]
fn a_design_for_another_plant_or_sample_time_is_refused() {
    let d = design();
    let mut sc = scenario();
    sc.ts = 0.001;
    let msg = assemble_err(&d, &sc).to_string();
    assert!(msg.contains("ts is 0.0005 in the design"), "{msg}");
    let mut sc = scenario();
    sc.plant.hardware.torque_limit = 5.0;
    let msg = assemble_err(&d, &sc).to_string();
    assert!(
        msg.contains("torque_limit") && msg.contains("pendubot design"),
        "{msg}"
    );
}

#[test]
fn an_old_format_design_file_is_refused_with_what_to_do() {
    // Format 1: no `format` key and no stored catch laws.
    let mut v: serde_yaml::Value = serde_yaml::from_str(&design_text()).unwrap();
    let m = v.as_mapping_mut().unwrap();
    m.remove("format");
    m.remove("catch");
    let old = serde_yaml::to_string(&v).unwrap();
    let msg = serde_yaml::from_str::<Design>(&old)
        .unwrap_err()
        .to_string();
    assert!(msg.contains("no `format` key"), "{msg}");
    assert!(msg.contains("format 2"), "{msg}");
    assert!(msg.contains("pendubot design"), "{msg}");
    // Another version number.
    let newer = design_text().replacen("format: 2", "format: 3", 1);
    let msg = serde_yaml::from_str::<Design>(&newer)
        .unwrap_err()
        .to_string();
    assert!(msg.contains("design format 3"), "{msg}");
    // Format 2 without its catch laws.
    let mut v: serde_yaml::Value = serde_yaml::from_str(&design_text()).unwrap();
    v.as_mapping_mut().unwrap().remove("catch");
    let msg = serde_yaml::from_str::<Design>(&serde_yaml::to_string(&v).unwrap())
        .unwrap_err()
        .to_string();
    assert!(msg.contains("catch: missing"), "{msg}");
}

#[test]
fn unusable_stored_values_are_refused_at_their_key_not_by_a_panic() {
    let mut d = design();
    d.throws.up.torque.clear();
    let msg = assemble_err(&d, &scenario()).to_string();
    assert!(msg.contains("throws.up.torque: empty"), "{msg}");
    let mut d = design();
    d.catch.rest.p[1][2] = f64::NAN;
    let msg = assemble_err(&d, &scenario()).to_string();
    assert!(msg.contains("catch.rest.p[1][2]"), "{msg}");
    let mut d = design();
    d.throws.down_from_ru.landing_step = d.throws.down_from_ru.torque.len() + 1;
    let msg = assemble_err(&d, &scenario()).to_string();
    assert!(msg.contains("throws.down_from_ru.landing_step"), "{msg}");
    let mut d = design();
    std::mem::swap(&mut d.throws.down_from_ur, &mut d.throws.down_from_ru);
    let msg = assemble_err(&d, &scenario()).to_string();
    assert!(
        msg.contains("throws.down_from_ur") && msg.contains("alpha_ur_r"),
        "{msg}"
    );
    // The same checks run when the file is read.
    let mut v: serde_yaml::Value = serde_yaml::from_str(&design_text()).unwrap();
    v["supervisor"]["thresholds"]["c_u"] = serde_yaml::Value::from(-1.0);
    let msg = serde_yaml::from_str::<Design>(&serde_yaml::to_string(&v).unwrap())
        .unwrap_err()
        .to_string();
    assert!(
        msg.contains("supervisor.thresholds") && msg.contains("c_u"),
        "{msg}"
    );
    // An invalid scenario is refused by the assembly too.
    let mut sc = scenario();
    sc.plant.hardware.torque_limit = -1.0;
    let e = assemble_err(&design(), &sc);
    assert!(matches!(e, DesignError::Scenario(_)), "{e:?}");
}

#[test]
fn a_design_round_trips_through_its_file_format() {
    let d = design();
    let text = serde_yaml::to_string(&d).unwrap();
    assert!(text.starts_with("format: 2\n"), "{}", &text[..40]);
    let back: Design = serde_yaml::from_str(&text).unwrap();
    assert_eq!(back, d);
}

#[test]
fn throws_have_one_vocabulary() {
    let d = design();
    for k in ThrowKind::ALL {
        let s = d.throws.get(k);
        assert_eq!((s.from, s.to), (k.from(), k.to()));
        assert_eq!(Law::Throw(k).name(), k.name());
        assert_eq!(Law::from_name(k.name()), Some(Law::Throw(k)));
    }
    assert_eq!(
        Mode::ThrowUp.law(Path::FromUprightRest),
        Law::Throw(ThrowKind::Up)
    );
    for p in [Path::FromUprightRest, Path::FromRestUpright] {
        assert_eq!(Mode::ThrowDown.law(p), Law::Throw(p.throw_down()));
    }
    let names: Vec<_> = d
        .evidence
        .as_ref()
        .unwrap()
        .throws
        .iter()
        .map(|t| t.name.clone())
        .collect();
    assert_eq!(names, ["alpha_r_u", "alpha_ur_r", "alpha_ru_r"]);
    // The wire names are unchanged.
    assert_eq!(
        serde_yaml::to_string(&Law::Throw(ThrowKind::DownFromRu))
            .unwrap()
            .trim(),
        "alpha_ru_r"
    );
    assert!(serde_yaml::from_str::<Law>("alpha_r_x").is_err());
}

#[test]
fn rules_keep_their_spec_numbers_on_the_wire() {
    let numbers: Vec<u8> = Rule::ALL.iter().map(|r| r.number()).collect();
    // 13–15: the re-swing (controller.reswing); 16: the operator calibrate.
    assert_eq!(numbers, (1..=16).collect::<Vec<u8>>());
    for r in Rule::ALL {
        assert_eq!(Rule::from_number(r.number()), Some(r));
        assert_eq!(
            serde_yaml::to_string(&r).unwrap().trim(),
            r.number().to_string()
        );
        assert_eq!(Rule::describe_number(r.number()), r.description());
    }
    assert_eq!(Rule::LostUprightCatch.number(), 8);
    assert_eq!(Rule::CalibrationDone.number(), 9);
    assert_eq!(Rule::from_number(0), None);
    assert_eq!(Rule::Starved.number(), 12);
    assert_eq!(Rule::OperatorCalibrate.number(), 16);
    assert_eq!(Rule::LostUprightReswing.number(), 13);
    assert_eq!(Rule::ReswingTimeout.number(), 15);
    assert_eq!(Rule::describe_number(17), "unknown rule");
    assert!(serde_yaml::from_str::<Rule>("17").is_err());
}

#[test]
fn shared_bounds_of_ts_duration_and_domain_id() {
    assert!(check_ts(0.0005).is_ok() && check_ts(1e-5).is_ok() && check_ts(0.05).is_ok());
    for bad in [0.0, 0.051, 9e-6, f64::NAN] {
        assert_eq!(check_ts(bad).unwrap_err().path, "ts", "{bad}");
    }
    assert!(check_duration(3600.0).is_ok());
    for bad in [0.0, 3600.5, f64::INFINITY] {
        assert_eq!(check_duration(bad).unwrap_err().path, "duration", "{bad}");
    }
    assert!(check_domain_id(0).is_ok() && check_domain_id(232).is_ok());
    let e = check_domain_id(233).unwrap_err();
    assert_eq!(e.path, "domain_id");
    assert!(e.to_string().contains("0..=232"), "{e}");
    assert!(check_domain_id(-1).is_err());
}

#[test]
fn a_scenario_with_another_observer_than_the_designs_evidence_gets_a_caveat() {
    let d = design();
    let mut sc = scenario();
    // The committed P-1 design was measured with the default (model-based high-gain) observer.
    assert_eq!(
        d.evidence.as_ref().and_then(|e| e.observer),
        Some(pendubot_core::observers::ObserverConfig::default())
    );
    assert_eq!(d.observer_caveat(&sc.controller), None);
    sc.controller.observer = serde_yaml::from_str("kind: finite_difference").unwrap();
    let caveat = d.observer_caveat(&sc.controller).expect("a caveat");
    assert!(
        caveat.contains("finite_difference") && caveat.contains("high_gain"),
        "{caveat}"
    );
    // A caveat, not a refusal: comparing observers under one design stays possible.
    assert!(d.assemble(&sc).is_ok());
}

#[test]
fn a_scenario_catching_with_another_law_than_the_designs_basin_gets_a_caveat() {
    use pendubot_core::laws::mpc::CatchLaw;
    let d = design();
    let mut sc = scenario();
    // The committed P-1 design's basin and c_u / c_u_exit are κ_u's (no catch_law key).
    assert_eq!(
        d.evidence.as_ref().map(|e| e.catch_law),
        Some(CatchLaw::KappaU)
    );
    assert_eq!(d.catch_law_caveat(&sc.controller), None);
    sc.controller.catch_law = CatchLaw::Nmpc;
    let caveat = d.catch_law_caveat(&sc.controller).expect("a caveat");
    assert!(
        caveat.contains("NMPC")
            && caveat.contains("kappa_u")
            && caveat.contains("--catch-law nmpc"),
        "{caveat}"
    );
    // Thresholds set by the scenario itself: no caveat.
    sc.controller.supervisor = Some(d.supervisor);
    assert_eq!(d.catch_law_caveat(&sc.controller), None);
    // The NMPC catch's own design: no caveat with the NMPC catch.
    let text = std::fs::read_to_string(format!("{ROOT}/designs/p1-nmpc.design.yaml")).unwrap();
    let dn: pendubot_core::design::Design = serde_yaml::from_str(&text).unwrap();
    assert_eq!(
        dn.evidence.as_ref().map(|e| e.catch_law),
        Some(CatchLaw::Nmpc)
    );
    sc.controller.supervisor = None;
    assert_eq!(dn.catch_law_caveat(&sc.controller), None);
}

#[test]
fn the_observer_velocity_limit_is_the_margin_times_the_fastest_throw_and_reaches_the_stack() {
    use pendubot_core::laws::throw::nominal_trajectory;
    use pendubot_core::observers::{ObserverConfig, VelocityLimit};
    let d = design();
    let sc = scenario();
    let params = sc.plant.params();
    let fastest = ThrowKind::ALL
        .iter()
        .flat_map(|&k| nominal_trajectory(&params, d.throws.get(k)))
        .fold(0.0f64, |a, x| a.max(x[1].abs()).max(x[3].abs()));
    let limit = d.observer_velocity_limit.expect("a derived limit");
    // 1.5 × the fastest candidate (the stored throws are candidates; for the P-1 the fastest
    // candidate is the stored throw up).
    assert!(limit >= 1.5 * fastest - 1e-9, "{limit} vs {fastest}");
    assert!((limit - 1.5 * fastest).abs() < 1e-6, "{limit} vs {fastest}");
    // Above the old fixed 40 rad/s, which clipped the fast throw's estimate.
    assert!(fastest > 40.0, "{fastest}");
    // `auto` runs with it: the swing-up with the default observer equals the one with the
    // limit fixed at the design's value, and differs from a fixed 40 rad/s.
    let with = |v: VelocityLimit| {
        let mut s = sc.clone();
        if let ObserverConfig::HighGain { velocity_limit, .. } = &mut s.controller.observer {
            *velocity_limit = v;
        }
        run(&s, d.assemble(&s).unwrap(), StopRule::FullDuration, |_| {})
    };
    let auto = with(VelocityLimit::Auto);
    assert_eq!(auto, with(VelocityLimit::Fixed(limit)));
    assert!(auto.caught && auto.catch_time_s.unwrap() <= 1.2, "{auto:?}");
    let clipped = with(VelocityLimit::Fixed(40.0));
    assert!(
        clipped.catch_time_s.unwrap_or(f64::INFINITY) > auto.catch_time_s.unwrap(),
        "{clipped:?}"
    );
}
