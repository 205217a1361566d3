//! Logging as a user and a ROS 2 tool see it: a lockstep graph run with `pendubot bag record
//! /rosout` (inside tools/netns-run, localhost-only) whose bag, decoded by the independent Python
//! reader (rosbags), holds `rcl_interfaces/msg/Log` records from every node with rclcpp's logger
//! names and the right levels, the supervisor's jumps among them; `--log-level` reaches the
//! launcher's children; the console shows the level of non-INFO records; and `--log-level` /
//! `RUST_LOG` filter a command's diagnostics.

mod common;
use common::*;
use pendubot_msgs::rcl_interfaces::Log;
use std::collections::{BTreeMap, BTreeSet};
use std::process::Command;

#[derive(Debug, Clone)]
struct Rec {
    level: u8,
    name: String,
    msg: String,
    file: String,
    line: u32,
}

/// The /rosout records of a bag, read by rosbags ($PENDUBOT_PYTHON, as tools/test sets it up);
/// without it (outside CI) by this project's own reader.
fn rosout_records(bag: &std::path::Path) -> Vec<Rec> {
    if let Some(py) = std::env::var_os("PENDUBOT_PYTHON") {
        let script = format!(
            "import json\nfrom rosbags.highlevel import AnyReader\nfrom pathlib import Path\nwith AnyReader([Path('{}')]) as r:\n    c=[x for x in r.connections if x.topic=='/rosout']\n    assert c and c[0].msgtype=='rcl_interfaces/msg/Log', [(x.topic, x.msgtype) for x in r.connections]\n    out=[]\n    for con,_,raw in r.messages(connections=c):\n        m=r.deserialize(raw, con.msgtype)\n        out.append(dict(level=int(m.level),name=m.name,msg=m.msg,file=m.file,line=int(m.line),sec=int(m.stamp.sec)))\n    print(json.dumps(out))\n",
            bag.display()
        );
        let o = Command::new(py).args(["-c", &script]).output().unwrap();
        assert!(
            o.status.success(),
            "rosbags could not read the bag: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        v.as_array()
            .unwrap()
            .iter()
            .map(|r| {
                assert!(
                    r["sec"].as_i64().unwrap() > 1_600_000_000,
                    "system-time stamp: {r}"
                );
                Rec {
                    level: r["level"].as_u64().unwrap() as u8,
                    name: r["name"].as_str().unwrap().into(),
                    msg: r["msg"].as_str().unwrap().into(),
                    file: r["file"].as_str().unwrap().into(),
                    line: r["line"].as_u64().unwrap() as u32,
                }
            })
            .collect()
    } else {
        assert!(
            std::env::var_os("CI").is_none(),
            "CI must provide the Python bag reader (tools/test does)"
        );
        println!("SKIPPED the independent reader: PENDUBOT_PYTHON is not set (run tools/test)");
        let reader = pendubot_bag::BagReader::open(bag).unwrap();
        reader
            .messages()
            .map(|m| m.unwrap())
            .filter(|m| &*m.topic == "/rosout")
            .map(|m| {
                let l: Log = m.decode().unwrap();
                Rec {
                    level: l.level,
                    name: l.name,
                    msg: l.msg,
                    file: l.file,
                    line: l.line,
                }
            })
            .collect()
    }
}

#[test]
fn lockstep_graph_logs_every_node_on_rosout_with_levels_and_names() {
    let dir = scratch_dir("logging");
    let root = repo_root().canonicalize().unwrap();
    let cfg = dir.join("launch.yaml");
    // The report cannot be written (no such directory): the plant logs an ERROR at the end.
    std::fs::write(
        &cfg,
        format!(
            "name: rosout\nnamespace: /pendubot\nlocalhost_only: true\nclock: lockstep\nduration: 4.0\nscenario: {}/launch-configs/scenarios/swing-up-from-rest.yaml\nplant: {{ report_file: /nonexistent-pendubot-dir/report.json }}\n",
            root.display()
        ),
    )
    .unwrap();
    let bag = dir.join("bag");
    let exe = env!("CARGO_BIN_EXE_pendubot");
    let (c, d) = (cfg.display(), dir.display());
    let script = format!(
        "{exe} bag record /rosout -o {bag} --config {c} > {d}/record.log 2>&1 & REC=$!\n\
         sleep 1\n\
         {exe} --log-level debug launch {c} > {d}/launch.log 2>&1; echo launch=$? >> {d}/status\n\
         sleep 1\n\
         kill -TERM $REC; wait $REC; echo record=$? >> {d}/status\n",
        bag = bag.display()
    );
    let out = Command::new(repo_root().join("tools/netns-run"))
        .args(["sh", "-c", &script])
        .output()
        .unwrap();
    let read = |f: &str| std::fs::read_to_string(dir.join(f)).unwrap_or_default();
    let (launch, record, status) = (read("launch.log"), read("record.log"), read("status"));
    let ctx = format!(
        "script {:?}\n--- status\n{status}\n--- launch\n{launch}\n--- record\n{record}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        status.contains("launch=0") && status.contains("record=0"),
        "{ctx}"
    );
    // Console: INFO without a level, others with it, after the launcher's prefix and the node.
    assert!(
        launch.contains("[plant           ] ERROR plant: cannot write the report /nonexistent-pendubot-dir/report.json"),
        "{ctx}"
    );
    assert!(
        launch.contains("[plant           ] plant: ") && !launch.contains("INFO"),
        "{ctx}"
    );
    assert!(
        launch.contains(
            "[observer        ] DEBUG observer: /rosout: publishing as pendubot.observer"
        ),
        "--log-level did not reach the nodes:\n{ctx}"
    );

    let recs = rosout_records(&bag);
    let by_node: BTreeMap<&str, Vec<&Rec>> = recs.iter().fold(BTreeMap::new(), |mut m, r| {
        m.entry(r.name.as_str()).or_default().push(r);
        m
    });
    let nodes = [
        "pendubot.plant",
        "pendubot.observer",
        "pendubot.supervisor",
        "pendubot.catch_controller",
        "pendubot.swing_controller",
    ];
    assert_eq!(
        by_node.keys().copied().collect::<BTreeSet<_>>(),
        nodes.into_iter().collect(),
        "{recs:#?}\n{ctx}"
    );
    for n in nodes {
        let levels: BTreeSet<u8> = by_node[n].iter().map(|r| r.level).collect();
        assert!(
            levels.contains(&Log::DEBUG) && levels.contains(&Log::INFO),
            "{n}: levels {levels:?}"
        );
        // The run summary, logged as a node stops: the plant's is logged before the launcher
        // stops the graph; the others are logged on SIGTERM, racing the recorder's own stop (a
        // clean-clone CI run once missed the swing controller's), so only the plant's is required.
        if n != "pendubot.plant" {
            continue;
        }
        assert!(
            by_node[n].iter().any(|r| r.level == Log::INFO
                && (r.msg.contains(" samples, input hop latency")
                    || r.msg.contains("loop latency"))),
            "{n}: no summary in {:#?}",
            by_node[n]
        );
    }
    for r in &recs {
        assert!(
            r.file.starts_with("nodes/src/") && r.file.ends_with(".rs") && r.line > 0,
            "{r:?}"
        );
    }
    let plant = &by_node["pendubot.plant"];
    assert!(
        plant
            .iter()
            .any(|r| r.level == Log::INFO && r.msg.contains("samples at Ts = 0.0005 s (lockstep)")),
        "the plant's startup record: {plant:#?}"
    );
    let errors: Vec<&&Rec> = plant.iter().filter(|r| r.level == Log::ERROR).collect();
    assert!(
        errors.len() == 1 && errors[0].msg.contains("cannot write the report"),
        "{plant:#?}"
    );
    assert!(
        !recs
            .iter()
            .any(|r| r.level == Log::ERROR && r.name != "pendubot.plant"),
        "{recs:#?}"
    );
    // The supervisor's jumps: the same lines it prints, in the same order.
    let printed: Vec<String> = launch
        .lines()
        .filter_map(|l| {
            l.split_once("] supervisor: t=")
                .map(|(_, r)| format!("t={r}"))
        })
        .collect();
    let logged: Vec<String> = by_node["pendubot.supervisor"]
        .iter()
        .filter(|r| r.msg.starts_with("t="))
        .map(|r| {
            assert_eq!(r.level, Log::INFO);
            r.msg.clone()
        })
        .collect();
    assert!(printed.len() >= 2, "{ctx}");
    // Equal also means: not printed twice on the console (the record goes to /rosout only).
    assert_eq!(logged, printed, "{ctx}");
}

#[test]
fn log_level_and_rust_log_filter_a_commands_diagnostics() {
    let dir = std::env::temp_dir().join(format!("pendubot-loglevel-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let design = repo_root().join("launch-configs/designs/p1.design.yaml");
    let sc = dir.join("short.yaml");
    std::fs::write(
        &sc,
        format!(
            "name: short\nduration: 0.2\ninitial: {{ state: [3.1, 0.0, 0.0, 0.0] }}\ncontroller: {{ design: {} }}\n",
            design.display()
        ),
    )
    .unwrap();
    let run = |pre: &[&str], rust_log: Option<&str>| {
        let mut c = Command::new(env!("CARGO_BIN_EXE_pendubot"));
        c.args(pre)
            .arg("sim")
            .arg(&sc)
            .arg("-o")
            .arg(dir.join("out"))
            .current_dir(repo_root());
        match rust_log {
            Some(v) => c.env("RUST_LOG", v),
            None => c.env_remove("RUST_LOG"),
        };
        let o = c.output().unwrap();
        // 0.2 s is too short to catch (exit 1); 2 would be an error.
        assert!(
            matches!(o.status.code(), Some(0 | 1)),
            "{}",
            String::from_utf8_lossy(&o.stderr)
        );
        String::from_utf8_lossy(&o.stderr).to_string()
    };
    let shown = run(&[], None);
    assert!(
        shown.lines().any(|l| l.starts_with("wrote ")),
        "INFO by default: {shown}"
    );
    assert!(!run(&["--log-level", "warn"], None).contains("wrote "));
    assert!(!run(&[], Some("warn")).contains("wrote "));
    assert!(
        run(&["--log-level", "info"], Some("off")).contains("wrote "),
        "--log-level wins over RUST_LOG"
    );
    let bad = Command::new(env!("CARGO_BIN_EXE_pendubot"))
        .args(["--log-level", "loud", "sim", "--no-output"])
        .output()
        .unwrap();
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("possible values"));
}
