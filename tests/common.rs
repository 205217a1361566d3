//! Helpers shared by the system tests: run the real `pendubot` binary from the repository root.

#![allow(dead_code)]

use std::path::PathBuf;
use std::process::{Command, Output};

pub fn repo_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// Runs `pendubot ARGS` in the repository root.
pub fn pendubot(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_pendubot"))
        .args(args)
        .current_dir(repo_root())
        .output()
        .expect("the pendubot binary runs")
}

/// Runs and parses stdout as JSON, failing the test with stderr when the command failed to run.
pub fn pendubot_json(args: &[&str]) -> (serde_json::Value, Output) {
    let out = pendubot(args);
    let text = String::from_utf8_lossy(&out.stdout).to_string();
    let v = serde_json::from_str(&text).unwrap_or_else(|e| {
        panic!(
            "pendubot {args:?} did not print JSON ({e}); status {:?}\nstdout:\n{text}\nstderr:\n{}",
            out.status,
            String::from_utf8_lossy(&out.stderr)
        )
    });
    (v, out)
}

/// `(from, to, rule)` of every jump that changed q (rule-11 path updates left out).
pub fn mode_jumps(summary: &serde_json::Value) -> Vec<(i64, i64, i64, f64)> {
    summary["jumps"]
        .as_array()
        .expect("jumps array")
        .iter()
        .filter(|j| j["rule"].as_i64() != Some(11))
        .map(|j| {
            (
                j["from"].as_i64().unwrap(),
                j["to"].as_i64().unwrap(),
                j["rule"].as_i64().unwrap(),
                j["t"].as_f64().unwrap(),
            )
        })
        .collect()
}

/// `(t, from, to, rule)` of the supervisor's q-jumps as printed in a launch log.
pub fn logged_jumps(log: &str) -> Vec<(String, i64, i64, i64)> {
    log.lines()
        .filter_map(|l| l.split_once("supervisor: t=").map(|(_, r)| r))
        .filter(|r| r.contains(" q: "))
        .map(|r| {
            let t = r.split_whitespace().next().unwrap().to_string();
            let q = r.split_once(" q: ").unwrap().1;
            let mut it = q.split_whitespace();
            let from = it.next().unwrap().parse().unwrap();
            it.next();
            let to = it.next().unwrap().parse().unwrap();
            let rule = r
                .split_once("(rule ")
                .unwrap()
                .1
                .split(':')
                .next()
                .unwrap()
                .parse()
                .unwrap();
            (t, from, to, rule)
        })
        .collect()
}

/// The offline run's q-jumps in the same form (time printed as the supervisor prints it).
pub fn offline_jumps(v: &serde_json::Value) -> Vec<(String, i64, i64, i64)> {
    mode_jumps(v)
        .into_iter()
        .map(|(f, t, r, time)| (format!("{time:.4}"), f, t, r))
        .collect()
}

/// An empty scratch directory `pendubot-<tag>-<pid>` in the temp dir (left over contents removed).
pub fn scratch_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("pendubot-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A seed-004 scenario's text at another torque limit, its design path made absolute (the
/// copy is written elsewhere).
pub fn with_torque_limit(scenario: &str, limit: f64) -> String {
    let design = repo_root()
        .join("launch-configs/designs/p1.design.yaml")
        .canonicalize()
        .unwrap();
    let text = scenario
        .replace("torque_limit: 10.0", &format!("torque_limit: {limit}"))
        .replace(
            "design: ../designs/p1.design.yaml",
            &format!("design: {}", design.display()),
        );
    assert!(text.contains(&format!("torque_limit: {limit}")));
    text
}

/// The Python interpreter with Cyclone DDS's bindings (`pip install cyclonedds`, tools/test),
/// if any: the independent DDS peer of the ROS 2 service tests.
pub fn cyclone_python() -> Option<String> {
    let candidates = [
        std::env::var("PENDUBOT_PYTHON").ok(),
        Some(repo_root().join("target/test-venv/bin/python").to_string_lossy().to_string()),
        Some("python3".to_string()),
    ];
    candidates.into_iter().flatten().find(|py| {
        Command::new(py)
            .args(["-c", "import cyclonedds"])
            .output()
            .is_ok_and(|o| o.status.success())
    })
}

/// `CYCLONEDDS_URI` for a Cyclone DDS peer on loopback: no multicast there, unicast discovery
/// to 127.0.0.1.
pub const CYCLONE_LOOPBACK_URI: &str = "<CycloneDDS><Domain><General><Interfaces><NetworkInterface name=\"lo\"/></Interfaces><AllowMulticast>false</AllowMulticast></General><Discovery><ParticipantIndex>auto</ParticipantIndex><MaxAutoParticipantIndex>30</MaxAutoParticipantIndex><Peers><Peer address=\"127.0.0.1\"/></Peers></Discovery></Domain></CycloneDDS>";
