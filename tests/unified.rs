//! Unified mode (seed 004, issue 8): the NMPC alone swings up, balances and moves between
//! equilibria following the scenario's `setpoints`; `pendubot sim --json` reports each one.
//! Both seed-004 scenarios must reach and hold every setpoint at 6 and at 10 N·m.

mod common;
use common::*;

fn run_with_limit(name: &str, limit: f64) -> serde_json::Value {
    let src = repo_root().join(format!("launch-configs/scenarios/{name}.yaml"));
    let text = std::fs::read_to_string(&src).unwrap();
    let text = with_torque_limit(&text, limit);
    let dir = std::env::temp_dir().join(format!(
        "pendubot-unified-{name}-{limit}-{}",
        std::process::id()
    ));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("scenario.yaml");
    std::fs::write(&path, text).unwrap();
    let p = path.to_string_lossy().to_string();
    let (v, out) = pendubot_json(&["sim", &p, "--json", "--no-output"]);
    assert!(out.status.success(), "{name} at {limit} N·m: {v}");
    v
}

fn check(name: &str, expected: &[&str]) {
    for limit in [6.0, 10.0] {
        let v = run_with_limit(name, limit);
        let sps = v["setpoints"].as_array().expect("setpoints in the summary");
        let targets: Vec<&str> = sps.iter().map(|s| s["target"].as_str().unwrap()).collect();
        assert_eq!(targets, expected, "{name}");
        let mut prev = f64::NEG_INFINITY;
        for (i, s) in sps.iter().enumerate() {
            let at = s["commanded_at_s"].as_f64().unwrap();
            assert!((at - 5.0 * i as f64).abs() < 1e-9, "{name}: {s}");
            assert_eq!(s["held"], true, "{name} at {limit} N·m: {s}");
            let r = s["reached_at_s"].as_f64().unwrap();
            assert!(r >= at && r < at + 5.0 && r > prev, "{name}: {s}");
            prev = r;
            eprintln!(
                "{name} {limit} N·m: {} commanded {at} s reached {r:.3} s",
                targets[i]
            );
        }
        assert_eq!(v["caught"], true);
        let umax = v["max_abs_torque"].as_f64().unwrap();
        assert!(umax <= limit + 1e-12, "{name}: |u| max {umax}");
    }
}

#[test]
fn seed004_unforced_reaches_and_holds_every_setpoint_at_6_and_10_nm() {
    check("seed004-unforced", &["down_up", "up_up", "down_down"]);
}

#[test]
fn seed004_forced_reaches_and_holds_every_setpoint_at_6_and_10_nm() {
    check(
        "seed004-forced",
        &[
            "forced_down_plus",
            "forced_up_plus",
            "forced_up_minus",
            "forced_down_minus",
            "down_down",
        ],
    );
}

#[test]
fn malformed_setpoints_are_rejected_with_the_key_path() {
    let src = repo_root().join("launch-configs/scenarios/seed004-unforced.yaml");
    let text = std::fs::read_to_string(&src).unwrap();
    let design = repo_root()
        .join("launch-configs/designs/p1.design.yaml")
        .canonicalize()
        .unwrap();
    let text = text.replace(
        "design: ../designs/p1.design.yaml",
        &format!("design: {}", design.display()),
    );
    for (from, to, key) in [
        (
            "target: up_up",
            "target: up_sideways",
            "setpoints[1].target",
        ),
        ("{ at: 5.0,", "{ at: -1.0,", "setpoints[1].at"),
        (
            "target: up_up",
            "target: {phi1: 0.5, phi2: 0.0}",
            "setpoints[1].target",
        ),
    ] {
        let bad = text.replace(from, to);
        assert_ne!(bad, text);
        let dir = std::env::temp_dir().join(format!("pendubot-unified-bad-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("bad.yaml");
        std::fs::write(&path, bad).unwrap();
        let out = pendubot(&["sim", &path.to_string_lossy(), "--json", "--no-output"]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success());
        assert!(err.contains(key), "{to}: {err}");
    }
}

#[test]
fn setpoint_command_checks_its_target_before_publishing() {
    for args in [
        vec!["setpoint", "up_sideways"],
        vec!["setpoint", "--phi1", "0.5", "--phi2", "0.0"],
        vec!["setpoint"],
    ] {
        let out = pendubot(&args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(
            err.contains("setpoint") || err.contains("NAME"),
            "{args:?}: {err}"
        );
    }
    let out = pendubot(&["setpoint", "up_sideways"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("forced_up_plus"), "names listed: {err}");
}
