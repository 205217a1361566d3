//! `pendubot design`: the committed design files are exactly what the code computes from the
//! plant files (compute, don't paste), every throw is verified in closed loop, and the design
//! also succeeds for a plant given only by physical parameters.

mod common;
use common::*;

fn committed(path: &str) -> serde_json::Value {
    let text = std::fs::read_to_string(repo_root().join(path)).expect("committed design file");
    let yaml: serde_json::Value = serde_yaml_to_json(&text);
    yaml
}

fn serde_yaml_to_json(text: &str) -> serde_json::Value {
    // The design file is YAML; compare as JSON values through the CLI's own schema: parse the
    // YAML with the pendubot binary's `--json` echo is not available, so use serde_yaml here.
    let v: serde_yaml::Value = serde_yaml::from_str(text).expect("design YAML parses");
    serde_json::to_value(v).expect("YAML maps to JSON")
}

fn assert_close(a: &serde_json::Value, b: &serde_json::Value, path: &str) {
    match (a, b) {
        (serde_json::Value::Number(x), serde_json::Value::Number(y)) => {
            let (x, y) = (x.as_f64().unwrap(), y.as_f64().unwrap());
            assert!(
                (x - y).abs() <= 1e-9 * (1.0 + x.abs().max(y.abs())),
                "{path}: {x} != {y}"
            );
        }
        (serde_json::Value::Array(x), serde_json::Value::Array(y)) => {
            assert_eq!(x.len(), y.len(), "{path}: lengths differ");
            for (i, (p, q)) in x.iter().zip(y).enumerate() {
                assert_close(p, q, &format!("{path}[{i}]"));
            }
        }
        (serde_json::Value::Object(x), serde_json::Value::Object(y)) => {
            let kx: Vec<_> = x.keys().collect();
            let ky: Vec<_> = y.keys().collect();
            assert_eq!(kx, ky, "{path}: keys differ");
            for (k, p) in x {
                assert_close(p, &y[k], &format!("{path}.{k}"));
            }
        }
        _ => assert_eq!(a, b, "{path}"),
    }
}

fn check_design(plant: &str, design_file: &str) -> serde_json::Value {
    check_design_with(&["design", plant, "--json"], design_file)
}

fn check_design_with(args: &[&str], design_file: &str) -> serde_json::Value {
    let (fresh, out) = pendubot_json(args);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stored = committed(design_file);
    assert_close(&fresh["throws"], &stored["throws"], "throws");
    assert_close(&fresh["supervisor"], &stored["supervisor"], "supervisor");
    assert_close(&fresh["plant"], &stored["plant"], "plant");
    assert_close(
        &fresh["observer_velocity_limit"],
        &stored["observer_velocity_limit"],
        "observer_velocity_limit",
    );
    let ev = &fresh["evidence"];
    let cap = 0.7 * fresh["plant"]["torque_limit"].as_f64().unwrap();
    for t in ev["throws"].as_array().unwrap() {
        let cl = &t["closed_loop"];
        // Closed-loop landing from perturbed starts (random states in the throw's start set).
        assert_eq!(
            cl["landed"], cl["trials"],
            "{}: not every closed-loop trial landed: {t}",
            t["name"]
        );
        assert_eq!(cl["trials"], 40, "{t}");
        // The torque bound (70 % of the limit) and the terminal set, with margin, of every
        // throw's nominal.
        assert!(t["peak_torque"].as_f64().unwrap() <= cap + 1e-9, "{t}");
        assert!(t["margin"].as_f64().unwrap() > 0.0, "{t}");
    }
    // The observer's derived velocity limit exceeds every nominal's speeds (it is the margin
    // times the fastest of them).
    assert!(fresh["observer_velocity_limit"].as_f64().unwrap() > 0.0);
    // The throw up must reach the catch set from the exact start with margin.
    let up = &ev["throws"][0];
    assert_eq!(up["name"], "alpha_r_u");
    assert!(up["margin"].as_f64().unwrap() > 0.0, "{up}");
    // The proposed timers cover the slowest verified throw.
    let timers = &fresh["supervisor"]["timers"];
    assert!(
        timers["t_r_to_u"].as_f64().unwrap()
            >= up["closed_loop"]["worst_throw_time_s"].as_f64().unwrap()
    );
    fresh
}

#[test]
fn p1_design_is_reproduced_and_verified() {
    let d = check_design(
        "launch-configs/plants/p1.yaml",
        "launch-configs/designs/p1.design.yaml",
    );
    let ev = &d["evidence"];
    // The catch gains are the seed's (the 1 % check itself is in core/tests/laws.rs).
    let ku: Vec<f64> = ev["catch_upright_gain"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    let seed = [-88.06, -14.44, -85.46, -10.27];
    for (k, s) in ku.iter().zip(seed) {
        assert!(((k - s) / s).abs() < 0.01, "{ku:?}");
    }
    // The entry threshold lies inside the verified basin and the exit above it.
    let th = &d["supervisor"]["thresholds"];
    let basin = ev["basin"]["c_basin"].as_f64().unwrap();
    assert!(
        th["c_u"].as_f64().unwrap() <= basin
            && th["c_u_exit"].as_f64().unwrap() > th["c_u"].as_f64().unwrap()
    );
}

/// The NMPC catch (issue 8): `pendubot design --catch-law nmpc` estimates the basin of the MPC
/// catch with the estimator it uses for κ_u and proposes c_u, c_u_exit from it; the committed
/// p1-nmpc design is exactly that, and the nmpc-catch scenario runs it without overriding them.
#[test]
fn nmpc_catch_design_is_reproduced_and_its_thresholds_come_from_the_mpc_basin() {
    let d = check_design_with(
        &[
            "design",
            "launch-configs/plants/p1.yaml",
            "--catch-law",
            "nmpc",
            "--json",
        ],
        "launch-configs/designs/p1-nmpc.design.yaml",
    );
    let ev = &d["evidence"];
    assert_eq!(
        ev["catch_law"], "nmpc",
        "the design records the catch it was made for"
    );
    let stored = committed("launch-configs/designs/p1-nmpc.design.yaml");
    assert_close(&ev["basin"], &stored["evidence"]["basin"], "evidence.basin");
    let level = |basin: &serde_json::Value, w: f64| {
        basin["levels"]
            .as_array()
            .unwrap()
            .iter()
            .find(|l| (l["w_u"].as_f64().unwrap() - w).abs() < 1e-12)
            .map(|l| l["caught_fraction"].as_f64().unwrap())
            .unwrap()
    };
    // The goal: >= 95 % caught at W_u = 0.55 (seed 002's c̄_u), against κ_u's basin there.
    let kappa_u = committed("launch-configs/designs/p1.design.yaml");
    let (mpc, ku) = (
        level(&ev["basin"], 0.55),
        level(&kappa_u["evidence"]["basin"], 0.55),
    );
    assert!(
        mpc >= 0.95 && ku < 0.5,
        "W_u = 0.55: nmpc {mpc}, kappa_u {ku}"
    );
    // The thresholds follow the design's rule from this basin (not from κ_u's).
    let th = &d["supervisor"]["thresholds"];
    let (c_u, c_u_exit) = (
        th["c_u"].as_f64().unwrap(),
        th["c_u_exit"].as_f64().unwrap(),
    );
    let c_basin = ev["basin"]["c_basin"].as_f64().unwrap();
    let c_even = ev["basin"]["c_even_odds"].as_f64().unwrap();
    assert!((c_u - (0.5 * c_basin).min(0.08)).abs() < 1e-12, "c_u {c_u}");
    assert!(
        (c_u_exit - c_even.max(2.0 * c_u)).abs() < 1e-12,
        "c_u_exit {c_u_exit}"
    );
    assert!(
        c_u_exit
            > kappa_u["supervisor"]["thresholds"]["c_u_exit"]
                .as_f64()
                .unwrap()
    );
    // The scenario runs this design with the NMPC catch and sets no thresholds of its own.
    let sc = std::fs::read_to_string(repo_root().join("launch-configs/scenarios/nmpc-catch.yaml"))
        .unwrap();
    let sc: serde_yaml::Value = serde_yaml::from_str(&sc).unwrap();
    assert_eq!(
        sc["controller"]["design"].as_str(),
        Some("../designs/p1-nmpc.design.yaml")
    );
    assert_eq!(sc["controller"]["catch_law"].as_str(), Some("nmpc"));
    assert!(
        sc["controller"].get("supervisor").is_none(),
        "no hand-set thresholds"
    );
}

#[test]
fn p1_optimized_throws_are_never_slower_than_the_pfl_search_and_fit_the_seeds_timer() {
    let (pfl, out) = pendubot_json(&[
        "design",
        "launch-configs/plants/p1.yaml",
        "--throws",
        "pfl",
        "--trials",
        "0",
        "--json",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let opt = committed("launch-configs/designs/p1.design.yaml");
    let landing = |d: &serde_json::Value, i: usize| {
        d["evidence"]["throws"][i]["landing_time_s"]
            .as_f64()
            .unwrap()
    };
    for i in 0..3 {
        assert!(
            landing(&opt, i) <= landing(&pfl, i),
            "throw {i}: optimized {} s vs PFL {} s",
            landing(&opt, i),
            landing(&pfl, i)
        );
    }
    // The minimum-time throw up lands in well under the PFL throw's 2.57 s, and the proposed
    // T_r->u is the seed's 1.5 s again.
    assert!(
        landing(&opt, 0) < 0.5 * landing(&pfl, 0),
        "{}",
        landing(&opt, 0)
    );
    assert_eq!(opt["supervisor"]["timers"]["t_r_to_u"].as_f64(), Some(1.5));
}

#[test]
fn p1_is_caught_at_the_upright_within_1_2_s_from_rest() {
    let (v, _) = pendubot_json(&["sim", "--json", "--no-output"]);
    assert_eq!(v["caught"], true, "{v}");
    let t = v["catch_time_s"].as_f64().unwrap();
    assert!(t <= 1.2, "caught at {t} s");
}

#[test]
fn third_arm_design_is_reproduced_and_verified() {
    // Issue 13's third published pendubot (6 N·m): the PFL search finds no throw up or throw
    // from A_ru that lands; the optimized throws land in every trial.
    check_design(
        "launch-configs/plants/third-arm.yaml",
        "launch-configs/designs/third-arm.design.yaml",
    );
}

#[test]
fn a_plant_whose_throw_cannot_land_fails_the_design_naming_the_throw() {
    // The third arm with a 2 N·m motor: the catch holds it (the basin estimate passes) but no
    // throw up is found within 70 % of it.
    let dir = scratch_dir("weak-arm");
    let text = std::fs::read_to_string(repo_root().join("launch-configs/plants/third-arm.yaml"))
        .unwrap()
        .replace("torque_limit: 6.0", "torque_limit: 2.0");
    let plant = dir.join("weak-arm.yaml");
    std::fs::write(&plant, text).unwrap();
    let out_file = dir.join("weak-arm.design.yaml");
    let out = pendubot(&[
        "design",
        plant.to_str().unwrap(),
        "-o",
        out_file.to_str().unwrap(),
    ]);
    assert!(!out.status.success(), "the design succeeded");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("no feasible throw alpha_r_u"), "{err}");
    assert!(!out_file.exists(), "a design was written anyway");
}

#[test]
fn seed002_design_with_the_seed_observer_is_reproduced_and_verified() {
    // The seed-faithful experiments run the seed's finite-difference estimate with a design whose
    // closed-loop evidence was made with that same estimate.
    check_design(
        "launch-configs/plants/p1-seed002.yaml",
        "launch-configs/designs/p1-seed002.design.yaml",
    );
}

#[test]
fn physical_parameter_plant_design_is_reproduced_and_verified() {
    check_design(
        "launch-configs/plants/lab-arm-physical.yaml",
        "launch-configs/designs/lab-arm-physical.design.yaml",
    );
}

#[test]
fn a_design_for_another_plant_is_refused() {
    // The lab arm's design with the P-1 scenario: the fingerprint check names the difference.
    let out = pendubot(&[
        "sim",
        "launch-configs/scenarios/seed002-exp1.yaml",
        "--design",
        "launch-configs/designs/lab-arm-physical.design.yaml",
        "--no-output",
    ]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("lab-arm-physical.design.yaml")
            && err.contains("theta1")
            && err.contains("pendubot design"),
        "{err}"
    );
}
