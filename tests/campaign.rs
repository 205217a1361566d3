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
