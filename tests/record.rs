//! Issue 14 item 3, bags from sample 0: a lockstep `pendubot launch --record BAG` holds every
//! sample 0..N−1 of the loop topics (read back by our reader, by `bag info`, and by the
//! independent Python reader `rosbags` when PENDUBOT_PYTHON has it); a recorder started after
//! the launch says in `bag info` how many samples it missed at the start.

mod common;
use common::*;
use pendubot_bag::{sample_spans, BagReader};
use pendubot_msgs::sensor_msgs::JointState;
use std::path::Path;
use std::process::Command;

const TS_NS: i64 = 500_000; // swing-up-from-rest: Ts = 0.5 ms

/// One DDS copy of each lockstep sample (the default sends two, from two writers, against
/// random loss; the bag would hold both): the counts below are of publications.
fn launch_config(dir: &Path, duration: f64, record: &str) -> std::path::PathBuf {
    let root = repo_root().canonicalize().unwrap();
    let cfg = dir.join("launch.yaml");
    std::fs::write(
        &cfg,
        format!(
            "name: record-test\nnamespace: /pendubot\nlocalhost_only: true\nclock: lockstep\n\
             scenario: {}/launch-configs/scenarios/swing-up-from-rest.yaml\nduration: {duration}\n\
             plant: {{ lockstep_copies: 1 }}\n{record}",
            root.display()
        ),
    )
    .unwrap();
    cfg
}

fn in_netns(script: &str) -> std::process::Output {
    Command::new(repo_root().join("tools/netns-run"))
        .args(["sh", "-c", script])
        .output()
        .unwrap()
}

/// The stamps of joint_states in the bag, in the order recorded, as sample indices.
fn joint_state_samples(bag: &Path) -> Vec<i64> {
    let reader = BagReader::open(bag).unwrap();
    let mut out = Vec::new();
    for m in reader.messages() {
        let m = m.unwrap();
        if &*m.topic == "/pendubot/joint_states" {
            let js: JointState = m.decode().unwrap();
            let ns =
                i64::from(js.header.stamp.sec) * 1_000_000_000 + i64::from(js.header.stamp.nanosec);
            assert_eq!(ns % TS_NS, 0, "stamp {ns} ns is not k·Ts");
            out.push(ns / TS_NS);
        }
    }
    out
}

/// The same with the independent reader (rosbags), if PENDUBOT_PYTHON has it.
fn python_joint_state_samples(bag: &Path) -> Option<Vec<i64>> {
    let python = std::env::var_os("PENDUBOT_PYTHON")?;
    let script = format!(
        r#"
import json, sys
from pathlib import Path
try:
    from rosbags.highlevel import AnyReader
except ImportError as e:
    print("SKIP", e); sys.exit(77)
out = []
with AnyReader([Path({bag:?})]) as r:
    conns = [c for c in r.connections if c.topic == "/pendubot/joint_states"]
    for c, t, raw in r.messages(connections=conns):
        m = r.deserialize(raw, c.msgtype)
        ns = m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
        assert ns % {TS_NS} == 0, ns
        out.append(ns // {TS_NS})
print(json.dumps(out))
"#,
        bag = bag.display().to_string()
    );
    let o = Command::new(python).args(["-c", &script]).output().unwrap();
    if o.status.code() == Some(77) {
        assert!(
            std::env::var_os("CI").is_none(),
            "CI: rosbags missing in PENDUBOT_PYTHON"
        );
        println!(
            "SKIPPED python reader: {}",
            String::from_utf8_lossy(&o.stdout)
        );
        return None;
    }
    assert!(
        o.status.success(),
        "python reader failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    Some(serde_json::from_slice(&o.stdout).expect("python printed JSON"))
}

#[test]
fn lockstep_launch_record_holds_samples_from_zero() {
    let dir = scratch_dir("record");
    // Topics from the config, the bag path from --record (the flag overrides record.path).
    let cfg = launch_config(
        &dir,
        1.0,
        "record: { path: not-this-one, topics: [/pendubot/joint_states, /pendubot/state_estimate, /pendubot/supervisor/status, /pendubot/torque_command] }\n",
    );
    let bag = dir.join("bag");
    let exe = env!("CARGO_BIN_EXE_pendubot");
    let out = in_netns(&format!(
        "{exe} launch {} --record {} > {d}/launch.log 2>&1; echo launch=$? >> {d}/launch.log\n\
         {exe} bag info {} > {d}/info.txt 2>&1",
        cfg.display(),
        bag.display(),
        bag.display(),
        d = dir.display()
    ));
    let log = std::fs::read_to_string(dir.join("launch.log")).unwrap_or_default();
    let info = std::fs::read_to_string(dir.join("info.txt")).unwrap_or_default();
    let ctx = format!(
        "status {:?}\n--- launch\n{log}\n--- info\n{info}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(log.contains("launch=0"), "{ctx}");
    assert!(log.contains("recorder's subscriptions matched"), "{ctx}");
    assert!(
        !dir.join("not-this-one").exists(),
        "--record overrides record.path"
    );
    let n = 2000; // 1 s at Ts = 0.5 ms
                  // A lockstep sample whose command is late is re-published (retry_interval_s): the bag holds
                  // every publication, so such a sample is there twice — the plant says how many.
    let republished: u64 = log
        .split_once("re-publications ")
        .and_then(|(_, r)| r.split(',').next())
        .and_then(|r| r.trim().parse().ok())
        .unwrap_or_else(|| panic!("the plant reports its re-publications\n{ctx}"));
    let ours = joint_state_samples(&bag);
    assert_eq!(ours.len() as u64, n as u64 + republished, "{ctx}");
    let mut distinct = ours.clone();
    distinct.dedup();
    assert_eq!(
        distinct,
        (0..n).collect::<Vec<i64>>(),
        "joint_states holds samples 0..N-1 exactly, in order, no gap\n{ctx}"
    );
    // Every loop topic, as `bag info` computes it.
    let spans = sample_spans(&BagReader::open(&bag).unwrap()).unwrap();
    assert_eq!(spans.len(), 4, "{spans:?}");
    for s in &spans {
        assert_eq!(
            (s.first, s.last, s.distinct, s.missing_inside),
            (0, n as u64 - 1, n as u64, 0),
            "{s:?}"
        );
    }
    let js = spans
        .iter()
        .find(|s| s.topic == "/pendubot/joint_states")
        .unwrap();
    assert_eq!(js.repeated, republished, "{js:?}");
    assert!(
        info.contains("/pendubot/joint_states: samples 0..1999 (2000 held)"),
        "{ctx}"
    );
    if republished == 0 {
        assert!(
            info.contains("/pendubot/joint_states: samples 0..1999 (2000 held), none missing"),
            "{ctx}"
        );
    }
    assert!(!info.contains("recorder joined"), "{ctx}");
    // Only the configured topics.
    let reader = BagReader::open(&bag).unwrap();
    assert_eq!(reader.topics().len(), 4, "{ctx}");
    if let Some(py) = python_joint_state_samples(&bag) {
        assert_eq!(py, ours, "the independent reader sees the same samples");
        println!(
            "python reader (rosbags): {} joint_states ({republished} re-published), samples 0..{}",
            py.len(),
            n - 1
        );
    }
}

#[test]
fn a_recorder_that_joined_late_says_so() {
    let dir = scratch_dir("record-late");
    let cfg = launch_config(&dir, 8.0, "");
    let bag = dir.join("bag");
    let exe = env!("CARGO_BIN_EXE_pendubot");
    // The recorder starts once the plant is running: it misses the start.
    let out = in_netns(&format!(
        "{exe} launch {c} > {d}/launch.log 2>&1 & L=$!\n\
         for i in $(seq 1 200); do grep -q 'starting at sample 0' {d}/launch.log && break; sleep 0.05; done\n\
         sleep 0.5\n\
         {exe} bag record --all -o {b} --config {c} > {d}/record.log 2>&1 & R=$!\n\
         wait $L; echo launch=$? >> {d}/launch.log\n\
         sleep 0.3; kill -TERM $R; wait $R\n\
         {exe} bag info {b} > {d}/info.txt 2>&1",
        c = cfg.display(),
        b = bag.display(),
        d = dir.display()
    ));
    let log = std::fs::read_to_string(dir.join("launch.log")).unwrap_or_default();
    let info = std::fs::read_to_string(dir.join("info.txt")).unwrap_or_default();
    let ctx = format!(
        "status {:?}\n--- launch\n{log}\n--- info\n{info}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(log.contains("launch=0"), "{ctx}");
    let spans = sample_spans(&BagReader::open(&bag).unwrap()).unwrap();
    let js = spans
        .iter()
        .find(|s| s.topic == "/pendubot/joint_states")
        .unwrap_or_else(|| panic!("joint_states recorded\n{ctx}"));
    let ours = joint_state_samples(&bag);
    assert!(js.first > 0, "{js:?}");
    assert_eq!(
        js.first as i64, ours[0],
        "the first sample held, as our reader sees it"
    );
    assert_eq!(js.missing_start(), js.first);
    assert!(
        info.contains("loop samples before the recorder joined are missing"),
        "not just \"0 dropped\"\n{ctx}"
    );
    assert!(
        info.contains(&format!(
            "/pendubot/joint_states: samples {}..{} ",
            js.first, js.last
        )) && info.contains(&format!(
            "{} missing at the start (the recorder joined late)",
            js.first
        )),
        "{ctx}"
    );
}
