//! The ROS 2 graph over DDS, each node its own process, always inside a private loopback-only
//! network namespace (tools/netns-run) and in localhost-only mode:
//! lockstep runs equal the offline simulator bit for bit (and each other), real-time runs swing
//! up and hold, a killed controller makes the driver fall back to the safe torque after exactly
//! the watchdog's two periods, and the launcher cleans up.

mod common;
use common::*;
use std::path::PathBuf;
use std::sync::Mutex;

/// Graph tests run one at a time: five processes each, and the real-time ones measure timing on
/// a 2-core machine.
static ONE_GRAPH_AT_A_TIME: Mutex<()> = Mutex::new(());

fn serial() -> std::sync::MutexGuard<'static, ()> {
    ONE_GRAPH_AT_A_TIME
        .lock()
        .unwrap_or_else(|e| e.into_inner())
}
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

fn scratch_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("pendubot-graph-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Writes a launch config (scenario and design paths made absolute).
fn launch_config(tag: &str, body: &str) -> PathBuf {
    let root = repo_root().canonicalize().unwrap();
    let text = body.replace("ROOT", &root.to_string_lossy());
    let p = scratch_dir(tag).join("launch.yaml");
    std::fs::write(&p, text).unwrap();
    p
}

fn netns_launch(config: &PathBuf) -> Command {
    let mut c = Command::new(repo_root().join("tools/netns-run"));
    c.arg(env!("CARGO_BIN_EXE_pendubot"))
        .arg("launch")
        .arg(config)
        .current_dir(repo_root());
    c
}

fn run_launch(config: &PathBuf) -> (String, Output) {
    let out = netns_launch(config).output().expect("launch runs");
    let text =
        String::from_utf8_lossy(&out.stdout).to_string() + &String::from_utf8_lossy(&out.stderr);
    (text, out)
}

fn logged_final_state(log: &str) -> Vec<f64> {
    let line = log
        .lines()
        .find(|l| l.contains("plant: final true state"))
        .unwrap_or_else(|| panic!("no final state in:\n{log}"));
    let inner = line
        .split_once("final true state [")
        .unwrap()
        .1
        .split_once(']')
        .unwrap()
        .0;
    inner.split(", ").map(|v| v.parse().unwrap()).collect()
}

fn offline(scenario: &str, extra: &[&str]) -> serde_json::Value {
    let path = format!("launch-configs/scenarios/{scenario}.yaml");
    let mut args = vec!["sim", path.as_str(), "--json", "--no-output"];
    args.extend_from_slice(extra);
    pendubot_json(&args).0
}

fn lockstep_equals_offline(scenario: &str) {
    lockstep_with_nodes_equals_offline(scenario, "");
}

/// As [`lockstep_equals_offline`] with extra launch-config text (e.g. a `nodes:` map).
fn lockstep_with_nodes_equals_offline(scenario: &str, nodes: &str) {
    let cfg = launch_config(
        &format!("ls-{scenario}"),
        &format!("name: t\nnamespace: /pendubot\nlocalhost_only: true\nclock: lockstep\nscenario: ROOT/launch-configs/scenarios/{scenario}.yaml\n{nodes}"),
    );
    let (log_a, out_a) = run_launch(&cfg);
    assert!(out_a.status.success(), "launch failed:\n{log_a}");
    let (log_b, out_b) = run_launch(&cfg);
    assert!(out_b.status.success(), "second launch failed:\n{log_b}");
    let off = offline(scenario, &[]);
    let (ja, jb) = (logged_jumps(&log_a), logged_jumps(&log_b));
    assert!(!ja.is_empty(), "no jumps logged:\n{log_a}");
    assert_eq!(
        ja,
        offline_jumps(&off),
        "lockstep jumps differ from the offline run"
    );
    assert_eq!(ja, jb, "two lockstep runs differ");
    let (fa, fb) = (logged_final_state(&log_a), logged_final_state(&log_b));
    let foff: Vec<f64> = off["final_state"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    assert_eq!(
        fa, foff,
        "final state differs from the offline run (bit for bit)"
    );
    assert_eq!(fa, fb);
    assert_eq!(off["caught"], true);
    assert!(
        log_a.contains("timeouts 0"),
        "a lockstep sample timed out:\n{log_a}"
    );
}

#[test]
fn lockstep_experiment_1_equals_offline_and_itself() {
    let _g = serial();
    lockstep_equals_offline("seed002-exp1");
}

#[test]
fn lockstep_experiment_2_equals_offline_and_itself() {
    let _g = serial();
    lockstep_equals_offline("seed002-exp2");
}

/// Issue 13's goal in the graph: the P-1 caught at the upright within 1.2 s from rest, the
/// lockstep run equal to the offline one bit for bit.
#[test]
fn lockstep_swing_up_from_rest_is_caught_within_1_2_s_as_offline() {
    let _g = serial();
    lockstep_equals_offline("swing-up-from-rest");
    let off = offline("swing-up-from-rest", &[]);
    let t = off["catch_time_s"].as_f64().unwrap();
    assert!(t <= 1.2, "caught at {t} s");
}

/// The NMPC catch (issue 8) on its own controller node: lockstep == offline, bit for bit.
#[test]
fn lockstep_with_the_mpc_controller_node_equals_offline_and_itself() {
    let _g = serial();
    let launch =
        std::fs::read_to_string(repo_root().join("launch-configs/nmpc-catch.yaml")).unwrap();
    let nodes = &launch[launch.find("nodes:").expect("nodes in nmpc-catch.yaml")..];
    assert!(nodes.contains("laws: [nmpc]"));
    lockstep_with_nodes_equals_offline("nmpc-catch", nodes);
}

/// Unified mode (seed 004) on the mpc_controller node, setpoints by sample time: lockstep ==
/// offline, bit for bit, and the offline run reaches and holds every setpoint.
#[test]
fn lockstep_unified_mode_equals_offline() {
    let _g = serial();
    let launch =
        std::fs::read_to_string(repo_root().join("launch-configs/seed004-unforced.yaml")).unwrap();
    let nodes = &launch[launch
        .find("nodes:")
        .expect("nodes in seed004-unforced.yaml")..];
    let cfg = launch_config(
        "ls-seed004-unforced",
        &format!("name: t\nnamespace: /pendubot\nlocalhost_only: true\nclock: lockstep\nscenario: ROOT/launch-configs/scenarios/seed004-unforced.yaml\n{nodes}"),
    );
    let (log, out) = run_launch(&cfg);
    assert!(out.status.success(), "launch failed:\n{log}");
    let off = offline("seed004-unforced", &[]);
    let foff: Vec<f64> = off["final_state"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    assert_eq!(
        logged_final_state(&log),
        foff,
        "final state differs from the offline run (bit for bit)"
    );
    assert_eq!(off["caught"], true, "{}", off["setpoints"]);
    assert!(
        log.contains("timeouts 0"),
        "a lockstep sample timed out:\n{log}"
    );
}

#[test]
fn a_scenario_with_the_nmpc_catch_needs_a_node_for_law_nmpc() {
    let cfg = launch_config(
        "no-mpc-node",
        "name: t\nnamespace: /pendubot\nlocalhost_only: true\nclock: lockstep\nscenario: ROOT/launch-configs/scenarios/nmpc-catch.yaml\n",
    );
    let (log, out) = run_launch(&cfg);
    assert!(!out.status.success());
    assert!(log.contains("must compute law nmpc"), "{log}");
}

fn realtime_1khz_reaches_upright(scenario: &str) {
    let cfg = launch_config(
        &format!("rt-{scenario}"),
        &format!("name: t\nnamespace: /pendubot\nlocalhost_only: true\nclock: realtime\nrate_hz: 1000\nts: 0.001\ndesign: ROOT/launch-configs/designs/p1-seed002-1khz.design.yaml\nscenario: ROOT/launch-configs/scenarios/{scenario}.yaml\n"),
    );
    let (log, out) = run_launch(&cfg);
    assert!(out.status.success(), "launch failed:\n{log}");
    let jumps = logged_jumps(&log);
    let last = jumps.last().unwrap_or_else(|| panic!("no jumps:\n{log}"));
    assert_eq!(
        (last.1, last.2, last.3),
        (2, -3, 4),
        "does not end caught at the upright:\n{log}"
    );
    // Held: the true state at the end is upright (angles modulo 2π) and slow.
    let x = logged_final_state(&log);
    let wrap = |a: f64| {
        (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
    };
    assert!(
        wrap(x[0]).abs() < 0.1 && wrap(x[0] + x[2]).abs() < 0.1 && x[1].abs() < 1.0,
        "{x:?}\n{log}"
    );
    assert!(log.contains("loop latency"), "no latency report:\n{log}");
}

#[test]
fn realtime_1khz_experiment_1_swings_up_and_holds() {
    let _g = serial();
    realtime_1khz_reaches_upright("seed002-exp1");
}

#[test]
fn realtime_1khz_experiment_2_swings_up_and_holds() {
    let _g = serial();
    realtime_1khz_reaches_upright("seed002-exp2");
}

fn pkill(pattern: &str, signal: &str) {
    let _ = Command::new("pkill")
        .args([signal, "-f", "--", pattern])
        .status();
}

fn still_running(pattern: &str) -> bool {
    let out = Command::new("pgrep")
        .args(["-f", "--", pattern])
        .output()
        .expect("pgrep runs");
    // pgrep: 0 = found, 1 = none; anything else is a usage error that must not pass as "none".
    match out.status.code() {
        Some(0) => true,
        Some(1) => false,
        other => panic!(
            "pgrep failed ({other:?}): {}",
            String::from_utf8_lossy(&out.stderr)
        ),
    }
}

#[test]
fn killed_controller_gets_the_safe_torque_after_two_periods_and_is_restarted() {
    let _g = serial();
    let cfg = launch_config(
        "kill",
        "name: t\nnamespace: /pendubot\nlocalhost_only: true\nclock: realtime\nduration: 9.0\nscenario: ROOT/launch-configs/scenarios/swing-up-from-rest.yaml\nnodes:\n  plant: { kind: plant }\n  observer: { kind: observer }\n  supervisor: { kind: supervisor }\n  catch_controller: { kind: controller, laws: [kappa_u, kappa_r], restart: on_failure }\n  swing_controller: { kind: controller, laws: [kappa_e, alpha_ur_r, alpha_ru_r, alpha_r_u, kappa_0] }\n",
    );
    let child = netns_launch(&cfg)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // The arm is caught at the upright after ~3 s (plus discovery); kill κ_u's node while it holds.
    std::thread::sleep(Duration::from_secs(6));
    let pattern = format!("node catch_controller --config {}", cfg.display());
    assert!(
        still_running(&pattern),
        "the catch controller is not running"
    );
    pkill(&pattern, "-KILL");
    let out = child.wait_with_output().unwrap();
    let log =
        String::from_utf8_lossy(&out.stdout).to_string() + &String::from_utf8_lossy(&out.stderr);
    // The watchdog report caused by the kill: the last one before the launcher noticed the
    // failure (a loaded machine may trip the watchdog briefly earlier, which is fine).
    let lines: Vec<&str> = log.lines().collect();
    let failed_at = lines
        .iter()
        .position(|l| l.contains("launch: node catch_controller failed"))
        .unwrap_or_else(|| panic!("the launcher did not see the kill:\n{log}"));
    let line = lines[..failed_at]
        .iter()
        .rev()
        .find(|l| l.contains("watchdog: at tick") && !l.contains("answers sample none"))
        .unwrap_or_else(|| panic!("no watchdog report before the failure:\n{log}"));
    let tick: u64 = line
        .split_once("at tick ")
        .unwrap()
        .1
        .split_whitespace()
        .next()
        .unwrap()
        .parse()
        .unwrap();
    let answered: u64 = line
        .split_once("answers sample ")
        .unwrap()
        .1
        .split(':')
        .next()
        .unwrap()
        .parse()
        .unwrap();
    // The last command (sample s) covers its own period and is held for two more; the interval
    // integrated at tick s + 4 is the first with the safe torque.
    assert_eq!(tick - answered, 4, "{line}");
    assert!(log.contains("restart 1/3"), "no restart:\n{log}");
    assert!(
        log.contains("commands resumed"),
        "commands did not resume after the restart:\n{log}"
    );
    assert!(
        out.status.success(),
        "the launch should complete after the restart:\n{log}"
    );
}

#[test]
fn failing_node_fails_the_launch_and_sigterm_leaves_no_orphans() {
    let _g = serial();
    // A node that dies (no restart policy) fails the launch with a non-zero exit.
    let cfg = launch_config("fail", "name: t\nnamespace: /pendubot\nlocalhost_only: true\nclock: lockstep\nduration: 60.0\nscenario: ROOT/launch-configs/scenarios/swing-up-from-rest.yaml\n");
    let child = netns_launch(&cfg)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_secs(2));
    let pattern = format!("--config {}", cfg.display());
    pkill(&format!("node observer {pattern}"), "-KILL");
    let out = child.wait_with_output().unwrap();
    let log = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(
        !out.status.success(),
        "launch succeeded although a node died:\n{log}"
    );
    assert!(
        log.contains("node observer exited (killed by signal 9): FAILED"),
        "{log}"
    );
    assert!(
        !still_running(&pattern),
        "orphaned nodes after a failed launch"
    );

    // SIGTERM to the launcher stops every node, like SIGINT.
    let cfg2 = launch_config("term", "name: t\nnamespace: /pendubot\nlocalhost_only: true\nclock: lockstep\nduration: 60.0\nscenario: ROOT/launch-configs/scenarios/swing-up-from-rest.yaml\n");
    let mut child = netns_launch(&cfg2)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_secs(2));
    let pattern2 = format!("--config {}", cfg2.display());
    assert!(still_running(&format!("node plant {pattern2}")));
    pkill(&format!("pendubot launch {}", cfg2.display()), "-TERM");
    let t0 = Instant::now();
    let status = child.wait().unwrap();
    assert!(t0.elapsed() < Duration::from_secs(10));
    assert!(!status.success(), "an interrupted launch reports it");
    std::thread::sleep(Duration::from_millis(200));
    assert!(!still_running(&pattern2), "orphaned nodes after SIGTERM");
}
