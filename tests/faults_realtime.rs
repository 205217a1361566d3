//! Real-time faults (issue 10): the graph under UDP loss and a blackout made by nftables in a
//! nested private network namespace (`tools/netns-run --udp-loss / --blackout`, so tests in
//! parallel are unaffected), and a killed controller. The driver applies a command's predicted
//! horizon for missing samples, then the safe torque; the observer predicts through missing
//! measurements; the supervisor reports a starved loop (rule 12) and recovers through the
//! swing-up once traffic returns. A stopped supervisor (or split control container) skips its
//! backlog of estimates stale on arrival and reports rule 12 with that reason; a loss of the
//! commands alone (`plant.test_drop_commands`) is reported by the plant and in the supervisor's
//! log. Each test < ~40 s; the 10-run campaign per layout is
//! `tools/bench-faults-realtime` (docs/reliability.md).

mod common;
use common::*;
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::sync::Mutex;
use std::time::Duration;

static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

fn serial() -> std::sync::MutexGuard<'static, ()> {
    ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner())
}

fn nft_available() -> bool {
    Command::new("sh")
        .args(["-c", "command -v nft"])
        .stdout(Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

fn launch_config(tag: &str, body: &str) -> PathBuf {
    let root = repo_root().canonicalize().unwrap();
    let p = scratch_dir(&format!("faults-rt-{tag}")).join("launch.yaml");
    std::fs::write(&p, body.replace("ROOT", &root.to_string_lossy())).unwrap();
    p
}

/// The distributed layout at 1 kHz (each node its own process: 4 DDS hops a sample).
fn distributed_1khz(tag: &str, duration: f64, nodes: &str) -> PathBuf {
    launch_config(
        tag,
        &format!("name: t\nnamespace: /pendubot\nlocalhost_only: true\nclock: realtime\nrate_hz: 1000\nts: 0.001\nlayout: distributed\nduration: {duration}\ndesign: ROOT/launch-configs/designs/p1-1khz.design.yaml\nscenario: ROOT/launch-configs/scenarios/swing-up-from-rest.yaml\n{nodes}"),
    )
}

fn launch(faults: &[&str], cfg: &PathBuf) -> Command {
    let mut c = Command::new(repo_root().join("tools/netns-run"));
    c.args(faults)
        .arg(env!("CARGO_BIN_EXE_pendubot"))
        .arg("launch")
        .arg(cfg)
        .current_dir(repo_root())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    c
}

fn log_of(out: &std::process::Output) -> String {
    String::from_utf8_lossy(&out.stdout).to_string() + &String::from_utf8_lossy(&out.stderr)
}

/// The number after `key` in the plant's summary line.
fn counter(log: &str, key: &str) -> u64 {
    let line = log
        .lines()
        .find(|l| l.contains("plant: loop latency"))
        .unwrap_or_else(|| panic!("no plant summary:\n{log}"));
    let rest = line
        .split_once(key)
        .unwrap_or_else(|| panic!("no {key:?} in {line}"))
        .1;
    rest.split(|c: char| !c.is_ascii_digit())
        .next()
        .unwrap()
        .parse()
        .unwrap()
}

fn final_state(log: &str) -> Vec<f64> {
    let line = log
        .lines()
        .find(|l| l.contains("plant: final true state"))
        .unwrap_or_else(|| panic!("no final state in:\n{log}"));
    let inner = line.split_once("final true state [").unwrap().1;
    let inner = inner.split_once(']').unwrap().0;
    inner.split(", ").map(|v| v.parse().unwrap()).collect()
}

/// Held at the end: the run ends in q = −3 with the true state upright and slow.
fn assert_held(log: &str) {
    let jumps = logged_jumps(log);
    let last = jumps.last().unwrap_or_else(|| panic!("no jumps:\n{log}"));
    assert_eq!((last.2, last.3), (-3, 4), "not caught at the end:\n{log}");
    let x = final_state(log);
    let wrap = |a: f64| {
        (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
    };
    assert!(
        wrap(x[0]).abs() < 0.1 && wrap(x[0] + x[2]).abs() < 0.1 && x[1].abs() < 1.0,
        "not held upright: {x:?}\n{log}"
    );
}

/// Nothing unsafe reached the motor: no non-finite command accepted, no node failed.
fn assert_safe(log: &str, ok: bool) {
    assert!(ok, "the launch failed:\n{log}");
    assert!(!log.contains("panicked"), "{log}");
    assert!(!log.contains("FAILED"), "{log}");
    assert_eq!(counter(log, "non-finite rejected "), 0, "{log}");
}

#[test]
fn at_5_percent_udp_loss_the_distributed_1khz_graph_catches_and_holds() {
    if !nft_available() {
        eprintln!("SKIPPED: no nft (nftables) for the loss");
        return;
    }
    let _g = serial();
    let cfg = distributed_1khz("loss50", 6.0, "");
    let out = launch(&["--udp-loss", "50"], &cfg).output().unwrap();
    let log = log_of(&out);
    assert_safe(&log, out.status.success());
    assert_held(&log);
    // The loss was there and the horizon covered missing commands (5 % of each of 4 hops).
    let horizon = counter(&log, "horizon samples ");
    assert!(horizon > 100, "horizon samples {horizon}:\n{log}");
    assert!(log.contains("missing measurements predicted through"), "{log}");
}

#[test]
fn a_1s_blackout_is_reported_as_a_starved_loop_and_the_arm_is_caught_again() {
    if !nft_available() {
        eprintln!("SKIPPED: no nft (nftables) for the blackout");
        return;
    }
    let _g = serial();
    // Start-up and discovery take ~1-2 s, the catch ~1.3 s of the run: at 5 s the arm is held.
    let cfg = distributed_1khz("blackout", 14.0, "");
    let out = launch(&["--blackout", "5:1"], &cfg).output().unwrap();
    let log = log_of(&out);
    assert_safe(&log, out.status.success());
    // The driver held the safe torque once the horizon was used up, and said so.
    assert!(
        log.contains("watchdog: no torque command for 100 ms"),
        "{log}"
    );
    assert!(counter(&log, "safe-torque samples ") >= 500, "{log}");
    // The supervisor reported the starved loop (rule 12) after the catch ...
    let jumps = logged_jumps(&log);
    let caught = jumps
        .iter()
        .position(|j| j.2 == -3 && j.3 == 4)
        .unwrap_or_else(|| panic!("never caught before the blackout:\n{log}"));
    let starved = jumps
        .iter()
        .position(|j| j.3 == 12)
        .unwrap_or_else(|| panic!("no rule-12 jump:\n{log}"));
    assert!(starved > caught, "{jumps:?}");
    assert!(log.contains("loop starved: no estimate for"), "{log}");
    // ... and the arm was caught again once traffic returned, and held to the end.
    assert!(
        jumps[starved..].iter().any(|j| j.2 == -3 && j.3 == 4),
        "not caught again after the blackout: {jumps:?}\n{log}"
    );
    assert_held(&log);
}

#[test]
fn a_killed_catch_controller_gets_the_safe_torque_is_restarted_and_the_arm_is_held() {
    let _g = serial();
    let nodes = "nodes:\n  plant: { kind: plant }\n  observer: { kind: observer }\n  supervisor: { kind: supervisor }\n  catch_controller: { kind: controller, laws: [kappa_u, kappa_r], restart: on_failure }\n  swing_controller: { kind: controller, laws: [kappa_e, alpha_ur_r, alpha_ru_r, alpha_r_u, kappa_0] }\n";
    let cfg = distributed_1khz("kill", 14.0, nodes);
    let child = launch(&[], &cfg).spawn().unwrap();
    std::thread::sleep(Duration::from_secs(6));
    // The catch controller's process of this launch (found by its unique config path), by id.
    let pattern = format!("node catch_controller --config {}", cfg.display());
    let pgrep = Command::new("pgrep")
        .args(["-f", "--", &pattern])
        .output()
        .unwrap();
    let pids: Vec<String> = String::from_utf8_lossy(&pgrep.stdout)
        .split_whitespace()
        .map(str::to_string)
        .collect();
    assert!(!pids.is_empty(), "catch_controller not running");
    for pid in &pids {
        let _ = Command::new("kill").args(["-KILL", pid]).status();
    }
    let out = child.wait_with_output().unwrap();
    let log = log_of(&out);
    assert_safe(&log, out.status.success());
    assert!(log.contains("restart 1/3"), "{log}");
    // The driver fell back to the safe torque (horizon used up), reported the gap, and commands
    // resumed from the restarted node.
    assert!(
        log.contains("watchdog: no torque command for 100 ms"),
        "{log}"
    );
    assert!(log.contains("commands resumed"), "{log}");
    assert!(counter(&log, "safe-torque samples ") >= 50, "{log}");
    // The restarted node catches again: the arm is held at the end, whether the gap was short
    // enough for κ_u to keep it (measured: a 123 ms gap, no jump) or it fell (rule 8) and the
    // swing-up caught it again.
    assert_held(&log);
}

/// Signals (by id) every process of this launch whose command line has `what --config CFG`.
fn signal(what: &str, cfg: &PathBuf, sig: &str) -> usize {
    let pattern = format!("{what} --config {}", cfg.display());
    let pgrep = Command::new("pgrep")
        .args(["-f", "--", &pattern])
        .output()
        .unwrap();
    let pids: Vec<String> = String::from_utf8_lossy(&pgrep.stdout)
        .split_whitespace()
        .map(str::to_string)
        .collect();
    for pid in &pids {
        let _ = Command::new("kill").args([sig, pid]).status();
    }
    pids.len()
}

/// SIGSTOP of `what` 6 s after the launch starts (the arm is caught by then), SIGCONT 1 s later.
fn stop_for_a_second(what: &str, cfg: &PathBuf) -> String {
    let child = launch(&[], cfg).spawn().unwrap();
    std::thread::sleep(Duration::from_secs(6));
    assert!(signal(what, cfg, "-STOP") > 0, "{what} not running");
    std::thread::sleep(Duration::from_secs(1));
    signal(what, cfg, "-CONT");
    let out = child.wait_with_output().unwrap();
    let log = log_of(&out);
    assert_safe(&log, out.status.success());
    log
}

/// After the stop, the supervisor found its queued estimates stale, skipped them, reported the
/// starved loop (rule 12) with that reason after the catch, and the arm was caught again and held.
fn assert_stale_backlog_reported_and_recaught(log: &str) {
    let jumps = logged_jumps(log);
    let caught = jumps
        .iter()
        .position(|j| j.2 == -3 && j.3 == 4)
        .unwrap_or_else(|| panic!("never caught before the stop:\n{log}"));
    let starved = jumps[caught..]
        .iter()
        .position(|j| j.3 == 12)
        .map(|p| p + caught)
        .unwrap_or_else(|| panic!("no rule-12 jump after the catch: {jumps:?}\n{log}"));
    assert!(
        log.contains("stale on arrival (up to"),
        "the reason (stale backlog) not said:\n{log}"
    );
    let skipped: u64 = log
        .lines()
        .find_map(|l| l.split_once("stale estimates skipped ").map(|(_, r)| r))
        .unwrap_or_else(|| panic!("no supervisor summary:\n{log}"))
        .split(|c: char| !c.is_ascii_digit())
        .next()
        .unwrap()
        .parse()
        .unwrap();
    // A 1 s stop queues up to a second of estimates; how many of them survive the sockets'
    // buffers and the readers' bounded histories and arrive depends on the load (at 2 kHz on a
    // 2-core CI machine 78 and 248 did in two runs, locally ~1000). So the count is only asked
    // to be positive; what shows the backlog was found stale is the age of the oldest one
    // skipped: about the length of the stop, far beyond the 50 ms limit.
    assert!(skipped >= 1, "stale estimates skipped {skipped}:\n{log}");
    let oldest_ms: u64 = log
        .split("stale on arrival (up to ")
        .nth(1)
        .and_then(|r| r.split(|c: char| !c.is_ascii_digit()).next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no age of the stale estimates:\n{log}"));
    assert!(oldest_ms >= 500, "the oldest stale estimate was {oldest_ms} ms old:\n{log}");
    assert!(
        jumps[starved..].iter().any(|j| j.2 == -3 && j.3 == 4),
        "not caught again after the stop: {jumps:?}\n{log}"
    );
    assert_held(log);
}

#[test]
fn a_stopped_supervisor_skips_its_stale_backlog_reports_rule_12_and_the_arm_is_held() {
    let _g = serial();
    let cfg = distributed_1khz("stop-supervisor", 16.0, "");
    let log = stop_for_a_second("node supervisor", &cfg);
    assert_stale_backlog_reported_and_recaught(&log);
}

#[test]
fn a_stopped_control_container_at_2khz_skips_its_stale_backlog_and_the_arm_is_held() {
    let _g = serial();
    // The split layout at 2 kHz (the design of the scenario): plant | observer, supervisor and
    // controllers in one container, whose estimates are computed in-process from joint_states
    // that arrived late: they inherit that age.
    let cfg = launch_config(
        "stop-control",
        "name: t\nnamespace: /pendubot\nlocalhost_only: true\nclock: realtime\nrate_hz: 2000\nlayout: split\nduration: 16.0\nscenario: ROOT/launch-configs/scenarios/swing-up-from-rest.yaml\n",
    );
    let log = stop_for_a_second("container control", &cfg);
    assert_stale_backlog_reported_and_recaught(&log);
}

#[test]
fn losing_only_the_commands_is_reported_by_the_plant_and_in_the_supervisors_log() {
    let _g = serial();
    // Every command reaching the plant in sample time [4, 4.6) s is dropped (the test hook
    // `plant.test_drop_commands`); estimates and statuses keep flowing, so the supervisor's
    // loop sees no gap: only the plant's /diagnostics can tell it.
    let cfg = distributed_1khz(
        "drop-commands",
        14.0,
        "plant: { test_drop_commands: { at_s: 4.0, for_s: 0.6 } }\n",
    );
    let out = launch(&[], &cfg).output().unwrap();
    let log = log_of(&out);
    assert_safe(&log, out.status.success());
    // The driver used the horizon, then held the safe torque, and said so.
    assert!(log.contains("plant.test_drop_commands: dropping every torque command from tick 4000"), "{log}");
    assert!(log.contains("watchdog: no torque command for 100 ms (since tick"), "{log}");
    assert!(log.contains("commands resumed at tick"), "{log}");
    let dropped: u64 = log
        .lines()
        .find_map(|l| l.split_once("plant.test_drop_commands: ").map(|(_, r)| r))
        .filter(|r| r.contains("commands dropped"))
        .or_else(|| {
            log.lines()
                .filter_map(|l| l.split_once("plant.test_drop_commands: ").map(|(_, r)| r))
                .find(|r| r.contains("commands dropped"))
        })
        .unwrap_or_else(|| panic!("no drop count:\n{log}"))
        .split(|c: char| !c.is_ascii_digit())
        .next()
        .unwrap()
        .parse()
        .unwrap();
    // ~600 samples × (one command each, two during a throw) reached the plant and were dropped.
    assert!((500..=1400).contains(&dropped), "dropped {dropped}:\n{log}");
    assert!(counter(&log, "safe-torque samples ") >= 400, "{log}");
    // The supervisor saw no gap in its estimates, but the plant's status told it.
    assert!(
        log.contains("supervisor: the plant reports commands stale since tick"),
        "the supervisor did not report the command loss:\n{log}"
    );
    assert!(
        log.contains("supervisor: the plant receives torque commands again"),
        "{log}"
    );
    let reported: u64 = log
        .lines()
        .find_map(|l| l.split_once("stale-command stretches reported by the plant ").map(|(_, r)| r))
        .unwrap_or_else(|| panic!("no supervisor summary:\n{log}"))
        .trim()
        .parse()
        .unwrap();
    assert!(reported >= 1, "{log}");
}
