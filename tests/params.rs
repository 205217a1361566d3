//! Issue 15: ROS 2 parameters of the running graph, changed live in lockstep.
//!
//! One lockstep launch whose plant waits (`startup_delay_s`) while `pendubot param` — a client
//! of the standard rcl_interfaces services — lists, describes, gets and sets parameters:
//! read-only and invalid values are refused with the config file's reasons and change nothing;
//! a supervisor threshold, the observer gains and κ_e's gain are set to take effect at sample 0
//! (`--at 0`), catch weights (LQR gains recomputed off the loop) and a lower torque limit at
//! t = 11 s. The run's jumps must equal the offline run of the scenario edited to those values
//! (the t = 0 changes went through the loop exactly at sample 0), and the log names the sample
//! each change took effect at. `param dump` → `param load` round trips.

mod common;
use common::*;
use std::process::Command;

/// One graph at a time (the lifecycle test's command timeout is short).
static ONE_GRAPH_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn serial() -> std::sync::MutexGuard<'static, ()> {
    ONE_GRAPH_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner())
}

fn section<'a>(log: &'a str, tag: &str) -> &'a str {
    let start = format!("=== {tag}\n");
    let i = log.find(&start).unwrap_or_else(|| panic!("no section {tag} in:\n{log}")) + start.len();
    let rest = &log[i..];
    &rest[..rest.find("=== ").unwrap_or(rest.len())]
}

#[test]
fn parameters_change_live_at_a_deterministic_sample() {
    let _g = serial();
    let dir = scratch_dir("params");
    let root = repo_root().canonicalize().unwrap();
    let design = root.join("launch-configs/designs/p1.design.yaml");
    // The scenario as run live: the default swing-up, high-gain observer (default).
    let base = std::fs::read_to_string(root.join("launch-configs/scenarios/swing-up-from-rest.yaml"))
        .unwrap()
        .replace("design: ../designs/p1.design.yaml", &format!("design: {}", design.display()));
    let sc = dir.join("scenario.yaml");
    std::fs::write(&sc, &base).unwrap();
    let cfg = dir.join("launch.yaml");
    std::fs::write(
        &cfg,
        format!(
            "name: params\nnamespace: /pendubot\nlocalhost_only: true\nclock: lockstep\nscenario: {}\nplant: {{ startup_delay_s: 30.0 }}\n",
            sc.display()
        ),
    )
    .unwrap();
    let exe = env!("CARGO_BIN_EXE_pendubot");
    let c = cfg.display();
    let d = dir.display();
    let p = |args: &str| format!("{exe} param --config {c} {args} 2>&1; echo \"exit=$?\"");
    let script = [
        format!("{exe} launch {c} > {d}/launch.log 2>&1 & LAUNCH=$!"),
        // Until the launcher has brought the managed nodes up (configure -> activate).
        format!("i=0; while ! grep -q 'every managed node is at its target state' {d}/launch.log 2>/dev/null && [ $i -lt 600 ]; do sleep 0.1; i=$((i+1)); done"),
        "echo '=== list'".into(),
        p("list supervisor"),
        "echo '=== get'".into(),
        p("get supervisor thresholds.c_r"),
        "echo '=== describe'".into(),
        p("describe supervisor thresholds.c_u ts"),
        "echo '=== readonly'".into(),
        p("set supervisor ts 0.001"),
        "echo '=== invalid'".into(),
        p("set supervisor thresholds.c_r_exit 0.1"),
        "echo '=== basin'".into(),
        p("set supervisor thresholds.c_u 0.05"),
        "echo '=== observer_ro'".into(),
        p("set observer observer.kind finite_difference"),
        "echo '=== limit_up'".into(),
        p("set catch_controller torque_limit 20.0"),
        "echo '=== set_c_r'".into(),
        p("set supervisor thresholds.c_r 0.15 --at 0"),
        "echo '=== set_eps'".into(),
        p("set observer observer.epsilon 0.02 --at 0"),
        "echo '=== set_lambda'".into(),
        p("set swing_controller energy_removal_gain 0.3 --at 0"),
        "echo '=== set_weights'".into(),
        p("set catch_controller catch_weights.q '[20.0, 5.0, 5.0, 3.0]' --at 11"),
        "echo '=== set_limit'".into(),
        p("set catch_controller torque_limit 8.0 --at 11.5"),
        "echo '=== past'".into(),
        p("set catch_controller torque_limit 7.0 --at 11.0"),
        "echo '=== dump'".into(),
        p(&format!("dump supervisor --output {d}/supervisor.yaml")),
        "echo '=== load'".into(),
        p(&format!("load supervisor {d}/supervisor.yaml")),
        "echo '=== get2'".into(),
        p("get supervisor thresholds.c_r"),
        "echo '=== end'".into(),
        "wait $LAUNCH; echo launch=$?".into(),
    ]
    .join("\n");
    let out = Command::new(repo_root().join("tools/netns-run"))
        .args(["sh", "-c", &script])
        .current_dir(repo_root())
        .output()
        .expect("netns-run runs");
    let log = String::from_utf8_lossy(&out.stdout).to_string() + &String::from_utf8_lossy(&out.stderr);
    let launch = std::fs::read_to_string(dir.join("launch.log")).unwrap_or_default();
    let all = format!("{log}\n--- launch.log ---\n{launch}");
    assert!(log.contains("launch=0"), "{all}");

    let list = section(&log, "list");
    for n in ["thresholds.c_u", "thresholds.c_r", "timers.t_calib", "ts", "apply_at", "plant.theta"] {
        assert!(list.lines().any(|l| l == format!("  {n}")), "{n} not listed:\n{all}");
    }
    let design_c_r = {
        let d: serde_yaml::Value = serde_yaml::from_str(&std::fs::read_to_string(&design).unwrap()).unwrap();
        d["supervisor"]["thresholds"]["c_r"].as_f64().unwrap()
    };
    assert_eq!(section(&log, "get").trim(), format!("Double value is: {design_c_r:?}\nexit=0"), "{all}");
    let desc = section(&log, "describe");
    assert!(desc.contains("Parameter name: thresholds.c_u\n  Type: double\n"), "{all}");
    assert!(desc.contains("Parameter name: ts\n  Type: double\n"), "{all}");
    assert!(desc.contains("    Read only: true"), "{all}");
    assert!(section(&log, "readonly").starts_with("Setting parameter failed: parameter 'ts' is read-only: "), "{all}");
    assert!(section(&log, "readonly").contains("exit=1"), "{all}");
    assert!(
        section(&log, "invalid").contains(&format!(
            "Setting parameter failed: controller.supervisor.thresholds: c_r_exit = 0.1 must exceed c_r = {design_c_r} (hysteresis); nothing changed"
        )),
        "{all}"
    );
    assert!(section(&log, "basin").contains("outside the design's verified basin"), "{all}");
    assert!(section(&log, "observer_ro").contains("read-only: the observer kind is fixed"), "{all}");
    assert!(section(&log, "limit_up").contains("may only be lowered"), "{all}");
    for s in ["set_c_r", "set_eps", "set_lambda", "set_weights", "set_limit"] {
        assert_eq!(section(&log, s).trim(), "Set parameter successful\nexit=0", "{s}:\n{all}");
    }
    assert!(section(&log, "past").contains("a change for sample 23000 is pending"), "{all}");
    let dumped = std::fs::read_to_string(dir.join("supervisor.yaml")).unwrap();
    assert!(dumped.starts_with("/pendubot/supervisor:\n  ros__parameters:\n"), "{dumped}");
    assert!(dumped.contains("c_r: 0.15"), "{dumped}");
    let load = section(&log, "load");
    assert!(load.contains("Set parameter thresholds.c_r successful"), "{all}");
    assert!(!load.contains("failed"), "{all}");
    assert!(load.contains("read-only parameters left as they are"), "{all}");
    assert_eq!(section(&log, "get2").trim(), "Double value is: 0.15\nexit=0", "{all}");

    // Each change logged with the sample it took effect at.
    for (node, what, k) in [
        ("supervisor", "thresholds.c_r = 0.15", 0),
        ("observer", "observer.epsilon = 0.02", 0),
        ("swing_controller", "energy_removal_gain = 0.3", 0),
        ("catch_controller", "catch_weights.q = [20.0, 5.0, 5.0, 3.0]", 22000),
        ("catch_controller", "torque_limit = 8", 23000),
    ] {
        let want = format!("({what}) took effect at sample {k} ");
        assert!(
            launch.lines().any(|l| l.contains(&format!("/pendubot/{node}: parameter change #")) && l.contains(&want)),
            "no '{want}' of {node}:\n{all}"
        );
    }
    // The t = 0 changes entered the loop at sample 0: the jumps are the offline run's with
    // those values in the scenario (the catch-weight and limit changes come after the last jump).
    let mut edited: serde_yaml::Value = serde_yaml::from_str(&base).unwrap();
    let d: serde_yaml::Value = serde_yaml::from_str(&std::fs::read_to_string(&design).unwrap()).unwrap();
    let mut sup = d["supervisor"].clone();
    sup["thresholds"]["c_r"] = serde_yaml::Value::from(0.15);
    edited["controller"]["supervisor"] = sup;
    edited["controller"]["energy_removal_gain"] = serde_yaml::Value::from(0.3);
    edited["controller"]["observer"] = serde_yaml::from_str("{kind: high_gain, epsilon: 0.02}").unwrap();
    let off_sc = dir.join("offline.yaml");
    std::fs::write(&off_sc, serde_yaml::to_string(&edited).unwrap()).unwrap();
    let (off, _) = pendubot_json(&["sim", off_sc.to_str().unwrap(), "--json", "--no-output"]);
    let (unchanged, _) = pendubot_json(&["sim", sc.to_str().unwrap(), "--json", "--no-output"]);
    let live = logged_jumps(&launch);
    assert!(!live.is_empty(), "{all}");
    assert_eq!(live, offline_jumps(&off), "live jumps differ from the edited offline run:\n{all}");
    assert_ne!(
        offline_jumps(&off),
        offline_jumps(&unchanged),
        "the changes make no difference to the jumps: the test would not see them"
    );
    if let Some(last) = live.last() {
        assert!(last.0.parse::<f64>().unwrap() < 11.0, "a jump after the t = 11 s changes: {last:?}");
    }
}

/// Lifecycle of a controller: `pendubot lifecycle` (a client of the lifecycle_msgs services)
/// reads the state, lists the transitions, is refused a transition not available, deactivates
/// the catch controller; for the whole run it then computes nothing and every sample of its
/// laws gets the plant's safe torque after the command timeout.
#[test]
fn a_deactivated_controller_sends_nothing_and_the_plant_applies_safe_torque() {
    let _g = serial();
    let dir = scratch_dir("lifecycle");
    let root = repo_root().canonicalize().unwrap();
    let cfg = dir.join("launch.yaml");
    std::fs::write(
        &cfg,
        format!(
            "name: lifecycle\nnamespace: /pendubot\nlocalhost_only: true\nclock: lockstep\nduration: 0.25\nscenario: {}/launch-configs/scenarios/swing-up-from-rest.yaml\nplant: {{ startup_delay_s: 12.0, command_timeout_s: 0.05, retry_interval_s: 0.01 }}\n",
            root.display()
        ),
    )
    .unwrap();
    let exe = env!("CARGO_BIN_EXE_pendubot");
    let c = cfg.display();
    let d = dir.display();
    let l = |args: &str| format!("{exe} lifecycle --config {c} {args} 2>&1; echo \"exit=$?\"");
    let script = [
        format!("{exe} launch {c} > {d}/launch.log 2>&1 & LAUNCH=$!"),
        // Until the launcher has brought the managed nodes up (configure -> activate).
        format!("i=0; while ! grep -q 'every managed node is at its target state' {d}/launch.log 2>/dev/null && [ $i -lt 600 ]; do sleep 0.1; i=$((i+1)); done"),
        "echo '=== get'".into(),
        l("get catch_controller"),
        "echo '=== list'".into(),
        l("list catch_controller"),
        "echo '=== refused'".into(),
        l("set catch_controller configure"),
        "echo '=== deactivate'".into(),
        l("set catch_controller deactivate"),
        "echo '=== get2'".into(),
        l("get catch_controller"),
        "echo '=== end'".into(),
        "wait $LAUNCH; echo launch=$?".into(),
    ]
    .join("\n");
    let out = Command::new(repo_root().join("tools/netns-run"))
        .args(["sh", "-c", &script])
        .current_dir(repo_root())
        .output()
        .expect("netns-run runs");
    let log = String::from_utf8_lossy(&out.stdout).to_string() + &String::from_utf8_lossy(&out.stderr);
    let launch = std::fs::read_to_string(dir.join("launch.log")).unwrap_or_default();
    let all = format!("{log}\n--- launch.log ---\n{launch}");
    assert!(log.contains("launch=0"), "{all}");
    assert_eq!(section(&log, "get").trim(), "active [3]\nexit=0", "{all}");
    let list = section(&log, "list");
    assert!(list.contains("- deactivate [4]\n\tStart: active\n\tGoal: inactive"), "{all}");
    assert!(list.contains("- shutdown [7]"), "{all}");
    assert_eq!(section(&log, "refused").trim(), "Transitioning failed\nexit=1", "{all}");
    assert_eq!(section(&log, "deactivate").trim(), "Transitioning successful\nexit=0", "{all}");
    assert_eq!(section(&log, "get2").trim(), "inactive [2]\nexit=0", "{all}");
    assert!(launch.contains("/pendubot/catch_controller: lifecycle: configure: unconfigured -> inactive"), "{all}");
    assert!(launch.contains("/pendubot/catch_controller: lifecycle: activate: inactive -> active"), "{all}");
    assert!(launch.contains("/pendubot/catch_controller: lifecycle: deactivate: active -> inactive"), "{all}");
    // The catch controller stepped nothing; every sample not served by the swing controller
    // timed out to the safe torque.
    let count = |line_has: &str, before: &str| -> u64 {
        let line = launch
            .lines()
            .find(|l| l.contains(line_has))
            .unwrap_or_else(|| panic!("no line with {line_has}:\n{all}"));
        let head = line.split(before).next().unwrap();
        head.rsplit(|ch: char| !ch.is_ascii_digit()).find(|t| !t.is_empty()).unwrap().parse().unwrap()
    };
    assert!(launch.contains("catch_controller: 0 samples,"), "{all}");
    let swing = count("swing_controller: ", " samples, input hop");
    let plant_line = launch.lines().find(|l| l.contains("plant: loop latency")).unwrap_or_else(|| panic!("{all}"));
    let timeouts: u64 = plant_line.split("timeouts ").nth(1).unwrap().split(',').next().unwrap().trim().parse().unwrap();
    assert!(timeouts > 0, "{all}");
    assert_eq!(timeouts + swing, 500, "{all}");
}

/// Issue 15's goal: an independent DDS implementation (Cyclone DDS through its Python bindings,
/// not our code) with the exact ROS 2 service names and types lists, gets and sets a supervisor
/// threshold (an invalid one refused with the config file's reason) and deactivates the catch
/// controller; the graph reacts as documented (the change logged at its sample, the catch laws'
/// samples at the safe torque).
#[test]
fn an_independent_dds_peer_uses_the_ros2_services() {
    let Some(py) = cyclone_python() else {
        println!("SKIPPED: no Python with cyclonedds (pip install cyclonedds; tools/test installs it)");
        return;
    };
    let _g = serial();
    let dir = scratch_dir("peer");
    let root = repo_root().canonicalize().unwrap();
    let cfg = dir.join("launch.yaml");
    std::fs::write(
        &cfg,
        format!(
            "name: peer\nnamespace: /pendubot\nlocalhost_only: true\nclock: lockstep\nduration: 0.25\nscenario: {}/launch-configs/scenarios/swing-up-from-rest.yaml\nplant: {{ startup_delay_s: 15.0, command_timeout_s: 0.05, retry_interval_s: 0.01 }}\n",
            root.display()
        ),
    )
    .unwrap();
    let exe = env!("CARGO_BIN_EXE_pendubot");
    let uri = CYCLONE_LOOPBACK_URI;
    let script = format!(
        "{exe} launch {c} > {d}/launch.log 2>&1 & L=$!\ni=0; while ! grep -q 'every managed node is at its target state' {d}/launch.log 2>/dev/null && [ $i -lt 600 ]; do sleep 0.1; i=$((i+1)); done\nCYCLONEDDS_URI='{uri}' timeout 60 {py} {peer} /pendubot > {d}/peer.json 2> {d}/peer.err; echo peer=$?\nwait $L; echo launch=$?\n",
        c = cfg.display(),
        d = dir.display(),
        peer = root.join("tests/ros2_service_peer.py").display()
    );
    let out = Command::new(repo_root().join("tools/netns-run"))
        .args(["sh", "-c", &script])
        .current_dir(repo_root())
        .output()
        .expect("netns-run runs");
    let log = String::from_utf8_lossy(&out.stdout).to_string() + &String::from_utf8_lossy(&out.stderr);
    let launch = std::fs::read_to_string(dir.join("launch.log")).unwrap_or_default();
    let peer = std::fs::read_to_string(dir.join("peer.json")).unwrap_or_default();
    let err = std::fs::read_to_string(dir.join("peer.err")).unwrap_or_default();
    let all = format!("{log}\n--- peer ---\n{peer}{err}\n--- launch.log ---\n{launch}");
    assert!(log.contains("peer=0") && log.contains("launch=0"), "{all}");
    let v: serde_json::Value = serde_json::from_str(&peer).unwrap_or_else(|e| panic!("{e}: {all}"));
    let names: Vec<&str> = v["list"].as_array().unwrap().iter().map(|n| n.as_str().unwrap()).collect();
    assert!(names.contains(&"thresholds.c_r") && names.contains(&"timers.t_calib"), "{all}");
    assert_eq!(v["get_c_r"], 0.2, "{all}");
    assert_eq!(v["set"][0], serde_json::json!([true, ""]), "{all}");
    assert_eq!(
        v["set"][1],
        serde_json::json!([false, "controller.supervisor.thresholds: c_r_exit = 0.1 must exceed c_r = 0.15 (hysteresis); nothing changed"]),
        "{all}"
    );
    assert_eq!(v["get_c_r_after"], 0.15, "{all}");
    assert_eq!(v["deactivate"], true, "{all}");
    assert!(launch.contains("/pendubot/supervisor: parameter change #1 (thresholds.c_r = 0.15) took effect at sample 0"), "{all}");
    assert!(launch.contains("/pendubot/catch_controller: lifecycle: deactivate: active -> inactive"), "{all}");
    assert!(launch.contains("catch_controller: 0 samples,"), "{all}");
    let plant_line = launch.lines().find(|l| l.contains("plant: loop latency")).unwrap_or_else(|| panic!("{all}"));
    let timeouts: u64 = plant_line.split("timeouts ").nth(1).unwrap().split(',').next().unwrap().trim().parse().unwrap();
    let commands: u64 = plant_line.split("commands ").nth(1).unwrap().split(',').next().unwrap().trim().parse().unwrap();
    assert!(timeouts > 0, "{all}");
    assert_eq!(timeouts + commands, 500, "{all}");
}

/// The plant's final true state (bit for bit).
fn logged_final_state(log: &str) -> Vec<f64> {
    let line = log
        .lines()
        .find(|l| l.contains("plant: final true state"))
        .unwrap_or_else(|| panic!("no final state in:\n{log}"));
    let inner = line.split_once("final true state [").unwrap().1.split_once(']').unwrap().0;
    inner.split(", ").map(|v| v.parse().unwrap()).collect()
}

/// The plant's setpoint lines: (target, commanded_at_s, reached_at_s, held).
fn logged_setpoints(log: &str) -> Vec<(String, f64, Option<f64>, bool)> {
    log.lines()
        .filter_map(|l| l.split_once("plant: setpoint ").map(|(_, r)| r))
        .map(|r| {
            let f: Vec<&str> = r.split_whitespace().collect();
            assert_eq!(f.len(), 7, "setpoint line: {r}");
            (f[0].to_string(), f[2].parse().unwrap(), f[4].parse().ok(), f[6] == "true")
        })
        .collect()
}

/// Issue 15, the MPC node: seed 004's unified graph (the NMPC alone on mpc_controller),
/// lockstep. `pendubot param` describes the NMPC's parameters, is refused a read-only one, an
/// out-of-range horizon, weights not positive definite and a broken hysteresis with the config
/// file's reasons, then changes the swing weights at t = 2.5 s and the horizon (100 → 80) at
/// t = 5.5 s, mid-swing to ↑↑. Each change's controller is built off the loop and swapped in at exactly its sample,
/// warm-started from the running plan; the run then equals, bit for bit (final state, setpoints),
/// the offline run of the scenario with `controller.nmpc_changes` at those times, which differs
/// from the unchanged run. No lockstep sample times out.
#[test]
fn nmpc_weights_and_horizon_change_live_at_a_deterministic_sample() {
    let _g = serial();
    let dir = scratch_dir("params-mpc");
    let root = repo_root().canonicalize().unwrap();
    let design = root.join("launch-configs/designs/p1.design.yaml");
    let base = std::fs::read_to_string(root.join("launch-configs/scenarios/seed004-unforced.yaml"))
        .unwrap()
        .replace("design: ../designs/p1.design.yaml", &format!("design: {}", design.display()));
    let sc = dir.join("scenario.yaml");
    std::fs::write(&sc, &base).unwrap();
    let launch_yaml = std::fs::read_to_string(root.join("launch-configs/seed004-unforced.yaml")).unwrap();
    let nodes = &launch_yaml[launch_yaml.find("nodes:").unwrap()..];
    let cfg = dir.join("launch.yaml");
    std::fs::write(
        &cfg,
        format!(
            "name: params-mpc\nnamespace: /pendubot\nlocalhost_only: true\nclock: lockstep\nscenario: {}\nplant: {{ startup_delay_s: 25.0 }}\n{nodes}",
            sc.display()
        ),
    )
    .unwrap();
    let q = "[300.0, 300.0, 1.0, 200.0, 200.0, 1.0, 1.5]";
    let exe = env!("CARGO_BIN_EXE_pendubot");
    let c = cfg.display();
    let d = dir.display();
    let p = |args: &str| format!("{exe} param --config {c} {args} 2>&1; echo \"exit=$?\"");
    let script = [
        format!("{exe} launch {c} > {d}/launch.log 2>&1 & LAUNCH=$!"),
        "sleep 1.5".into(),
        "echo '=== describe'".into(),
        p("describe mpc_controller nmpc.horizon nmpc.swing.q"),
        "echo '=== readonly'".into(),
        p("set mpc_controller nmpc.ts 0.02"),
        "echo '=== horizon_bad'".into(),
        p("set mpc_controller nmpc.horizon 1"),
        "echo '=== not_pd'".into(),
        p("set mpc_controller nmpc.swing.q '[200.0, 0.0, 1.0, 200.0, 200.0, 1.0, 1.5]'"),
        "echo '=== hysteresis'".into(),
        p("set mpc_controller nmpc.switch_exit_radius 0.1"),
        "echo '=== set_q'".into(),
        p(&format!("set mpc_controller nmpc.swing.q '{q}' --at 2.5")),
        "echo '=== set_horizon'".into(),
        p("set mpc_controller nmpc.horizon 80 --at 5.5"),
        "echo '=== get_horizon'".into(),
        p("get mpc_controller nmpc.horizon"),
        "echo '=== get_terminal'".into(),
        p("get mpc_controller nmpc.swing.terminal"),
        "echo '=== end'".into(),
        "wait $LAUNCH; echo launch=$?".into(),
    ]
    .join("\n");
    let out = Command::new(repo_root().join("tools/netns-run"))
        .args(["sh", "-c", &script])
        .current_dir(repo_root())
        .output()
        .expect("netns-run runs");
    let log = String::from_utf8_lossy(&out.stdout).to_string() + &String::from_utf8_lossy(&out.stderr);
    let launch = std::fs::read_to_string(dir.join("launch.log")).unwrap_or_default();
    let all = format!("{log}\n--- launch.log ---\n{launch}");
    assert!(log.contains("launch=0"), "{all}");

    let desc = section(&log, "describe");
    assert!(desc.contains("Parameter name: nmpc.horizon\n  Type: integer\n"), "{all}");
    assert!(desc.contains("2..=2000 intervals"), "{all}");
    assert!(desc.contains("Parameter name: nmpc.swing.q\n  Type: double array\n"), "{all}");
    for (s, want) in [
        ("readonly", "Setting parameter failed: parameter 'nmpc.ts' is read-only: fixed for the run"),
        ("horizon_bad", "Setting parameter failed: controller.nmpc.horizon: 1: expected 2..=2000 intervals; nothing changed\nexit=1"),
        ("not_pd", "Setting parameter failed: controller.nmpc.swing.q: q[0] = 200, q[1] = 0: expected both > 0 (the cos and sin weights of phi1: with one of them zero the cost is not positive definite in phi1 at every angle); nothing changed\nexit=1"),
        ("hysteresis", "Setting parameter failed: controller.nmpc.switch_exit_radius: 0.1: expected a finite value >= switch_radius (0.3); nothing changed\nexit=1"),
    ] {
        assert!(section(&log, s).trim().starts_with(want), "{s}: want {want:?}:\n{all}");
    }
    for s in ["set_q", "set_horizon"] {
        assert_eq!(section(&log, s).trim(), "Set parameter successful\nexit=0", "{s}:\n{all}");
    }
    assert_eq!(section(&log, "get_horizon").trim(), "Integer value is: 80\nexit=0", "{all}");
    assert_eq!(
        section(&log, "get_terminal").trim(),
        "Double values are: [300.0, 300.0, 1.0, 200.0, 200.0, 1.0, 1.5]\nexit=0",
        "the terminal weights follow q:\n{all}"
    );
    for (what, k) in [(format!("nmpc.swing.q = {q}"), 5000), ("nmpc.horizon = 80".to_string(), 11000)] {
        let want = format!("({what}) took effect at sample {k} ");
        assert!(
            launch.lines().any(|l| l.contains("/pendubot/mpc_controller: parameter change #") && l.contains(&want)),
            "no '{want}':\n{all}"
        );
    }
    assert!(!launch.contains("no workspace built off the loop"), "{all}");
    assert!(launch.contains("timeouts 0"), "a lockstep sample timed out:\n{all}");

    // The offline twin: the same values from the same samples, in the scenario.
    let edited = base.replace(
        "controller:\n",
        &format!("controller:\n  nmpc_changes:\n    - {{ at: 2.5, swing: {{ q: {q}, r: 0.75 }} }}\n    - {{ at: 5.5, horizon: 80 }}\n"),
    );
    assert_ne!(edited, base);
    let off_sc = dir.join("offline.yaml");
    std::fs::write(&off_sc, &edited).unwrap();
    let (off, o) = pendubot_json(&["sim", off_sc.to_str().unwrap(), "--json", "--no-output"]);
    assert!(o.status.success(), "{off}");
    let (unchanged, _) = pendubot_json(&["sim", sc.to_str().unwrap(), "--json", "--no-output"]);
    let fstate = |v: &serde_json::Value| -> Vec<f64> {
        v["final_state"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect()
    };
    assert_ne!(fstate(&off), fstate(&unchanged), "the changes make no difference: the test would not see them");
    assert_eq!(logged_final_state(&launch), fstate(&off), "final state differs from the edited offline run:\n{all}");
    let setpoints = logged_setpoints(&launch);
    assert_eq!(setpoints.len(), 3, "{all}");
    let offline: Vec<(String, f64, Option<f64>, bool)> = off["setpoints"]
        .as_array()
        .unwrap()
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
    assert_eq!(setpoints, offline, "graph vs offline setpoints:\n{all}");
    assert_eq!(off["caught"], true, "{}", off["setpoints"]);
}
