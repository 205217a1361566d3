//! `pendubot launch`: every process of a launch config — a container (`pendubot container
//! NAME`) or a node running alone (`pendubot node NAME`) — log lines prefixed with the process's
//! name, SIGINT and SIGTERM treated alike (SIGTERM to every
//! node, SIGKILL after the shutdown timeout), per-node restart policy, children that die with
//! the launcher (no orphans), and a non-zero exit when a process fails.

use crate::config::{LoadedLaunch, NodeKind, ProcessSpec, RestartPolicy};
use anyhow::{Context, Result};
use std::ffi::OsStr;
use std::io::{BufRead, BufReader};
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::Ordering;
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// How the launch ended.
#[derive(Debug, Clone, PartialEq)]
pub struct LaunchOutcome {
    /// The plant ran the scenario to its end.
    pub completed: bool,
    /// Nodes that failed (name, exit description).
    pub failures: Vec<(String, String)>,
    /// Stopped by SIGINT/SIGTERM.
    pub interrupted: bool,
}

impl LaunchOutcome {
    pub fn success(&self) -> bool {
        self.completed && self.failures.is_empty() && !self.interrupted
    }
}

struct Running {
    name: String,
    spec: ProcessSpec,
    /// It runs the plant (its end of run ends the launch).
    plant: bool,
    child: Child,
    restarts: u32,
}

/// The environment variable naming the file the launch's recorder creates once its
/// subscriptions have matched; the plant waits for it before sample 0 (see
/// [`wait_for_recorder`]).
pub const RECORD_READY_ENV: &str = "PENDUBOT_RECORD_READY";

impl Running {
    /// A helper process of the launch (the Foxglove bridge, the bag recorder): not a process of
    /// the graph, never restarted, its end never ends the launch.
    fn helper(name: &str, child: Child) -> Self {
        Self {
            name: name.into(),
            spec: ProcessSpec {
                name: name.into(),
                container: false,
                nodes: Vec::new(),
                restart: RestartPolicy::Never,
                max_restarts: 0,
                realtime_priority: None,
                cpu_affinity: None,
                lock_memory: false,
            },
            plant: false,
            child,
            restarts: 0,
        }
    }
}

/// `lifecycle`: Some(file) for the first start (the launcher drives the lifecycle and creates
/// the file once every managed node is up); None for a restart (the process brings its
/// managed nodes up itself).
fn spawn(
    exe: &Path,
    config: &Path,
    p: &ProcessSpec,
    ready: Option<&Path>,
    lifecycle: Option<&Path>,
    tx: &mpsc::Sender<String>,
) -> Result<Child> {
    let what = if p.container { "container" } else { "node" };
    let args = [
        OsStr::new(what),
        OsStr::new(&p.name),
        OsStr::new("--config"),
    ];
    // Set only by a recording launch: one inherited from the launcher's environment is cleared.
    let env: Vec<(&str, &OsStr)> = vec![
        (
            RECORD_READY_ENV,
            ready.map_or(OsStr::new(""), Path::as_os_str),
        ),
        (
            crate::bringup::MODE_ENV,
            OsStr::new(if lifecycle.is_some() { "launcher" } else { "self" }),
        ),
        (
            crate::bringup::READY_ENV,
            lifecycle.map_or(OsStr::new(""), Path::as_os_str),
        ),
    ];
    spawn_env(exe, &args, config, &p.name, &env, tx)
}

/// Before sample 0: when the launch records (the launcher set [`RECORD_READY_ENV`]), waits until
/// the recorder reports its subscriptions matched, at most `timeout`; an error names the file.
/// Returns false when `stop` was raised while waiting.
pub fn wait_for_recorder(timeout: Duration, stop: &std::sync::atomic::AtomicBool) -> Result<bool> {
    let Some(file) = std::env::var_os(RECORD_READY_ENV).filter(|f| !f.is_empty()) else {
        return Ok(true);
    };
    let file = PathBuf::from(file);
    let t0 = Instant::now();
    while !file.exists() {
        if stop.load(Ordering::Relaxed) {
            return Ok(false);
        }
        if t0.elapsed() > timeout {
            anyhow::bail!(
                "the launch records a bag, but the recorder did not report its subscriptions matched \
                 within {:.1} s (plant.startup_timeout_s; no {}): see the [record] log lines",
                timeout.as_secs_f64(),
                file.display()
            );
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    tracing::info!(
        "the recorder's subscriptions matched after {:.2} s: starting at sample 0",
        t0.elapsed().as_secs_f64()
    );
    Ok(true)
}

/// `exe ARGS CONFIG` with the log level, its output prefixed with `name`.
fn spawn_with(
    exe: &Path,
    args: &[&OsStr],
    config: &Path,
    name: &str,
    tx: &mpsc::Sender<String>,
) -> Result<Child> {
    spawn_env(exe, args, config, name, &[], tx)
}

/// As [`spawn_with`], with extra environment variables.
fn spawn_env(
    exe: &Path,
    args: &[&OsStr],
    config: &Path,
    name: &str,
    env: &[(&str, &OsStr)],
    tx: &mpsc::Sender<String>,
) -> Result<Child> {
    let mut cmd = Command::new(exe);
    cmd.args(args)
        .arg(config)
        .envs(env.iter().copied())
        .args(crate::logging::child_args())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .stdin(Stdio::null());
    // SAFETY: prctl is async-signal-safe; it makes the child receive SIGTERM when the launcher
    // dies, so a killed launcher leaves no orphans.
    unsafe {
        cmd.pre_exec(|| {
            libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM);
            Ok(())
        });
    }
    let mut child = cmd
        .spawn()
        .with_context(|| format!("cannot start node {name} ({})", exe.display()))?;
    let width = 16;
    for stream in [
        child
            .stdout
            .take()
            .map(|s| Box::new(s) as Box<dyn std::io::Read + Send>),
        child
            .stderr
            .take()
            .map(|s| Box::new(s) as Box<dyn std::io::Read + Send>),
    ]
    .into_iter()
    .flatten()
    {
        let tx = tx.clone();
        let prefix = format!("[{name:<width$}] ");
        std::thread::spawn(move || {
            for line in BufReader::new(stream).lines().map_while(Result::ok) {
                if tx.send(format!("{prefix}{line}")).is_err() {
                    break;
                }
            }
        });
    }
    Ok(child)
}

fn describe(status: std::process::ExitStatus) -> String {
    use std::os::unix::process::ExitStatusExt;
    match (status.code(), status.signal()) {
        (Some(c), _) => format!("exit code {c}"),
        (None, Some(s)) => format!("killed by signal {s}"),
        _ => "unknown exit".into(),
    }
}

/// Runs the graph of `config`; the plant's end of run ends the launch. Node log lines are
/// printed with their prefix.
pub fn launch(config: &Path, exe: &Path) -> Result<LaunchOutcome> {
    launch_with(config, exe, &mut |line| println!("{line}"))
}

/// As [`launch`], handing every log line to `sink`.
pub fn launch_with(config: &Path, exe: &Path, sink: &mut dyn FnMut(&str)) -> Result<LaunchOutcome> {
    launch_recording(config, exe, None, sink)
}

/// As [`launch_with`]; `record` (`pendubot launch --record BAG`) records into that bag
/// directory, overriding `record.path` of the config (its `record.topics` are kept; all topics
/// without a `record:` key).
pub fn launch_recording(
    config: &Path,
    exe: &Path,
    record: Option<&Path>,
    sink: &mut dyn FnMut(&str),
) -> Result<LaunchOutcome> {
    let loaded = LoadedLaunch::load(config)?;
    // Validate the whole setup once here, so a bad scenario (or parameter file) fails before
    // anything starts.
    let setup = crate::graph::Setup::load(config)?;
    crate::bringup::validate_files(&setup)?;
    drop(setup);
    let stop = crate::stop_flag()?;
    let cfg = &loaded.config;
    let config: PathBuf = config
        .canonicalize()
        .unwrap_or_else(|_| config.to_path_buf());
    let (tx, rx) = mpsc::channel::<String>();
    // The recorder (`record:` key or --record) before everything else: not a node of the graph,
    // stopped last so it has every sample; the plant waits for its ready file before sample 0.
    let bag: Option<PathBuf> = record
        .map(Path::to_path_buf)
        .or_else(|| loaded.record_path());
    let mut recorder: Option<(Child, PathBuf)> = None;
    if let Some(bag) = &bag {
        if bag.exists()
            && std::fs::read_dir(bag)
                .map(|mut d| d.next().is_some())
                .unwrap_or(true)
        {
            anyhow::bail!(
                "record: the bag directory {} exists and is not empty",
                bag.display()
            );
        }
        let ready = std::env::temp_dir().join(format!(
            "pendubot-record-ready-{}-{}",
            std::process::id(),
            std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0, |d| d.subsec_nanos())
        ));
        let _ = std::fs::remove_file(&ready);
        let ns = cfg.namespace.trim_end_matches('/');
        let mut args: Vec<std::ffi::OsString> = vec!["bag".into(), "record".into()];
        let topics = cfg
            .record
            .as_ref()
            .map(|r| r.topics.clone())
            .unwrap_or_default();
        if topics.is_empty() {
            args.push("--all".into());
            // Ready once the loop topics are matched (the other topics are picked up as found).
            for t in [
                "joint_states",
                "state_estimate",
                "supervisor/status",
                "torque_command",
            ] {
                args.push("--wait-for".into());
                args.push(format!("{ns}/{t}").into());
            }
        } else {
            args.extend(topics.iter().map(Into::into));
        }
        args.extend([
            "-o".into(),
            bag.as_os_str().to_owned(),
            "--ready-file".into(),
            ready.as_os_str().to_owned(),
            "--config".into(),
        ]);
        let args: Vec<&OsStr> = args.iter().map(|a| a.as_os_str()).collect();
        sink(&format!("launch: recording into {}", bag.display()));
        recorder = Some((spawn_with(exe, &args, &config, "record", &tx)?, ready));
    }
    let ready = recorder.as_ref().map(|(_, r)| r.clone());
    // The Foxglove bridge (`foxglove:` key) first, so it sees the graph come up. It is not a
    // node of the graph: its failure is reported, but never stops the run.
    let mut bridge = match &cfg.foxglove {
        Some(_) => Some(spawn_with(
            exe,
            &[OsStr::new("foxglove"), OsStr::new("--config")],
            &config,
            "foxglove",
            &tx,
        )?),
        None => None,
    };
    let mut bridge_failure: Option<String> = None;
    let mut running: Vec<Running> = Vec::new();
    // The plant's process last: the others are listening when sample 0 goes out.
    let has_plant = |p: &ProcessSpec| {
        p.nodes
            .iter()
            .any(|n| cfg.nodes.get(n).is_some_and(|s| s.kind == NodeKind::Plant))
    };
    let mut order = cfg.processes();
    order.sort_by_key(|p| has_plant(p));
    // The lifecycle bring-up: the plant starts sample 0 once this file exists.
    let lifecycle_ready = std::env::temp_dir().join(format!(
        "pendubot-lifecycle-ready-{}-{}",
        std::process::id(),
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.subsec_nanos())
    ));
    let _ = std::fs::remove_file(&lifecycle_ready);
    // A permissive secured launch (`security.enforce: false`) may have processes that joined
    // without security, which the launcher's secured participant cannot reach: there every
    // process brings its own managed nodes up (as a restarted one does).
    let drive = crate::security::keystore_of(Some(&loaded))?.is_none_or(|(_, enforce)| enforce);
    if !drive {
        sink("launch: lifecycle: permissive DDS Security: each process configures and activates its own managed nodes");
    }
    let lifecycle_file = drive.then_some(lifecycle_ready.as_path());
    for p in order {
        running.push(Running {
            name: p.name.clone(),
            plant: has_plant(&p),
            child: spawn(exe, &config, &p, ready.as_deref(), lifecycle_file, &tx)?,
            spec: p,
            restarts: 0,
        });
    }
    // Configure → activate every managed node over its lifecycle services, off this thread.
    let (up_tx, up_rx) = mpsc::channel::<Result<(), String>>();
    if drive {
        let (config, tx, stop) = (config.clone(), tx.clone(), stop.clone());
        std::thread::Builder::new()
            .name("lifecycle".into())
            .spawn(move || {
                let log = |line: String| {
                    let _ = tx.send(line);
                };
                let r = crate::bringup::bring_up(&config, &log, &stop).map_err(|e| format!("{e:#}"));
                let _ = up_tx.send(r);
            })
            .context("cannot start the lifecycle bring-up thread")?;
    }
    let mut brought_up = !drive;
    sink(&format!(
        "launch: {} — {} nodes in {} processes ({} layout) in {} ({:?} clock)",
        cfg.name,
        cfg.nodes.len(),
        running.len(),
        cfg.layout_name(),
        cfg.namespace,
        cfg.clock
    ));
    let mut outcome = LaunchOutcome {
        completed: false,
        failures: vec![],
        interrupted: false,
    };
    'supervise: loop {
        while let Ok(line) = rx.recv_timeout(Duration::from_millis(20)) {
            sink(&line);
            if stop.load(Ordering::Relaxed) {
                break;
            }
        }
        if stop.load(Ordering::Relaxed) {
            outcome.interrupted = true;
            sink("launch: signal received, stopping all nodes");
            break;
        }
        if !brought_up {
            match up_rx.try_recv() {
                Ok(Ok(())) => {
                    brought_up = true;
                    if let Err(e) = std::fs::write(&lifecycle_ready, b"up\n") {
                        sink(&format!("launch: cannot write {}: {e}", lifecycle_ready.display()));
                        outcome.failures.push(("lifecycle".into(), e.to_string()));
                        break 'supervise;
                    }
                    sink("launch: lifecycle: every managed node is at its target state: the plant starts");
                }
                Ok(Err(why)) => {
                    sink(&format!("launch: {why}: stopping"));
                    outcome.failures.push(("lifecycle".into(), why));
                    break 'supervise;
                }
                Err(mpsc::TryRecvError::Empty) => {}
                Err(mpsc::TryRecvError::Disconnected) => {
                    outcome.failures.push(("lifecycle".into(), "the bring-up thread ended without a result".into()));
                    break 'supervise;
                }
            }
        }
        if let Some((r, _)) = recorder.as_mut() {
            if let Ok(Some(status)) = r.try_wait() {
                // Without its recorder the run is not what was asked for: stop.
                let why = describe(status);
                sink(&format!("launch: the recorder exited ({why}): stopping"));
                outcome.failures.push(("record".into(), why));
                recorder = None;
                break 'supervise;
            }
        }
        if let Some(b) = bridge.as_mut() {
            if let Ok(Some(status)) = b.try_wait() {
                let why = describe(status);
                sink(&format!(
                    "launch: the foxglove bridge exited ({why}); the graph keeps running"
                ));
                bridge = None;
                if !status.success() {
                    bridge_failure = Some(why);
                }
            }
        }
        let mut i = 0;
        while i < running.len() {
            let r = &mut running[i];
            let status = match r.child.try_wait() {
                Ok(Some(s)) => s,
                Ok(None) => {
                    i += 1;
                    continue;
                }
                Err(e) => {
                    outcome
                        .failures
                        .push((r.name.clone(), format!("cannot wait: {e}")));
                    break 'supervise;
                }
            };
            let spec = &r.spec;
            let what = if spec.container { "container" } else { "node" };
            if r.plant && status.success() {
                outcome.completed = true;
                sink(&format!("launch: {} finished the scenario", r.name));
                running.remove(i);
                break 'supervise;
            }
            let why = describe(status);
            if spec.restart == RestartPolicy::OnFailure
                && !status.success()
                && r.restarts < spec.max_restarts
            {
                r.restarts += 1;
                sink(&format!(
                    "launch: {what} {} failed ({why}); restart {}/{}",
                    r.name, r.restarts, spec.max_restarts
                ));
                r.child = spawn(exe, &config, spec, ready.as_deref(), None, &tx)?;
                i += 1;
                continue;
            }
            sink(&format!(
                "launch: {what} {} exited ({why}){}",
                r.name,
                if status.success() { "" } else { ": FAILED" }
            ));
            if !status.success() || r.plant {
                outcome.failures.push((r.name.clone(), why));
            }
            running.remove(i);
            if !outcome.failures.is_empty() {
                break 'supervise;
            }
        }
    }
    let _ = std::fs::remove_file(&lifecycle_ready);
    if let Some(child) = bridge {
        // Not a process of the graph: never restarted, its end never ends the launch.
        running.push(Running::helper("foxglove", child));
    }
    if let Some(why) = bridge_failure {
        outcome.failures.push(("foxglove".into(), why));
    }
    shutdown(
        &mut running,
        Duration::from_secs_f64(cfg.shutdown_timeout_s),
        &rx,
        &mut outcome,
        sink,
    );
    if let Some((child, ready)) = recorder {
        // Last, once the graph has stopped: everything published is in its queues; SIGTERM
        // finalizes the bag.
        let mut last = vec![Running::helper("record", child)];
        std::thread::sleep(Duration::from_millis(100));
        shutdown(
            &mut last,
            Duration::from_secs_f64(cfg.shutdown_timeout_s.max(10.0)),
            &rx,
            &mut outcome,
            sink,
        );
        let _ = std::fs::remove_file(ready);
        if let Some(bag) = &bag {
            sink(&format!("launch: bag written to {}", bag.display()));
        }
    }
    Ok(outcome)
}

fn shutdown(
    running: &mut Vec<Running>,
    timeout: Duration,
    rx: &mpsc::Receiver<String>,
    outcome: &mut LaunchOutcome,
    sink: &mut dyn FnMut(&str),
) {
    for r in running.iter() {
        unsafe {
            libc::kill(r.child.id() as i32, libc::SIGTERM);
        }
    }
    let t0 = Instant::now();
    while !running.is_empty() {
        while let Ok(line) = rx.try_recv() {
            sink(&line);
        }
        running.retain_mut(|r| match r.child.try_wait() {
            Ok(Some(s)) => {
                if !s.success() && !outcome.interrupted {
                    use std::os::unix::process::ExitStatusExt;
                    // Exiting through our own SIGTERM is a clean stop.
                    if s.signal() != Some(libc::SIGTERM) {
                        outcome.failures.push((r.name.clone(), describe(s)));
                    }
                }
                false
            }
            Ok(None) => true,
            Err(_) => false,
        });
        if t0.elapsed() > timeout {
            for r in running.iter_mut() {
                sink(&format!(
                    "launch: {} {} did not stop within {:.1} s: SIGKILL",
                    if r.spec.container {
                        "container"
                    } else {
                        "node"
                    },
                    r.name,
                    timeout.as_secs_f64()
                ));
                let _ = r.child.kill();
                let _ = r.child.wait();
            }
            running.clear();
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    // Drain the last lines.
    std::thread::sleep(Duration::from_millis(50));
    while let Ok(line) = rx.try_recv() {
        sink(&line);
    }
}
