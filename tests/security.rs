//! DDS Security (issue 11): keystores made by `pendubot security`, start-up refusals (enforce),
//! least-privilege permissions, and a secured graph.
//!
//! The secured graph runs in the `single` layout (one participant) and in the distributed
//! layout (five secured participants plus a secured `topic echo` with the tools' enclave).
//! The distributed graph needs the governance `generate-artifacts` writes (submessage
//! protection, payload protection NONE): RustDDS 0.15.1's payload protection fails between
//! two or more secured participants (docs/security.md).
//! An unauthenticated Cyclone DDS participant ($PENDUBOT_PYTHON with cyclonedds, else SKIPPED)
//! sees none of the secured graph's data and its commands reach nothing.
//!
//! `tools/netns-run cargo test --release -p pendubot --test security`.

mod common;

use common::*;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn netns(args: &[&str]) -> (String, Output) {
    let out = Command::new(repo_root().join("tools/netns-run"))
        .arg(env!("CARGO_BIN_EXE_pendubot"))
        .args(args)
        .current_dir(repo_root())
        .output()
        .expect("netns-run runs");
    let text =
        String::from_utf8_lossy(&out.stdout).to_string() + &String::from_utf8_lossy(&out.stderr);
    (text, out)
}

fn pendubot_ok(args: &[&str]) -> String {
    let out = pendubot(args);
    let text =
        String::from_utf8_lossy(&out.stdout).to_string() + &String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "pendubot {args:?} failed:\n{text}");
    text
}

/// A keystore for a secured `single`-layout lockstep launch in a scratch dir (`extra` appended
/// to the config), and the config path.
fn secured(tag: &str, extra: &str, enforce: bool) -> (PathBuf, PathBuf) {
    secured_in(tag, "single", extra, enforce)
}

/// `secured` in another layout.
fn secured_in(tag: &str, layout: &str, extra: &str, enforce: bool) -> (PathBuf, PathBuf) {
    let dir = scratch_dir(&format!("sec-{tag}"));
    let root = repo_root().canonicalize().unwrap();
    let ks = dir.join("keystore");
    let cfg = dir.join("launch.yaml");
    std::fs::write(
        &cfg,
        format!(
            "name: t\nnamespace: /pendubot\nlocalhost_only: true\nclock: lockstep\nlayout: {layout}\nscenario: {}/launch-configs/scenarios/swing-up-from-rest.yaml\nsecurity: {{ keystore: keystore, enforce: {enforce} }}\n{extra}",
            root.display()
        ),
    )
    .unwrap();
    pendubot_ok(&[
        "security",
        "generate-artifacts",
        ks.to_str().unwrap(),
        "--config",
        cfg.to_str().unwrap(),
    ]);
    (ks, cfg)
}

/// Runs a bash script inside a private network namespace; its exit and the log it wrote.
/// Runs `script` in a private network namespace, stopped after 300 s (a secured graph that
/// stalls fails the test instead of hanging the run: the launcher's SIGTERM stops its nodes).
fn netns_script(script: &str, log_path: &Path) -> (Output, String) {
    let out = Command::new(repo_root().join("tools/netns-run"))
        .args(["timeout", "-k", "10", "300", "bash", "-c", script])
        .current_dir(repo_root())
        .output()
        .unwrap();
    (out, std::fs::read_to_string(log_path).unwrap_or_default())
}

/// The launch log's jumps and final state equal the offline run of the scenario (returned).
fn assert_equals_offline(log: &str) -> serde_json::Value {
    let off = pendubot_json(&["sim", "launch-configs/scenarios/swing-up-from-rest.yaml", "--json", "--no-output"]).0;
    assert_eq!(logged_jumps(log), offline_jumps(&off), "{log}");
    let final_line = log.lines().find(|l| l.contains("plant: final true state")).unwrap_or_else(|| panic!("{log}"));
    let foff: Vec<String> = off["final_state"].as_array().unwrap().iter().map(|v| format!("{}", v.as_f64().unwrap())).collect();
    assert!(final_line.contains(&format!("[{}]", foff.join(", "))), "{final_line} vs {foff:?}");
    off
}

fn enclave(ks: &Path, name: &str) -> PathBuf {
    ks.join("enclaves").join(name.trim_start_matches('/'))
}

#[test]
fn generate_artifacts_lays_out_an_sros2_keystore_with_least_privilege_permissions() {
    let dir = scratch_dir("sec-layout");
    let ks = dir.join("ks");
    let out = pendubot_ok(&[
        "security",
        "generate-artifacts",
        ks.to_str().unwrap(),
        "--config",
        "launch-configs/default.yaml",
    ]);
    for f in ["public/ca.cert.pem", "public/identity_ca.cert.pem", "public/permissions_ca.cert.pem", "private/ca.key.pem", "enclaves/governance.xml", "enclaves/governance.p7s"] {
        assert!(ks.join(f).is_file(), "{f} missing");
    }
    for e in ["plant", "observer", "supervisor", "catch_controller", "swing_controller", "tools", "operator"] {
        let d = enclave(&ks, &format!("/pendubot/{e}"));
        for f in ["identity_ca.cert.pem", "cert.pem", "key.pem", "permissions_ca.cert.pem", "governance.p7s", "permissions.p7s", "permissions.xml"] {
            assert!(d.join(f).is_file(), "{e}/{f} missing");
        }
        let check = pendubot_ok(&["security", "check", ks.to_str().unwrap(), &format!("/pendubot/{e}")]);
        assert!(check.contains("valid"), "{check}");
    }
    let perms = |e: &str| std::fs::read_to_string(enclave(&ks, e).join("permissions.xml")).unwrap();
    let publishes = |e: &str, t: &str| {
        let p = perms(e);
        let publish = p.split("<publish>").nth(1).unwrap().split("</publish>").next().unwrap().to_string();
        publish.contains(&format!("<topic>{t}</topic>"))
    };
    let subscribes = |e: &str, t: &str| {
        let p = perms(e);
        p.split("<subscribe>").nth(1).unwrap().split("</subscribe>").next().unwrap().contains(&format!("<topic>{t}</topic>"))
    };
    let cmd = "rt/pendubot/torque_command";
    // torque_command: published only by the controllers, read only by the driver (and the
    // tools, which may read everything).
    assert!(publishes("/pendubot/catch_controller", cmd) && publishes("/pendubot/swing_controller", cmd));
    for e in ["/pendubot/plant", "/pendubot/observer", "/pendubot/supervisor", "/pendubot/tools", "/pendubot/operator"] {
        assert!(!publishes(e, cmd), "{e} may publish torque_command");
    }
    assert!(subscribes("/pendubot/plant", cmd));
    for e in ["/pendubot/observer", "/pendubot/supervisor", "/pendubot/catch_controller"] {
        assert!(!subscribes(e, cmd), "{e} may read torque_command");
    }
    // Disturbance requests only from the operator's enclave.
    let dist = "rt/pendubot/plant/disturbance";
    assert!(publishes("/pendubot/operator", dist));
    for e in ["/pendubot/tools", "/pendubot/plant", "/pendubot/catch_controller"] {
        assert!(!publishes(e, dist), "{e}");
    }
    assert!(subscribes("/pendubot/tools", "*"));
    assert!(perms("/pendubot/plant").contains("<default>DENY</default>"));
    let gov = std::fs::read_to_string(ks.join("enclaves/governance.xml")).unwrap();
    assert!(gov.contains("<allow_unauthenticated_participants>false"));
    // The DATA submessage (payload included) is protected; the separate payload transform is
    // off (RustDDS 0.15.1 payload protection fails between secured participants).
    assert!(gov.contains("<metadata_protection_kind>ENCRYPT"));
    assert!(gov.contains("<data_protection_kind>NONE"));
    assert!(out.contains("/pendubot/plant: publish"), "{out}");
    // Signed instead of encrypted.
    pendubot_ok(&["security", "set-governance", ks.to_str().unwrap(), "--protection", "sign"]);
    let gov = std::fs::read_to_string(ks.join("enclaves/governance.xml")).unwrap();
    assert!(gov.contains("<metadata_protection_kind>SIGN"));
    assert!(gov.contains("<data_protection_kind>NONE"));
    pendubot_ok(&["security", "check", ks.to_str().unwrap(), "/pendubot/plant"]);
}

/// Enforce: tampered, foreign, expired or missing credentials stop the node before it joins,
/// with an error that names the file and the reason.
#[test]
fn bad_credentials_are_refused_at_start_up_with_a_clear_error() {
    let refused = |cfg: &Path, want: &str| {
        let (log, out) = netns(&["container", "graph", "--config", cfg.to_str().unwrap()]);
        assert_eq!(out.status.code(), Some(2), "started with bad credentials:\n{log}");
        assert!(log.contains("refusing to start without valid credentials"), "{log}");
        assert!(log.contains(want), "expected {want:?} in:\n{log}");
    };
    // Tampered permissions: a topic added to the signed document.
    let (ks, cfg) = secured("tamper", "", true);
    let p7s = enclave(&ks, "/pendubot/graph").join("permissions.p7s");
    let text = std::fs::read_to_string(&p7s).unwrap();
    let forged = text.replacen("<topic>rt/rosout</topic>", "<topic>*</topic>", 1);
    assert_ne!(text, forged);
    std::fs::write(&p7s, forged).unwrap();
    refused(&cfg, "permissions.p7s is not signed by permissions_ca.cert.pem");
    // An identity from another keystore.
    let (ks, cfg) = secured("foreign-cert", "", true);
    let (other, _) = secured("foreign-cert-other", "", true);
    std::fs::copy(
        enclave(&other, "/pendubot/graph").join("cert.pem"),
        enclave(&ks, "/pendubot/graph").join("cert.pem"),
    )
    .unwrap();
    refused(&cfg, "cert.pem is not signed by identity_ca.cert.pem");
    // Expired certificate and expired permissions (valid for 0 days).
    let (ks, cfg) = secured("expired", "", true);
    let ksp = ks.to_str().unwrap();
    pendubot_ok(&["security", "create-enclave", ksp, "/pendubot/graph", "--days", "0"]);
    let policy = scratch_dir("sec-policy").join("p.yaml");
    std::fs::write(&policy, "publish: ['*']\nsubscribe: ['*']\n").unwrap();
    pendubot_ok(&["security", "create-permission", ksp, "/pendubot/graph", policy.to_str().unwrap()]);
    std::thread::sleep(std::time::Duration::from_millis(1100));
    refused(&cfg, "expired on");
    pendubot_ok(&["security", "create-enclave", ksp, "/pendubot/graph"]);
    pendubot_ok(&["security", "create-permission", ksp, "/pendubot/graph", policy.to_str().unwrap(), "--days", "0"]);
    std::thread::sleep(std::time::Duration::from_millis(1100));
    refused(&cfg, "the permissions expired on");
    // No enclave for the process.
    let (ks, cfg) = secured("missing", "", true);
    std::fs::remove_dir_all(enclave(&ks, "/pendubot/graph")).unwrap();
    refused(&cfg, "missing identity_ca.cert.pem");
    // Permissive: the same warns and joins without security.
    let (ks, cfg) = secured("permissive", "duration: 0.5\n", false);
    std::fs::remove_dir_all(enclave(&ks, "/pendubot/graph")).unwrap();
    let (log, out) = netns(&["launch", cfg.to_str().unwrap()]);
    assert!(out.status.success(), "{log}");
    assert!(log.contains("DDS Security is permissive: joining WITHOUT security"), "{log}");
}

/// Access control: an enclave whose permissions do not allow torque_command cannot publish it,
/// so the node cannot start (it would drive the motor).
#[test]
fn a_node_without_permission_for_torque_command_cannot_drive_the_motor() {
    let (ks, cfg) = secured("noperm", "", true);
    let policy = scratch_dir("sec-noperm-policy").join("p.yaml");
    // Everything the graph needs except publishing torque_command.
    let text = std::fs::read_to_string(enclave(&ks, "/pendubot/graph").join("permissions.xml")).unwrap();
    let topics = |sect: &str| -> Vec<String> {
        text.split(&format!("<{sect}>")).nth(1).unwrap().split(&format!("</{sect}>")).next().unwrap()
            .split("<topic>").skip(1).map(|t| t.split("</topic>").next().unwrap().to_string()).collect()
    };
    let publish: Vec<String> = topics("publish").into_iter().filter(|t| t != "rt/pendubot/torque_command").collect();
    assert_eq!(publish.len() + 1, topics("publish").len());
    std::fs::write(&policy, serde_yaml::to_string(&serde_json::json!({"publish": publish, "subscribe": topics("subscribe")})).unwrap()).unwrap();
    pendubot_ok(&["security", "create-permission", ks.to_str().unwrap(), "/pendubot/graph", policy.to_str().unwrap()]);
    let (log, out) = netns(&["launch", cfg.to_str().unwrap()]);
    assert!(!out.status.success(), "ran without permission for torque_command:\n{log}");
    assert!(log.contains("torque_command"), "{log}");
    assert!(!log.contains("plant: final true state"), "{log}");
}

/// The secured lockstep graph (single layout) equals the offline run; an unauthenticated
/// Cyclone DDS participant on the domain sees none of its data, and its NaN/huge/forged
/// commands match no reader.
#[test]
fn secured_lockstep_graph_equals_offline_and_an_unauthenticated_participant_sees_nothing() {
    let (_ks, cfg) = secured("graph", "", true);
    let py = std::env::var("PENDUBOT_PYTHON").ok().filter(|p| {
        Command::new(p).args(["-c", "import cyclonedds.domain"]).status().is_ok_and(|s| s.success())
    });
    let dir = cfg.parent().unwrap().to_path_buf();
    let log_path = dir.join("launch.log");
    let mut script = format!(
        "{} launch {} > {} 2>&1 &\nL=$!\nsleep 1.5\n",
        env!("CARGO_BIN_EXE_pendubot"),
        cfg.display(),
        log_path.display()
    );
    if let Some(py) = &py {
        for m in ["attack", "listen"] {
            script += &format!(
                "{py} {} {m} 6 > {} 2>&1 &\n",
                repo_root().canonicalize().unwrap().join("tests/foreign_writer.py").display(),
                dir.join(format!("peer-{m}.json")).display()
            );
        }
    } else {
        println!("SKIPPED the unauthenticated participant: PENDUBOT_PYTHON with cyclonedds is not set up (run tools/test)");
    }
    script += "wait $L\nrc=$?\nwait\nexit $rc\n";
    let (out, log) = netns_script(&script, &log_path);
    assert!(out.status.success(), "secured launch failed:\n{log}");
    assert!(log.contains("DDS Security on: enclave /pendubot/graph"), "{log}");
    assert_equals_offline(&log);
    if py.is_some() {
        for m in ["attack", "listen"] {
            let text = std::fs::read_to_string(dir.join(format!("peer-{m}.json"))).unwrap();
            let v: serde_json::Value = text.lines().rev().find_map(|l| serde_json::from_str(l).ok()).unwrap_or_else(|| panic!("{text}"));
            assert_eq!(v["status_seen"], 0, "the unauthenticated participant read status: {v}");
            assert_eq!(v["joint_states_seen"], 0, "the unauthenticated participant read joint_states: {v}");
            assert_eq!(v["matched_readers"], 0, "{v}");
        }
    }
}

/// The secured distributed lockstep graph (five secured participants, one enclave each) equals
/// the offline run, and a secured `topic echo` with the tools' enclave (a sixth participant)
/// receives joint_states from it (`--wait 8`: six secured participants take a few seconds to
/// authenticate each other and exchange keys on a loaded machine).
#[test]
fn secured_distributed_lockstep_graph_equals_offline_and_a_secured_echo_sees_data() {
    let (_ks, cfg) = secured_in("dist", "distributed", "", true);
    let dir = cfg.parent().unwrap().to_path_buf();
    let log_path = dir.join("launch.log");
    let echo_path = dir.join("echo.txt");
    let exe = env!("CARGO_BIN_EXE_pendubot");
    let script = format!(
        "{exe} launch {cfg} > {log} 2>&1 &\nL=$!\nsleep 2\ntimeout 60 {exe} topic echo /pendubot/joint_states --once --wait 8 --config {cfg} --enclave /pendubot/tools > {echo} 2>&1\necho \"echo exit $?\" >> {echo}\nwait $L\n",
        cfg = cfg.display(),
        log = log_path.display(),
        echo = echo_path.display()
    );
    let (out, log) = netns_script(&script, &log_path);
    let echo = std::fs::read_to_string(&echo_path).unwrap_or_default();
    assert!(out.status.success(), "secured distributed launch failed:\n{log}");
    for p in ["plant", "observer", "swing_controller", "catch_controller", "supervisor"] {
        assert!(log.contains(&format!("DDS Security on: enclave /pendubot/{p}")), "{p}:\n{log}");
    }
    assert_equals_offline(&log);
    assert!(echo.contains("DDS Security on: enclave /pendubot/tools"), "{echo}");
    assert!(echo.contains("echo exit 0"), "the secured echo got no sample:\n{echo}");
    assert!(echo.contains("name:\n- shoulder\n- elbow"), "{echo}");
    assert!(echo.contains("position:"), "{echo}");
}

/// The experiment on the secured distributed graph: an unauthenticated participant
/// sends NaN, ±∞, ±1e6, stale and forged-`source` torque commands while another listens, and
/// the launch records its own bag with the tools' enclave. The run equals the offline run, the
/// intruders match none of our readers and see no data, and the bag holds every sample.
#[test]
fn secured_distributed_graph_ignores_an_unauthenticated_attacker_and_records_every_sample() {
    let py = std::env::var("PENDUBOT_PYTHON").ok().filter(|p| {
        Command::new(p)
            .args(["-c", "import cyclonedds"])
            .output()
            .is_ok_and(|o| o.status.success())
    });
    let (_ks, cfg) = secured_in("attack", "distributed", "", true);
    let dir = cfg.parent().unwrap().to_path_buf();
    let (log_path, bag) = (dir.join("launch.log"), dir.join("bag"));
    let exe = env!("CARGO_BIN_EXE_pendubot");
    let peer = repo_root().join("tests/foreign_writer.py");
    let peers = match &py {
        Some(py) => format!(
            "sleep 4\n{py} {peer} attack 10 > {d}/attack.json 2>{d}/attack.err &\n{py} {peer} listen 10 > {d}/listen.json 2>{d}/listen.err &\n",
            peer = peer.display(),
            d = dir.display()
        ),
        None => {
            eprintln!("SKIPPED the unauthenticated peers: no cyclonedds at $PENDUBOT_PYTHON");
            String::new()
        }
    };
    let script = format!(
        "{exe} launch {cfg} --record {bag} > {log} 2>&1 &\nL=$!\n{peers}wait $L\nS=$?\nwait\nexit $S\n",
        cfg = cfg.display(),
        bag = bag.display(),
        log = log_path.display(),
    );
    let (out, log) = netns_script(&script, &log_path);
    assert!(out.status.success(), "secured distributed launch failed:\n{log}");
    let off = assert_equals_offline(&log);
    let summary = log.lines().find(|l| l.contains("plant: loop latency")).unwrap_or_else(|| panic!("{log}"));
    for clean in ["saturated 0", "non-finite rejected 0", "safe-torque samples 0", "timeouts 0"] {
        assert!(summary.contains(clean), "{clean}: {summary}");
    }
    // The bag, recorded with the tools' enclave, holds every loop sample.
    let samples = off["steps"].as_u64().unwrap();
    let info = pendubot_ok(&["bag", "info", bag.to_str().unwrap()]);
    for topic in ["joint_states", "state_estimate", "supervisor/status", "torque_command"] {
        let want = format!("/pendubot/{topic}: samples 0..{} ({samples} held)", samples - 1);
        assert!(info.contains(&want), "{want}:\n{info}");
    }
    if py.is_some() {
        let read = |f: &str| -> serde_json::Value {
            let t = std::fs::read_to_string(dir.join(f)).unwrap_or_default();
            serde_json::from_str(t.trim()).unwrap_or_else(|e| panic!("{f}: {e}: {t}"))
        };
        let (attack, listen) = (read("attack.json"), read("listen.json"));
        assert!(attack["sent"].as_u64().unwrap() > 1000, "{attack}");
        assert_eq!(attack["matched_readers"].as_u64(), Some(0), "{attack}");
        assert_eq!(attack["status_seen"].as_u64(), Some(0), "{attack}");
        assert_eq!(listen["joint_states_seen"].as_u64(), Some(0), "{listen}");
        assert_eq!(listen["status_seen"].as_u64(), Some(0), "{listen}");
    }
}

/// The CI stall of the attack test above (docs/security.md, "Defence in depth"): the plant's
/// `ros_discovery_info` reader heard nothing from one controller (a lost key exchange of that
/// one reader/writer pair), so every command of that controller was dropped and the lockstep
/// graph held sim time for good. Here the plant's first reader is made deaf on purpose
/// (`PENDUBOT_TEST_DEAF_DISCOVERY_READERS=1`): after 5 s it re-subscribes with a new reader,
/// every controller's announcement arrives, and the run still equals the offline one.
#[test]
fn secured_lockstep_plant_resubscribes_when_a_controllers_discovery_data_is_missing() {
    let (_ks, cfg) = secured_in("deaf", "distributed", "", true);
    let dir = cfg.parent().unwrap().to_path_buf();
    let log_path = dir.join("launch.log");
    let exe = env!("CARGO_BIN_EXE_pendubot");
    let script = format!(
        "PENDUBOT_TEST_DEAF_DISCOVERY_READERS=1 {exe} launch {cfg} > {log} 2>&1\n",
        cfg = cfg.display(),
        log = log_path.display(),
    );
    let (out, log) = netns_script(&script, &log_path);
    assert!(out.status.success(), "secured distributed launch failed:\n{log}");
    assert!(
        log.contains("s: re-subscribed to it with a new reader (2 so far)"),
        "no re-subscription after 5 s:\n{log}"
    );
    assert!(log.contains("every controller node's ros_discovery_info arrived after"), "{log}");
    assert!(!log.contains("starting anyway"), "{log}");
    assert_equals_offline(&log);
    let summary = log.lines().find(|l| l.contains("plant: loop latency")).unwrap_or_else(|| panic!("{log}"));
    assert!(summary.contains("timeouts 0"), "{summary}");
}
