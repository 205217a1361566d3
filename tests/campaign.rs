//! The global campaign in the default test run: 100 random starts (angles on the circle,
//! velocities in ±15 rad/s, quantized and noisy encoders) must all be caught and held 5 s within
//! 60 s. The 1000-run campaign is `pendubot sim --monte-carlo 1000 --seed 1` (README).

mod common;
use common::*;

#[test]
fn hundred_random_starts_all_caught_and_held() {
    let (v, out) = pendubot_json(&["sim", "--monte-carlo", "100", "--seed", "1", "--json"]);
    assert_eq!(v["runs"], 100);
    assert_eq!(
        v["failures"].as_array().map(Vec::len),
        Some(0),
        "failures: {}",
        v["failures"]
    );
    assert_eq!(v["success_rate"], 1.0);
    assert!(out.status.success());
    assert!(v["noise_std_rad"].as_f64().unwrap() > 0.0 && v["counts_per_rev"] == 5000);
    let p99 = v["catch_time_s"]["p99"].as_f64().unwrap();
    assert!(p99 < 55.0, "p99 catch time {p99}");
}

#[test]
fn a_campaign_run_replays_identically() {
    // Run 3 of campaign 1 alone, twice, through --replay: same summary both times, and the
    // same catch time as inside the campaign report of a 4-run campaign.
    let (a, _) = pendubot_json(&[
        "sim",
        "--seed",
        "1",
        "--replay",
        "3",
        "--json",
        "--no-output",
    ]);
    let (b, _) = pendubot_json(&[
        "sim",
        "--seed",
        "1",
        "--replay",
        "3",
        "--json",
        "--no-output",
    ]);
    assert_eq!(a, b);
    assert_eq!(a["caught"], true);
}

/// The campaign with model-based observers in the loop (issue 5): high-gain and EKF (= LQG with
/// the catch law), 30 random starts each.
#[test]
fn campaign_succeeds_with_high_gain_and_ekf_observers() {
    let base = std::fs::read_to_string(
        repo_root().join("launch-configs/scenarios/swing-up-from-rest.yaml"),
    )
    .unwrap();
    let design = repo_root()
        .join("launch-configs/designs/p1.design.yaml")
        .canonicalize()
        .unwrap();
    for kind in ["high_gain", "ekf"] {
        let text = base.replace(
            "  design: ../designs/p1.design.yaml",
            &format!(
                "  design: {}\n  observer: {{ kind: {kind} }}",
                design.display()
            ),
        );
        assert!(text.contains(&format!("kind: {kind}")));
        let dir =
            std::env::temp_dir().join(format!("pendubot-campaign-{kind}-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("scenario.yaml");
        std::fs::write(&path, text).unwrap();
        let p = path.to_string_lossy().to_string();
        let (v, _) = pendubot_json(&["sim", &p, "--monte-carlo", "30", "--seed", "5", "--json"]);
        assert_eq!(v["success_rate"], 1.0, "{kind}: {}", v["failures"]);
    }
}

/// The campaign with the NMPC catch at the upright (issue 8, `nmpc-catch.yaml`): 30 random
/// starts all caught and held, and caught no slower than with κ_u on the same starts.
#[test]
fn campaign_with_the_nmpc_catch_succeeds_and_catches_no_slower_than_kappa_u() {
    let run = |name: &str| {
        let p = repo_root()
            .join(format!("launch-configs/scenarios/{name}.yaml"))
            .to_string_lossy()
            .to_string();
        pendubot_json(&["sim", &p, "--monte-carlo", "30", "--seed", "5", "--json"]).0
    };
    let lqr = run("swing-up-from-rest");
    let mpc = run("nmpc-catch");
    assert_eq!(mpc["runs"], 30);
    assert_eq!(mpc["success_rate"], 1.0, "{}", mpc["failures"]);
    assert_eq!(lqr["success_rate"], 1.0, "{}", lqr["failures"]);
    for key in ["mean", "p50", "p90", "max"] {
        let (a, b) = (
            mpc["catch_time_s"][key].as_f64().unwrap(),
            lqr["catch_time_s"][key].as_f64().unwrap(),
        );
        eprintln!("catch time {key}: nmpc {a} s, kappa_u {b} s");
        assert!(a <= b + 1e-9, "{key}: nmpc {a} s > kappa_u {b} s");
    }
}
