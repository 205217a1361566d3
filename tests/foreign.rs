//! Foreign and malformed data on our topics (issues 10 and 11): an independent DDS
//! implementation (Cyclone DDS from Python, `tests/foreign_writer.py`, no credentials) joins the
//! domain while the graph runs and publishes under our topic names — NaN, ±∞, ±1e6 N·m, stale
//! samples and a forged `source` with our type name; truncated and garbage CDR under our type
//! name; a std_msgs/String under our topic name. The plant accepts torque commands only from
//! the DDS writers of the launch's controller nodes (matched by `ros_discovery_info`): every
//! foreign command is counted and dropped before the safety layer, and the lockstep run equals
//! the offline run bit for bit.
//!
//! Needs `cyclonedds` in $PENDUBOT_PYTHON (tools/test installs it); otherwise SKIPPED. Run inside
//! a network namespace: `tools/netns-run cargo test --release -p pendubot --test foreign`; the
//! 1 kHz distributed run (DDS on the loop, timing depends on the load) is a campaign:
//! `tools/netns-run cargo test --release -p pendubot --test foreign -- --ignored`.

mod common;

use common::*;
use std::path::Path;
use std::process::Command;

/// A Python with cyclonedds, or None (SKIPPED; CI must have it).
fn python(what: &str) -> Option<String> {
    let py = std::env::var("PENDUBOT_PYTHON").ok();
    let ok = py.as_ref().is_some_and(|p| {
        Command::new(p)
            .args(["-c", "import cyclonedds.domain"])
            .status()
            .is_ok_and(|s| s.success())
    });
    if ok {
        return py;
    }
    assert!(
        std::env::var_os("CI").is_none(),
        "CI must provide cyclonedds in PENDUBOT_PYTHON (tools/test installs it)"
    );
    println!("SKIPPED {what}: PENDUBOT_PYTHON with cyclonedds is not set up (run tools/test)");
    None
}

struct Run {
    log: String,
    report: serde_json::Value,
    /// The peers' JSON lines by mode.
    peers: Vec<(String, serde_json::Value)>,
}

/// Launches `body` (ROOT → repository root; a report file is added) and, `delay` s later, the
/// foreign peers `modes` for `seconds`, all in one private network namespace.
fn run_with_peers(tag: &str, body: &str, py: &str, modes: &[&str], delay: f64, seconds: f64) -> Run {
    let dir = scratch_dir(&format!("foreign-{tag}"));
    let root = repo_root().canonicalize().unwrap();
    let report = dir.join("report.json");
    let cfg = dir.join("launch.yaml");
    std::fs::write(
        &cfg,
        body.replace("ROOT", &root.to_string_lossy())
            + &format!("plant: {{ report_file: {} }}\n", report.display()),
    )
    .unwrap();
    let log = dir.join("launch.log");
    let peer = |m: &str| dir.join(format!("peer-{m}.json"));
    let mut script = format!(
        "{} launch {} > {} 2>&1 &\nL=$!\nsleep {delay}\n",
        env!("CARGO_BIN_EXE_pendubot"),
        cfg.display(),
        log.display()
    );
    for m in modes {
        script += &format!(
            "{py} {} {m} {seconds} > {} 2>&1 &\n",
            root.join("tests/foreign_writer.py").display(),
            peer(m).display()
        );
    }
    script += "wait $L\nrc=$?\nwait\nexit $rc\n";
    let out = Command::new(repo_root().join("tools/netns-run"))
        .args(["bash", "-c", &script])
        .current_dir(repo_root())
        .output()
        .expect("netns-run runs");
    let log = std::fs::read_to_string(&log).unwrap_or_default();
    assert!(out.status.success(), "launch failed:\n{log}");
    let read_json = |p: &Path| -> serde_json::Value {
        let text = std::fs::read_to_string(p).unwrap_or_default();
        text.lines()
            .rev()
            .find_map(|l| serde_json::from_str(l).ok())
            .unwrap_or_else(|| panic!("no JSON from {}:\n{text}", p.display()))
    };
    Run {
        report: read_json(&report),
        peers: modes
            .iter()
            .map(|m| (m.to_string(), read_json(&peer(m))))
            .collect(),
        log,
    }
}

fn peer<'a>(r: &'a Run, mode: &str) -> &'a serde_json::Value {
    &r.peers.iter().find(|(m, _)| m == mode).unwrap().1
}

fn logged_final_state(log: &str) -> Vec<f64> {
    let line = log
        .lines()
        .find(|l| l.contains("plant: final true state"))
        .unwrap_or_else(|| panic!("no final state in:\n{log}"));
    let inner = line.split_once("final true state [").unwrap().1.split_once(']').unwrap().0;
    inner.split(", ").map(|v| v.parse().unwrap()).collect()
}

fn n(v: &serde_json::Value) -> u64 {
    v.as_u64().unwrap_or_else(|| panic!("not a count: {v}"))
}

/// The lockstep default graph with all three peers at once: the attack's commands are all
/// dropped (counted per foreign writer), the malformed samples counted as unreadable, the
/// wrong type never matched; no NaN, ∞ or 1e6 reached the safety layer; jumps and final state
/// equal the offline run.
#[test]
fn lockstep_graph_ignores_foreign_nan_huge_stale_forged_malformed_and_wrong_type_data() {
    let Some(py) = python("the foreign-writer check") else {
        return;
    };
    let r = run_with_peers(
        "lockstep",
        "name: t\nnamespace: /pendubot\nlocalhost_only: true\nclock: lockstep\nscenario: ROOT/launch-configs/scenarios/swing-up-from-rest.yaml\n",
        &py,
        &["attack", "malformed", "wrongtype"],
        1.5,
        7.0,
    );
    let (attack, malformed, wrong) = (peer(&r, "attack"), peer(&r, "malformed"), peer(&r, "wrongtype"));
    // The peers really were on the bus: they saw our data and matched our reader.
    assert!(n(&attack["sent"]) > 1000, "{attack}");
    assert!(n(&attack["status_seen"]) > 1000, "unsecured: the peer reads our topics {attack}");
    assert_eq!(n(&attack["matched_readers"]), 1, "the plant's reader matched {attack}");
    assert_eq!(n(&wrong["matched_readers"]), 0, "a String never matches our type {wrong}");
    let rep = &r.report;
    assert_eq!(n(&rep["foreign_writers"]), 1, "{rep}\n{}", r.log);
    // Samples written before discovery matched the writer are lost on the wire (best effort),
    // not dropped by the plant; the rest all are.
    let dropped = n(&rep["foreign_commands_dropped"]);
    assert!(
        dropped <= n(&attack["sent"]) && 2 * dropped >= n(&attack["sent"]) && dropped > 1000,
        "dropped {dropped} of {attack}"
    );
    assert!(n(&rep["unreadable_samples"]) > 1000, "{rep} {malformed}");
    assert!(n(&malformed["sent"]) > 1000, "{malformed}");
    // Nothing foreign reached the safety layer.
    assert_eq!(n(&rep["non_finite_rejected"]), 0, "{rep}");
    assert_eq!(n(&rep["saturated"]), 0, "{rep}");
    assert_eq!(n(&rep["safe_torque_samples"]), 0, "{rep}");
    assert_eq!(n(&rep["timeouts"]), 0, "{rep}");
    assert!(r.log.contains("foreign torque_command writer"), "{}", r.log);
    // The run is the offline run, bit for bit.
    let off = pendubot_json(&[
        "sim",
        "launch-configs/scenarios/swing-up-from-rest.yaml",
        "--json",
        "--no-output",
    ])
    .0;
    assert_eq!(logged_jumps(&r.log), offline_jumps(&off), "{}", r.log);
    let foff: Vec<f64> = off["final_state"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    assert_eq!(logged_final_state(&r.log), foff);
    assert_eq!(off["caught"], true);
}

/// The experiment at 1 kHz in the distributed layout (DDS on every hop): the attack
/// starts once the arm is caught and lasts 8 s; the arm stays caught, 0 foreign commands
/// applied.
#[test]
#[ignore]
fn realtime_1khz_distributed_graph_stays_caught_under_a_foreign_writer() {
    let Some(py) = python("the 1 kHz foreign-writer campaign") else {
        return;
    };
    let r = run_with_peers(
        "rt1k",
        "name: t\nnamespace: /pendubot\nlocalhost_only: true\nclock: realtime\nrate_hz: 1000\nts: 0.001\nlayout: distributed\ndesign: ROOT/launch-configs/designs/p1-1khz.design.yaml\nscenario: ROOT/launch-configs/scenarios/swing-up-from-rest.yaml\n",
        &py,
        &["attack"],
        5.0,
        8.0,
    );
    let rep = &r.report;
    assert_eq!(n(&rep["foreign_writers"]), 1, "{rep}\n{}", r.log);
    assert!(n(&rep["foreign_commands_dropped"]) > 1000, "{rep}");
    assert_eq!(n(&rep["non_finite_rejected"]), 0, "{rep}");
    assert_eq!(n(&rep["saturated"]), 0, "{rep}");
    let jumps = logged_jumps(&r.log);
    let last = jumps.last().unwrap_or_else(|| panic!("no jumps:\n{}", r.log));
    assert_eq!((last.1, last.2, last.3), (2, -3, 4), "not caught at the end:\n{}", r.log);
    let x = logged_final_state(&r.log);
    let wrap = |a: f64| (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
    assert!(
        wrap(x[0]).abs() < 0.1 && wrap(x[0] + x[2]).abs() < 0.1 && x[1].abs() < 1.0,
        "{x:?}\n{}",
        r.log
    );
    println!("1 kHz distributed under attack: {rep}");
}
