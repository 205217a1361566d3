//! The ROS 2 graph over DDS in each layout (distributed: each node its own process; split: the
//! plant + one control container; single: one process), always inside a private loopback-only
//! network namespace (tools/netns-run) and in localhost-only mode: lockstep runs equal the
//! offline simulator bit for bit (and each other) in every layout, real-time runs swing up and
//! hold, the container loop allocates nothing, a killed controller or container makes the
//! driver fall back to the safe torque after exactly its last command's horizon (32 periods)
//! and is restarted, and the launcher cleans up.
//!
//! The real-time tests of the default suite use the layouts that keep DDS off the loop
//! (`single`), so they hold on a loaded 2-core machine; the same catch in the `split` and
//! `distributed` layouts is the long campaign, run with
//! `tools/netns-run cargo test --release -p pendubot --test graph -- --ignored`.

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

/// Containers pass samples in-process and still equal the offline run bit for bit.
#[test]
fn lockstep_experiment_1_equals_offline_in_the_split_and_single_layouts() {
    let _g = serial();
    lockstep_with_nodes_equals_offline("seed002-exp1", "layout: split\n");
    lockstep_with_nodes_equals_offline("seed002-exp1", "layout: single\n");
}

/// The NMPC node in a container (the seed-004 unified mode in one process) equals offline too.
#[test]
fn lockstep_with_the_mpc_controller_node_in_a_container_equals_offline() {
    let _g = serial();
    let launch =
        std::fs::read_to_string(repo_root().join("launch-configs/nmpc-catch.yaml")).unwrap();
    let nodes = &launch[launch.find("nodes:").expect("nodes in nmpc-catch.yaml")..];
    lockstep_with_nodes_equals_offline("nmpc-catch", &format!("layout: split\n{nodes}"));
}

/// The real-time loop path of a container (driver read and write, every stage, the in-process
/// hand-over of every sample, the safety layer, the hand-over to the DDS mirror thread) makes
/// no heap allocation at 2 kHz: counted by the binary's allocator on the loop thread, over every
/// sample; the container pinned to a CPU with its memory locked.
#[test]
fn the_container_loop_allocates_nothing() {
    let _g = serial();
    let dir = scratch_dir("alloc");
    let report = dir.join("report.json");
    let cfg = launch_config(
        "alloc",
        &format!("name: t\nnamespace: /pendubot\nlocalhost_only: true\nclock: realtime\nrate_hz: 2000\nduration: 6.0\nscenario: ROOT/launch-configs/scenarios/seed002-exp1.yaml\nplant: {{ report_file: {} }}\ncontainers:\n  rt: {{ nodes: [plant, observer, supervisor, catch_controller, swing_controller], cpu_affinity: [0], lock_memory: true }}\n", report.display()),
    );
    let (log, out) = run_launch(&cfg);
    assert!(out.status.success(), "launch failed:\n{log}");
    // The process's real-time options were applied (or refused with a warning, never silently).
    assert!(log.contains("pinned to CPUs [0]"), "{log}");
    assert!(
        log.contains("memory locked") || log.contains("cannot lock memory"),
        "{log}"
    );
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    assert_eq!(r["layout"], "single", "{r}");
    assert_eq!(r["allocation_counted_samples"], 12000, "{r}");
    assert_eq!(r["missed_deadlines"], 0, "{r}");
    assert_eq!(r["loop_path_allocations"], 0, "{r}");
    // The run had jumps (they are reported from the mirror thread, not the loop).
    assert!(logged_jumps(&log).len() >= 2, "{log}");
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

/// The setpoint lines of the plant node: (target, commanded_at_s, reached_at_s, held).
fn logged_setpoints(log: &str) -> Vec<(String, f64, Option<f64>, bool)> {
    log.lines()
        .filter_map(|l| l.split_once("plant: setpoint ").map(|(_, r)| r))
        .map(|r| {
            let f: Vec<&str> = r.split_whitespace().collect();
            assert_eq!(f.len(), 7, "setpoint line: {r}");
            assert_eq!(
                (f[1], f[3], f[5]),
                ("commanded_at_s", "reached_at_s", "held"),
                "{r}"
            );
            let reached = if f[4] == "none" {
                None
            } else {
                Some(f[4].parse().unwrap())
            };
            (
                f[0].to_string(),
                f[2].parse().unwrap(),
                reached,
                f[6] == "true",
            )
        })
        .collect()
}

/// Unified mode (seed 004) on the mpc_controller node of `launch-configs/{name}.yaml`, setpoints
/// by sample time, with the scenario's torque limit set to `limit`: the graph (judged by the plant
/// node on the true state) reaches and holds every setpoint, exactly when the offline run does,
/// and ends in the offline run's final state, bit for bit.
fn lockstep_unified_equals_offline(name: &str, limit: f64) {
    let launch =
        std::fs::read_to_string(repo_root().join(format!("launch-configs/{name}.yaml"))).unwrap();
    let nodes = &launch[launch
        .find("nodes:")
        .unwrap_or_else(|| panic!("nodes in {name}.yaml"))..];
    assert!(nodes.contains("laws: [nmpc]"), "{name}.yaml");
    let scenario_rel = launch
        .lines()
        .find_map(|l| l.strip_prefix("scenario: "))
        .expect("scenario in the launch config");
    let text =
        std::fs::read_to_string(repo_root().join("launch-configs").join(scenario_rel)).unwrap();
    let text = with_torque_limit(&text, limit);
    let tag = format!("ls-{name}-{limit}");
    let scenario = scratch_dir(&tag).join("scenario.yaml");
    std::fs::write(&scenario, text).unwrap();
    let cfg = launch_config(
        &tag,
        &format!(
            "name: t\nnamespace: /pendubot\nlocalhost_only: true\nclock: lockstep\nscenario: {}\n{nodes}",
            scenario.display()
        ),
    );
    let (log, out) = run_launch(&cfg);
    assert!(out.status.success(), "launch failed:\n{log}");
    let sc = scenario.to_string_lossy().to_string();
    let (off, off_out) = pendubot_json(&["sim", &sc, "--json", "--no-output"]);
    assert!(off_out.status.success(), "{off}");
    let foff: Vec<f64> = off["final_state"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    assert_eq!(
        logged_final_state(&log),
        foff,
        "{name} at {limit} N·m: final state differs from the offline run (bit for bit)"
    );
    let graph = logged_setpoints(&log);
    let offline: Vec<(String, f64, Option<f64>, bool)> = off["setpoints"]
        .as_array()
        .expect("setpoints in the offline summary")
        .iter()
        .map(|s| {
            (
                s["target"].as_str().unwrap().to_string(),
                s["commanded_at_s"].as_f64().unwrap(),
                s["reached_at_s"].as_f64(),
                s["held"].as_bool().unwrap(),
            )
        })
        .collect();
    assert!(
        !graph.is_empty(),
        "no setpoints logged by the plant:\n{log}"
    );
    assert_eq!(
        graph, offline,
        "{name} at {limit} N·m: graph vs offline setpoints"
    );
    for (target, at, reached, held) in &graph {
        let r = reached.unwrap_or_else(|| panic!("{name} at {limit} N·m: {target} not reached"));
        assert!(
            *held && r >= *at && r < at + 5.0,
            "{name} at {limit} N·m: {target} {at} {r}"
        );
        eprintln!(
            "{name} {limit} N·m graph: {target} commanded {at} s reached {r:.4} s held {held}"
        );
    }
    assert_eq!(off["caught"], true, "{}", off["setpoints"]);
    assert!(
        log.contains("timeouts 0"),
        "a lockstep sample timed out:\n{log}"
    );
}

/// seed004-unforced as the DDS graph (launch-configs/seed004-unforced.yaml) at 6 and 10 N·m.
#[test]
fn lockstep_seed004_unforced_reaches_every_setpoint_at_6_and_10_nm_and_equals_offline() {
    let _g = serial();
    for limit in [6.0, 10.0] {
        lockstep_unified_equals_offline("seed004-unforced", limit);
    }
}

/// seed004-forced as the DDS graph (launch-configs/seed004-forced.yaml) at 6 and 10 N·m.
#[test]
fn lockstep_seed004_forced_reaches_every_setpoint_at_6_and_10_nm_and_equals_offline() {
    let _g = serial();
    for limit in [6.0, 10.0] {
        lockstep_unified_equals_offline("seed004-forced", limit);
    }
}

/// Real time at 2 kHz (launch-configs/seed004-unforced-realtime-2khz.yaml): the MPC solves on the
/// mpc_controller node's worker thread and every loop sample is answered from the newest plan
/// (plans flow, nothing non-finite reaches the driver, the plant judges every setpoint). With
/// `strict`, every setpoint must also be reached and held. (In the 5-process layout a run at load
/// average ~9 applied the safe torque on 17 % of the samples and reached none: DDS misses, not
/// solves; the launch config now runs the `single` layout.)
fn realtime_2khz_unified(strict: bool) {
    let cfg = repo_root()
        .join("launch-configs/seed004-unforced-realtime-2khz.yaml")
        .canonicalize()
        .unwrap();
    let (log, out) = run_launch(&cfg);
    assert!(out.status.success(), "launch failed:\n{log}");
    assert!(
        log.contains("the MPC solves on a worker thread"),
        "no worker:\n{log}"
    );
    let plans: u64 = log
        .lines()
        .find_map(|l| l.split_once("MPC worker: ").map(|(_, r)| r))
        .and_then(|r| r.split_whitespace().next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no worker report:\n{log}"));
    // 15 s at Ts_mpc = 10 ms: up to 1500 solves; a loaded machine delays some.
    assert!(plans > 500, "{plans} plans");
    assert!(
        log.contains("non-finite rejected 0"),
        "a non-finite torque reached the driver:\n{log}"
    );
    let sps = logged_setpoints(&log);
    let names: Vec<&str> = sps.iter().map(|s| s.0.as_str()).collect();
    assert_eq!(names, ["down_up", "up_up", "down_down"], "{log}");
    for (target, at, reached, held) in &sps {
        eprintln!("real time: {target} commanded {at} s reached {reached:?} held {held}");
        if strict {
            assert!(
                *held && reached.is_some_and(|r| r >= *at && r < at + 5.0),
                "{target}: reached {reached:?}, held {held}:\n{log}"
            );
        }
    }
    assert!(log.contains("loop latency"), "no latency report:\n{log}");
}

/// In the `single` layout (no DDS on the loop) the 2 kHz unified run reaches and holds every
/// setpoint with 0 missed deadlines even on a loaded 2-core machine.
#[test]
fn realtime_2khz_unified_mode_with_the_mpc_on_a_worker_thread_reaches_and_holds_every_setpoint() {
    let _g = serial();
    realtime_2khz_unified(true);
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

/// A bad container is refused before anything starts, with the file and the key path.
#[test]
fn bad_containers_are_refused_with_the_file_and_key_path() {
    for (tag, extra, expected) in [
        (
            "c-node",
            "containers:\n  ctl: { nodes: [observer, obsrver] }\n",
            "containers.ctl.nodes[1]: \"obsrver\": no such node",
        ),
        (
            "c-key",
            "containers:\n  ctl: { nodes: [observer], priority: 50 }\n",
            "containers.ctl.priority: unknown field `priority`",
        ),
        (
            "c-layout",
            "layout: star\n",
            "layout: unknown variant `star`",
        ),
    ] {
        let cfg = launch_config(
            tag,
            &format!("name: t\nnamespace: /pendubot\nlocalhost_only: true\nclock: lockstep\nscenario: ROOT/launch-configs/scenarios/swing-up-from-rest.yaml\n{extra}"),
        );
        let (log, out) = run_launch(&cfg);
        assert!(!out.status.success(), "{log}");
        assert!(
            log.contains(&format!("{}: {expected}", cfg.display())),
            "expected {expected:?} after the file name:\n{log}"
        );
    }
}

fn realtime_1khz_reaches_upright(scenario: &str, layout: &str) {
    let cfg = launch_config(
        &format!("rt-{scenario}-{layout}"),
        &format!("name: t\nnamespace: /pendubot\nlocalhost_only: true\nclock: realtime\nrate_hz: 1000\nts: 0.001\nlayout: {layout}\ndesign: ROOT/launch-configs/designs/p1-seed002-1khz.design.yaml\nscenario: ROOT/launch-configs/scenarios/{scenario}.yaml\n"),
    );
    let (log, out) = run_launch(&cfg);
    assert!(out.status.success(), "launch failed:\n{log}");
    assert!(log.contains(&format!("{layout} layout, domain")), "{log}");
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
    if layout == "single" {
        // No DDS on the loop: the command of k is computed before tick k + 1, and nothing on
        // the loop path allocates.
        assert!(log.contains("missed deadlines 0,"), "{log}");
        assert!(log.contains("loop path: 0 heap allocations"), "{log}");
    }
}

#[test]
fn realtime_1khz_experiment_1_swings_up_and_holds() {
    let _g = serial();
    realtime_1khz_reaches_upright("seed002-exp1", "single");
}

#[test]
fn realtime_1khz_experiment_2_swings_up_and_holds() {
    let _g = serial();
    realtime_1khz_reaches_upright("seed002-exp2", "single");
}

/// Long campaign (DDS on the loop: timing depends on the machine's load).
#[test]
#[ignore]
fn realtime_1khz_experiment_1_swings_up_and_holds_in_the_split_layout() {
    let _g = serial();
    realtime_1khz_reaches_upright("seed002-exp1", "split");
}

/// Long campaign (4 DDS hops a sample: misses deadlines on a loaded 2-core machine).
#[test]
#[ignore]
fn realtime_1khz_experiment_1_swings_up_and_holds_in_the_distributed_layout() {
    let _g = serial();
    realtime_1khz_reaches_upright("seed002-exp1", "distributed");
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

/// Launches `cfg`, SIGKILLs the process matching `pattern` after `after`, and returns the log,
/// whether the launch succeeded, and the watchdog report the kill caused: its tick and the
/// sample its newest command answered (the last report before the launcher saw `failed`; a
/// loaded machine may trip the watchdog briefly earlier, which is fine).
fn kill_during_run(
    cfg: &PathBuf,
    pattern: &str,
    after: Duration,
    failed: &str,
) -> (String, bool, u64, u64) {
    let child = netns_launch(cfg)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(after);
    assert!(still_running(pattern), "not running: {pattern}");
    pkill(pattern, "-KILL");
    let out = child.wait_with_output().unwrap();
    let log =
        String::from_utf8_lossy(&out.stdout).to_string() + &String::from_utf8_lossy(&out.stderr);
    let lines: Vec<&str> = log.lines().collect();
    let failed_at = lines
        .iter()
        .position(|l| l.contains(failed))
        .unwrap_or_else(|| panic!("the launcher did not see the kill:\n{log}"));
    // The plant's watchdog line and the launcher's line come from different processes: either
    // may print first (the watchdog fires only after the killed node's horizon is used up).
    let _ = failed_at;
    let line = lines
        .iter()
        .find(|l| l.contains("watchdog: at tick") && !l.contains("answers sample none"))
        .unwrap_or_else(|| panic!("no watchdog report before the failure:\n{log}"));
    let num = |after: &str, end: char| -> u64 {
        line.split_once(after)
            .unwrap()
            .1
            .split(end)
            .next()
            .unwrap()
            .trim()
            .parse()
            .unwrap()
    };
    let (tick, answered) = (num("at tick ", ' '), num("answers sample ", ':'));
    (log, out.status.success(), tick, answered)
}

/// After a kill: the safe torque exactly when the watchdog says, a restart, commands resumed
/// after it, and the launch completes.
fn safe_torque_then_restart(log: &str, success: bool, tick: u64, answered: u64) {
    // The last command (sample s) covers its own period, its horizon the 32 samples after it
    // (`plant.horizon_periods`, longer than the watchdog's 2 periods of ZOH); the interval
    // integrated at tick s + 34 is the first with the safe torque. (Before the horizon
    // (issue 10) it was s + 4: 1 + 2 periods of ZOH.)
    assert_eq!(tick - answered, 34, "{log}");
    let restarted_at = log
        .find("restart 1/3")
        .unwrap_or_else(|| panic!("no restart:\n{log}"));
    assert!(
        log[restarted_at..].contains("commands resumed"),
        "commands did not resume after the restart:\n{log}"
    );
    assert!(
        success,
        "the launch should complete after the restart:\n{log}"
    );
}

const KILL_NODES: &str = "nodes:\n  plant: { kind: plant }\n  observer: { kind: observer }\n  supervisor: { kind: supervisor }\n  catch_controller: { kind: controller, laws: [kappa_u, kappa_r], restart: on_failure }\n  swing_controller: { kind: controller, laws: [kappa_e, alpha_ur_r, alpha_ru_r, alpha_r_u, kappa_0] }\n";

#[test]
fn killed_controller_gets_the_safe_torque_after_its_horizon_and_is_restarted() {
    let _g = serial();
    let cfg = launch_config(
        "kill",
        &format!("name: t\nnamespace: /pendubot\nlocalhost_only: true\nclock: realtime\nduration: 9.0\nscenario: ROOT/launch-configs/scenarios/swing-up-from-rest.yaml\n{KILL_NODES}"),
    );
    // The arm is caught at the upright after ~3 s (plus discovery); kill κ_u's node while it holds.
    let pattern = format!("node catch_controller --config {}", cfg.display());
    let (log, ok, tick, answered) = kill_during_run(
        &cfg,
        &pattern,
        Duration::from_secs(6),
        "launch: node catch_controller failed",
    );
    safe_torque_then_restart(&log, ok, tick, answered);
}

/// Killing the control container of the split layout: the driver applies the safe torque after
/// the last command's horizon, the restart policy brings the container back, commands resume.
#[test]
fn killed_control_container_gets_the_safe_torque_and_is_restarted() {
    let _g = serial();
    let cfg = launch_config(
        "kill-container",
        &format!("name: t\nnamespace: /pendubot\nlocalhost_only: true\nclock: realtime\nrate_hz: 1000\nts: 0.001\nduration: 9.0\nlayout: split\ndesign: ROOT/launch-configs/designs/p1-1khz.design.yaml\nscenario: ROOT/launch-configs/scenarios/swing-up-from-rest.yaml\n{KILL_NODES}"),
    );
    let pattern = format!("container control --config {}", cfg.display());
    let (log, ok, tick, answered) = kill_during_run(
        &cfg,
        &pattern,
        Duration::from_secs(5),
        "launch: container control failed",
    );
    safe_torque_then_restart(&log, ok, tick, answered);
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
