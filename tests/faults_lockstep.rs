//! Faults in lockstep (issue 10): the distributed graph under random UDP loss, bursts and a
//! blackout (nftables in a nested private namespace: `tools/netns-run --udp-loss N ...`, so the
//! loss touches only this launch), and process faults (SIGSTOP/SIGCONT of every node, SIGKILL
//! with and without a restart policy). Lockstep must end with exactly the offline run's jumps
//! and final state whatever the bus loses or a stopped node delays; a restarted node loses its
//! state (the plant and the node say so) and the run goes on; a killed node without a restart
//! policy fails the launch. Scenarios are the default swing-up, shortened so each run takes a
//! few seconds.
//!
//! Wall times under loss are measured by `tools/bench-lockstep-faults`, not here.

mod common;
use common::*;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// One graph at a time: five processes each on a shared machine.
static ONE_GRAPH_AT_A_TIME: Mutex<()> = Mutex::new(());

fn serial() -> std::sync::MutexGuard<'static, ()> {
    ONE_GRAPH_AT_A_TIME
        .lock()
        .unwrap_or_else(|e| e.into_inner())
}

/// The default scenario (swing-up from rest, caught at the upright after 1.1 s) cut to
/// `duration` s, written to a scratch directory; returns the scenario path.
fn scenario(tag: &str, duration: f64) -> PathBuf {
    let root = repo_root().canonicalize().unwrap();
    let text =
        std::fs::read_to_string(root.join("launch-configs/scenarios/swing-up-from-rest.yaml"))
            .unwrap();
    let design = root.join("launch-configs/designs/p1.design.yaml");
    let text = text
        .replace("duration: 12.0", &format!("duration: {duration}"))
        .replace(
            "design: ../designs/p1.design.yaml",
            &format!("design: {}", design.display()),
        );
    assert!(text.contains(&format!("duration: {duration}")));
    let p = scratch_dir(&format!("ls-faults-{tag}")).join("scenario.yaml");
    std::fs::write(&p, text).unwrap();
    p
}

/// A lockstep launch config of `scenario` with extra text (layout, nodes).
fn launch_config(scenario: &Path, extra: &str) -> PathBuf {
    let p = scenario.with_file_name("launch.yaml");
    std::fs::write(
        &p,
        format!(
            "name: faults\nnamespace: /pendubot\nlocalhost_only: true\nclock: lockstep\nscenario: {}\n{extra}",
            scenario.display()
        ),
    )
    .unwrap();
    p
}

/// The offline run of a scenario file: (q-jumps, final state).
fn offline(scenario: &Path) -> (Vec<(String, i64, i64, i64)>, Vec<f64>) {
    let (v, _) = pendubot_json(&["sim", scenario.to_str().unwrap(), "--json", "--no-output"]);
    let fin = v["final_state"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    (offline_jumps(&v), fin)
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

fn after<'a>(s: &'a str, key: &str) -> &'a str {
    s.split_once(key)
        .unwrap_or_else(|| panic!("{key:?} not in {s:?}"))
        .1
}

fn number(s: &str) -> u64 {
    let end = s.find(|c: char| !c.is_ascii_digit()).unwrap_or(s.len());
    s[..end]
        .parse()
        .unwrap_or_else(|e| panic!("no number at {s:?}: {e:?}"))
}

/// The plant's exit summary line.
fn summary(log: &str) -> &str {
    log.lines()
        .find(|l| l.contains("plant: loop latency"))
        .unwrap_or_else(|| panic!("no plant summary:\n{log}"))
}

/// The running launch (inside `tools/netns-run FAULTS`); on drop every stopped node is
/// continued and the launcher killed (the nodes follow it).
struct Launch {
    child: Child,
    lines: Arc<Mutex<Vec<String>>>,
    paused: Vec<u32>,
    started: Instant,
}

impl Drop for Launch {
    fn drop(&mut self) {
        for pid in &self.paused {
            signal(*pid, "-CONT");
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Launch {
    fn start(config: &Path, faults: &[&str]) -> Self {
        let mut child = Command::new(repo_root().join("tools/netns-run"))
            .args(faults)
            .arg(env!("CARGO_BIN_EXE_pendubot"))
            .arg("launch")
            .arg(config)
            .current_dir(repo_root())
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("launch runs");
        let lines: Arc<Mutex<Vec<String>>> = Arc::default();
        let streams: Vec<Box<dyn std::io::Read + Send>> = vec![
            Box::new(child.stdout.take().unwrap()),
            Box::new(child.stderr.take().unwrap()),
        ];
        for s in streams {
            let lines = Arc::clone(&lines);
            std::thread::spawn(move || {
                for l in BufReader::new(s).lines().map_while(Result::ok) {
                    lines.lock().unwrap().push(l);
                }
            });
        }
        Self {
            child,
            lines,
            paused: vec![],
            started: Instant::now(),
        }
    }

    fn log(&self) -> String {
        self.lines.lock().unwrap().join("\n")
    }

    fn wait_for(&mut self, what: &str, timeout: Duration) {
        let t0 = Instant::now();
        while !self.lines.lock().unwrap().iter().any(|l| l.contains(what)) {
            if t0.elapsed() > timeout || self.child.try_wait().ok().flatten().is_some() {
                panic!("no line with {what:?} within {timeout:?}:\n{}", self.log());
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    /// Waits for the end (at most `timeout`): whether the launch succeeded, and the log.
    fn finish(&mut self, timeout: Duration) -> (bool, String) {
        loop {
            if let Some(s) = self.child.try_wait().unwrap() {
                std::thread::sleep(Duration::from_millis(200));
                return (s.success(), self.log());
            }
            if self.started.elapsed() > timeout {
                panic!("the launch did not end within {timeout:?}:\n{}", self.log());
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// SIGSTOP `pid` for `how_long`, then SIGCONT.
    fn pause(&mut self, pid: u32, how_long: Duration) {
        signal(pid, "-STOP");
        self.paused.push(pid);
        std::thread::sleep(how_long);
        signal(pid, "-CONT");
        self.paused.retain(|p| *p != pid);
    }
}

fn signal(pid: u32, sig: &str) {
    let ok = Command::new("kill")
        .args([sig, &pid.to_string()])
        .status()
        .is_ok_and(|s| s.success());
    assert!(ok, "kill {sig} {pid} failed");
}

/// The pid of process `what` (`node NAME` or `container NAME`) of the launch of `config`.
fn pid_of(what: &str, config: &Path) -> u32 {
    let pattern = format!("{what} --config {}", config.display());
    let out = Command::new("pgrep")
        .args(["-f", "--", &pattern])
        .output()
        .expect("pgrep runs");
    let pids: Vec<u32> = String::from_utf8_lossy(&out.stdout)
        .split_whitespace()
        .map(|p| p.parse().unwrap())
        .collect();
    assert_eq!(pids.len(), 1, "processes of {pattern:?}: {pids:?}");
    pids[0]
}

/// The run equals the offline run: jumps and final state bit for bit, no sample timed out.
fn assert_offline(log: &str, scenario: &Path, what: &str) {
    let (jumps, fin) = offline(scenario);
    assert!(!jumps.is_empty());
    assert_eq!(
        logged_jumps(log),
        jumps,
        "{what}: jumps differ from the offline run:\n{log}"
    );
    assert_eq!(
        logged_final_state(log),
        fin,
        "{what}: final state differs from the offline run:\n{log}"
    );
    let s = summary(log);
    assert_eq!(number(after(s, "timeouts ")), 0, "{what}: {s}");
    assert_eq!(number(after(s, "safe-torque samples ")), 0, "{what}: {s}");
}

/// Runs a launch under bus faults to its end and checks it against the offline run.
fn under_bus_faults(tag: &str, duration: f64, faults: &[&str]) -> String {
    let sc = scenario(tag, duration);
    let cfg = launch_config(&sc, "");
    let mut launch = Launch::start(&cfg, faults);
    let (ok, log) = launch.finish(Duration::from_secs(120));
    assert!(ok, "the launch under {faults:?} failed:\n{log}");
    assert_offline(&log, &sc, tag);
    let s = summary(&log);
    eprintln!("{faults:?}: {s}");
    for l in log.lines().filter(|l| l.contains("duplicates answered")) {
        eprintln!("{l}");
    }
    log
}

#[test]
fn lockstep_at_5_percent_udp_loss_equals_the_offline_run() {
    let _g = serial();
    let log = under_bus_faults("loss50", 2.5, &["--udp-loss", "50"]);
    // The loss was there and was recovered: samples were re-published.
    assert!(
        number(after(summary(&log), "re-publications ")) > 0,
        "{log}"
    );
}

#[test]
fn lockstep_at_20_percent_udp_loss_completes_as_the_offline_run() {
    let _g = serial();
    let log = under_bus_faults("loss200", 2.5, &["--udp-loss", "200"]);
    assert!(
        number(after(summary(&log), "re-publications ")) > 0,
        "{log}"
    );
}

/// A 1 s blackout of every UDP packet 3 s after the start (mid-run), and 0.2 s bursts every
/// 2 s: sim time is held through each, the plant reports the stall, the result is unchanged.
#[test]
fn lockstep_through_a_blackout_and_bursts_equals_the_offline_run() {
    let _g = serial();
    let log = under_bus_faults("blackout", 8.0, &["--blackout", "3:1", "--bursts", "2:0.2"]);
    let s = summary(&log);
    assert!(number(after(s, "re-publications ")) > 0, "{s}");
    eprintln!(
        "stall reports: {}",
        log.lines()
            .filter(|l| l.contains("answered after a stall"))
            .count()
    );
}

/// Every node of the distributed graph stopped (SIGSTOP) for 1.2 s and continued, one after
/// the other: sim time waits for each, the plant reports every stall (log and /diagnostics
/// key `lockstep_stalls`), no sample times out, and the result is the offline run's.
#[test]
fn lockstep_sigstop_of_every_node_keeps_the_offline_result() {
    let _g = serial();
    let sc = scenario("sigstop", 8.0);
    let cfg = launch_config(&sc, "");
    let mut launch = Launch::start(&cfg, &[]);
    launch.wait_for("plant: 16000 samples", Duration::from_secs(60));
    std::thread::sleep(Duration::from_millis(1500));
    for node in ["observer", "supervisor", "catch_controller", "plant"] {
        let pid = pid_of(&format!("node {node}"), &cfg);
        launch.pause(pid, Duration::from_millis(1200));
        std::thread::sleep(Duration::from_millis(200));
    }
    let (ok, log) = launch.finish(Duration::from_secs(120));
    assert!(ok, "the launch failed:\n{log}");
    assert!(log.contains("launch: plant finished the scenario"), "{log}");
    assert_offline(&log, &sc, "sigstop");
    let s = summary(&log);
    eprintln!("{s}");
    // The three nodes on the command path stalled the plant (its own pause is not its stall).
    let stalls = number(after(s, "stalls "));
    assert!(
        stalls >= 3,
        "each stop of a node on the command path is a stall: {s}\n{log}"
    );
    assert!(
        log.contains("has waited 1 s for its torque command"),
        "the stall was not reported while it lasted:\n{log}"
    );
    assert!(log.contains("answered after a stall of"), "{log}");
}

/// The split layout: the control container stopped for 1.2 s; the same offline result.
#[test]
fn lockstep_sigstop_of_the_control_container_keeps_the_offline_result() {
    let _g = serial();
    let sc = scenario("sigstop-split", 5.0);
    let cfg = launch_config(&sc, "layout: split\n");
    let mut launch = Launch::start(&cfg, &[]);
    launch.wait_for("plant: 10000 samples", Duration::from_secs(60));
    std::thread::sleep(Duration::from_millis(1200));
    let pid = pid_of("container control", &cfg);
    launch.pause(pid, Duration::from_millis(1200));
    let (ok, log) = launch.finish(Duration::from_secs(120));
    assert!(ok, "the launch failed:\n{log}");
    assert_offline(&log, &sc, "sigstop-split");
    assert!(number(after(summary(&log), "stalls ")) >= 1, "{log}");
}

/// SIGKILL of the observer and of the catch controller, both with `restart: on_failure`: the
/// graph goes on after each restart (sim time waits for the new process), the restarted node
/// says it starts from a fresh state, the plant reports the new writer of its topic, and the
/// launch completes the scenario. (The result is no longer the offline run's: the new
/// observer starts from the measured angles at zero velocity.)
#[test]
fn lockstep_sigkill_with_restart_goes_on_and_is_reported() {
    let _g = serial();
    let sc = scenario("restart", 8.0);
    let cfg = launch_config(
        &sc,
        "nodes:\n  plant: { kind: plant }\n  observer: { kind: observer, restart: on_failure }\n  supervisor: { kind: supervisor }\n  catch_controller: { kind: controller, laws: [kappa_u, kappa_r], restart: on_failure }\n  swing_controller: { kind: controller, laws: [kappa_e, alpha_ur_r, alpha_ru_r, alpha_r_u, kappa_0] }\n",
    );
    let mut launch = Launch::start(&cfg, &[]);
    launch.wait_for("plant: 16000 samples", Duration::from_secs(60));
    std::thread::sleep(Duration::from_millis(1500));
    signal(pid_of("node catch_controller", &cfg), "-KILL");
    launch.wait_for("catch_controller failed", Duration::from_secs(10));
    launch.wait_for("a controller node restarted", Duration::from_secs(30));
    signal(pid_of("node observer", &cfg), "-KILL");
    launch.wait_for("observer failed", Duration::from_secs(10));
    let (ok, log) = launch.finish(Duration::from_secs(120));
    assert!(ok, "the launch should complete after the restarts:\n{log}");
    assert!(log.contains("launch: plant finished the scenario"), "{log}");
    for node in ["catch_controller", "observer"] {
        assert!(
            log.contains(&format!(
                "launch: node {node} failed (killed by signal 9); restart 1/3"
            )),
            "{log}"
        );
        assert!(
            log.lines().any(
                |l| l.contains(&format!("{node}: the first input sample is"))
                    && l.contains("starts from a fresh state")
            ),
            "the restarted {node} did not say it lost its state:\n{log}"
        );
    }
    assert!(log.contains("an observer node restarted"), "{log}");
    let s = summary(&log);
    eprintln!("{s}");
    assert!(number(after(s, "new loop writers ")) >= 2, "{s}");
    assert_eq!(number(after(s, "timeouts ")), 0, "{s}");
}

/// SIGKILL of the supervisor without a restart policy: the launch reports it and exits
/// non-zero at once (no hang: the plant waiting in lockstep is stopped with the graph).
#[test]
fn lockstep_sigkill_without_restart_fails_the_launch_promptly() {
    let _g = serial();
    let sc = scenario("kill", 8.0);
    let cfg = launch_config(&sc, "");
    let mut launch = Launch::start(&cfg, &[]);
    launch.wait_for("plant: 16000 samples", Duration::from_secs(60));
    std::thread::sleep(Duration::from_millis(1500));
    signal(pid_of("node supervisor", &cfg), "-KILL");
    let t0 = Instant::now();
    let (ok, log) = loop {
        if let Some(s) = launch.child.try_wait().unwrap() {
            std::thread::sleep(Duration::from_millis(200));
            break (s.success(), launch.log());
        }
        assert!(
            t0.elapsed() < Duration::from_secs(15),
            "the launch hangs after the kill:\n{}",
            launch.log()
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    assert!(
        !ok,
        "the launch succeeded although the supervisor died:\n{log}"
    );
    assert!(
        log.contains("node supervisor exited (killed by signal 9): FAILED"),
        "{log}"
    );
    assert!(
        !log.contains("launch: plant finished the scenario"),
        "{log}"
    );
}
