//! Issue 15: the driver as a managed node, the launcher's lifecycle bring-up, the driver's live
//! torque limit and the launch config's parameter files.
//!
//! Every launch here is lockstep in its own network namespace (tools/netns-run); the clients
//! are `pendubot lifecycle` / `pendubot param`, clients of the standard lifecycle_msgs and
//! rcl_interfaces services.

mod common;
use common::*;
use std::path::Path;
use std::process::Command;

/// One graph at a time (each launch has its own namespace, but the machine has 2 cores).
static ONE_GRAPH_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn serial() -> std::sync::MutexGuard<'static, ()> {
    ONE_GRAPH_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner())
}

fn section<'a>(log: &'a str, tag: &str) -> &'a str {
    let start = format!("=== {tag}\n");
    let i = log
        .find(&start)
        .unwrap_or_else(|| panic!("no section {tag} in:\n{log}"))
        + start.len();
    let rest = &log[i..];
    &rest[..rest.find("=== ").unwrap_or(rest.len())]
}

/// Runs `steps` (shell lines; `$EXE`, `$CFG`, `$DIR` are set) beside `pendubot launch CFG`
/// inside one network namespace; returns (the steps' output, the launch log).
fn with_launch(dir: &Path, cfg: &Path, steps: &[String]) -> (String, String) {
    let exe = env!("CARGO_BIN_EXE_pendubot");
    let mut script = vec![
        format!("EXE={exe}; CFG={}; DIR={}", cfg.display(), dir.display()),
        "$EXE launch $CFG > $DIR/launch.log 2>&1 & LAUNCH=$!".to_string(),
        // Until the launcher reports the bring-up (or 60 s).
        "i=0; while ! grep -q 'every managed node is at its target state' $DIR/launch.log 2>/dev/null && [ $i -lt 600 ]; do sleep 0.1; i=$((i+1)); done".into(),
    ];
    script.extend(steps.iter().cloned());
    script.push("echo '=== end'".into());
    script.push("wait $LAUNCH; echo launch=$?".into());
    let out = Command::new(repo_root().join("tools/netns-run"))
        .args(["sh", "-c", &script.join("\n")])
        .current_dir(repo_root())
        .output()
        .expect("netns-run runs");
    let log = String::from_utf8_lossy(&out.stdout).to_string()
        + &String::from_utf8_lossy(&out.stderr);
    let launch = std::fs::read_to_string(dir.join("launch.log")).unwrap_or_default();
    (log, launch)
}

fn lc(args: &str) -> String {
    format!("$EXE lifecycle --config $CFG {args} 2>&1; echo \"exit=$?\"")
}

fn param(args: &str) -> String {
    format!("$EXE param --config $CFG {args} 2>&1; echo \"exit=$?\"")
}

/// The number in `line` right after `after`.
fn number_after(text: &str, after: &str) -> u64 {
    let i = text
        .find(after)
        .unwrap_or_else(|| panic!("no {after:?} in:\n{text}"))
        + after.len();
    text[i..]
        .chars()
        .take_while(|c| c.is_ascii_digit())
        .collect::<String>()
        .parse()
        .unwrap_or_else(|_| panic!("no number after {after:?}"))
}

fn scenario() -> String {
    repo_root()
        .canonicalize()
        .unwrap()
        .join("launch-configs/scenarios/swing-up-from-rest.yaml")
        .display()
        .to_string()
}

/// The launcher brings every managed node (driver and controllers) to active through the
/// lifecycle services before sample 0 (get_state from a client says so); the driver's
/// torque_limit is raised within plant.torque_limit_max, refused above it, lowered, each at
/// its sample; deactivating the driver gives the safe torque for exactly the samples it is
/// inactive, and activating it brings the commands back.
#[test]
fn the_launcher_activates_every_managed_node_and_the_driver_follows_its_lifecycle() {
    let _g = serial();
    let dir = scratch_dir("lifecycle-driver");
    let cfg = dir.join("launch.yaml");
    std::fs::write(
        &cfg,
        format!(
            "name: driver-lifecycle\nnamespace: /pendubot\nlocalhost_only: true\nclock: lockstep\nscenario: {}\nplant: {{ startup_delay_s: 6.0, torque_limit_max: 12.0 }}\n",
            scenario()
        ),
    )
    .unwrap();
    let steps = [
        "echo '=== get_plant'".into(),
        lc("get plant"),
        "echo '=== get_catch'".into(),
        lc("get catch_controller"),
        "echo '=== get_swing'".into(),
        lc("get swing_controller"),
        "echo '=== above_max'".into(),
        param("set plant torque_limit 13.0"),
        "echo '=== raise'".into(),
        param("set plant torque_limit 11.0 --at 2"),
        "echo '=== lower'".into(),
        param("set plant torque_limit 4.0 --at 3"),
        "echo '=== describe'".into(),
        param("describe plant torque_limit"),
        // Into the run (the startup delay is 6 s): the first jump is at sample 0.
        "i=0; while ! grep -q 'rule 2' $DIR/launch.log && [ $i -lt 300 ]; do sleep 0.05; i=$((i+1)); done".into(),
        "echo '=== deactivate'".into(),
        lc("set plant deactivate"),
        "echo '=== get_inactive'".into(),
        lc("get plant"),
        "echo '=== activate'".into(),
        lc("set plant activate"),
    ];
    let (log, launch) = with_launch(&dir, &cfg, &steps);
    let all = format!("{log}\n--- launch.log ---\n{launch}");
    assert!(log.contains("launch=0"), "{all}");
    for s in ["get_plant", "get_catch", "get_swing"] {
        assert_eq!(section(&log, s).trim(), "active [3]\nexit=0", "{s}:\n{all}");
    }
    // The launcher did it, over the services: configure, then activate, driver last.
    for n in ["catch_controller", "swing_controller", "plant"] {
        assert!(launch.contains(&format!("launch: lifecycle: /pendubot/{n} is unconfigured [1]")), "{n}:\n{all}");
        assert!(launch.contains(&format!("launch: lifecycle: /pendubot/{n}: configure -> inactive")), "{n}:\n{all}");
        assert!(launch.contains(&format!("launch: lifecycle: /pendubot/{n}: activate -> active")), "{n}:\n{all}");
    }
    let pos = |s: &str| launch.find(s).unwrap_or_else(|| panic!("no {s}:\n{all}"));
    assert!(
        pos("/pendubot/plant: activate -> active") > pos("/pendubot/catch_controller: activate -> active")
            && pos("/pendubot/plant: activate -> active") > pos("/pendubot/swing_controller: activate -> active"),
        "the driver is activated last:\n{all}"
    );
    assert!(
        pos("the plant starts") < pos("starting at sample 0"),
        "sample 0 only after the bring-up:\n{all}"
    );
    // Torque limit.
    assert!(
        section(&log, "above_max").contains(
            "Setting parameter failed: torque_limit = 13: above plant.torque_limit_max = 12 N·m of the launch config; nothing changed"
        ),
        "{all}"
    );
    for s in ["raise", "lower"] {
        assert_eq!(section(&log, s).trim(), "Set parameter successful\nexit=0", "{s}:\n{all}");
    }
    assert!(section(&log, "describe").contains("0 < torque_limit <= 12 (plant.torque_limit_max)"), "{all}");
    assert!(launch.contains("/pendubot/plant: parameter change #1 (torque_limit = 11) took effect at sample 4000 "), "{all}");
    assert!(launch.contains("/pendubot/plant: parameter change #2 (torque_limit = 4) took effect at sample 6000 "), "{all}");
    assert!(launch.contains("torque limit 4 N·m at the end"), "{all}");
    // The driver's lifecycle.
    assert_eq!(section(&log, "deactivate").trim(), "Transitioning successful\nexit=0", "{all}");
    assert_eq!(section(&log, "get_inactive").trim(), "inactive [2]\nexit=0", "{all}");
    assert_eq!(section(&log, "activate").trim(), "Transitioning successful\nexit=0", "{all}");
    let off = number_after(&launch, "/pendubot/plant: lifecycle: driver inactive from sample ");
    let on = number_after(&launch, "/pendubot/plant: lifecycle: driver active from sample ");
    assert!(on > off, "{all}");
    assert!(
        launch.contains(&format!(
            "/pendubot/plant: lifecycle: active at the end, 2 transition(s) during the run, {} sample(s) inactive (safe torque)",
            on - off
        )),
        "inactive for exactly the samples {off}..{on}:\n{all}"
    );
    // After it the controllers' commands were applied again: the run ends normally.
    assert!(launch.contains("launch: plant finished the scenario"), "{all}");
}

/// `autostart: false` on the driver: the launcher configures it and leaves it inactive, the
/// whole run gets the safe torque (sim time still advances in lockstep); without
/// plant.torque_limit_max a raise is refused.
#[test]
fn a_driver_left_inactive_applies_the_safe_torque_for_the_whole_run() {
    let _g = serial();
    let dir = scratch_dir("lifecycle-inactive");
    let cfg = dir.join("launch.yaml");
    let nodes = "nodes:\n  plant: { kind: plant, autostart: false }\n  observer: { kind: observer }\n  supervisor: { kind: supervisor }\n  catch_controller: { kind: controller, laws: [kappa_u, kappa_r] }\n  swing_controller: { kind: controller, laws: [kappa_e, alpha_ur_r, alpha_ru_r, alpha_r_u, kappa_0] }\n";
    std::fs::write(
        &cfg,
        format!(
            "name: driver-inactive\nnamespace: /pendubot\nlocalhost_only: true\nclock: lockstep\nduration: 0.5\nscenario: {}\nplant: {{ startup_delay_s: 4.0 }}\n{nodes}",
            scenario()
        ),
    )
    .unwrap();
    let steps = [
        "echo '=== get_plant'".into(),
        lc("get plant"),
        "echo '=== get_catch'".into(),
        lc("get catch_controller"),
        "echo '=== raise'".into(),
        param("set plant torque_limit 10.5"),
    ];
    let (log, launch) = with_launch(&dir, &cfg, &steps);
    let all = format!("{log}\n--- launch.log ---\n{launch}");
    assert!(log.contains("launch=0"), "{all}");
    assert_eq!(section(&log, "get_plant").trim(), "inactive [2]\nexit=0", "{all}");
    assert_eq!(section(&log, "get_catch").trim(), "active [3]\nexit=0", "{all}");
    assert!(section(&log, "raise").contains("raising the driver's limit (now 10 N·m) is not allowed: the launch config has no plant.torque_limit_max (lowering only); nothing changed"), "{all}");
    assert!(launch.contains("launch: lifecycle: /pendubot/plant (plant) left inactive (autostart: false)"), "{all}");
    assert!(!launch.contains("/pendubot/plant: activate -> active"), "{all}");
    assert!(launch.contains("/pendubot/plant: lifecycle: driver inactive from sample 0 "), "{all}");
    assert!(
        launch.contains("/pendubot/plant: lifecycle: inactive at the end, 0 transition(s) during the run, 1000 sample(s) inactive (safe torque)"),
        "every one of the 1000 samples:\n{all}"
    );
    assert!(launch.contains("launch: plant finished the scenario"), "{all}");
}

/// A parameter file in the launch config (the `param dump` layout) takes effect at sample 0:
/// the run's jumps are the offline run's with that value; `param dump` of the running nodes
/// gives it back; those dumps as the parameter files of a second launch dump the same again.
#[test]
fn a_parameter_file_in_the_launch_config_round_trips_through_dump() {
    let _g = serial();
    let dir = scratch_dir("lifecycle-paramfile");
    let root = repo_root().canonicalize().unwrap();
    let design = root.join("launch-configs/designs/p1.design.yaml");
    let base = std::fs::read_to_string(root.join("launch-configs/scenarios/swing-up-from-rest.yaml"))
        .unwrap()
        .replace("design: ../designs/p1.design.yaml", &format!("design: {}", design.display()));
    let sc = dir.join("scenario.yaml");
    std::fs::write(&sc, &base).unwrap();
    std::fs::write(
        dir.join("mine.yaml"),
        "/pendubot/supervisor:\n  ros__parameters:\n    thresholds:\n      c_r: 0.15\n    ts: 0.0005\nswing_controller:\n  ros__parameters:\n    energy_removal_gain: 0.3\n/pendubot/observer:\n  ros__parameters:\n    observer:\n      epsilon: 0.02\n",
    )
    .unwrap();
    let launch_cfg = |name: &str, files: &str, extra: &str| {
        let cfg = dir.join(name);
        std::fs::write(
            &cfg,
            format!(
                "name: paramfile\nnamespace: /pendubot\nlocalhost_only: true\nclock: lockstep\nscenario: {}\nparameters: [{files}]\n{extra}",
                sc.display()
            ),
        )
        .unwrap();
        cfg
    };
    let cfg1 = launch_cfg("one.yaml", "mine.yaml", "plant: { startup_delay_s: 4.0 }\n");
    let steps = [
        "echo '=== dump1'".into(),
        param("dump supervisor --output $DIR/sup1.yaml"),
        param("dump swing_controller --output $DIR/swing1.yaml"),
        param("dump observer --output $DIR/obs1.yaml"),
    ];
    let (log, launch) = with_launch(&dir, &cfg1, &steps);
    let all = format!("{log}\n--- launch.log ---\n{launch}");
    assert!(log.contains("launch=0"), "{all}");
    assert!(launch.contains("/pendubot/supervisor: 1 parameter(s) from the launch's parameter files, in effect from sample 0"), "{all}");
    assert!(launch.contains("/pendubot/supervisor: parameter change #1 (thresholds.c_r = 0.15) took effect at sample 0 "), "{all}");
    assert!(launch.contains("/pendubot/swing_controller: parameter change #1 (energy_removal_gain = 0.3) took effect at sample 0 "), "{all}");
    let sup1 = std::fs::read_to_string(dir.join("sup1.yaml")).unwrap_or_else(|_| panic!("{all}"));
    let swing1 = std::fs::read_to_string(dir.join("swing1.yaml")).unwrap_or_else(|_| panic!("{all}"));
    assert!(sup1.contains("c_r: 0.15"), "{sup1}");
    assert!(swing1.contains("energy_removal_gain: 0.3"), "{swing1}");
    // Exactly the offline run with those values in the scenario.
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
    assert_ne!(offline_jumps(&off), offline_jumps(&unchanged), "the file makes no difference: the test would not see it");

    // The dumps (every parameter, read-only ones included) as the files of a second launch.
    let cfg2 = launch_cfg("two.yaml", "sup1.yaml, swing1.yaml, obs1.yaml", "duration: 0.1\nplant: { startup_delay_s: 4.0 }\n");
    let steps = [
        "echo '=== dump2'".into(),
        param("dump supervisor --output $DIR/sup2.yaml"),
        param("dump swing_controller --output $DIR/swing2.yaml"),
        param("dump observer --output $DIR/obs2.yaml"),
    ];
    let (log, launch) = with_launch(&dir, &cfg2, &steps);
    let all = format!("{log}\n--- launch.log ---\n{launch}");
    assert!(log.contains("launch=0"), "{all}");
    assert_eq!(std::fs::read_to_string(dir.join("sup2.yaml")).unwrap_or_default(), sup1, "{all}");
    assert_eq!(std::fs::read_to_string(dir.join("swing2.yaml")).unwrap_or_default(), swing1, "{all}");
    let obs1 = std::fs::read_to_string(dir.join("obs1.yaml")).unwrap_or_default();
    assert!(obs1.contains("epsilon: 0.02"), "{obs1}");
    assert_eq!(std::fs::read_to_string(dir.join("obs2.yaml")).unwrap_or_default(), obs1, "{all}");
}

/// Parameter files are validated before anything starts: an unknown node, an unknown
/// parameter, a read-only value other than the configuration's, a value the live check refuses
/// (a driver limit raise without plant.torque_limit_max) — each an error with the file and the
/// key path. And the new keys' bounds.
#[test]
fn bad_parameter_files_and_keys_stop_the_launch_before_it_starts() {
    let dir = scratch_dir("lifecycle-badfiles");
    let cases = [
        ("/pendubot/nope:\n  ros__parameters:\n    x: 1.0\n", "bad.yaml: /pendubot/nope: no node of this launch has that name"),
        ("supervisor:\n  ros__parameters:\n    thresholds:\n      c_q: 1.0\n", "bad.yaml: supervisor.ros__parameters.thresholds.c_q: not a parameter of /pendubot/supervisor"),
        ("/pendubot/observer:\n  ros__parameters:\n    ts: 0.001\n", "bad.yaml: /pendubot/observer.ros__parameters.ts: read-only parameter: Double value is: 0.001 differs from the configuration's Double value is: 0.0005"),
        ("plant:\n  ros__parameters:\n    torque_limit: 20.0\n", "bad.yaml: plant: /pendubot/plant.ros__parameters: torque_limit = 20: raising the driver's limit (now 10 N·m) is not allowed"),
        ("supervisor:\n  ros__parameters:\n    thresholds:\n      c_r_exit: 0.01\n", "must exceed c_r"),
        ("supervisor:\n  params: {}\n", "bad.yaml: supervisor: expected the key ros__parameters"),
    ];
    for (text, want) in cases {
        std::fs::write(dir.join("bad.yaml"), text).unwrap();
        let cfg = dir.join("launch.yaml");
        std::fs::write(
            &cfg,
            format!(
                "name: bad\nnamespace: /pendubot\nlocalhost_only: true\nclock: lockstep\nscenario: {}\nparameters: [bad.yaml]\n",
                scenario()
            ),
        )
        .unwrap();
        let out = pendubot(&["launch", cfg.to_str().unwrap()]);
        let err = String::from_utf8_lossy(&out.stderr).to_string() + &String::from_utf8_lossy(&out.stdout);
        assert!(!out.status.success(), "{text}: {err}");
        assert!(err.contains(want), "{text}: want {want:?} in:\n{err}");
        assert!(!err.contains("launch: swing-up"), "nothing started:\n{err}");
    }
    for (extra, want) in [
        ("plant: { torque_limit_max: 8.0 }\n", "plant.torque_limit_max: 8 N·m: expected at least the scenario's plant.hardware.torque_limit (10 N·m"),
        ("plant: { torque_limit_max: -1.0 }\n", "plant.torque_limit_max: -1: expected a finite limit > 0 N·m"),
        ("nodes:\n  plant: { kind: plant }\n  observer: { kind: observer, autostart: false }\n", "nodes.observer.autostart: only managed nodes (kind plant or controller) have a lifecycle"),
    ] {
        let cfg = dir.join("keys.yaml");
        std::fs::write(
            &cfg,
            format!(
                "name: bad\nnamespace: /pendubot\nlocalhost_only: true\nclock: lockstep\nscenario: {}\n{extra}",
                scenario()
            ),
        )
        .unwrap();
        let out = pendubot(&["launch", cfg.to_str().unwrap()]);
        let err = String::from_utf8_lossy(&out.stderr).to_string() + &String::from_utf8_lossy(&out.stdout);
        assert!(!out.status.success(), "{extra}: {err}");
        assert!(err.contains(want), "{extra}: want {want:?} in:\n{err}");
    }
}
