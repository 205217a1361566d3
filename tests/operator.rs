//! Issue-4 acceptance: seed 002 experiment 3 driven live as a user would — `pendubot launch`,
//! the pushes injected from the command line while `pendubot bag record` runs and `pendubot
//! watch` (in tmux) shows the recovery, then `pendubot plot` of the bag. Everything in one private
//! network namespace, localhost-only.

mod common;
use common::*;
use std::process::Command;

#[test]
fn experiment_3_live_with_inject_record_watch_and_plot() {
    let has_tmux = Command::new("tmux")
        .arg("-V")
        .output()
        .is_ok_and(|o| o.status.success());
    let dir = scratch_dir("operator");
    let root = repo_root().canonicalize().unwrap();
    let cfg = dir.join("launch.yaml");
    std::fs::write(
        &cfg,
        format!(
            "name: exp3-live\nnamespace: /pendubot\nlocalhost_only: true\nclock: lockstep\nscenario: {}/launch-configs/scenarios/seed002-exp3-live.yaml\nplant: {{ startup_delay_s: 2.5, lockstep_copies: 1 }}\n",
            root.display()
        ),
    )
    .unwrap();
    let bag = dir.join("bag");
    let exe = env!("CARGO_BIN_EXE_pendubot");
    let c = cfg.display();
    // The same pushes as launch-configs/scenarios/seed002-exp3.yaml, scheduled from the CLI.
    let watch = if has_tmux {
        format!("tmux -L pendubot-test-{pid} new-session -d -s w -x 130 -y 45 '{exe} watch --config {c}'", pid = std::process::id())
    } else {
        "true".into()
    };
    let capture = if has_tmux {
        format!("tmux -L pendubot-test-{pid} capture-pane -p -t w > {d}/pane.txt; tmux -L pendubot-test-{pid} send-keys -t w C-c; sleep 0.3; tmux -L pendubot-test-{pid} kill-server", pid = std::process::id(), d = dir.display())
    } else {
        "true".into()
    };
    let script = format!(
        "{exe} bag record --all -o {bag} --config {c} > {d}/record.log 2>&1 & REC=$!\n\
         {watch}\n\
         sleep 1\n\
         {exe} launch {c} > {d}/launch.log 2>&1 & LAUNCH=$!\n\
         sleep 1\n\
         {exe} inject --config {c} --at 11 torque --joint 1 --torque 1.0 --duration 0.05 > {d}/inject.log 2>&1 || echo FAIL1 >> {d}/inject.log\n\
         {exe} inject --config {c} --at 13 torque --joint 2 --torque 0.1 --duration 0.05 >> {d}/inject.log 2>&1 || echo FAIL2 >> {d}/inject.log\n\
         {exe} inject --config {c} --at 15 torque --joint 2 --torque -0.1 --duration 0.05 >> {d}/inject.log 2>&1 || echo FAIL3 >> {d}/inject.log\n\
         {exe} inject --config {c} --at 18 torque --joint 2 --torque 0.5 --duration 0.05 >> {d}/inject.log 2>&1 || echo FAIL4 >> {d}/inject.log\n\
         wait $LAUNCH; echo launch=$? >> {d}/inject.log\n\
         sleep 0.5\n\
         {capture}\n\
         kill -TERM $REC; wait $REC; echo record=$? >> {d}/inject.log\n",
        bag = bag.display(),
        d = dir.display()
    );
    let out = Command::new(repo_root().join("tools/netns-run"))
        .args(["sh", "-c", &script])
        .output()
        .unwrap();
    let read = |f: &str| std::fs::read_to_string(dir.join(f)).unwrap_or_default();
    let (launch, inject, record) = (read("launch.log"), read("inject.log"), read("record.log"));
    let ctx = format!(
        "script status {:?}\n--- inject\n{inject}\n--- launch\n{launch}\n--- record\n{record}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    // Every push acknowledged with the time it applies.
    for t in ["11.0000", "13.0000", "15.0000", "18.0000"] {
        assert!(
            inject.contains(&format!("applied at t = {t} s")),
            "push at {t} not acknowledged:\n{ctx}"
        );
    }
    assert!(
        inject.contains("launch=0") && inject.contains("record=0"),
        "{ctx}"
    );
    // The recovery: small pushes rejected, the large one loses the catch, a second swing-up.
    let jumps = logged_jumps(&launch);
    // Live and scheduled pushes are the same disturbances: the run equals the offline one.
    let (off, _) = pendubot_json(&[
        "sim",
        "launch-configs/scenarios/seed002-exp3.yaml",
        "--json",
        "--no-output",
    ]);
    let expected = offline_jumps(&off);
    assert_eq!(
        jumps, expected,
        "live run differs from the offline experiment 3\n{ctx}"
    );
    assert!(
        jumps.iter().any(|j| j.3 == 8) && jumps.last().map(|j| (j.1, j.2)) == Some((2, -3)),
        "{ctx}"
    );
    // The bag: every joint_states sample the plant published was recorded.
    let published: u64 = launch
        .split("joint_states published ")
        .nth(1)
        .and_then(|r| r.split(|c: char| !c.is_ascii_digit()).next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no publish count:\n{ctx}"));
    let info = Command::new(exe)
        .args(["bag", "info"])
        .arg(&bag)
        .output()
        .unwrap();
    let info = String::from_utf8_lossy(&info.stdout).to_string();
    let count = |topic: &str| -> u64 {
        let l = info
            .lines()
            .find(|l| l.contains(&format!("Topic: {topic} |")) && l.contains("Count:"))
            .unwrap_or_else(|| panic!("{topic} not in the bag:\n{info}"));
        l.split("Count: ")
            .nth(1)
            .unwrap()
            .split_whitespace()
            .next()
            .unwrap()
            .parse()
            .unwrap()
    };
    assert_eq!(
        count("/pendubot/joint_states"),
        published,
        "recorded != published\n{info}\n{ctx}"
    );
    assert_eq!(
        count("/pendubot/supervisor/jumps"),
        off["jumps"].as_array().unwrap().len() as u64,
        "{info}"
    );
    assert!(
        count("/pendubot/supervisor/status") >= 60_000
            && count("/pendubot/torque_command") >= 60_000,
        "{info}"
    );
    assert!(info.contains("Dropped messages:  0"), "{info}");
    // An independent reader opens it (when the test peers are installed, as in CI); rosbags
    // checks every recorded RIHS01 type hash against its own hash of the recorded schema.
    if let Some(py) = std::env::var_os("PENDUBOT_PYTHON") {
        let check = format!(
            "from rosbags.highlevel import AnyReader\nfrom pathlib import Path\nwith AnyReader([Path('{}')]) as r:\n    assert all(x.digest.startswith('RIHS01_') for x in r.connections), [(x.topic, x.digest) for x in r.connections]\n    c=[x for x in r.connections if x.topic=='/pendubot/supervisor/jumps']\n    rules=[r.deserialize(raw, con.msgtype).rule for con,_,raw in r.messages(connections=c)]\n    print(rules)\n    assert 8 in rules, rules\n",
            bag.display()
        );
        let o = Command::new(py).args(["-c", &check]).output().unwrap();
        assert!(
            o.status.success(),
            "rosbags could not read the bag: {}",
            String::from_utf8_lossy(&o.stderr)
        );
    }
    // The plot of the bag.
    let plot = Command::new(exe).arg("plot").arg(&bag).output().unwrap();
    assert!(
        plot.status.success(),
        "{}",
        String::from_utf8_lossy(&plot.stderr)
    );
    for f in ["plot.svg", "phase.svg", "energies.svg"] {
        let svg = std::fs::read_to_string(bag.join(f)).unwrap();
        assert!(svg.starts_with("<svg") && svg.len() > 10_000, "{f}");
    }
    // watch showed the recovery.
    if has_tmux {
        let pane = read("pane.txt");
        assert!(
            pane.contains("pendubot watch")
                && pane.contains("rule  8")
                && pane.contains("q  2 -> -3"),
            "watch pane:\n{pane}"
        );
    } else {
        assert!(
            std::env::var_os("CI").is_none(),
            "CI must install tmux (.ci/run does)"
        );
        println!("SKIPPED the watch check: tmux is not installed");
    }
}
