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

/// A state near the upright with W_u = `level` (random direction, scaled onto the level set).
fn on_level(p: &Params, level: f64, rng: &mut pendubot_core::rng::Rng) -> [f64; 4] {
    use pendubot_core::model::{energy::w, Equilibrium};
    let d = [
        rng.normal(),
        3.0 * rng.normal(),
        rng.normal(),
        3.0 * rng.normal(),
    ];
    let at = |s: f64| [s * d[0], s * d[1], s * d[2], s * d[3]];
    let (mut lo, mut hi) = (0.0, 1e-3);
    while w(p, Equilibrium::Upright, &at(hi)) < level && hi < 100.0 {
        lo = hi;
        hi *= 2.0;
    }
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if w(p, Equilibrium::Upright, &at(mid)) < level {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    at(lo)
}

/// Catches from `runs` states on W_u = `level` with the law detached and every plan handed back
/// `delay` loop samples after its request (`None`: inline). Every sample is answered at once
/// (κ_u before the entry's first plan, as `LawSet` does); returns (caught, runs).
fn detached_catches(delay: Option<u64>, level: f64, runs: usize, limit: f64) -> (usize, usize) {
    use pendubot_core::laws::mpc::{MpcLaw, MpcPlan};
    use pendubot_core::model::{energy::w, integrate::rk4_step, Equilibrium};
    use pendubot_core::mpc::NmpcConfig;
    let p = Params::p1();
    let lqr = Lqr::design(&p, 0.0, 0.0, TS, &ControllerConfig::default().catch_weights).unwrap();
    let mut rng = pendubot_core::rng::Rng::new(11);
    let mut caught = 0;
    let mut law = MpcLaw::upright(&p, NmpcConfig::catch_upright(), TS);
    let mut solver = delay.map(|_| law.detach().expect("detaches once"));
    assert_eq!(law.is_detached(), delay.is_some());
    for _ in 0..runs {
        let mut x = on_level(&p, level, &mut rng);
        let mut in_flight: Option<(u64, MpcPlan)> = None;
        law.enter(&x, limit);
        for k in 0..(3.0 / TS) as u64 {
            if let Some((due, plan)) = in_flight {
                if k >= due {
                    assert!(law.offer_plan(plan));
                    if let Some(s) = solver.as_mut() {
                        s.prepare();
                    }
                    in_flight = None;
                }
            }
            let u = law.torque_or(&x, |x| lqr.torque(x));
            assert!(u.is_finite() && u.abs() <= limit, "u = {u}");
            if let (Some(s), Some(r)) = (solver.as_mut(), law.take_request()) {
                assert!(in_flight.is_none(), "a request while one is out");
                in_flight = Some((k + delay.unwrap_or(0).max(1), s.solve(&r)));
            }
            x = rk4_step(&p, &x, u, [0.0; 2], TS);
        }
        if w(&p, Equilibrium::Upright, &x) < 0.005 {
            caught += 1;
        }
    }
    (caught, runs)
}

/// Real time (issue 8): a solve that takes longer than a loop sample, or than Ts_mpc, never
/// holds up a sample; the loop is answered from the newest plan plus its first-stage feedback and
/// still catches where the inline law catches.
#[test]
fn detached_law_answers_every_sample_and_catches_with_late_plans() {
    let runs = 12;
    let (inline, _) = detached_catches(None, 0.3, runs, 10.0);
    assert_eq!(inline, runs, "inline law at W_u = 0.3");
    // Up to twice Ts_mpc (20 samples at 2 kHz) late: the law follows the plan's own trajectory
    // interval by interval. (60 samples late, three intervals, catches about half: a solver
    // that slow cannot keep up with the plant any more.)
    for delay in [1, 4, 20, 40] {
        let (c, n) = detached_catches(Some(delay), 0.3, runs, 10.0);
        eprintln!("plans {delay} samples late: caught {c}/{n} at W_u = 0.3");
        assert_eq!(c, n, "plans {delay} samples late");
    }
}

#[test]
fn detached_law_drops_the_plans_of_an_earlier_entry() {
    use pendubot_core::laws::mpc::MpcLaw;
    use pendubot_core::mpc::NmpcConfig;
    let p = Params::p1();
    let mut law = MpcLaw::upright(&p, NmpcConfig::catch_upright(), TS);
    let mut solver = law.detach().unwrap();
    assert!(law.detach().is_none(), "detaches once");
    let x = [0.05, 0.0, -0.05, 0.0];
    law.enter(&x, 10.0);
    let first = law.take_request().expect("the entry asks for a solve");
    assert!(first.entry && first.sample == 0);
    assert!(law.take_request().is_none(), "taken once");
    assert!(!law.has_plan());
    // The feed-forward (0 at the upright) until a plan is back.
    assert_eq!(law.torque(&x), 0.0);
    let old = solver.solve(&first);
    law.enter(&x, 10.0);
    let second = law.take_request().unwrap();
    assert!(second.generation != first.generation);
    assert!(
        !law.offer_plan(old),
        "a plan of the earlier entry is dropped"
    );
    assert!(!law.has_plan());
    let plan = solver.solve(&second);
    assert!(law.offer_plan(plan));
    assert!(law.has_plan());
    let u = law.torque(&x);
    assert!(u.is_finite() && u.abs() <= 10.0);
    // Whatever a plan holds, the torque stays finite and within the entry's limit, on every
    // sample and interval of the plan (property: garbage plans, late plans, garbage estimates).
    let mut rng = pendubot_core::rng::Rng::new(3);
    law.enter(&x, 6.0);
    let r = law.take_request().unwrap();
    let junk = [
        f64::NAN,
        f64::INFINITY,
        -f64::INFINITY,
        1e300,
        -1e300,
        0.0,
        5.0,
    ];
    for k in 0..2000u64 {
        if k % 7 == 0 {
            let mut p = solver.solve(&r);
            let pick = |rng: &mut pendubot_core::rng::Rng| junk[(rng.next_u64() % 7) as usize];
            p.u = pick(&mut rng);
            p.gain[(k % 5) as usize] = pick(&mut rng);
            p.x[(k % 4) as usize] = pick(&mut rng);
            let j = (k as usize / 7) % p.stages.len();
            p.stages[j].0 = pick(&mut rng);
            p.stages[j].1[(k % 4) as usize] = pick(&mut rng);
            law.offer_plan(p);
        }
        let xe = if k % 13 == 0 {
            [junk[(k % 7) as usize], 0.0, 0.0, 0.0]
        } else {
            [
                rng.range(-1.0, 1.0),
                rng.range(-20.0, 20.0),
                rng.range(-1.0, 1.0),
                rng.range(-20.0, 20.0),
            ]
        };
        let u = law.torque_or(&xe, |_| f64::NAN);
        assert!(u.is_finite() && u.abs() <= 6.0, "sample {k}: u = {u}");
        let _ = law.take_request();
    }
}
