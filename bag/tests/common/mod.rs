//! Shared fixture: a bag of our message types at 1 kHz, with the values written kept for
//! comparison (in Rust, and as JSON for tests/read_bag.py).
#![allow(dead_code)]

use pendubot_bag::{offered_qos_yaml, BagSummary, BagWriter, Qos, WriterOptions};
use pendubot_msgs::builtin_interfaces::Time;
use pendubot_msgs::pendubot_msgs::{DisturbanceAck, Jump, SupervisorStatus};
use pendubot_msgs::sensor_msgs::JointState;
use pendubot_msgs::std_msgs::Header;
use pendubot_msgs::RosMessage;
use serde_json::{json, Value};
use std::path::{Path, PathBuf};

/// Log-time origin: 2023-11-14 22:13:20 UTC.
pub const T0: u64 = 1_700_000_000_000_000_000;
pub const MS: u64 = 1_000_000;

pub const JOINT_STATES: &str = "/pendubot/joint_states";
pub const STATUS: &str = "/pendubot/supervisor/status";
pub const JUMPS: &str = "/pendubot/supervisor/jumps";
pub const DISTURBANCE_ACK: &str = "/pendubot/plant/disturbance_ack";

/// The QoS texts of `pendubot_nodes::dds::QosClass::describe`.
pub const LOOP_QOS: &str = "best_effort, volatile, keep_last(4)";
pub const LATCHED_QOS: &str = "reliable, transient_local, keep_last(100)";
pub const COMMAND_QOS: &str = "reliable, volatile, keep_last(16)";

/// A fresh directory path under the test target directory (removed, not created; each test
/// uses its own name).
pub fn fresh_dir(name: &str) -> PathBuf {
    let base = Path::new(env!("CARGO_TARGET_TMPDIR")).join("pendubot-bag-tests");
    std::fs::create_dir_all(&base).unwrap();
    let dir = base.join(name);
    let _ = std::fs::remove_dir_all(&dir);
    let _ = std::fs::remove_file(dir.with_extension("expected.json"));
    dir
}

/// Runs tests/read_bag.py on `dir` with `expected` if `PENDUBOT_PYTHON` is set and has the
/// modules. Returns whether it ran (it panics if a check failed).
pub fn run_python_readers(dir: &Path, expected: &Value) -> bool {
    // In CI the independent readers are installed by .ci/run (tools/test): a skip there would
    // hide an interop regression, so it fails instead.
    let in_ci = std::env::var_os("CI").is_some();
    let Some(python) = std::env::var_os("PENDUBOT_PYTHON") else {
        assert!(
            !in_ci,
            "CI is set but PENDUBOT_PYTHON is not: the independent bag readers did not run"
        );
        println!(
            "SKIPPED python readers: set PENDUBOT_PYTHON to a python with mcap, \
             mcap-ros2-support and rosbags (python3 -m venv /tmp/bagvenv && \
             /tmp/bagvenv/bin/pip install mcap mcap-ros2-support rosbags)"
        );
        return false;
    };
    let expected_path = dir.with_extension("expected.json");
    std::fs::write(&expected_path, serde_json::to_vec(expected).unwrap()).unwrap();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/read_bag.py");
    let out = std::process::Command::new(&python)
        .arg(&script)
        .arg(dir)
        .arg(&expected_path)
        .output()
        .expect("run PENDUBOT_PYTHON");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    print!("{stdout}");
    eprint!("{stderr}");
    if out.status.code() == Some(77) {
        assert!(
            !in_ci,
            "CI: the Python bag readers are missing modules: {}",
            stdout.trim()
        );
        println!("SKIPPED python readers: {}", stdout.trim());
        return false;
    }
    assert!(out.status.success(), "read_bag.py failed: {stderr}");
    assert!(stdout.contains("python readers OK"));
    true
}

/// The JSON of tests/read_bag.py for a bag as our reader sees it (topics, counts, QoS,
/// messages decoded into our types).
pub fn expected_from_bag(dir: &Path, min_chunks: u64) -> Value {
    let r = pendubot_bag::BagReader::open(dir).unwrap();
    let m = r.metadata();
    let msgs: Vec<_> = r.messages().collect::<Result<_, _>>().unwrap();
    let topics: Vec<Value> = r
        .topics()
        .iter()
        .map(|t| {
            let messages: Vec<Value> = msgs
                .iter()
                .filter(|msg| *msg.topic == *t.name)
                .map(|msg| {
                    let fields = match t.type_name.as_str() {
                        "sensor_msgs/msg/JointState" => joint_state_fields(&msg.decode().unwrap()),
                        "pendubot_msgs/msg/SupervisorStatus" => {
                            status_fields(&msg.decode().unwrap())
                        }
                        "pendubot_msgs/msg/Jump" => jump_fields(&msg.decode().unwrap()),
                        other => panic!("no fields for {other}"),
                    };
                    json!({"log_time": msg.log_time_ns, "publish_time": msg.publish_time_ns,
                           "cdr_hex": hex(&msg.data), "fields": fields})
                })
                .collect();
            let q = t.qos[0];
            json!({"name": t.name, "type": t.type_name, "schema": t.schema_text,
                   "type_hash": t.type_description_hash, "count": messages.len(),
                   "qos": {"reliability": q.reliability.as_str(),
                           "durability": q.durability.as_str(), "depth": q.depth},
                   "messages": messages})
        })
        .collect();
    json!({
        "file": m.relative_file_paths[0],
        "start_ns": m.starting_time_ns,
        "end_ns": m.starting_time_ns + m.duration_ns,
        "min_chunks": min_chunks,
        "ros_distro": m.ros_distro,
        "custom_data": m.custom_data,
        "topics": topics,
    })
}

pub fn stamp(k: u64) -> Time {
    Time::from_nanos((k * MS) as i64)
}

pub fn joint_state(k: u64) -> JointState {
    let t = k as f64 * 1e-3;
    JointState {
        header: Header::at(stamp(k)),
        name: vec!["shoulder".into(), "elbow".into()],
        position: vec![
            0.1 * (10.0 * t).sin(),
            std::f64::consts::PI - 0.2 * (13.0 * t).cos(),
        ],
        velocity: vec![(10.0 * t).cos(), 2.6 * (13.0 * t).sin()],
        effort: if k.is_multiple_of(2) {
            Vec::new()
        } else {
            vec![0.5 * (20.0 * t).cos(), 0.0]
        },
    }
}

pub const MODES: [i8; 6] = [-3, -2, 0, 1, 2, 4];
pub const LAWS: [&str; 3] = ["kappa_u", "kappa_r", "catch"];

pub fn status(k: u64) -> SupervisorStatus {
    let js = joint_state(k);
    SupervisorStatus {
        header: Header::at(stamp(k)),
        sample: k,
        x_hat: [
            js.position[0],
            js.velocity[0],
            js.position[1],
            js.velocity[1],
        ],
        q: MODES[(k / 300 % 6) as usize],
        p: (k % 3) as u8,
        tau: (k % 300) as f64 * 1e-3,
        steps_in_mode: k % 300,
        active_law: LAWS[(k % 3) as usize].into(),
        law_entered: k.is_multiple_of(300),
        w_u: 0.25,
        w_r: -1.5,
        w_ur: k as f64 * 1e-6,
        w_ru: 2.0,
        last_jump_time: (k / 300 * 300) as f64 * 1e-3,
        last_jump_from: -2,
        last_jump_to: 0,
        last_jump_rule: 3,
        jumped: k.is_multiple_of(300),
        angle_offsets: [1e-3, -2e-3],
        rezeroed: false,
    }
}

pub fn jump(k: u64) -> Jump {
    let from = MODES[((k / 300 + 5) % 6) as usize];
    let to = MODES[(k / 300 % 6) as usize];
    Jump {
        header: Header::at(stamp(k)),
        sample: k,
        from_q: from,
        to_q: to,
        from_p: 1,
        to_p: 2,
        rule: (k / 300 % 7) as u8 + 1,
        reason: format!("sample {k}: q {from} -> {to}"),
    }
}

fn stamp_fields(t: Time) -> (i64, u64) {
    (t.sec as i64, t.nanosec as u64)
}

pub fn joint_state_fields(m: &JointState) -> Value {
    let (sec, ns) = stamp_fields(m.header.stamp);
    json!({"stamp_sec": sec, "stamp_nanosec": ns, "name": m.name, "position": m.position,
           "velocity": m.velocity, "effort": m.effort})
}

pub fn status_fields(m: &SupervisorStatus) -> Value {
    let (sec, ns) = stamp_fields(m.header.stamp);
    json!({"stamp_sec": sec, "stamp_nanosec": ns, "sample": m.sample, "q": m.q, "p": m.p,
           "tau": m.tau, "x_hat": m.x_hat, "active_law": m.active_law,
           "law_entered": m.law_entered, "last_jump_from": m.last_jump_from,
           "angle_offsets": m.angle_offsets})
}

pub fn jump_fields(m: &Jump) -> Value {
    let (sec, ns) = stamp_fields(m.header.stamp);
    json!({"stamp_sec": sec, "stamp_nanosec": ns, "from_q": m.from_q, "to_q": m.to_q,
           "rule": m.rule, "reason": m.reason})
}

/// One message as written.
#[derive(Debug, Clone, PartialEq)]
pub struct Written {
    pub topic: String,
    pub log_time: u64,
    pub publish_time: u64,
    pub bytes: Vec<u8>,
}

pub struct Fixture {
    pub summary: BagSummary,
    pub written: Vec<Written>,
    /// JSON for tests/read_bag.py.
    pub expected: Value,
    pub samples: u64,
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// Writes `samples` 1 kHz samples: joint states and supervisor status every sample, a jump
/// every 300 samples, and a topic without messages. Joint states report 3 dropped messages.
pub fn write_fixture(dir: &Path, samples: u64, options: WriterOptions) -> Fixture {
    let mut w = BagWriter::create(dir, options).unwrap();
    let loop_qos = Qos::from_description(LOOP_QOS).unwrap();
    let latched = Qos::from_description(LATCHED_QOS).unwrap();
    let command = Qos::from_description(COMMAND_QOS).unwrap();

    let js = w
        .add_msg_topic::<JointState>(JOINT_STATES, &[loop_qos])
        .unwrap();
    // The string API, as `pendubot bag record` calls it for a discovered topic.
    let st = w
        .add_topic(
            STATUS,
            &SupervisorStatus::full_name(),
            &SupervisorStatus::schema_text(),
            &offered_qos_yaml(&[loop_qos]),
        )
        .unwrap();
    let ju = w.add_msg_topic::<Jump>(JUMPS, &[latched]).unwrap();
    w.add_msg_topic::<DisturbanceAck>(DISTURBANCE_ACK, &[command])
        .unwrap();

    let mut written = Vec::new();
    let mut msgs: Vec<(&str, Vec<Value>)> = vec![
        (JOINT_STATES, vec![]),
        (STATUS, vec![]),
        (JUMPS, vec![]),
        (DISTURBANCE_ACK, vec![]),
    ];
    let mut record = |topic: &str, log: u64, publish: u64, bytes: Vec<u8>, f: Value| {
        let entry = msgs.iter_mut().find(|(t, _)| *t == topic).unwrap();
        entry
            .1
            .push(json!({"log_time": log, "publish_time": publish,
                                "cdr_hex": hex(&bytes), "fields": f}));
        written.push(Written {
            topic: topic.to_string(),
            log_time: log,
            publish_time: publish,
            bytes,
        });
    };
    for k in 0..samples {
        let publish = T0 + k * MS;
        let m = joint_state(k);
        w.write_msg(js, publish + 20_000, publish, &m).unwrap();
        let b = pendubot_bag::to_cdr(&m).unwrap();
        record(
            JOINT_STATES,
            publish + 20_000,
            publish,
            b,
            joint_state_fields(&m),
        );

        let m = status(k);
        let b = pendubot_bag::to_cdr(&m).unwrap();
        // The raw API with wire bytes.
        w.write(st, publish + 150_000, publish + 100_000, &b)
            .unwrap();
        record(
            STATUS,
            publish + 150_000,
            publish + 100_000,
            b,
            status_fields(&m),
        );

        if k.is_multiple_of(300) {
            let m = jump(k);
            w.write_msg(ju, publish + 160_000, publish + 100_000, &m)
                .unwrap();
            let b = pendubot_bag::to_cdr(&m).unwrap();
            record(
                JUMPS,
                publish + 160_000,
                publish + 100_000,
                b,
                jump_fields(&m),
            );
        }
    }
    w.note_dropped(js, 2);
    w.note_dropped(js, 1);
    let summary = w.finish().unwrap();

    let start = written.iter().map(|m| m.log_time).min().unwrap();
    let end = written.iter().map(|m| m.log_time).max().unwrap();
    let defs = [
        (JOINT_STATES, JointState::DEF, LOOP_QOS),
        (STATUS, SupervisorStatus::DEF, LOOP_QOS),
        (JUMPS, Jump::DEF, LATCHED_QOS),
        (DISTURBANCE_ACK, DisturbanceAck::DEF, COMMAND_QOS),
    ];
    let topics: Vec<Value> = defs
        .iter()
        .map(|(name, def, qos)| {
            let q = Qos::from_description(qos).unwrap();
            let messages = msgs.iter().find(|(t, _)| t == name).unwrap().1.clone();
            let (ty, schema, hash) = (def.full_name(), def.schema_text(), def.type_hash().unwrap());
            json!({"name": name, "type": ty, "schema": schema, "type_hash": hash,
                   "count": messages.len(),
                   "qos": {"reliability": q.reliability.as_str(),
                           "durability": q.durability.as_str(), "depth": q.depth},
                   "messages": messages})
        })
        .collect();
    let file = summary
        .mcap_path
        .file_name()
        .unwrap()
        .to_string_lossy()
        .into_owned();
    let expected = json!({
        "file": file,
        "start_ns": start,
        "end_ns": end,
        "min_chunks": 2,
        "ros_distro": summary.metadata.ros_distro,
        "custom_data": {"pendubot.dropped_total": "3",
                        format!("pendubot.dropped:{JOINT_STATES}"): "3"},
        "topics": topics,
    });
    Fixture {
        summary,
        written,
        expected,
        samples,
    }
}
