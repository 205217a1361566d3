//! The NMPC catch law (`controller.catch_law: nmpc`): catches from states on W_u level sets
//! (10 N·m, quantized encoders, the configured estimator started at the true state, as the
//! design's basin estimate), far beyond the saturated κ_u.

use pendubot_core::config::ControllerConfig;
use pendubot_core::design::{estimate_basin, DesignOptions};
use pendubot_core::laws::lqr::Lqr;
use pendubot_core::laws::mpc::CatchLaw;
use pendubot_core::model::Params;
use pendubot_core::plant::RigConfig;

const TS: f64 = 0.0005;

fn table(law: CatchLaw, samples: usize) -> Vec<(f64, f64)> {
    let p = Params::p1();
    let env = |k: &str, d: f64| {
        std::env::var(k)
            .ok()
            .and_then(|s| s.parse().ok())
            .unwrap_or(d)
    };
    let mut c = ControllerConfig {
        catch_law: law,
        ..ControllerConfig::default()
    };
    let d = c
        .nmpc
        .unwrap_or_else(pendubot_core::mpc::NmpcConfig::catch_upright);
    let w = pendubot_core::mpc::WeightSet {
        q: [
            env("Q1", d.swing.q[0]),
            env("Q1", d.swing.q[1]),
            env("Q2", d.swing.q[2]),
            env("Q3", d.swing.q[3]),
            env("Q3", d.swing.q[4]),
            env("Q4", d.swing.q[5]),
            env("QU", d.swing.q[6]),
        ],
        r: env("R", d.swing.r),
        terminal: None,
    };
    let mut n = d;
    n.horizon = env("N", d.horizon as f64) as usize;
    n.ts = env("TSM", d.ts);
    n.swing = w;
    n.balance = w;
    c.nmpc = Some(n);
    let lqr = Lqr::design(&p, 0.0, 0.0, TS, &c.catch_weights).unwrap();
    let opts = DesignOptions {
        basin_samples: samples,
        ..DesignOptions::default()
    };
    let b = estimate_basin(&p, &lqr, &RigConfig::default(), TS, &c, &opts).unwrap();
    b.levels
        .iter()
        .map(|l| (l.w_u, l.caught_fraction))
        .collect()
}

#[test]
#[ignore]
fn basin_table_mpc_vs_kappa_u() {
    let n: usize = std::env::var("BASIN_SAMPLES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(20);
    let t0 = std::time::Instant::now();
    let ku = table(CatchLaw::KappaU, n);
    let t1 = std::time::Instant::now();
    let mpc = table(CatchLaw::Nmpc, n);
    let t2 = std::time::Instant::now();
    eprintln!(
        "W_u    kappa_u  nmpc   ({n} samples per level; {:.1} s / {:.1} s)",
        (t1 - t0).as_secs_f64(),
        (t2 - t1).as_secs_f64()
    );
    for ((w, a), (_, b)) in ku.iter().zip(mpc.iter()) {
        eprintln!("{w:<6} {:>6.0} % {:>5.0} %", 100.0 * a, 100.0 * b);
    }
}

#[test]
fn nmpc_catch_holds_the_w_u_055_level_set_where_kappa_u_does_not() {
    let n = 16;
    let ku = table(CatchLaw::KappaU, n);
    let mpc = table(CatchLaw::Nmpc, n);
    let at = |t: &[(f64, f64)], w: f64| {
        t.iter()
            .find(|(l, _)| (*l - w).abs() < 1e-12)
            .map(|(_, f)| *f)
            .unwrap()
    };
    eprintln!(
        "W_u = 0.55: kappa_u {:.2}, nmpc {:.2}",
        at(&ku, 0.55),
        at(&mpc, 0.55)
    );
    assert!(at(&mpc, 0.55) >= 0.95, "nmpc caught {}", at(&mpc, 0.55));
    assert!(at(&ku, 0.55) < 0.5, "kappa_u caught {}", at(&ku, 0.55));
    for ((w, a), (_, b)) in ku.iter().zip(mpc.iter()) {
        assert!(b >= a, "W_u = {w}: nmpc {b} < kappa_u {a}");
    }
}

#[test]
fn nmpc_law_torque_is_finite_and_within_the_limit() {
    use pendubot_core::laws::mpc::MpcLaw;
    use pendubot_core::mpc::NmpcConfig;
    use pendubot_core::rng::Rng;
    let p = Params::p1();
    let mut rng = Rng::new(5);
    for limit in [6.0, 10.0] {
        let mut law = MpcLaw::upright(&p, NmpcConfig::catch_upright(), TS);
        assert_eq!(law.ratio(), 20);
        for run in 0..20 {
            let mut x = [
                0.8 * rng.normal(),
                5.0 * rng.normal(),
                0.8 * rng.normal(),
                5.0 * rng.normal(),
            ];
            law.enter(&x, limit);
            for k in 0..400 {
                // Garbage now and then: non-finite and implausible estimates.
                let xe = match (run + k) % 97 {
                    0 => [f64::NAN, 0.0, 0.0, 0.0],
                    1 => [1e9, -1e9, 1e9, f64::INFINITY],
                    _ => x,
                };
                let u = law.torque(&xe);
                assert!(u.is_finite() && u.abs() <= limit, "u = {u}");
                x = pendubot_core::model::integrate::rk4_step(&p, &x, u, [0.0; 2], TS);
                if !x.iter().all(|v| v.is_finite()) {
                    break;
                }
            }
        }
    }
}

#[test]
fn malformed_nmpc_catch_config_is_rejected_with_its_key_path() {
    let base = "name: t\nduration: 1.0\ninitial: {state: [0.1, 0, 0, 0], q: -3}\n";
    for (extra, key) in [
        (
            "controller: {catch_law: nmpc, nmpc: {horizon: 1}}",
            "controller.nmpc.horizon",
        ),
        ("controller: {nmpc: {ts: 0.5}}", "controller.nmpc.ts"),
        (
            "controller: {nmpc: {swing: {q: [1, 1, 1, 1, 1, 1, -1], r: 1}}}",
            "controller.nmpc.swing.q[6]",
        ),
        (
            "controller: {nmpc: {torque_limit: 0}}",
            "controller.nmpc.torque_limit",
        ),
    ] {
        let sc: pendubot_core::config::Scenario =
            serde_yaml::from_str(&format!("{base}{extra}\n")).unwrap();
        let e = sc.validate().expect_err(extra);
        assert_eq!(e.path, key, "{extra}: {e}");
    }
    for bad in [
        "controller: {catch_law: lqr}",
        "controller: {nmpc: {horizn: 3}}",
    ] {
        let r: Result<pendubot_core::config::Scenario, _> =
            serde_yaml::from_str(&format!("{base}{bad}\n"));
        assert!(r.is_err(), "{bad} accepted");
    }
}
