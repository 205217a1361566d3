//! `pendubot bench robustness` (the RealAIGym pendubot robustness protocol v2) in its reduced
//! form (`--quick`: 5 levels per criterion, 3 repetitions, 6 perturbation profiles) on the
//! benchmark's pendubot at 500 Hz. The full protocol is the documented command
//! `pendubot bench robustness` (docs/reliability.md).

mod common;
use common::*;
use serde_json::Value;

fn scores(v: &Value) -> Vec<(String, Vec<(String, f64)>, f64)> {
    v["feeds"]
        .as_array()
        .expect("feeds")
        .iter()
        .map(|f| {
            (
                f["feed"].as_str().unwrap().to_string(),
                f["criteria"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|c| {
                        (
                            c["criterion"].as_str().unwrap().to_string(),
                            c["score"].as_f64().unwrap(),
                        )
                    })
                    .collect(),
                f["overall"].as_f64().unwrap(),
            )
        })
        .collect()
}

#[test]
fn reduced_protocol_on_the_benchmark_pendubot() {
    let args = ["bench", "robustness", "--quick", "--seed", "7", "--json"];
    let (v, out) = pendubot_json(&args);
    assert!(out.status.success());
    assert_eq!(v["ts"], 0.002);
    assert_eq!(v["plant"], "realaigym-pendubot");
    // Per feed: model 10 × 5, noise 2 × 5 × 3, response 5, delay 5, perturbation 6.
    assert_eq!(v["runs"], 2 * (50 + 30 + 5 + 5 + 6));
    let s = scores(&v);
    assert_eq!(s.len(), 2);
    for (feed, criteria, overall) in &s {
        let names: Vec<&str> = criteria.iter().map(|c| c.0.as_str()).collect();
        assert_eq!(
            names,
            ["model", "velocity_noise", "torque_noise", "torque_response", "delay", "perturbation"]
        );
        let mean = criteria.iter().map(|c| c.1).sum::<f64>() / 6.0;
        assert!((overall - mean).abs() < 1e-12, "{feed}: overall {overall} != mean {mean}");
    }
    let failures = v["failures"].as_array().unwrap();
    for f in v["feeds"].as_array().unwrap() {
        let feed = f["feed"].as_str().unwrap();
        for c in f["criteria"].as_array().unwrap() {
            let crit = c["criterion"].as_str().unwrap();
            let mut runs = 0usize;
            let mut ok = 0.0;
            for row in c["rows"].as_array().unwrap() {
                let levels = row["levels"].as_array().unwrap();
                let rates = row["success_rate"].as_array().unwrap();
                assert_eq!(levels.len(), rates.len());
                for (l, r) in levels.iter().zip(rates) {
                    let (l, r) = (l.as_f64().unwrap(), r.as_f64().unwrap());
                    let reps = if crit.ends_with("noise") { 3 } else { 1 };
                    runs += reps;
                    ok += r * reps as f64;
                    // The unperturbed plant swings up and holds with either feed.
                    let nominal = match row["parameter"].as_str().unwrap() {
                        "Ir" | "b1" | "b2" | "cf1" | "cf2" | "delay" | "velocity_noise"
                        | "torque_noise" => l == 0.0,
                        "perturbation" | "torque_response" => false,
                        _ => l == 1.0,
                    };
                    if nominal {
                        assert_eq!(r, 1.0, "{feed} {crit} {}: nominal level failed", row["parameter"]);
                    }
                }
            }
            assert_eq!(runs as u64, c["runs"].as_u64().unwrap(), "{feed} {crit}");
            // Every failed run is listed for replay.
            let listed = failures
                .iter()
                .filter(|r| r["feed"] == feed && r["change"]["criterion"] == crit)
                .count();
            assert_eq!(listed as f64, runs as f64 - ok, "{feed} {crit}");
        }
    }
    // Measured on this branch (docs/reliability.md): these floors fail if the controller or
    // the protocol regress.
    let measured = &s[0];
    assert_eq!(measured.0, "measured");
    let get = |name: &str| measured.1.iter().find(|c| c.0 == name).unwrap().1;
    assert_eq!(get("torque_noise"), 1.0);
    assert_eq!(get("torque_response"), 1.0);
    // The re-swing NMPC's velocity damping (R3, controller.reswing.nmpc) and its identified
    // model (controller.reswing.adapt_model) re-catch most missed throws under link-2 errors:
    // 44 of 50 here (40 with the damping alone, 30 before it).
    assert!(get("model") >= 0.85, "model {}", get("model"));
    // The 20 ms prediction of the estimate (controller.delay_compensation) holds every delay
    // level of the measured feed (0.799 overall measured here).
    assert_eq!(get("delay"), 1.0);
    // The re-swing (controller.reswing, q = 3) re-catches the arm after the pulses: 6 of 6
    // profiles here (0.967 overall measured with R3's damped re-swing); at most one may fail.
    assert!(get("perturbation") >= 5.0 / 6.0 - 1e-9, "perturbation {}", get("perturbation"));
    assert!(measured.2 >= 0.95, "overall {}", measured.2);
    // Seeded: the same command gives the same scores and the same failed runs.
    let (again, _) = pendubot_json(&args);
    assert_eq!(scores(&again), s);
    assert_eq!(again["failures"], v["failures"]);
}

#[test]
fn bad_arguments_are_named() {
    let out = pendubot(&["bench", "robustness", "--criteria", "wind"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--criteria: wind"), "{err}");
    let out = pendubot(&["bench", "robustness", "--ts", "1.0", "--quick"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--ts"), "{err}");
}

#[test]
fn levels_table_marks_each_level() {
    let out = pendubot(&[
        "bench", "robustness", "--quick", "--criteria", "delay,model", "--feeds", "measured", "--levels",
    ]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    let rows: Vec<&str> = text.lines().filter(|l| l.starts_with("  ")).collect();
    // Model: ten parameters; delay: one; five levels each in the reduced protocol.
    assert_eq!(rows.len(), 11, "{text}");
    for row in &rows {
        let f: Vec<&str> = row.split_whitespace().collect();
        assert_eq!(f[2].len(), 5, "{row}");
        assert!(f[2].chars().all(|c| c == '#' || c == '.'), "{row}");
        let passing = f[2].chars().filter(|&c| c == '#').count();
        assert_eq!(f[3], format!("{passing}/5"), "{row}");
    }
    assert!(rows.iter().any(|r| r.contains(" model ") && r.contains(" m2r2 ")), "{text}");
}

/// A scenario on the benchmark pendubot (its plant file's plant and controller, measured
/// velocities) starting from `state` in logic mode `q`, optionally without the re-swing.
fn knocked_scenario(dir: &std::path::Path, tag: &str, state: [f64; 4], q: i64, reswing: bool) -> String {
    let root = repo_root();
    let text = std::fs::read_to_string(root.join("launch-configs/plants/realaigym-pendubot.yaml")).unwrap();
    let mut pf: serde_yaml::Value = serde_yaml::from_str(&text).unwrap();
    let design = root
        .join("launch-configs/designs/realaigym-pendubot.design.yaml")
        .canonicalize()
        .unwrap();
    let ctrl = pf["controller"].as_mapping_mut().unwrap();
    ctrl.insert("design".into(), design.display().to_string().into());
    assert!(ctrl.contains_key("reswing"), "the benchmark plant re-swings");
    if !reswing {
        ctrl.remove("reswing");
    }
    let mut plant = pf["plant"].clone();
    plant["sensing"] = serde_yaml::from_str("{ measured_velocity: true }").unwrap();
    let scenario = serde_yaml::to_string(&serde_json::json!({
        "name": format!("knocked-{tag}"),
        "description": "knocked out of the upright catch",
        "duration": 3.0,
        "ts": 0.002,
        "initial": { "state": state, "q": q, "p": 1 },
    }))
    .unwrap();
    let mut s: serde_yaml::Value = serde_yaml::from_str(&scenario).unwrap();
    s["plant"] = plant;
    s["controller"] = pf["controller"].clone();
    let path = dir.join(format!("{tag}.yaml"));
    std::fs::write(&path, serde_yaml::to_string(&s).unwrap()).unwrap();
    path.display().to_string()
}

/// The re-swing (controller.reswing, q = 3, rules 13/4): knocked out of the upright catch by a
/// pulse, the benchmark pendubot is back in the catch within 1.5 s and held; without the
/// re-swing (recovery → rest catch → throw) the same states are not caught in 3 s.
#[test]
fn knocked_out_of_the_catch_the_reswing_catches_within_1_5_s() {
    let dir = scratch_dir("reswing");
    let knocks: [[f64; 4]; 4] = [
        [0.4, 5.0, -0.8, -8.0],
        [-1.0, -6.0, 2.0, 10.0],
        [2.0, 3.0, -1.0, 4.0],
        [0.0, 0.0, 0.0, 15.0],
    ];
    for (i, x) in knocks.iter().enumerate() {
        // Started in the catch (q = −3): rule 13 fires at once, then rule 4 catches.
        let p = knocked_scenario(&dir, &format!("on{i}"), *x, -3, true);
        let (v, out) = pendubot_json(&["sim", &p, "--json", "--no-output"]);
        assert!(out.status.success(), "{v}");
        let jumps = mode_jumps(&v);
        assert_eq!(jumps.first().map(|j| (j.0, j.1, j.2)), Some((-3, 3, 13)), "{x:?}: {jumps:?}");
        assert_eq!(jumps.last().map(|j| (j.0, j.1, j.2)), Some((3, -3, 4)), "{x:?}: {jumps:?}");
        assert_eq!(v["caught"], true, "{x:?}: {v}");
        let t = v["catch_time_s"].as_f64().unwrap();
        assert!(t < 1.5, "{x:?}: caught at {t} s");
        let off = knocked_scenario(&dir, &format!("off{i}"), *x, 0, false);
        // (`pendubot sim` exits non-zero when the run ends uncaught.)
        let (v, _) = pendubot_json(&["sim", &off, "--json", "--no-output"]);
        assert_eq!(v["caught"], false, "{x:?} without the re-swing: {v}");
        assert!(mode_jumps(&v).iter().all(|j| j.1 != 3), "{x:?}: {v}");
    }
}

/// The benchmark's swing-up from rest (10 s, measured velocities, q = 0) on the benchmark
/// pendubot's plant file with a model error `mismatch`; the keys `drop` are removed from the
/// plant file's `controller.reswing` (`nmpc`: the re-swing then uses the default NMPC, seed
/// 004's weights; `adapt_model`: it plans with the nominal model).
fn model_error_scenario(
    dir: &std::path::Path,
    tag: &str,
    mismatch: serde_json::Value,
    drop: &[&str],
) -> String {
    let root = repo_root();
    let text = std::fs::read_to_string(root.join("launch-configs/plants/realaigym-pendubot.yaml")).unwrap();
    let mut pf: serde_yaml::Value = serde_yaml::from_str(&text).unwrap();
    let design = root
        .join("launch-configs/designs/realaigym-pendubot.design.yaml")
        .canonicalize()
        .unwrap();
    let ctrl = pf["controller"].as_mapping_mut().unwrap();
    ctrl.insert("design".into(), design.display().to_string().into());
    let reswing = ctrl.get_mut("reswing").and_then(|r| r.as_mapping_mut()).unwrap();
    for key in drop {
        assert!(reswing.contains_key(*key), "the benchmark plant sets controller.reswing.{key}");
        reswing.remove(*key);
    }
    let mut plant = pf["plant"].clone();
    plant["sensing"] = serde_yaml::from_str("{ measured_velocity: true }").unwrap();
    plant["mismatch"] = serde_yaml::to_value(&mismatch).unwrap();
    let scenario = serde_yaml::to_string(&serde_json::json!({
        "name": format!("model-{tag}"),
        "description": "swing-up from rest under a model error",
        "duration": 10.0,
        "ts": 0.002,
        "initial": { "state": [std::f64::consts::PI, 0.0, 0.0, 0.0], "q": 0, "p": 1 },
    }))
    .unwrap();
    let mut s: serde_yaml::Value = serde_yaml::from_str(&scenario).unwrap();
    s["plant"] = plant;
    s["controller"] = pf["controller"].clone();
    let path = dir.join(format!("{tag}.yaml"));
    std::fs::write(&path, serde_yaml::to_string(&s).unwrap()).unwrap();
    path.display().to_string()
}

/// `pendubot sim` of [`model_error_scenario`]: the run summary.
fn sim_model_error(dir: &std::path::Path, tag: &str, mismatch: serde_json::Value, drop: &[&str]) -> Value {
    let p = model_error_scenario(dir, tag, mismatch, drop);
    pendubot_json(&["sim", &p, "--json", "--no-output"]).0
}

/// The benchmark's success box around the upright on a run summary's final state
/// ([φ1, φ̇1, φ2, φ̇2]: |φ1|, |φ2| < 0.35 rad wrapped, |φ̇1|, |φ̇2| < 1 rad/s).
fn ends_upright(v: &Value) -> bool {
    let x: Vec<f64> = v["final_state"].as_array().unwrap().iter().map(|a| a.as_f64().unwrap()).collect();
    let wrap = |a: f64| (a + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI) - std::f64::consts::PI;
    wrap(x[0]).abs() < 0.35 && wrap(x[2]).abs() < 0.35 && x[1].abs() < 1.0 && x[3].abs() < 1.0
}

/// The re-swing NMPC's elbow-velocity damping (the benchmark plant's `controller.reswing.nmpc`,
/// φ̇2 weight 10): with a wrong link 2 the first throw misses and rule 14 hands over to the
/// re-swing, which then ends upright within the benchmark's 10 s; with the default re-swing
/// NMPC (φ̇2 weight 1) the same runs end in a limit cycle (link 2 whirling or the arm turning).
#[test]
fn with_a_wrong_link_2_the_damped_reswing_ends_upright() {
    let dir = scratch_dir("model-error");
    let cases = [
        ("i2-0.8", serde_json::json!({ "i2": 0.8 })),
        ("b2-neg0.05", serde_json::json!({ "viscous": [0.0, -0.05] })),
    ];
    for (tag, m) in cases {
        // (Both on the nominal model: the damping alone.)
        let v = sim_model_error(&dir, tag, m.clone(), &["adapt_model"]);
        let jumps = mode_jumps(&v);
        assert!(jumps.iter().any(|j| j.1 == 3 && j.2 == 14), "{tag}: {jumps:?}");
        assert!(ends_upright(&v), "{tag} with the damped re-swing: {v}");
        let v = sim_model_error(&dir, &format!("{tag}-default"), m, &["adapt_model", "nmpc"]);
        assert!(!ends_upright(&v), "{tag} with the default re-swing NMPC: {v}");
    }
}

/// The online identification (`controller.reswing.adapt_model`): with a light link 2 the
/// first throw misses (rule 14) and the damped re-swing on the nominal model ends the 10 s in a
/// limit cycle; planned with the model identified from the throw's own motion it ends upright.
#[test]
fn with_a_light_link_2_the_reswing_on_the_identified_model_ends_upright() {
    let dir = scratch_dir("model-adapt");
    let cases = [
        ("m2-0.75", serde_json::json!({ "m2": 0.75 })),
        ("m2r2-0.8", serde_json::json!({ "m2r2": 0.8 })),
    ];
    for (tag, m) in cases {
        let v = sim_model_error(&dir, tag, m.clone(), &[]);
        let jumps = mode_jumps(&v);
        assert!(jumps.iter().any(|j| j.1 == 3 && j.2 == 14), "{tag}: {jumps:?}");
        assert!(ends_upright(&v), "{tag} with the identified model: {v}");
        let v = sim_model_error(&dir, &format!("{tag}-nominal"), m, &["adapt_model"]);
        assert!(!ends_upright(&v), "{tag} on the nominal model: {v}");
    }
}
