//! The Foxglove bridge and the URDF as a user's tools see them: a lockstep graph launched with
//! `foxglove:` in its config (inside tools/netns-run, localhost-only), and a Foxglove WebSocket
//! client that is not ours (tests/foxglove_client.py: Python `websockets`, messages decoded by
//! `rosbags` from the schemas the bridge advertises) that lists the channels, subscribes to
//! joint_states, supervisor/jumps, robot_description and /tf before sample 0, and decodes them.
//! The URDFs are read by an independent parser (`urdf_parser_py`).
//!
//! The Python peers come from tools/test (target/test-venv, $PENDUBOT_PYTHON); without them the
//! checks that need them say SKIPPED (CI must have them).

mod common;
use common::*;
use pendubot_msgs::pendubot_msgs::Jump;
use pendubot_msgs::sensor_msgs::JointState;
use pendubot_msgs::std_msgs::StringMsg;
use pendubot_msgs::tf2_msgs::TFMessage;
use pendubot_msgs::RosMessage;
use serde_json::Value;
use std::process::Command;

const TS: f64 = 0.0005;
/// The P-1's θ (seed 002): the URDF's link 1 is θ3/θ5, link 2 (nominal uniform rod) 1.5 θ2/θ5.
const P1_THETA: [f64; 7] = [0.0271, 0.0091, 0.0072, 0.1817, 0.0640, 0.0034, 0.0014];

/// A Python with the packages, or None (SKIPPED; CI must have them).
fn python(modules: &str, what: &str) -> Option<String> {
    let py = std::env::var("PENDUBOT_PYTHON").ok();
    let ok = py.as_ref().is_some_and(|p| {
        Command::new(p)
            .args(["-c", &format!("import {modules}")])
            .status()
            .is_ok_and(|s| s.success())
    });
    if ok {
        return py;
    }
    assert!(
        std::env::var_os("CI").is_none(),
        "CI must provide {modules} in PENDUBOT_PYTHON (tools/test installs them)"
    );
    println!("SKIPPED {what}: PENDUBOT_PYTHON with {modules} is not set up (run tools/test)");
    None
}

/// Joints and links of a URDF as urdf_parser_py reads them.
fn parse_urdf(py: &str, urdf: &str) -> Value {
    let script = "import sys, json\nfrom urdf_parser_py.urdf import URDF\n\
        r = URDF.from_xml_string(sys.stdin.read().encode())\n\
        out = {'name': r.name, 'root': r.get_root(), 'joints': {}, 'links': {}}\n\
        for j in r.joints:\n    out['joints'][j.name] = dict(type=j.type, parent=j.parent, child=j.child, axis=list(j.axis), xyz=list(j.origin.xyz), damping=(j.dynamics.damping if j.dynamics else None), effort=(j.limit.effort if j.limit else None))\n\
        for l in r.links:\n    v = l.visual\n    g = v.geometry if v else None\n    out['links'][l.name] = dict(length=getattr(g, 'length', None), visual_xyz=(list(v.origin.xyz) if v else None), mass=(l.inertial.mass if l.inertial else None), com=(list(l.inertial.origin.xyz) if l.inertial else None))\n\
        print(json.dumps(out))\n";
    let mut child = Command::new(py)
        .args(["-c", script])
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    use std::io::Write;
    child
        .stdin
        .take()
        .unwrap()
        .write_all(urdf.as_bytes())
        .unwrap();
    let o = child.wait_with_output().unwrap();
    assert!(
        o.status.success(),
        "urdf_parser_py rejected the URDF: {}\n{urdf}",
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_slice(&o.stdout).unwrap()
}

fn close(a: &Value, b: f64) -> bool {
    a.as_f64().is_some_and(|a| (a - b).abs() < 1e-9)
}

/// Two links in a chain base_link → link1 → link2, both joints about +y, with these lengths.
fn check_arm(u: &Value, l1: f64, l2: f64) {
    let (sh, el) = (&u["joints"]["shoulder"], &u["joints"]["elbow"]);
    assert_eq!(u["root"], "base_link", "{u}");
    assert_eq!(
        (&sh["parent"], &sh["child"], &el["parent"], &el["child"]),
        (
            &Value::from("base_link"),
            &Value::from("link1"),
            &Value::from("link1"),
            &Value::from("link2")
        ),
        "{u}"
    );
    for j in [sh, el] {
        assert_eq!(j["type"], "continuous", "{u}");
        assert_eq!(j["axis"], serde_json::json!([0.0, 1.0, 0.0]), "{u}");
    }
    assert!(close(&sh["xyz"][2], 0.0), "{u}");
    assert!(close(&el["xyz"][2], l1), "elbow at l1 = {l1}: {u}");
    for (link, l) in [("link1", l1), ("link2", l2)] {
        let v = &u["links"][link];
        assert!(close(&v["length"], l), "{link} length {l}: {u}");
        assert!(
            close(&v["visual_xyz"][2], 0.5 * l),
            "{link} drawn from its joint: {u}"
        );
    }
}

#[test]
fn urdf_of_a_physical_plant_has_its_link_lengths_masses_and_joint_axes() {
    let out = pendubot(&["urdf", "launch-configs/plants/lab-arm-physical.yaml"]);
    assert!(out.status.success(), "{out:?}");
    let text = String::from_utf8(out.stdout).unwrap();
    let bad = pendubot(&["urdf", "launch-configs/plants/nonexistent.yaml"]);
    assert!(!bad.status.success());
    assert!(
        String::from_utf8_lossy(&bad.stderr).contains("nonexistent.yaml"),
        "{bad:?}"
    );
    let Some(py) = python("urdf_parser_py.urdf", "the URDF parser check") else {
        assert!(text.contains("<joint name=\"elbow\" type=\"continuous\">"));
        return;
    };
    // launch-configs/plants/lab-arm-physical.yaml: 0.25 m + 0.30 m, com 0.12 / 0.15 m,
    // 0.80 / 0.40 kg, joint friction 0.005 / 0.002, 8 N·m motor.
    let u = parse_urdf(&py, &text);
    check_arm(&u, 0.25, 0.30);
    assert_eq!(u["name"], "lab-arm-physical");
    assert!(close(&u["links"]["link1"]["mass"], 0.80), "{u}");
    assert!(close(&u["links"]["link2"]["mass"], 0.40), "{u}");
    assert!(close(&u["links"]["link1"]["com"][2], 0.12), "{u}");
    assert!(close(&u["links"]["link2"]["com"][2], 0.15), "{u}");
    assert!(close(&u["joints"]["shoulder"]["damping"], 0.005), "{u}");
    assert!(close(&u["joints"]["elbow"]["damping"], 0.002), "{u}");
    assert!(close(&u["joints"]["shoulder"]["effort"], 8.0), "{u}");
    assert!(
        u["joints"]["elbow"]["effort"].is_null(),
        "the elbow is passive: {u}"
    );

    // A plant given by θ: link 1 exact from θ3/θ5, link 2 the nominal rod.
    let out = pendubot(&["urdf", "launch-configs/plants/p1.yaml"]);
    assert!(out.status.success(), "{out:?}");
    let t = P1_THETA;
    check_arm(
        &parse_urdf(&py, &String::from_utf8(out.stdout).unwrap()),
        t[2] / t[4],
        1.5 * t[1] / t[4],
    );
}

#[test]
fn bad_foxglove_keys_are_reported_with_their_key_path() {
    let dir = scratch_dir("foxglove-bad");
    let root = repo_root().canonicalize().unwrap();
    let cfg = dir.join("bad.yaml");
    std::fs::write(
        &cfg,
        format!(
            "name: bad\nclock: lockstep\nlocalhost_only: true\nscenario: {}/launch-configs/scenarios/swing-up-from-rest.yaml\nfoxglove: {{ port: 8765, address: everywhere }}\n",
            root.display()
        ),
    )
    .unwrap();
    for args in [
        vec!["launch", cfg.to_str().unwrap()],
        vec!["foxglove", "--config", cfg.to_str().unwrap()],
    ] {
        let out = pendubot(&args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(
            err.contains("bad.yaml") && err.contains("foxglove.address: \"everywhere\""),
            "{args:?}: {err}"
        );
    }
}

/// The schema a channel must carry (rosbag2's ros2msg layout of the crate's definitions).
fn check_channel(channels: &[Value], topic: &str, schema_name: &str, schema: &str) -> Value {
    let c = channels
        .iter()
        .find(|c| c["topic"] == topic)
        .unwrap_or_else(|| {
            panic!(
                "no channel {topic}: {:?}",
                channels.iter().map(|c| &c["topic"]).collect::<Vec<_>>()
            )
        });
    assert_eq!(c["encoding"], "cdr", "{c}");
    assert_eq!(c["schemaEncoding"], "ros2msg", "{c}");
    assert_eq!(c["schemaName"], schema_name, "{c}");
    assert_eq!(c["schema"], schema, "{c}");
    c.clone()
}

#[test]
fn a_foxglove_client_decodes_joint_states_jumps_urdf_and_tf_of_a_lockstep_run() {
    let Some(py) = python(
        "websockets, rosbags, urdf_parser_py.urdf",
        "the Foxglove client check",
    ) else {
        return;
    };
    let dir = scratch_dir("foxglove");
    let root = repo_root().canonicalize().unwrap();
    let cfg = dir.join("launch.yaml");
    // startup_delay_s: the client connects and subscribes before sample 0.
    std::fs::write(
        &cfg,
        format!(
            "name: foxglove-test\nnamespace: /pendubot\nlocalhost_only: true\nclock: lockstep\nduration: 4.0\nscenario: {}/launch-configs/scenarios/swing-up-from-rest.yaml\nplant: {{ startup_delay_s: 4.0 }}\nfoxglove: {{ port: 8765 }}\n",
            root.display()
        ),
    )
    .unwrap();
    let exe = env!("CARGO_BIN_EXE_pendubot");
    let client = root.join("tests/foxglove_client.py");
    let (c, d) = (cfg.display(), dir.display());
    let script = format!(
        "{exe} launch {c} > {d}/launch.log 2>&1 & L=$!\n\
         {py} {client} ws://127.0.0.1:8765 --wait-for /pendubot/joint_states /pendubot/supervisor/jumps --subscribe /pendubot/joint_states /pendubot/supervisor/jumps /pendubot/robot_description /tf /pendubot/supervisor/thresholds --timeout 90 > {d}/client.json 2> {d}/client.err; echo client=$? >> {d}/status\n\
         wait $L; echo launch=$? >> {d}/status\n",
        client = client.display()
    );
    let out = Command::new(repo_root().join("tools/netns-run"))
        .args(["sh", "-c", &script])
        .output()
        .unwrap();
    let read = |f: &str| std::fs::read_to_string(dir.join(f)).unwrap_or_default();
    let (launch, status, cerr) = (read("launch.log"), read("status"), read("client.err"));
    let ctx = format!(
        "script {:?}\n--- status\n{status}\n--- launch\n{launch}\n--- client stderr\n{cerr}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        status.contains("launch=0") && status.contains("client=0"),
        "{ctx}"
    );
    let v: Value = serde_json::from_str(&read("client.json")).expect(&ctx);
    assert_eq!(v["decode_errors"], serde_json::json!([]), "{ctx}");
    let channels = v["channels"].as_array().unwrap().clone();

    // Channels: every graph topic with its ros2msg schema; down-sampling said in the metadata.
    let js = check_channel(
        &channels,
        "/pendubot/joint_states",
        "sensor_msgs/msg/JointState",
        &JointState::schema_text(),
    );
    assert!(
        js["metadata"]["downsampling"]
            .as_str()
            .is_some_and(|s| s.contains("per client to at most 200 Hz")),
        "{js}"
    );
    assert_eq!(
        js["metadata"]["type_hash"],
        "RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e"
    );
    let jumps_ch = check_channel(
        &channels,
        "/pendubot/supervisor/jumps",
        "pendubot_msgs/msg/Jump",
        &Jump::schema_text(),
    );
    assert!(
        jumps_ch["metadata"]["downsampling"]
            .as_str()
            .is_some_and(|s| s.starts_with("none")),
        "{jumps_ch}"
    );
    check_channel(
        &channels,
        "/pendubot/robot_description",
        "std_msgs/msg/String",
        &StringMsg::schema_text(),
    );
    check_channel(
        &channels,
        "/tf",
        "tf2_msgs/msg/TFMessage",
        &TFMessage::schema_text(),
    );
    let topics: Vec<&str> = channels
        .iter()
        .map(|c| c["topic"].as_str().unwrap())
        .collect();
    for t in [
        "/pendubot/state_estimate",
        "/pendubot/supervisor/status",
        "/pendubot/torque_command",
        "/rosout",
        "/clock",
    ] {
        assert!(topics.contains(&t), "{t} advertised: {topics:?}");
    }
    // The shipped layout (docs/foxglove-layout.json) plots only what the bridge serves: every
    // topic it names is advertised, every field it reads is in that channel's schema.
    let layout: Value = serde_json::from_str(
        &std::fs::read_to_string(root.join("docs/foxglove-layout.json")).unwrap(),
    )
    .unwrap();
    let mut refs: Vec<String> = Vec::new();
    fn walk(v: &Value, out: &mut Vec<String>) {
        match v {
            Value::Object(o) => {
                for (k, x) in o {
                    if let (true, Some(s)) = (
                        ["value", "topicPath", "topic", "topicToRender"].contains(&k.as_str()),
                        x.as_str(),
                    ) {
                        if s.starts_with('/') {
                            out.push(s.to_string());
                        }
                    }
                    walk(x, out);
                }
            }
            Value::Array(a) => a.iter().for_each(|x| walk(x, out)),
            _ => {}
        }
    }
    walk(&layout["configById"], &mut refs);
    assert!(refs.len() >= 15, "{refs:?}");
    for r in &refs {
        let (topic, field) = match r.split_once('.') {
            Some((t, f)) => (t, Some(f.split(['[', '.']).next().unwrap())),
            None => (r.as_str(), None),
        };
        let c = channels
            .iter()
            .find(|c| c["topic"] == topic)
            .unwrap_or_else(|| panic!("layout reads {r}: {topic} is not advertised ({topics:?})"));
        if let Some(f) = field {
            let schema = c["schema"].as_str().unwrap();
            let in_schema = if c["encoding"] == "json" {
                schema.contains(&format!("\"{f}\""))
            } else {
                schema.lines().any(|l| {
                    let mut w = l.split_whitespace();
                    w.next().is_some() && w.next() == Some(f)
                })
            };
            assert!(
                in_schema,
                "layout reads {r}: no field {f} in {topic}'s schema"
            );
        }
    }

    // Lazy: only what the client viewed was subscribed on DDS.
    assert!(
        launch.contains("foxglove: subscribed to /pendubot/joint_states on DDS"),
        "{ctx}"
    );
    assert!(
        !launch.contains("subscribed to /pendubot/state_estimate on DDS")
            && !launch.contains("subscribed to /pendubot/supervisor/status on DDS"),
        "topics nobody views are not subscribed: {ctx}"
    );

    let msgs = &v["messages"];
    // Jumps: the offline run's (the lockstep graph equals it), every one, none down-sampled.
    let (offline, _) = pendubot_json(&["sim", "--json", "--no-output"]);
    let expected: Vec<(i64, i64, i64, i64)> = offline["jumps"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|j| j["t"].as_f64().unwrap() < 4.0)
        .map(|j| {
            (
                (j["t"].as_f64().unwrap() / TS).round() as i64,
                j["from"].as_i64().unwrap(),
                j["to"].as_i64().unwrap(),
                j["rule"].as_i64().unwrap(),
            )
        })
        .collect();
    let got: Vec<(i64, i64, i64, i64)> = msgs["/pendubot/supervisor/jumps"]
        .as_array()
        .expect(&ctx)
        .iter()
        .map(|m| {
            let m = &m["msg"];
            (
                m["sample"].as_i64().unwrap(),
                m["from_q"].as_i64().unwrap(),
                m["to_q"].as_i64().unwrap(),
                m["rule"].as_i64().unwrap(),
            )
        })
        .collect();
    assert!(expected.len() >= 3, "{offline}");
    assert_eq!(got, expected, "jumps over Foxglove = offline jumps");

    // Joint states: decoded, in order, from the start, at most 200 Hz per client.
    let js: Vec<(u64, f64, [f64; 2])> = msgs["/pendubot/joint_states"]
        .as_array()
        .expect(&ctx)
        .iter()
        .map(|m| {
            let s = &m["msg"]["header"]["stamp"];
            let p = &m["msg"]["position"];
            assert_eq!(m["msg"]["name"], serde_json::json!(["shoulder", "elbow"]));
            (
                m["log_time"].as_u64().unwrap(),
                s["sec"].as_f64().unwrap() + 1e-9 * s["nanosec"].as_f64().unwrap(),
                [p[0].as_f64().unwrap(), p[1].as_f64().unwrap()],
            )
        })
        .collect();
    assert!(js.len() > 50, "{} joint states", js.len());
    assert!(
        js[0].1 < 0.05,
        "subscribed before the run: first stamp {}",
        js[0].1
    );
    // The rest hangs at φ1 ≈ ±π (SPEC: A_r); the run ends near the upright.
    assert!(
        (js[0].2[0].abs() - std::f64::consts::PI).abs() < 0.3,
        "{:?}",
        js[0]
    );
    let last_stamp = js[js.len() - 1].1;
    assert!(last_stamp > 3.5, "received up to the end: {last_stamp}");
    let min_gap = js
        .windows(2)
        .map(|w| w[1].0 as i64 - w[0].0 as i64)
        .min()
        .unwrap();
    assert!(
        min_gap >= 4_999_000,
        "per-client limit 200 Hz: min gap {min_gap} ns"
    );
    assert!(js.windows(2).all(|w| w[1].1 >= w[0].1), "stamps in order");
    let produced = (last_stamp - js[0].1) / TS + 1.0;
    assert!(
        (js.len() as f64) < produced / 3.0,
        "down-sampled: {} of {produced} samples",
        js.len()
    );

    // /tf: base_link → link1 → link2, rotated about +y by the joint states' angles (the tf of a
    // sample and the sample itself carry the same log time).
    let l1 = P1_THETA[2] / P1_THETA[4];
    let tfs = msgs["/tf"].as_array().expect(&ctx);
    assert!(tfs.len() > 50, "{} tf messages", tfs.len());
    let mut matched = 0;
    for m in tfs {
        let tr = m["msg"]["transforms"].as_array().unwrap();
        assert_eq!(tr.len(), 2);
        assert_eq!(
            (
                &tr[0]["header"]["frame_id"],
                &tr[0]["child_frame_id"],
                &tr[1]["header"]["frame_id"],
                &tr[1]["child_frame_id"]
            ),
            (
                &Value::from("base_link"),
                &Value::from("link1"),
                &Value::from("link1"),
                &Value::from("link2")
            )
        );
        assert!(close(&tr[1]["transform"]["translation"]["z"], l1));
        if let Some(j) = js.iter().find(|j| j.0 == m["log_time"].as_u64().unwrap()) {
            for (i, t) in tr.iter().enumerate() {
                let q = &t["transform"]["rotation"];
                let half = 0.5 * j.2[i];
                assert!(
                    close(&q["y"], half.sin()) && close(&q["w"], half.cos()),
                    "{q} vs {:?}",
                    j.2
                );
                assert!(close(&q["x"], 0.0) && close(&q["z"], 0.0));
            }
            matched += 1;
        }
    }
    assert!(
        matched * 10 >= tfs.len() * 9,
        "tf and joint states from the same samples: {matched} of {}",
        tfs.len()
    );

    // The design's thresholds (launch-configs/designs/p1.design.yaml), for the energy plots.
    let th = msgs["/pendubot/supervisor/thresholds"]
        .as_array()
        .expect(&ctx);
    assert!(th.len() >= 10, "10 Hz over the run: {}", th.len());
    let design: serde_yaml::Value = serde_yaml::from_str(
        &std::fs::read_to_string(root.join("launch-configs/designs/p1.design.yaml")).unwrap(),
    )
    .unwrap();
    for key in ["c_u", "c_u_exit", "c_r", "c_r_to_u"] {
        let want = design["supervisor"]["thresholds"][key].as_f64().unwrap();
        assert!(
            close(&th[0]["msg"][key], want),
            "{key}: {} vs {want}",
            th[0]["msg"]
        );
    }

    // robot_description: the URDF of the launch's plant (the P-1), once, to the subscriber.
    let desc = msgs["/pendubot/robot_description"].as_array().expect(&ctx);
    assert_eq!(desc.len(), 1, "{desc:?}");
    let u = parse_urdf(&py, desc[0]["msg"]["data"].as_str().unwrap());
    check_arm(&u, l1, 1.5 * P1_THETA[1] / P1_THETA[4]);
}
