//! Seed 002 experiments 1–4 (SPEC §4 table) through the real CLI: the mode sequences and the
//! final catch must hold (timings are the hardware's, so only their order and windows are
//! asserted).

mod common;
use common::*;

fn run(scenario: &str) -> serde_json::Value {
    let path = format!("launch-configs/scenarios/{scenario}.yaml");
    let (v, out) = pendubot_json(&["sim", &path, "--json", "--no-output"]);
    assert!(
        out.status.success(),
        "{scenario}: not caught, exit {:?}: {v}",
        out.status
    );
    assert_eq!(v["caught"], true, "{scenario}: {v}");
    v
}

fn transitions(v: &serde_json::Value) -> Vec<(i64, i64, i64)> {
    mode_jumps(v)
        .into_iter()
        .map(|(f, t, r, _)| (f, t, r))
        .collect()
}

#[test]
fn experiment_1_recovery_catch_at_rest_throw_catch_upright() {
    let v = run("seed002-exp1");
    assert_eq!(transitions(&v), vec![(0, -2, 2), (-2, 2, 3), (2, -3, 4)]);
}

#[test]
fn experiment_2_throw_down_from_a_ur_then_swing_up() {
    let v = run("seed002-exp2");
    assert_eq!(
        transitions(&v),
        vec![(0, 1, 1), (1, -2, 2), (-2, 2, 3), (2, -3, 4)]
    );
    // The throw down lands at rest well within the seed's 1.5 s: the design's minimum-time
    // throw from A_ur reaches the rest catch set after about 0.3 s (the PFL throw took ~1 s).
    let t_rest = mode_jumps(&v)[1].3;
    assert!((0.1..1.0).contains(&t_rest), "catch at rest at {t_rest} s");
}

#[test]
fn experiment_3_small_pushes_rejected_large_push_recovered() {
    let v = run("seed002-exp3");
    let jumps = mode_jumps(&v);
    // First swing-up done before the pushes.
    let first_catch = jumps
        .iter()
        .find(|j| j.1 == -3)
        .expect("a first catch at the upright");
    assert!(first_catch.3 < 11.0, "first catch at {} s", first_catch.3);
    // Pushes at 11, 13 and 15 s are rejected by kappa_u: no jump at all until the large push.
    assert!(
        jumps
            .iter()
            .all(|j| j.3 < first_catch.3 + 1e-9 || j.3 >= 18.0),
        "a small push made the supervisor leave the catch: {jumps:?}"
    );
    // The large push at 18 s is a lost catch (rule 8), then recovery and a new swing-up.
    let after: Vec<(i64, i64, i64)> = jumps
        .iter()
        .filter(|j| j.3 >= 18.0)
        .map(|j| (j.0, j.1, j.2))
        .collect();
    assert_eq!(after, vec![(-3, 0, 8), (0, -2, 2), (-2, 2, 3), (2, -3, 4)]);
    let lost = jumps.iter().find(|j| j.2 == 8).unwrap().3;
    assert!((18.0..18.5).contains(&lost), "catch lost at {lost} s");
}

#[test]
fn experiment_4_disturbed_throw_times_out_and_the_retry_succeeds() {
    let v = run("seed002-exp4");
    assert_eq!(
        transitions(&v),
        vec![
            (0, -2, 2),
            (-2, 2, 3),
            (2, 0, 7),
            (0, -2, 2),
            (-2, 2, 3),
            (2, -3, 4)
        ]
    );
    let jumps = mode_jumps(&v);
    // The first throw starts before the push at 5 s and its timer expires after it.
    assert!(jumps[1].3 < 5.0 && jumps[2].3 > 5.0, "{jumps:?}");
}

#[test]
fn default_scenario_swings_up_from_rest_and_holds() {
    let (v, out) = pendubot_json(&["sim", "--json", "--no-output"]);
    assert!(out.status.success());
    assert_eq!(v["caught"], true);
    assert_eq!(transitions(&v), vec![(0, -2, 2), (-2, 2, 3), (2, -3, 4)]);
    // Held until the end: the final state is upright (angles modulo 2π) and slow.
    let x: Vec<f64> = v["final_state"]
        .as_array()
        .unwrap()
        .iter()
        .map(|a| a.as_f64().unwrap())
        .collect();
    let wrap = |a: f64| {
        (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
    };
    assert!(wrap(x[0]).abs() < 0.05 && wrap(x[2]).abs() < 0.05, "{x:?}");
    assert!(x[1].abs() < 1.0 && x[3].abs() < 1.0, "{x:?}");
    assert!(v["max_abs_torque"].as_f64().unwrap() <= 10.0 + 1e-12);
}

#[test]
fn physical_parameter_plant_swings_up_with_its_own_design() {
    let v = run("lab-arm-swing-up");
    assert_eq!(transitions(&v).last(), Some(&(2, -3, 4)));
    assert!(v["max_abs_torque"].as_f64().unwrap() <= 8.0 + 1e-12);
}

#[test]
fn same_scenario_twice_gives_identical_results() {
    let a = pendubot(&[
        "sim",
        "launch-configs/scenarios/seed002-exp3.yaml",
        "--json",
        "--no-output",
    ]);
    let b = pendubot(&[
        "sim",
        "launch-configs/scenarios/seed002-exp3.yaml",
        "--json",
        "--no-output",
    ]);
    assert!(!a.stdout.is_empty());
    assert_eq!(a.stdout, b.stdout);
}

#[test]
fn encoder_miscount_is_repaired_by_the_reset_path() {
    let v = run("encoder-miscount");
    assert_eq!(
        transitions(&v),
        vec![(-2, 4, 10), (4, 0, 9), (0, -2, 2), (-2, 2, 3), (2, -3, 4)],
        "stuck at the wrong rest -> calibration -> re-zero -> swing-up"
    );
    // Stuck detection after T_reset = 8 s in q = -2, calibration for T_calib = 7 s.
    let j = mode_jumps(&v);
    assert!(
        (j[0].3 - 8.0).abs() < 0.01 && (j[1].3 - 15.0).abs() < 0.01,
        "{j:?}"
    );
}

/// RMS and peak of the applied torque of a run's trajectory.csv over `t0 <= t < t1`.
fn torque_rms_max(dir: &std::path::Path, t0: f64, t1: f64) -> (f64, f64) {
    let csv = std::fs::read_to_string(dir.join("trajectory.csv")).expect("trajectory.csv");
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().expect("header").split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).expect(name);
    let (it, iu) = (col("t"), col("u"));
    let u: Vec<f64> = lines
        .map(|l| l.split(',').collect::<Vec<_>>())
        .filter(|f| {
            let t: f64 = f[it].parse().unwrap();
            t0 <= t && t < t1
        })
        .map(|f| f[iu].parse().unwrap())
        .collect();
    assert!(u.len() > 1000, "{} samples in [{t0}, {t1})", u.len());
    let rms = (u.iter().map(|v| v * v).sum::<f64>() / u.len() as f64).sqrt();
    (rms, u.iter().fold(0.0_f64, |m, v| m.max(v.abs())))
}

#[test]
fn default_observer_holds_the_upright_with_far_less_torque_than_the_seed_fd() {
    // Experiment 3's upright hold between its catch and the first push (11 s), once with the
    // seed's finite difference (the committed seed-faithful scenario) and once with the default
    // (model-based high-gain) observer and the default design: the FD estimate makes κ_u chatter.
    let tmp = std::env::temp_dir().join(format!("pendubot-hold-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).unwrap();
    let exp3 =
        std::fs::read_to_string(repo_root().join("launch-configs/scenarios/seed002-exp3.yaml"))
            .unwrap();
    let design = repo_root().join("launch-configs/designs/p1.design.yaml");
    let default_observer = exp3
        .lines()
        .filter(|l| !l.trim_start().starts_with("observer:"))
        .map(|l| {
            if l.trim_start().starts_with("design:") {
                format!("  design: {}", design.display())
            } else {
                l.replace("name: seed002-exp3", "name: exp3-default-observer")
            }
        })
        .collect::<Vec<_>>()
        .join("\n");
    let hgo_file = tmp.join("exp3-default-observer.yaml");
    std::fs::write(&hgo_file, default_observer).unwrap();
    let mut hold = Vec::new();
    for (scenario, out) in [
        (
            repo_root().join("launch-configs/scenarios/seed002-exp3.yaml"),
            tmp.join("fd"),
        ),
        (hgo_file, tmp.join("default")),
    ] {
        let (v, o) = pendubot_json(&[
            "sim",
            scenario.to_str().unwrap(),
            "--json",
            "-o",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{v}");
        let caught = mode_jumps(&v)
            .into_iter()
            .find(|j| j.1 == -3)
            .expect("caught at the upright")
            .3;
        assert!(caught < 10.0, "first catch at {caught} s");
        hold.push(torque_rms_max(&out, caught + 0.5, 11.0));
    }
    let _ = std::fs::remove_dir_all(&tmp);
    let ((fd_rms, fd_max), (hgo_rms, hgo_max)) = (hold[0], hold[1]);
    // Measured: FD 0.65 N·m RMS (max 1.9), default 0.14 (max 0.4).
    assert!(
        hgo_rms < 0.25 && hgo_max < 0.8,
        "default observer: {hgo_rms} / {hgo_max}"
    );
    assert!(
        hgo_rms < 0.5 * fd_rms,
        "default {hgo_rms} vs FD {fd_rms} N·m RMS"
    );
    assert!(fd_max > hgo_max, "FD max {fd_max}, default max {hgo_max}");
}

#[test]
fn third_arm_swings_up_from_rest_with_its_own_design() {
    // Issue 13's third published arm (6 N·m): the PFL search's throw up lands in 0/40 trials;
    // the optimized one swings it up in about 1.1 s after the catch at rest.
    let v = run("third-arm-swing-up");
    assert_eq!(transitions(&v), vec![(0, -2, 2), (-2, 2, 3), (2, -3, 4)]);
    let t = v["catch_time_s"].as_f64().unwrap();
    assert!(t < 2.0, "caught at {t} s");
    assert!(v["max_abs_torque"].as_f64().unwrap() <= 6.0 + 1e-12);
}
