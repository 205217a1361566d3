//! Issue 15, deliverable 3: the operator services of the running graph (`pendubot service`,
//! and an independent Cyclone DDS peer), in lockstep at deterministic samples.
//!
//! `operator_services_take_effect_at_their_samples`: one lockstep swing-up whose plant waits
//! while `pendubot service` lists the services and their types, is refused an unknown type, a
//! wrong field and a node that does not answer, then schedules (`--at T`)
//! - `supervisor/calibrate` at C (the arm held at rest): the jump q → 4 by rule 16 at exactly
//!   t = C, rule 9 → 0 T_calib later, and the arm is swung up and caught at the upright (rule 4);
//! - `catch_controller/redesign` at R (κ_u active): the catch laws recomputed off the loop for
//!   the plant and the current weights (the design's gains, bit for bit), swapped at sample
//!   R/Ts: no missed sample, the catch goes on without a jump;
//! - `plant/hold` true at H1 and false at H2: exactly (H2 − H1)/Ts samples at the safe
//!   torque, every other sample the controllers' command.
//! Before C the jumps equal the offline run's.

mod common;
use common::*;
use std::process::Command;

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

/// The number after `key` in the plant's summary line.
fn plant_count(launch: &str, key: &str) -> u64 {
    let line = launch.lines().find(|l| l.contains("plant: loop latency")).unwrap_or_else(|| panic!("no plant line:\n{launch}"));
    line.split(key)
        .nth(1)
        .unwrap_or_else(|| panic!("no {key:?} in {line}"))
        .split([',', ';'])
        .next()
        .unwrap()
        .trim()
        .parse()
        .unwrap_or_else(|e| panic!("{key}: {e}: {line}"))
}

const TS: f64 = 0.0005;
const DURATION: f64 = 12.0;
/// While the arm is held at rest (q = −2): the calibration re-zeroes a settled arm.
const CALIBRATE_AT: f64 = 0.2;
/// After the catch at the upright that follows the calibration (κ_u active).
const REDESIGN_AT: f64 = 10.0;
const HOLD_AT: f64 = 11.0;
const RELEASE_AT: f64 = 11.5;

#[test]
fn operator_services_take_effect_at_their_samples() {
    let _g = serial();
    let dir = scratch_dir("services");
    let root = repo_root().canonicalize().unwrap();
    let design = root.join("launch-configs/designs/p1.design.yaml");
    let base = std::fs::read_to_string(root.join("launch-configs/scenarios/swing-up-from-rest.yaml"))
        .unwrap()
        .replace("design: ../designs/p1.design.yaml", &format!("design: {}", design.display()))
        .replace("duration: 12.0", &format!("duration: {DURATION}"));
    let sc = dir.join("scenario.yaml");
    std::fs::write(&sc, &base).unwrap();
    let cfg = dir.join("launch.yaml");
    std::fs::write(
        &cfg,
        format!(
            "name: services\nnamespace: /pendubot\nlocalhost_only: true\nclock: lockstep\nscenario: {}\nplant: {{ startup_delay_s: 25.0 }}\n",
            sc.display()
        ),
    )
    .unwrap();
    let exe = env!("CARGO_BIN_EXE_pendubot");
    let c = cfg.display();
    let d = dir.display();
    let s = |args: &str| format!("{exe} service --config {c} {args} 2>&1; echo \"exit=$?\"");
    let script = [
        format!("{exe} launch {c} > {d}/launch.log 2>&1 & LAUNCH=$!"),
        "sleep 1.5".into(),
        "echo '=== list'".into(),
        s("list"),
        "echo '=== type'".into(),
        s("type supervisor/calibrate"),
        "echo '=== unknown'".into(),
        s("call supervisor/calibrate std_srvs/srv/Empty"),
        "echo '=== field'".into(),
        s("call plant/hold std_srvs/srv/SetBool '{value: true}'"),
        "echo '=== nobody'".into(),
        s("call /nobody/node/calibrate std_srvs/srv/Trigger --timeout 2"),
        "echo '=== redesign'".into(),
        s(&format!("call catch_controller/redesign std_srvs/srv/Trigger --at {REDESIGN_AT}")),
        "echo '=== calibrate'".into(),
        s(&format!("call supervisor/calibrate std_srvs/srv/Trigger --at {CALIBRATE_AT}")),
        "echo '=== hold'".into(),
        s(&format!("call plant/hold std_srvs/srv/SetBool '{{data: true}}' --at {HOLD_AT}")),
        "echo '=== release'".into(),
        s(&format!("call plant/hold std_srvs/srv/SetBool '{{data: false}}' --at {RELEASE_AT}")),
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

    // list / type / refusals.
    let list = section(&log, "list");
    for l in [
        "/pendubot/supervisor/calibrate [std_srvs/srv/Trigger]",
        "/pendubot/plant/hold [std_srvs/srv/SetBool]",
        "/pendubot/catch_controller/redesign [std_srvs/srv/Trigger]",
        "/pendubot/swing_controller/redesign [std_srvs/srv/Trigger]",
        "/pendubot/supervisor/get_parameters [rcl_interfaces/srv/GetParameters]",
    ] {
        assert!(list.lines().any(|x| x == l), "{l} not listed:\n{all}");
    }
    assert_eq!(section(&log, "type").trim(), "std_srvs/srv/Trigger\nexit=0", "{all}");
    let unknown = section(&log, "unknown");
    assert!(unknown.contains("unknown service type \"std_srvs/srv/Empty\": this build calls std_srvs/srv/Trigger, std_srvs/srv/SetBool, pendubot_msgs/srv/SetSetpoint"), "{all}");
    assert!(!unknown.contains("exit=0"), "{all}");
    assert!(section(&log, "field").contains("std_srvs/srv/SetBool has no field \"value\" (fields: data)"), "{all}");
    assert!(section(&log, "nobody").contains("no answer from /nobody/node/calibrate within 2.0 s"), "{all}");

    // The answers, printed as ros2 service call prints them.
    let k = |t: f64| (t / TS).round() as u64;
    assert_eq!(
        section(&log, "calibrate").trim(),
        format!(
            "requester: making request: std_srvs.srv.Trigger_Request()\n\nresponse:\nstd_srvs.srv.Trigger_Response(success=True, message='calibrate: enter q = 4 (rule 16): takes effect at sample {} (t = {CALIBRATE_AT:.4} s)')\nexit=0",
            k(CALIBRATE_AT)
        ),
        "{all}"
    );
    // The recomputed gains are the design's (same plant, same weights).
    let d: serde_yaml::Value = serde_yaml::from_str(&std::fs::read_to_string(&design).unwrap()).unwrap();
    let gain: Vec<f64> = d["evidence"]["catch_upright_gain"]
        .as_sequence()
        .unwrap_or_else(|| panic!("no evidence.catch_upright_gain in {}", design.display()))
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    assert!(
        section(&log, "redesign").contains(&format!("success=True, message='redesign: kappa_u K = {gain:?}: takes effect at sample {} ", k(REDESIGN_AT))),
        "{gain:?}\n{all}"
    );
    assert!(section(&log, "hold").contains("std_srvs.srv.SetBool_Request(data=True)"), "{all}");
    assert!(section(&log, "hold").contains("SetBool_Response(success=True, message='hold: the safe torque"), "{all}");
    assert!(section(&log, "release").contains("SetBool_Response(success=True, message='hold released"), "{all}");

    // Each took effect at its sample.
    for (node, what, t) in [
        ("catch_controller", "(redesign: kappa_u K = ", REDESIGN_AT),
        ("supervisor", "(calibrate: enter q = 4 (rule 16))", CALIBRATE_AT),
        ("plant", "(hold: the safe torque", HOLD_AT),
        ("plant", "(hold released", RELEASE_AT),
    ] {
        let want = format!("took effect at sample {} ", k(t));
        assert!(
            launch.lines().any(|l| l.contains(&format!("/pendubot/{node}: ")) && l.contains(what) && l.contains(&want)),
            "no '{what} ... {want}' of {node}:\n{all}"
        );
    }

    // The jumps: the offline run's before C, then q → 4 by rule 16 at C, rule 9 → 0 after
    // T_calib, a catch at the upright before the redesign, held through it until the hold.
    let (off, _) = pendubot_json(&["sim", sc.to_str().unwrap(), "--json", "--no-output"]);
    let offline = offline_jumps(&off);
    let live = logged_jumps(&launch);
    let t = |j: &(String, i64, i64, i64)| j.0.parse::<f64>().unwrap();
    let before: Vec<_> = live.iter().filter(|j| t(j) < CALIBRATE_AT).cloned().collect();
    let off_before: Vec<_> = offline.iter().filter(|j| t(j) < CALIBRATE_AT).cloned().collect();
    assert!(!before.is_empty(), "{all}");
    assert_eq!(before, off_before, "before the calibrate request the run is the offline run:\n{all}");
    let after: Vec<_> = live.iter().filter(|j| t(j) >= CALIBRATE_AT).cloned().collect();
    assert!(after.len() >= 3, "{all}");
    let q_before = before.last().unwrap().2;
    assert_eq!(after[0], (format!("{CALIBRATE_AT:.4}"), q_before, 4, 16), "{all}");
    let t_calib = 7.0;
    assert_eq!(after[1], (format!("{:.4}", CALIBRATE_AT + t_calib + TS), 4, 0, 9), "{all}");
    let caught = after.iter().position(|j| j.3 == 4 && j.2 == -3).unwrap_or_else(|| panic!("not caught at the upright after the calibration:\n{all}"));
    assert!(t(&after[caught]) < REDESIGN_AT, "{:?}\n{all}", after[caught]);
    if let Some(next) = after.get(caught + 1) {
        assert!(t(next) > HOLD_AT, "a jump before the hold: the redesign disturbed the catch: {next:?}\n{all}");
    }
    assert_ne!(
        offline.iter().filter(|j| t(j) >= CALIBRATE_AT).cloned().collect::<Vec<_>>(),
        after,
        "the calibrate request made no difference"
    );

    // The hold: exactly its samples at the safe torque, the controllers' command on all others.
    let samples = k(DURATION);
    assert_eq!(plant_count(&launch, "held by the operator "), k(RELEASE_AT) - k(HOLD_AT), "{all}");
    assert_eq!(plant_count(&launch, "safe-torque samples "), 0, "{all}");
    assert_eq!(plant_count(&launch, "timeouts "), 0, "{all}");
    assert_eq!(plant_count(&launch, "commands "), samples, "{all}");
}

/// Issue 15's goal: an independent DDS implementation (Cyclone DDS through its Python bindings,
/// tests/ros2_service_peer.py, not our code) calls `/pendubot/supervisor/calibrate` with the
/// exact ROS 2 names and types (`rq/pendubot/supervisor/calibrateRequest`,
/// `std_srvs::srv::dds_::Trigger_Request_`), scheduled by `apply_at` through the standard
/// `set_parameters`: the supervisor jumps to q = 4 by rule 16 at exactly that sample.
#[test]
fn an_independent_dds_peer_calls_calibrate() {
    let Some(py) = cyclone_python() else {
        println!("SKIPPED: no Python with cyclonedds (pip install cyclonedds; tools/test installs it)");
        return;
    };
    let _g = serial();
    let dir = scratch_dir("calibrate-peer");
    let root = repo_root().canonicalize().unwrap();
    let cfg = dir.join("launch.yaml");
    std::fs::write(
        &cfg,
        format!(
            "name: peer\nnamespace: /pendubot\nlocalhost_only: true\nclock: lockstep\nduration: 0.25\nscenario: {}/launch-configs/scenarios/swing-up-from-rest.yaml\nplant: {{ startup_delay_s: 15.0 }}\n",
            root.display()
        ),
    )
    .unwrap();
    let exe = env!("CARGO_BIN_EXE_pendubot");
    let uri = CYCLONE_LOOPBACK_URI;
    let script = format!(
        "{exe} launch {c} > {d}/launch.log 2>&1 & L=$!\nsleep 2\nCYCLONEDDS_URI='{uri}' timeout 60 {py} {peer} /pendubot calibrate 0.1 > {d}/peer.json 2> {d}/peer.err; echo peer=$?\nwait $L; echo launch=$?\n",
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
    assert_eq!(v["apply_at"][0], serde_json::json!([true, ""]), "{all}");
    assert_eq!(
        v["calibrate"],
        serde_json::json!([true, "calibrate: enter q = 4 (rule 16): takes effect at sample 200 (t = 0.1000 s)"]),
        "{all}"
    );
    assert!(
        launch.contains("/pendubot/supervisor: parameter change #1 (calibrate: enter q = 4 (rule 16)) took effect at sample 200 "),
        "{all}"
    );
    let jumps = logged_jumps(&launch);
    let at = jumps.iter().position(|j| j.0 == "0.1000").unwrap_or_else(|| panic!("no jump at 0.1 s:\n{all}"));
    assert_eq!((jumps[at].2, jumps[at].3), (4, 16), "{all}");
    assert_eq!(at + 1, jumps.len(), "q = 4 for the rest of the run (T_calib = 7 s):\n{all}");
    assert!(launch.contains("final q = 4 (reset)"), "{all}");
}

fn logged_final_state(log: &str) -> Vec<f64> {
    let line = log
        .lines()
        .find(|l| l.contains("plant: final true state"))
        .unwrap_or_else(|| panic!("no final state in:\n{log}"));
    let inner = line.split_once("final true state [").unwrap().1.split_once(']').unwrap().0;
    inner.split(", ").map(|v| v.parse().unwrap()).collect()
}

/// The MPC setpoint as a service equals the setpoint given otherwise: seed004-unforced without
/// its t = 10 s setpoint, `mpc_controller/set_setpoint '{name: down_down}' --at 10` instead,
/// ends in the offline run's final state of the whole scenario, bit for bit (the schedule of the
/// scenario and the service set the same target at the same sample); the response carries the
/// target `pendubot setpoint down_down` (the topic) resolves and publishes.
#[test]
fn the_setpoint_service_equals_the_setpoint_schedule_and_topic() {
    let _g = serial();
    let dir = scratch_dir("setpoint-service");
    let root = repo_root().canonicalize().unwrap();
    let design = root.join("launch-configs/designs/p1.design.yaml");
    let full = std::fs::read_to_string(root.join("launch-configs/scenarios/seed004-unforced.yaml"))
        .unwrap()
        .replace("design: ../designs/p1.design.yaml", &format!("design: {}", design.display()));
    let cut = full.replace("  - { at: 10.0, target: down_down }\n", "");
    assert_ne!(cut, full);
    let sc_full = dir.join("full.yaml");
    let sc_cut = dir.join("cut.yaml");
    std::fs::write(&sc_full, &full).unwrap();
    std::fs::write(&sc_cut, &cut).unwrap();
    let cfg = dir.join("launch.yaml");
    std::fs::write(
        &cfg,
        format!(
            "name: setpoint\nnamespace: /pendubot\nlocalhost_only: true\nclock: lockstep\nscenario: {}\nplant: {{ startup_delay_s: 10.0 }}\nnodes:\n  plant: {{ kind: plant }}\n  observer: {{ kind: observer }}\n  supervisor: {{ kind: supervisor }}\n  catch_controller: {{ kind: controller, laws: [kappa_u, kappa_r] }}\n  mpc_controller: {{ kind: controller, laws: [nmpc] }}\n  swing_controller: {{ kind: controller, laws: [kappa_e, alpha_ur_r, alpha_ru_r, alpha_r_u, kappa_0] }}\n",
            sc_cut.display()
        ),
    )
    .unwrap();
    let exe = env!("CARGO_BIN_EXE_pendubot");
    let c = cfg.display();
    let d = dir.display();
    let script = [
        format!("{exe} launch {c} > {d}/launch.log 2>&1 & LAUNCH=$!"),
        "sleep 1.5".into(),
        "echo '=== bad'".into(),
        format!("{exe} service --config {c} call mpc_controller/set_setpoint pendubot_msgs/srv/SetSetpoint '{{name: up_sideways}}' 2>&1; echo \"exit=$?\""),
        "echo '=== call'".into(),
        format!("{exe} service --config {c} call mpc_controller/set_setpoint pendubot_msgs/srv/SetSetpoint '{{name: down_down}}' --at 10 2>&1; echo \"exit=$?\""),
        "echo '=== topic'".into(),
        format!("{exe} setpoint down_down --config {c} --publish-for 0.1 2>&1; echo \"exit=$?\""),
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
    let bad = section(&log, "bad");
    assert!(bad.contains("success=False, message='setpoint: ") && bad.contains("exit=1"), "{all}");
    let call = section(&log, "call");
    assert!(call.contains("pendubot_msgs.srv.SetSetpoint_Request(name='down_down', phi1=0.0, phi2=0.0, apply_at=10.0)"), "{all}");
    assert!(call.contains("takes effect at sample 20000 (t = 10.0000 s)") && call.contains("exit=0"), "{all}");
    // The topic command's resolution of the same name: "phi1 X rad, phi2 Y rad, holding torque Z".
    let topic = section(&log, "topic");
    let num = |s: &str, key: &str| -> f64 {
        let rest = s.split(key).nth(1).unwrap_or_else(|| panic!("no {key} in {s}"));
        rest.split([' ', ',', ')', '\'']).next().unwrap().parse().unwrap_or_else(|e| panic!("{key}: {e}: {rest}"))
    };
    let resp = call.split("SetSetpoint_Response(").nth(1).unwrap_or_else(|| panic!("{all}"));
    for (r, t) in [("phi1=", "(phi1 "), ("phi2=", "phi2 "), ("u_ref=", "holding torque ")] {
        assert!((num(resp, r) - num(topic, t)).abs() < 1e-3, "{r}: {resp} vs {topic}");
    }
    assert!(launch.contains("/pendubot/mpc_controller: parameter change #1 (setpoint down_down"), "{all}");
    assert!(launch.contains("took effect at sample 20000 (t = 10.0000 s)"), "{all}");
    let (off_full, _) = pendubot_json(&["sim", sc_full.to_str().unwrap(), "--json", "--no-output"]);
    let (off_cut, _) = pendubot_json(&["sim", sc_cut.to_str().unwrap(), "--json", "--no-output"]);
    let fin = |v: &serde_json::Value| -> Vec<f64> { v["final_state"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect() };
    assert_ne!(fin(&off_full), fin(&off_cut), "the t = 10 s setpoint makes no difference");
    assert_eq!(logged_final_state(&launch), fin(&off_full), "the service's setpoint is not the schedule's:\n{all}");
}
