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
    let c = ControllerConfig {
        catch_law: law,
        ..ControllerConfig::default()
    };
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
#[ignore]
fn debug_single_catch() {
    use pendubot_core::laws::mpc::MpcLaw;
    use pendubot_core::model::integrate::rk4_step;
    use pendubot_core::mpc::NmpcConfig;
    let p = Params::p1();
    let env = |k: &str, d: f64| {
        std::env::var(k)
            .ok()
            .and_then(|s| s.parse().ok())
            .unwrap_or(d)
    };
    let w = pendubot_core::mpc::WeightSet {
        q: [
            env("Q1", 10.0),
            env("Q1", 10.0),
            env("Q2", 5.0),
            env("Q3", 5.0),
            env("Q3", 5.0),
            env("Q4", 3.0),
            env("QU", 1.0),
        ],
        r: env("R", 1e-3),
        terminal: None,
    };
    let cfg = NmpcConfig {
        horizon: env("N", 50.0) as usize,
        ts: env("TSM", 0.01),
        swing: w,
        balance: w,
        initial_push: 0.0,
        ..NmpcConfig::default()
    };
    let mut law = MpcLaw::upright(&p, cfg, TS);
    let mut x = [
        env("X0", 0.05),
        env("X1", 0.0),
        env("X2", -0.05),
        env("X3", 0.0),
    ];
    law.enter(&x, 10.0);
    for k in 0..2000 {
        let u = law.torque(&x);
        if k % 100 == 0 {
            eprintln!("{k} {:?} u {u:.3} {:?}", x, law.stats());
        }
        x = rk4_step(&p, &x, u, [0.0; 2], TS);
    }
}
