//! `controller.tracking_energy_gain`: the energy feedback of tracking throws
//! (core/src/laws/throw.rs), on the RealAIGym benchmark pendubot and its stored design.

use pendubot_core::config::Scenario;
use pendubot_core::design::Design;
use pendubot_core::sim::{run, StopRule};

const PLANT: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../launch-configs/plants/realaigym-pendubot.yaml"
);
const DESIGN: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../launch-configs/designs/realaigym-pendubot.design.yaml"
);

/// The bench's run (swing-up from rest, 10 s, measured velocities) with the elbow link's
/// inertia `i2` × nominal on the plant only and the energy gain `k`.
fn swing_up(i2: f64, k: f64) -> [f64; 4] {
    let pf: serde_yaml::Value = serde_yaml::from_str(&std::fs::read_to_string(PLANT).unwrap()).unwrap();
    let mut plant = pf["plant"].clone();
    let mut controller = pf["controller"].clone();
    plant["mismatch"] = serde_yaml::from_str(&format!("{{ i2: {i2} }}")).unwrap();
    plant["sensing"] = serde_yaml::from_str("{ measured_velocity: true }").unwrap();
    controller["design"] = serde_yaml::Value::Null;
    controller["tracking_energy_gain"] = serde_yaml::Value::from(k);
    // The throw alone is compared: the re-swing after a missed throw plans with the nominal
    // model here (its identified model, `adapt_model`, catches I2 × 1.2 either way).
    if let Some(r) = controller["reswing"].as_mapping_mut() {
        r.remove("adapt_model");
    }
    let mut s: serde_yaml::Value = serde_yaml::from_str(
        "{ name: t, duration: 10.0, ts: 0.002, initial: { state: [3.141592653589793, 0.0, 0.0, 0.0], q: 0, p: 1 } }",
    )
    .unwrap();
    s["plant"] = plant;
    s["controller"] = controller;
    let s: Scenario = serde_yaml::from_value(s).unwrap();
    s.validate().unwrap();
    let d: Design = serde_yaml::from_str(&std::fs::read_to_string(DESIGN).unwrap()).unwrap();
    run(&s, d.assemble(&s).unwrap(), StopRule::FullDuration, |_| {}).final_state
}

/// The benchmark's success box around the upright.
fn upright(x: &[f64; 4]) -> bool {
    let wrap = |a: f64| (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
    wrap(x[0]).abs() < 0.35 && wrap(x[2]).abs() < 0.35 && x[1].abs() < 1.0 && x[3].abs() < 1.0
}

#[test]
fn energy_feedback_catches_a_heavier_elbow_link_the_clock_tracking_misses() {
    // Nominal plant: caught either way.
    assert!(upright(&swing_up(1.0, 0.0)));
    assert!(upright(&swing_up(1.0, 3.0)));
    // I2 × 1.2: the time-varying LQR alone misses every throw in the 10 s; with the energy
    // fed back the first throw lands (`pendubot bench robustness --levels`, docs/reliability.md).
    let without = swing_up(1.2, 0.0);
    let with = swing_up(1.2, 3.0);
    assert!(!upright(&without), "{without:?}");
    assert!(upright(&with), "{with:?}");
}

#[test]
fn the_gain_is_checked() {
    for bad in ["-0.1", "100.5", ".nan", ".inf"] {
        let text = format!(
            "name: t\nduration: 1.0\nts: 0.002\ninitial: {{ state: [3.0, 0.0, 0.0, 0.0] }}\ncontroller: {{ tracking_energy_gain: {bad} }}\n"
        );
        let s: Scenario = serde_yaml::from_str(&text).unwrap();
        let e = s.validate().unwrap_err().to_string();
        assert!(e.contains("controller.tracking_energy_gain"), "{bad}: {e}");
    }
    let s: Scenario = serde_yaml::from_str("name: t\nduration: 1.0\nts: 0.002\ninitial: { state: [3.0, 0.0, 0.0, 0.0] }\n").unwrap();
    assert_eq!(s.controller.tracking_energy_gain, 0.0);
}
