//! Pause and resume (issue 9): every process of the real-time graph is stopped with SIGSTOP for
//! a second and continued with SIGCONT, one after the other, in one launch. The graph keeps
//! working: the driver held the safe torque while a node on the command path was stopped and
//! said so, commands resume from every node afterwards, the plant finishes its scenario, and no
//! node died (RustDDS 0.15.1 lost its event-loop and discovery threads on the EINTR that
//! SIGCONT causes; vendor/rustdds/PATCHES.md). Always inside a private loopback-only network
//! namespace (tools/netns-run). Assertions are on resumption and survival, not on tight timing.
//! In lockstep, sim time waits for a stopped observer: the result is the offline run's.

mod common;
use common::*;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// One graph at a time: five processes each, and the real-time one runs on a 2-core machine.
static ONE_GRAPH_AT_A_TIME: Mutex<()> = Mutex::new(());

fn serial() -> std::sync::MutexGuard<'static, ()> {
    ONE_GRAPH_AT_A_TIME
        .lock()
        .unwrap_or_else(|e| e.into_inner())
}

const TS: f64 = 0.001;
const SAMPLES: u64 = 16_000;
const PAUSE: Duration = Duration::from_secs(1);

/// The launch's output lines with the instant each arrived.
type Lines = Arc<Mutex<Vec<(Instant, String)>>>;

/// The running launch; on drop every paused node is continued and the launcher killed (the
/// nodes follow it: PR_SET_PDEATHSIG), so a failing test leaves nothing stopped behind.
struct Launch {
    child: Child,
    lines: Lines,
    paused: Vec<u32>,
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
    fn start(config: &Path) -> Self {
        let mut child = Command::new(repo_root().join("tools/netns-run"))
            .arg(env!("CARGO_BIN_EXE_pendubot"))
            .arg("launch")
            .arg(config)
            .current_dir(repo_root())
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("launch runs");
        let lines: Lines = Arc::default();
        let streams: Vec<Box<dyn std::io::Read + Send>> = vec![
            Box::new(child.stdout.take().unwrap()),
            Box::new(child.stderr.take().unwrap()),
        ];
        for s in streams {
            let lines = Arc::clone(&lines);
            std::thread::spawn(move || {
                for l in BufReader::new(s).lines().map_while(Result::ok) {
                    lines.lock().unwrap().push((Instant::now(), l));
                }
            });
        }
        Self {
            child,
            lines,
            paused: vec![],
        }
    }

    fn log(&self) -> String {
        let lines = self.lines.lock().unwrap();
        lines
            .iter()
            .map(|(_, l)| l.as_str())
            .collect::<Vec<_>>()
            .join("\n")
    }

    /// The arrival instant of the first line containing `what`, waiting up to `timeout`.
    fn wait_for(&mut self, what: &str, timeout: Duration) -> Instant {
        let t0 = Instant::now();
        loop {
            if let Some((t, _)) = self
                .lines
                .lock()
                .unwrap()
                .iter()
                .find(|(_, l)| l.contains(what))
            {
                return *t;
            }
            if t0.elapsed() > timeout || self.child.try_wait().ok().flatten().is_some() {
                panic!("no line with {what:?} within {timeout:?}:\n{}", self.log());
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    /// Waits for the launch to end (at most `timeout`), returning whether it succeeded.
    fn wait(&mut self, timeout: Duration) -> bool {
        let t0 = Instant::now();
        loop {
            if let Some(s) = self.child.try_wait().unwrap() {
                // Let the reader threads take the last lines.
                std::thread::sleep(Duration::from_millis(200));
                return s.success();
            }
            if t0.elapsed() > timeout {
                panic!("the launch did not end within {timeout:?}:\n{}", self.log());
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

fn signal(pid: u32, sig: &str) {
    let ok = Command::new("kill")
        .args([sig, &pid.to_string()])
        .status()
        .is_ok_and(|s| s.success());
    assert!(ok, "kill {sig} {pid} failed");
}

/// The pid of node `name` of the launch of `config` (exactly one process).
fn node_pid(name: &str, config: &Path) -> u32 {
    let pattern = format!("node {name} --config {}", config.display());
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

/// A gap the plant reported when commands resumed:
/// `commands resumed at tick K after N ms without a fresh torque command: the safe torque U was
/// held over ticks A..=B (S samples)`.
#[derive(Debug, Clone, Copy)]
struct Gap {
    arrived: Instant,
    resumed_at: u64,
    ms: f64,
    from: u64,
    to: u64,
    samples: u64,
}

fn after<'a>(s: &'a str, key: &str) -> &'a str {
    s.split_once(key)
        .unwrap_or_else(|| panic!("{key:?} not in {s:?}"))
        .1
}

fn number<T: std::str::FromStr>(s: &str) -> T
where
    T::Err: std::fmt::Debug,
{
    let end = s.find(|c: char| !c.is_ascii_digit()).unwrap_or(s.len());
    s[..end]
        .parse()
        .unwrap_or_else(|e| panic!("no number at {s:?}: {e:?}"))
}

fn reported_gaps(lines: &[(Instant, String)]) -> Vec<Gap> {
    lines
        .iter()
        .filter(|(_, l)| l.contains("without a fresh torque command"))
        .map(|(t, l)| {
            let held = after(l, "held over ticks ");
            Gap {
                arrived: *t,
                resumed_at: number(after(l, "commands resumed at tick ")),
                ms: number(after(l, " after ")),
                from: number(held),
                to: number(after(held, "..=")),
                samples: number(after(held, "(")),
            }
        })
        .collect()
}

/// `name -> (commands, last sample)` from the plant's run summary
/// (`commands by source: a N (last sample S), ...`).
fn commands_by_source(log: &str) -> Vec<(String, u64, u64)> {
    let line = log
        .lines()
        .find(|l| l.contains("commands by source: "))
        .unwrap_or_else(|| panic!("no commands-by-source summary:\n{log}"));
    after(line, "commands by source: ")
        .split("), ")
        .map(|item| {
            let mut it = item.split_whitespace();
            let name = it.next().unwrap().to_string();
            let n = it.next().unwrap().parse().unwrap();
            (name, n, number(after(item, "(last sample ")))
        })
        .collect()
}

fn launch_config(tag: &str, body: &str) -> PathBuf {
    let root = repo_root().canonicalize().unwrap();
    let p = scratch_dir(tag).join("launch.yaml");
    std::fs::write(&p, body.replace("ROOT", &root.to_string_lossy())).unwrap();
    p
}

fn assert_no_rustdds_thread_ended(log: &str) {
    // RustDDS's last words when its event loop or discovery thread ends.
    for dying in [
        "poll failed",
        "Failed in waiting of poll",
        "not responding to",
    ] {
        assert!(
            !log.contains(dying),
            "a RustDDS thread ended ({dying:?}):\n{log}"
        );
    }
}

#[test]
fn every_node_survives_sigstop_and_sigcont_and_commands_resume() {
    let _g = serial();
    let cfg = launch_config(
        "pause-rt",
        &format!(
            "name: pause\nnamespace: /pendubot\nlocalhost_only: true\nclock: realtime\nrate_hz: 1000\nts: {TS}\nduration: {}\ndesign: ROOT/launch-configs/designs/p1-1khz.design.yaml\nscenario: ROOT/launch-configs/scenarios/swing-up-from-rest.yaml\n",
            SAMPLES as f64 * TS
        ),
    );
    let mut launch = Launch::start(&cfg);
    // Tick k is due k·Ts after the plant's clock starts (the line arrives a little later, so
    // ticks estimated from it are a little early: the checks below allow for it).
    let t0 = launch.wait_for("plant: real-time clock started", Duration::from_secs(60));
    let tick_at = |t: Instant| (t.saturating_duration_since(t0).as_secs_f64() / TS) as u64;
    // The swing controller first: the throw starts ~0.3 s in (it is stopped then and serves the
    // throw after SIGCONT); the catch controller when the arm is caught or at rest, both of
    // which are its laws again after SIGCONT; the plant last.
    let schedule = [
        ("swing_controller", 0.1),
        ("observer", 2.6),
        ("supervisor", 5.1),
        ("catch_controller", 7.6),
        ("plant", 10.1),
    ];
    let mut windows = vec![];
    for (name, at) in schedule {
        let due = t0 + Duration::from_secs_f64(at);
        std::thread::sleep(due.saturating_duration_since(Instant::now()));
        let pid = node_pid(name, &cfg);
        signal(pid, "-STOP");
        let stopped = Instant::now();
        launch.paused.push(pid);
        std::thread::sleep(PAUSE);
        signal(pid, "-CONT");
        let continued = Instant::now();
        launch.paused.retain(|p| *p != pid);
        windows.push((name, stopped, continued));
    }
    let ok = launch.wait(Duration::from_secs(60));
    let log = launch.log();
    let lines = launch.lines.lock().unwrap().clone();
    assert!(ok, "the launch failed:\n{log}");
    assert!(log.contains("launch: plant finished the scenario"), "{log}");
    assert!(
        !log.contains("FAILED") && !log.contains("restart"),
        "a node died:\n{log}"
    );
    assert_no_rustdds_thread_ended(&log);
    let gaps = reported_gaps(&lines);
    // What happened (shown with --nocapture or on failure).
    for (name, stopped, continued) in &windows {
        eprintln!(
            "paused {name} over ticks ~{}..{}",
            tick_at(*stopped),
            tick_at(*continued)
        );
    }
    for l in log.lines().filter(|l| {
        l.contains("without a fresh torque command")
            || l.contains("no torque command for")
            || l.contains("plant: loop latency")
    }) {
        eprintln!("{l}");
    }
    for (name, stopped, continued) in &windows {
        let (s, c) = (tick_at(*stopped), tick_at(*continued));
        // The gap caused by this pause: reported after SIGCONT, before the next pause, and
        // spanning the stop (ticks estimated from the wall clock, 0.2 s of slack).
        let caused = gaps.iter().find(|g| {
            g.arrived > *continued
                && g.arrived < *continued + PAUSE + Duration::from_millis(500)
                && g.from <= c + 200
                && g.to + 200 >= s
        });
        if let Some(g) = caused {
            assert_eq!(g.to + 1, g.resumed_at, "{g:?}");
            assert_eq!(g.to + 1 - g.from, g.samples, "{g:?}");
        }
        match (*name, caused) {
            // The plant's own pause: after SIGCONT it catches up the ticks it missed, at the
            // safe torque until its downstream nodes keep up; the gaps then say little.
            ("plant", _) => {}
            // Always on the command path: the driver held the safe torque for most of the stop.
            ("observer" | "supervisor", Some(g)) => assert!(
                g.ms >= 400.0,
                "{name} was stopped for {PAUSE:?}; the safe torque was held for {} ms only: {g:?}\n{log}",
                g.ms
            ),
            ("observer" | "supervisor", None) => panic!(
                "no safe-torque gap reported for the pause of {name} (ticks ~{s}..{c}); gaps {gaps:?}\n{log}"
            ),
            // A controller is on the command path only while the supervisor selects its laws,
            // which may begin late in its stop (a catch during the pause of the catch
            // controller): the gap is as long as that overlap, and it ends once it runs again.
            (_, Some(g)) => assert!(
                g.resumed_at + 200 >= c,
                "{name}'s commands resumed at tick {} while it was stopped until ~{c}: {g:?}\n{log}",
                g.resumed_at
            ),
            // A controller whose laws were not selected while it was stopped: no gap needed.
            _ => {}
        }
    }
    // Commands resumed from every node after its pause: each controller commanded after its
    // SIGCONT, and the last samples of the run were answered (plant, observer, supervisor).
    let sources = commands_by_source(&log);
    for (name, _, continued) in &windows {
        if name.ends_with("controller") {
            let last = sources
                .iter()
                .find(|(n, _, _)| n == name)
                .unwrap_or_else(|| panic!("no commands from {name}: {sources:?}"))
                .2;
            assert!(
                last > tick_at(*continued),
                "{name} sent no command after SIGCONT (tick ~{}): {sources:?}\n{log}",
                tick_at(*continued)
            );
        }
    }
    let newest = sources.iter().map(|s| s.2).max().unwrap();
    assert!(
        newest + 50 >= SAMPLES,
        "the end of the run was not commanded (newest command answers sample {newest} of {SAMPLES}):\n{log}"
    );
    // The plant's summary counts the pause among its long gaps and its safe-torque samples.
    let summary = log
        .lines()
        .find(|l| l.contains("plant: loop latency"))
        .unwrap();
    let stale: u64 = number(after(summary, "safe-torque samples "));
    let held: u64 = gaps.iter().map(|g| g.samples).sum();
    assert!(stale >= held, "{summary}");
    let long: u64 = number(after(summary, "(long gaps "));
    assert!(long >= 2, "{summary}");
}

/// Lockstep: the observer stopped for 2.5 s. Sim time waits for it: the plant holds the
/// sample, reports the stall while it lasts (every second) and when it ends, no sample times
/// out (no safe torque), every node goes on to the end, and the run is the offline run exactly
/// (jumps and final state).
#[test]
fn lockstep_graph_waits_for_a_stopped_observer_and_equals_the_offline_run() {
    let _g = serial();
    // The default scenario, 15 s, as a file the offline run reads too.
    let root = repo_root().canonicalize().unwrap();
    let scenario = scratch_dir("pause-ls-scenario").join("scenario.yaml");
    let text =
        std::fs::read_to_string(root.join("launch-configs/scenarios/swing-up-from-rest.yaml"))
            .unwrap()
            .replace("duration: 12.0", "duration: 15.0")
            .replace(
                "design: ../designs/p1.design.yaml",
                &format!(
                    "design: {}",
                    root.join("launch-configs/designs/p1.design.yaml").display()
                ),
            );
    std::fs::write(&scenario, text).unwrap();
    let cfg = launch_config(
        "pause-ls",
        &format!(
            "name: pause\nnamespace: /pendubot\nlocalhost_only: true\nclock: lockstep\nscenario: {}\n",
            scenario.display()
        ),
    );
    let mut launch = Launch::start(&cfg);
    // (The launcher brings the managed nodes up before sample 0.)
    launch.wait_for("starting at sample 0", Duration::from_secs(60));
    // Discovery and sample 0 take a moment; 30 000 lockstep samples take 5-15 s here.
    std::thread::sleep(Duration::from_millis(800));
    let pid = node_pid("observer", &cfg);
    signal(pid, "-STOP");
    launch.paused.push(pid);
    std::thread::sleep(Duration::from_millis(2500));
    signal(pid, "-CONT");
    launch.paused.clear();
    let ok = launch.wait(Duration::from_secs(90));
    let log = launch.log();
    assert!(ok, "the launch failed:\n{log}");
    assert!(log.contains("launch: plant finished the scenario"), "{log}");
    assert_no_rustdds_thread_ended(&log);
    let summary = log
        .lines()
        .find(|l| l.contains("plant: loop latency"))
        .unwrap_or_else(|| panic!("no plant summary:\n{log}"));
    for l in log.lines().filter(|l| l.contains("lockstep: sample")) {
        eprintln!("{l}");
    }
    eprintln!("{summary}");
    let timeouts: u64 = number(after(summary, "timeouts "));
    assert_eq!(
        timeouts, 0,
        "lockstep waits, it does not time out: {summary}\n{log}"
    );
    let stale: u64 = number(after(summary, "safe-torque samples "));
    assert_eq!(stale, 0, "{summary}");
    let stalls: u64 = number(after(summary, "stalls "));
    assert!(stalls >= 1, "the stop was a stall: {summary}");
    assert!(
        log.contains("has waited 2 s for its torque command"),
        "the stall is reported while it lasts:\n{log}"
    );
    assert!(log.contains("answered after a stall of 2."), "{log}");
    // Every node went on to the end (each reports its count of samples at exit).
    for node in ["observer", "supervisor"] {
        let line = log
            .lines()
            .find(|l| l.contains(&format!("{node}: ")) && l.contains(" samples, input hop"))
            .unwrap_or_else(|| panic!("no summary of {node}:\n{log}"));
        let n: u64 = number(after(line, &format!("{node}: ")));
        assert_eq!(n, 30_000, "{node} stepped every sample once: {line}");
    }
    // The offline run of the same scenario, exactly.
    let (off, _) = pendubot_json(&["sim", scenario.to_str().unwrap(), "--json", "--no-output"]);
    assert_eq!(
        logged_jumps(&log),
        offline_jumps(&off),
        "jumps differ from the offline run"
    );
    let fin: Vec<f64> = off["final_state"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    let line = log
        .lines()
        .find(|l| l.contains("plant: final true state ["))
        .unwrap_or_else(|| panic!("no final state:\n{log}"));
    let logged: Vec<f64> = after(line, "final true state [")
        .split_once(']')
        .unwrap()
        .0
        .split(", ")
        .map(|v| v.parse().unwrap())
        .collect();
    assert_eq!(logged, fin, "final state differs from the offline run");
}
