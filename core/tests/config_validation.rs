//! Integration tests of scenario parsing (serde) and value validation (`Scenario::validate`),
//! which must name the key path of the offending value.

use pendubot_core::config::{ModelSpec, Scenario};
use pendubot_core::model::Link;
use pendubot_core::plant::{Disturbance, Joint};
use pendubot_core::supervisor::{Mode, Path, SupervisorConfig, Thresholds};

const MINIMAL: &str = "name: t\nduration: 1.0\ninitial: { state: [3.1, 0, 0, 0] }\n";

fn base() -> Scenario {
    serde_yaml::from_str(MINIMAL).expect("minimal scenario parses")
}

fn error_path(s: &Scenario) -> String {
    match s.validate() {
        Ok(()) => panic!("expected a validation error, scenario was accepted: {s:?}"),
        Err(e) => {
            assert!(!e.message.is_empty(), "empty message for {}", e.path);
            e.path
        }
    }
}

fn link(mass: f64, length: f64, com: f64) -> Link {
    Link {
        mass,
        length,
        com,
        inertia: 0.001,
        friction: 0.001,
    }
}

#[test]
fn minimal_scenario_parses_with_defaults_and_validates() {
    let s = base();
    assert_eq!(s.name, "t");
    assert_eq!(s.duration, 1.0);
    assert_eq!(s.ts, 0.0005);
    assert_eq!(s.initial.state, [3.1, 0.0, 0.0, 0.0]);
    assert_eq!(s.initial.q, Mode::Recovery);
    assert_eq!(s.initial.p, Path::FromUprightRest);
    assert_eq!(s.plant.hardware.torque_limit, 10.0);
    assert_eq!(s.plant.hardware.counts_per_rev, 5000);
    assert!(s.disturbances.is_empty());
    assert_eq!(s.validate(), Ok(()));
}

#[test]
fn negative_torque_limit_is_reported_at_its_path() {
    let mut s = base();
    s.plant.hardware.torque_limit = -1.0;
    assert_eq!(error_path(&s), "plant.hardware.torque_limit");
    s.plant.hardware.torque_limit = 0.0;
    assert_eq!(error_path(&s), "plant.hardware.torque_limit");
    // The same from YAML.
    let s: Scenario = serde_yaml::from_str(&format!(
        "{MINIMAL}plant: {{ hardware: {{ torque_limit: -2 }} }}\n"
    ))
    .unwrap();
    assert_eq!(error_path(&s), "plant.hardware.torque_limit");
}

#[test]
fn bad_noise_std_is_reported_at_its_path() {
    let mut s = base();
    s.plant.hardware.noise_std = -0.1;
    assert_eq!(error_path(&s), "plant.hardware.noise_std");
}

#[test]
fn hysteresis_violation_is_reported_at_thresholds() {
    let mut s = base();
    s.controller.supervisor = Some(SupervisorConfig {
        thresholds: Thresholds {
            c_u: 0.5,
            c_u_exit: 0.5,
            ..Thresholds::default()
        },
        ..SupervisorConfig::default()
    });
    assert_eq!(error_path(&s), "controller.supervisor.thresholds");
    // A valid supervisor block passes.
    s.controller.supervisor = Some(SupervisorConfig::default());
    assert_eq!(s.validate(), Ok(()));
    // From YAML, c_u_exit < c_u.
    let yaml = format!(
        "{MINIMAL}controller:\n  supervisor:\n    thresholds: {{ c_u: 0.6, c_u_exit: 0.3, c_r: 0.2, \
         c_r_exit: 2.0, c_r_to_u: 0.01, c_ur_to_r: 0.1, c_ru_to_r: 0.1 }}\n"
    );
    let s: Scenario = serde_yaml::from_str(&yaml).unwrap();
    assert_eq!(error_path(&s), "controller.supervisor.thresholds");
}

#[test]
fn bad_timer_is_reported_at_timers() {
    let mut s = base();
    let mut cfg = SupervisorConfig::default();
    cfg.timers.t_calib = 0.0;
    s.controller.supervisor = Some(cfg);
    assert_eq!(error_path(&s), "controller.supervisor.timers");
}

#[test]
fn bad_pulse_duration_is_reported_with_the_disturbance_index() {
    let mut s = base();
    s.disturbances = vec![
        Disturbance::VelocityKick {
            at: 0.5,
            joint: Joint::Shoulder,
            delta: 1.0,
        },
        Disturbance::TorquePulse {
            at: 0.6,
            joint: Joint::Elbow,
            torque: 1.0,
            duration: 0.0,
        },
    ];
    assert_eq!(error_path(&s), "disturbances[1].duration");
    if let Disturbance::TorquePulse { duration, .. } = &mut s.disturbances[1] {
        *duration = -0.1;
    }
    assert_eq!(error_path(&s), "disturbances[1].duration");
    if let Disturbance::TorquePulse { duration, .. } = &mut s.disturbances[1] {
        *duration = 0.1;
    }
    assert_eq!(s.validate(), Ok(()));
    // From YAML.
    let yaml = format!(
        "{MINIMAL}disturbances:\n  - {{ kind: velocity_kick, at: 0.5, joint: 1, delta: 1.0 }}\n  \
         - {{ kind: torque_pulse, at: 0.6, joint: 2, torque: 1.0, duration: 20.0 }}\n"
    );
    let s: Scenario = serde_yaml::from_str(&yaml).unwrap();
    assert_eq!(error_path(&s), "disturbances[1].duration");
}

#[test]
fn other_disturbance_fields_are_reported() {
    let mut s = base();
    s.disturbances = vec![Disturbance::EncoderOffset {
        at: -1.0,
        joint: Joint::Shoulder,
        counts: 3,
    }];
    assert_eq!(error_path(&s), "disturbances[0].at");
    s.disturbances = vec![Disturbance::EncoderOffset {
        at: 1.0,
        joint: Joint::Shoulder,
        counts: 0,
    }];
    assert_eq!(error_path(&s), "disturbances[0].counts");
}

#[test]
fn non_finite_initial_state_is_reported_with_its_index() {
    let mut s = base();
    s.initial.state[2] = f64::NAN;
    assert_eq!(error_path(&s), "initial.state[2]");
    let mut s = base();
    s.initial.state[0] = f64::INFINITY;
    assert_eq!(error_path(&s), "initial.state[0]");
}

#[test]
fn bad_duration_and_sample_time_are_reported() {
    for d in [0.0, -1.0, f64::NAN, 1e6] {
        let mut s = base();
        s.duration = d;
        assert_eq!(error_path(&s), "duration", "duration = {d}");
    }
    for ts in [0.0, -0.0005, 1.0, f64::NAN] {
        let mut s = base();
        s.ts = ts;
        assert_eq!(error_path(&s), "ts", "ts = {ts}");
    }
}

#[test]
fn physical_com_beyond_the_link_is_reported() {
    let mut s = base();
    s.plant.model = ModelSpec::Physical {
        link1: link(0.5, 0.2, 0.25),
        link2: link(0.3, 0.25, 0.12),
        g: 9.81,
    };
    assert_eq!(error_path(&s), "plant.model.physical.link1.com");
    s.plant.model = ModelSpec::Physical {
        link1: link(0.5, 0.2, 0.1),
        link2: link(0.3, 0.25, 0.12),
        g: 9.81,
    };
    assert_eq!(s.validate(), Ok(()));
    s.plant.model = ModelSpec::Physical {
        link1: link(0.5, 0.2, 0.1),
        link2: link(-0.3, 0.25, 0.12),
        g: 9.81,
    };
    assert_eq!(error_path(&s), "plant.model.physical.link2.mass");
}

#[test]
fn singular_theta_is_reported_at_the_model() {
    let mut s = base();
    s.plant.model = ModelSpec::Theta {
        theta: [0.25, 0.0625, 0.125, 0.18, 0.06, 0.003, 0.001],
        g: 9.81,
    };
    assert_eq!(error_path(&s), "plant.model.theta");
}

#[test]
fn bad_catch_weights_are_reported() {
    let mut s = base();
    s.controller.catch_weights.r = 0.0;
    assert_eq!(error_path(&s), "controller.catch_weights.r");
    let mut s = base();
    s.controller.catch_weights.q[3] = -1.0;
    assert_eq!(error_path(&s), "controller.catch_weights.q[3]");
}

#[test]
fn unknown_keys_are_rejected() {
    let top = format!("{MINIMAL}bogus: 1\n");
    let e = serde_yaml::from_str::<Scenario>(&top).expect_err("unknown top-level key");
    assert!(e.to_string().contains("bogus"), "{e}");

    let hw = format!("{MINIMAL}plant: {{ hardware: {{ torque_limt: 5.0 }} }}\n");
    let e = serde_yaml::from_str::<Scenario>(&hw).expect_err("unknown key in plant.hardware");
    assert!(e.to_string().contains("torque_limt"), "{e}");

    let init = "name: t\nduration: 1.0\ninitial: { state: [3.1, 0, 0, 0], speed: 2 }\n";
    assert!(serde_yaml::from_str::<Scenario>(init).is_err());

    // A correctly spelled hardware key is accepted.
    let ok = format!("{MINIMAL}plant: {{ hardware: {{ torque_limit: 5.0 }} }}\n");
    let s: Scenario = serde_yaml::from_str(&ok).unwrap();
    assert_eq!(s.plant.hardware.torque_limit, 5.0);
}

#[test]
fn invalid_logic_mode_is_rejected_with_the_valid_codes() {
    // (q = 3 is the re-swing of `controller.reswing` since R1.)
    let yaml = "name: t\nduration: 1.0\ninitial: { state: [3.1, 0, 0, 0], q: 5 }\n";
    let e = serde_yaml::from_str::<Scenario>(yaml).expect_err("q = 5 is not a mode");
    let msg = e.to_string();
    for code in ["-3", "-2", "0", "1", "2", "3", "4"] {
        assert!(msg.contains(code), "message does not list {code}: {msg}");
    }
    assert!(msg.contains("-3, -2, 0, 1, 2, 3, 4"), "{msg}");
    // Valid codes parse.
    let yaml = "name: t\nduration: 1.0\ninitial: { state: [3.1, 0, 0, 0], q: -2, p: 2 }\n";
    let s: Scenario = serde_yaml::from_str(yaml).unwrap();
    assert_eq!(s.initial.q, Mode::CatchRest);
    assert_eq!(s.initial.p, Path::FromRestUpright);
    // Bad path code.
    let yaml = "name: t\nduration: 1.0\ninitial: { state: [3.1, 0, 0, 0], p: 3 }\n";
    assert!(serde_yaml::from_str::<Scenario>(yaml).is_err());
}

#[test]
fn reswing_keys_are_validated_at_their_path() {
    let with = |r: &str| format!("{MINIMAL}controller: {{ reswing: {r} }}\n");
    let s: Scenario = serde_yaml::from_str(&with("{}")).unwrap();
    assert_eq!(s.validate(), Ok(()));
    let r = s.controller.reswing.expect("reswing on");
    assert_eq!((r.timeout, r.catch_threshold, r.latency_samples), (8.0, 0.2, 0));
    for (bad, path) in [
        ("{ timeout: 0.0 }", "controller.reswing.timeout"),
        ("{ timeout: .nan }", "controller.reswing.timeout"),
        ("{ catch_threshold: -0.1 }", "controller.reswing.catch_threshold"),
        ("{ latency_samples: 1001 }", "controller.reswing.latency_samples"),
        ("{ nmpc: { horizon: 1 } }", "controller.reswing.nmpc.horizon"),
    ] {
        let s: Scenario = serde_yaml::from_str(&with(bad)).unwrap();
        assert_eq!(s.validate().unwrap_err().path, path, "{bad}");
    }
    assert!(serde_yaml::from_str::<Scenario>(&with("{ timout: 1.0 }")).is_err());
    // Absent: off.
    assert_eq!(serde_yaml::from_str::<Scenario>(MINIMAL).unwrap().controller.reswing, None);
}
