//! The command line as a user meets it: malformed configs are rejected with the file, the key
//! path and what was expected; a run writes its trajectory and plot; --help explains.

mod common;
use common::*;
use std::path::PathBuf;

fn scratch(name: &str, text: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("pendubot-cli-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

/// Runs `pendubot sim FILE`, expects exit 2 and returns stderr.
fn rejected(name: &str, text: &str) -> (String, String) {
    let p = scratch(name, text);
    let ps = p.to_string_lossy().to_string();
    let out = pendubot(&["sim", &ps, "--no-output"]);
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    assert_eq!(
        out.status.code(),
        Some(2),
        "expected a config error for {name}, got {:?}: {err}",
        out.status
    );
    assert!(
        err.contains(&ps),
        "error does not name the file {ps}: {err}"
    );
    (ps, err)
}

const GOOD: &str = "name: t\nduration: 1.0\ninitial: { state: [3.1, 0.0, 0.0, 0.0] }\ncontroller: { design: DESIGN }\n";

fn good() -> String {
    let design = repo_root().join("launch-configs/designs/p1.design.yaml");
    GOOD.replace("DESIGN", &design.to_string_lossy())
}

#[test]
fn unknown_key_is_rejected_with_its_path() {
    let text = good() + "plant: { hardware: { torq_limit: 5.0 } }\n";
    let (_, err) = rejected("unknown.yaml", &text);
    assert!(
        err.contains("plant.hardware")
            && err.contains("torq_limit")
            && err.contains("torque_limit"),
        "{err}"
    );
}

#[test]
fn bad_value_is_rejected_with_its_path_and_expectation() {
    let text = good() + "plant: { hardware: { torque_limit: -3.0 } }\n";
    let (_, err) = rejected("negative.yaml", &text);
    assert!(
        err.contains("plant.hardware.torque_limit") && err.contains("expected a limit > 0"),
        "{err}"
    );
}

#[test]
fn wrong_type_is_rejected_with_its_path() {
    let text = good() + "disturbances:\n  - { kind: torque_pulse, at: 1.0, joint: 2, torque: big, duration: 0.1 }\n";
    let (_, err) = rejected("type.yaml", &text);
    // Inside a tagged entry the path stops at the entry; the expectation names the type.
    assert!(
        err.contains("disturbances[0]") && err.contains("expected f64"),
        "{err}"
    );
    assert!(
        !err.contains("disturbances[0]: disturbances:"),
        "path said twice: {err}"
    );
}

#[test]
fn bad_joint_and_mode_codes_are_explained() {
    let text =
        good() + "disturbances:\n  - { kind: velocity_kick, at: 1.0, joint: 3, delta: 1.0 }\n";
    let (_, err) = rejected("joint.yaml", &text);
    assert!(err.contains("expected 1 (shoulder) or 2 (elbow)"), "{err}");
    let text = good().replace(
        "initial: { state: [3.1, 0.0, 0.0, 0.0] }",
        "initial: { state: [3.1, 0.0, 0.0, 0.0], q: 3 }",
    );
    // q = 3 (the re-swing) only with controller.reswing.
    let (_, err) = rejected("mode.yaml", &text);
    assert!(
        err.contains("initial.q") && err.contains("controller.reswing") && err.contains("-3, -2, 0, 1, 2, 4"),
        "{err}"
    );
    let text = good().replace(
        "initial: { state: [3.1, 0.0, 0.0, 0.0] }",
        "initial: { state: [3.1, 0.0, 0.0, 0.0], q: 5 }",
    );
    let (_, err) = rejected("mode5.yaml", &text);
    assert!(err.contains("initial") && err.contains("-3, -2, 0, 1, 2, 3, 4"), "{err}");
}

#[test]
fn hysteresis_violation_is_rejected() {
    let text = good().replace(
        "controller: { design:",
        "controller: { supervisor: { thresholds: { c_u: 0.2, c_u_exit: 0.1, c_r: 0.2, c_r_exit: 2.0, c_r_to_u: 0.01, c_ur_to_r: 0.1, c_ru_to_r: 0.1 } }, design:",
    );
    let (_, err) = rejected("hysteresis.yaml", &text);
    assert!(
        err.contains("controller.supervisor.thresholds") && err.contains("c_u_exit"),
        "{err}"
    );
}

#[test]
fn missing_file_names_the_file() {
    let out = pendubot(&["sim", "no/such/scenario.yaml"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("no/such/scenario.yaml"));
}

#[test]
fn a_run_writes_its_trajectory_and_plot() {
    let dir = std::env::temp_dir().join(format!("pendubot-cli-out-{}", std::process::id()));
    let d = dir.to_string_lossy().to_string();
    let (v, out) = pendubot_json(&[
        "sim",
        "launch-configs/scenarios/seed002-exp2.yaml",
        "--json",
        "--out",
        &d,
    ]);
    assert!(out.status.success());
    let csv = std::fs::read_to_string(dir.join("trajectory.csv")).unwrap();
    let mut lines = csv.lines();
    assert!(lines
        .next()
        .unwrap()
        .starts_with("t,phi1,dphi1,phi2,dphi2,"));
    assert_eq!(
        lines.count() as u64,
        v["steps"].as_u64().unwrap(),
        "one CSV row per sample"
    );
    let svg = std::fs::read_to_string(dir.join("plot.svg")).unwrap();
    assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
    // Fig. 6 style: φ1, φ2 and the logic mode q, with the jumps marked.
    for label in [
        "φ1 [rad]",
        "φ2 [rad]",
        "logic mode q",
        "caught at the upright",
    ] {
        assert!(svg.contains(label), "plot lacks {label}");
    }
    assert!(
        svg.matches("stroke-dasharray").count() >= 4,
        "jump markers missing"
    );
    for f in ["phase.svg", "energies.svg", "run.json"] {
        assert!(dir.join(f).exists(), "{f} not written");
    }
    // The run as a bag with the graph's topics: `bag info` reads it back with one message per
    // sample on the loop topics and every jump.
    let info = pendubot(&["bag", "info", &format!("{d}/bag")]);
    let info = String::from_utf8_lossy(&info.stdout).to_string();
    let steps = v["steps"].as_u64().unwrap();
    for topic in [
        "/pendubot/plant/true_state",
        "/pendubot/supervisor/status",
        "/pendubot/torque_command",
    ] {
        assert!(
            info.contains(&format!("Topic: {topic} |"))
                && info.contains(&format!("Count: {steps} |")),
            "{topic}:\n{info}"
        );
    }
    let n_jumps = v["jumps"].as_array().unwrap().len();
    assert!(
        info.contains(&format!(
            "Topic: /pendubot/supervisor/jumps | Type: pendubot_msgs/msg/Jump | Count: {n_jumps} |"
        )),
        "{info}"
    );
}

#[test]
fn help_lists_the_commands() {
    let out = pendubot(&["--help"]);
    let text = String::from_utf8_lossy(&out.stdout);
    for cmd in ["design", "sim", "bench"] {
        assert!(text.contains(cmd), "{text}");
    }
    let out = pendubot(&["sim", "--help"]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("--monte-carlo") && text.contains("--replay") && text.contains("--json"),
        "{text}"
    );
}

#[test]
fn bench_mpc_reports_both_solvers_and_the_riccati_loop_allocates_nothing() {
    let (v, out) = pendubot_json(&[
        "bench",
        "mpc",
        "--json",
        "--seconds",
        "2.5",
        "--torque-limit",
        "6",
    ]);
    assert!(out.status.success(), "{v}");
    let solvers = v["solvers"].as_array().expect("solvers");
    let names: Vec<_> = solvers
        .iter()
        .map(|s| s["solver"].as_str().unwrap_or(""))
        .collect();
    assert_eq!(names, ["riccati", "clarabel"]);
    for s in solvers {
        assert_eq!(s["samples"], 250, "{s}");
        assert_eq!(s["qp_failures"], 0, "{s}");
        assert!(s["max_abs_torque"].as_f64().unwrap() <= 6.0);
        let t = &s["total"];
        assert!(
            t["mean_ms"].as_f64().unwrap() > 0.0 && t["max_ms"].as_f64() >= t["p99_ms"].as_f64()
        );
        // ↓↑ is commanded at 0 s and reached within the 2.5 s.
        assert_eq!(s["setpoints"][0]["held"], true, "{s}");
    }
    assert_eq!(
        solvers[0]["allocations_in_loop"], 0,
        "the Riccati NMHE + NMPC loop allocated"
    );
    assert!(solvers[1]["allocations_in_loop"].as_u64().unwrap() > 0);
}

/// `pendubot bench swingup`: its figures for the design's throws equal a hand computation on
/// the trajectory the same scenario's `pendubot sim` writes (independent code: the CSV trace).
#[test]
fn bench_swingup_figures_match_a_hand_computation_on_the_recorded_run() {
    let dir = scratch_dir("bench-swingup");
    let (sim, out) = pendubot_json(&["sim", "--json", "-o", dir.to_str().unwrap()]);
    assert!(out.status.success());
    let (bench, out) = pendubot_json(&["bench", "swingup", "--json"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let csv = std::fs::read_to_string(dir.join("trajectory.csv")).expect("trajectory.csv");
    let mut lines = csv.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| head.iter().position(|h| *h == name).unwrap();
    let (ct, c1, cd1, c2, cd2, cu) = (
        col("t"),
        col("phi1"),
        col("dphi1"),
        col("phi2"),
        col("dphi2"),
        col("u"),
    );
    let rows: Vec<Vec<f64>> = lines
        .map(|l| {
            l.split(',')
                .map(|v| v.parse().unwrap_or(f64::NAN))
                .collect()
        })
        .collect();
    // The P-1 is given by θ: l1 = θ3/θ5, l2 = θ2/θ5 (seed 002's identified θ).
    let theta = [0.0271, 0.0091, 0.0072, 0.1817, 0.0640, 0.0034, 0.0014];
    let (l1, l2) = (theta[2] / theta[4], theta[1] / theta[4]);
    assert!((bench["tip"]["l1"].as_f64().unwrap() - l1).abs() < 1e-12);
    assert!((bench["tip"]["l2"].as_f64().unwrap() - l2).abs() < 1e-12);
    let ts = 0.0005;
    let mut swing_up = None;
    let (mut energy, mut torque, mut velocity, mut peak) = (0.0, 0.0, 0.0, 0.0f64);
    for r in &rows {
        let h = l1 * r[c1].cos() + l2 * (r[c1] + r[c2]).cos();
        if h > 0.9 * (l1 + l2) {
            swing_up.get_or_insert(r[ct]);
        } else {
            swing_up = None;
        }
        energy += (r[cu] * r[cd1]).abs() * ts;
        torque += r[cu] * r[cu] * ts;
        velocity += (r[cd1] * r[cd1] + r[cd2] * r[cd2]) * ts;
        peak = peak.max(r[cu].abs());
    }
    let du: Vec<f64> = rows.windows(2).map(|w| w[1][cu] - w[0][cu]).collect();
    let mean = du.iter().sum::<f64>() / du.len() as f64;
    let std = (du.iter().map(|d| (d - mean).powi(2)).sum::<f64>() / du.len() as f64).sqrt();
    let ours = &bench["rows"][0];
    let close = |key: &str, want: f64, rel: f64| {
        let got = ours[key]
            .as_f64()
            .unwrap_or_else(|| panic!("{key}: {ours}"));
        assert!(
            (got - want).abs() <= rel * want.abs() + 1e-9,
            "{key}: bench {got} vs hand {want}"
        );
    };
    // The CSV rounds (u to 1e-5, angles and velocities to 1e-6).
    close("energy_j", energy, 1e-4);
    close("torque_cost", torque, 1e-4);
    close("velocity_cost", velocity, 1e-4);
    close("smoothness", std, 1e-3);
    close("max_abs_torque", peak, 1e-5);
    let t_up = swing_up.expect("the tip ends above 90 % of its height");
    // (within a sample: the rounded angles could move the last crossing by one)
    let got = ours["swing_up_time_s"].as_f64().unwrap();
    assert!(
        (got - t_up).abs() <= ts + 1e-9,
        "swing-up: bench {got} vs hand {t_up}"
    );
    assert!(t_up < 1.2, "swing-up time {t_up} s");
    // The same run the sim made; the PFL row beside it is slower.
    assert_eq!(ours["catch_time_s"], sim["catch_time_s"]);
    assert_eq!(
        ours["max_abs_torque"].as_f64(),
        sim["max_abs_torque"].as_f64()
    );
    let pfl = &bench["rows"][1];
    assert_eq!(pfl["throws"], "PFL search");
    assert!(
        pfl["swing_up_time_s"].as_f64().unwrap() > t_up,
        "{pfl} vs {ours}"
    );
}
