//! `pendubot bench observers`: the observer table seed 000 never produced. Each observer
//! estimates the velocities of a recorded closed-loop swing-up from quantized (5000 counts/rev)
//! angles, without and with added Gaussian angle noise (two levels): RMS and max velocity error
//! per joint, lag, measured cost per update, and the success rate of a Monte Carlo campaign with
//! that observer in the loop. FD + low-pass (seed 002) is the yardstick row.

use crate::monte_carlo::campaign_scenario;
use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use pendubot_core::config::Scenario;
use pendubot_core::design::Design;
use pendubot_core::model::State;
use pendubot_core::observers::ObserverConfig;
use pendubot_core::rng::Rng;
use pendubot_core::sim::{run as run_sim, StopRule};
use pendubot_nodes::files::LoadedScenario;
use rayon::prelude::*;
use serde::Serialize;
use std::hint::black_box;
use std::path::PathBuf;
use std::time::Instant;

/// The observers compared, as configuration (defaults of each kind); kinds this build does not
/// know are reported and skipped.
const CANDIDATES: [(&str, &str); 8] = [
    ("FD + low-pass (seed 002)", "{kind: finite_difference}"),
    ("high-gain, model term", "{kind: high_gain}"),
    ("high-gain, linear", "{kind: high_gain, model_term: false}"),
    ("sliding-mode", "{kind: sliding_mode}"),
    ("Luenberger full order", "{kind: luenberger}"),
    ("Luenberger reduced order", "{kind: luenberger_reduced}"),
    ("EKF (LQG with kappa_u)", "{kind: ekf}"),
    ("NMHE (50 x 10 ms)", "{kind: mhe}"),
];

/// Angle-noise levels on top of quantization [rad].
const NOISE_LEVELS: [f64; 3] = [0.0, 2e-4, 1e-3];

#[derive(Serialize, Clone)]
struct Row {
    observer: String,
    config: String,
    noise_std_rad: f64,
    rms_velocity_error: [f64; 2],
    max_velocity_error: [f64; 2],
    lag_ms: f64,
    ns_per_update: f64,
    campaign_success_rate: Option<f64>,
    campaign_runs: usize,
}

/// A recorded closed-loop swing-up: true states and applied torques per sample.
struct Recording {
    ts: f64,
    x: Vec<State>,
    u: Vec<f64>,
}

fn record(sc: &Scenario, design: &Design) -> Result<Recording> {
    let mut x = Vec::new();
    let mut u = Vec::new();
    let stack = design.assemble(sc)?;
    run_sim(sc, stack, StopRule::FullDuration, |s| {
        x.push(s.x);
        u.push(s.u);
    });
    Ok(Recording { ts: sc.ts, x, u })
}

fn quantize(a: f64, res: f64) -> f64 {
    (a / res).floor() * res
}

/// Velocity errors of `cfg` on the recording; the first 0.2 s (convergence) are left out.
fn replay(
    sc: &Scenario,
    rec: &Recording,
    cfg: &ObserverConfig,
    auto_velocity_limit: Option<f64>,
    noise: f64,
    seed: u64,
) -> ([f64; 2], [f64; 2], f64, Vec<[f64; 2]>) {
    let params = sc.plant.params();
    let res = sc.plant.hardware.resolution();
    // (`velocity_limit: auto` takes the design's limit, as in the closed loop)
    let mut obs = cfg.build_with(&params, rec.ts, auto_velocity_limit);
    let mut rng = Rng::new(seed);
    let skip = (0.2 / rec.ts) as usize;
    let (mut sq, mut mx, mut n) = ([0.0; 2], [0.0f64; 2], 0usize);
    let mut est = Vec::with_capacity(rec.x.len());
    let mut ys = Vec::with_capacity(rec.x.len());
    for x in &rec.x {
        ys.push([
            quantize(x[0], res) + noise * rng.normal(),
            quantize(x[2], res) + noise * rng.normal(),
        ]);
    }
    obs.reset(ys[0]);
    let t0 = Instant::now();
    for k in 0..rec.x.len() {
        let u_prev = if k == 0 { 0.0 } else { rec.u[k - 1] };
        let xh = obs.update(black_box(ys[k]), u_prev);
        est.push([xh[1], xh[3]]);
    }
    let ns = t0.elapsed().as_nanos() as f64 / rec.x.len() as f64;
    for (k, e) in est.iter().enumerate().skip(skip) {
        let x = &rec.x[k];
        for j in 0..2 {
            let err = e[j] - x[2 * j + 1];
            sq[j] += err * err;
            mx[j] = mx[j].max(err.abs());
        }
        n += 1;
    }
    let rms = [(sq[0] / n as f64).sqrt(), (sq[1] / n as f64).sqrt()];
    (rms, mx, ns, est)
}

/// Lag of the estimate behind the true shoulder velocity: the shift (0..50 ms) that minimises
/// the squared difference.
fn lag_ms(rec: &Recording, est: &[[f64; 2]]) -> f64 {
    let max_shift = ((0.05 / rec.ts) as usize).min(est.len() / 4);
    let skip = (0.2 / rec.ts) as usize;
    let mut best = (f64::INFINITY, 0);
    for shift in 0..=max_shift {
        let mut s = 0.0;
        for k in skip..est.len() - max_shift {
            let d = est[k + shift][0] - rec.x[k][1];
            s += d * d;
        }
        if s < best.0 {
            best = (s, shift);
        }
    }
    best.1 as f64 * rec.ts * 1e3
}

pub fn run(scenario: Option<PathBuf>, runs: usize, seed: u64, json: bool) -> Result<bool> {
    let path = scenario.unwrap_or_else(crate::default_scenario);
    let loaded = LoadedScenario::load(&path)?;
    let sc = loaded.scenario.clone();
    let design = loaded.design(None, true)?;
    let mut rec_sc = sc.clone();
    rec_sc.plant.hardware.counts_per_rev = 0; // the recording is the true motion
    let rec = record(&rec_sc, &design)?;
    tracing::info!(
        "bench observers: recorded {} samples of {} ({} s)",
        rec.x.len(),
        sc.name,
        sc.duration
    );
    let mut configs = Vec::new();
    for (label, text) in CANDIDATES {
        match serde_yaml::from_str::<ObserverConfig>(text) {
            Ok(c) => configs.push((label, text, c)),
            Err(_) => tracing::warn!(
                "bench observers: {label} ({text}) is not available in this build: skipped"
            ),
        }
    }
    let mut rows = Vec::new();
    let bar = ProgressBar::new((configs.len() * (NOISE_LEVELS.len() + runs)) as u64);
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    for (label, text, cfg) in &configs {
        bar.set_message(label.to_string());
        let success = if runs > 0 {
            let mut base = sc.clone();
            base.controller.observer = *cfg;
            let ok = (0..runs)
                .into_par_iter()
                .map(|i| -> Result<bool> {
                    let s = campaign_scenario(&base, seed, i, 60.0);
                    let r = run_sim(&s, design.assemble(&s)?, StopRule::HeldFor(5.0), |_| {});
                    bar.inc(1);
                    Ok(r.caught
                        && r.catch_time_s
                            .is_some_and(|t| r.steps as f64 * s.ts - t >= 5.0 - 1e-9))
                })
                .collect::<Result<Vec<bool>>>()?
                .into_iter()
                .filter(|ok| *ok)
                .count();
            Some(ok as f64 / runs as f64)
        } else {
            None
        };
        for (i, &noise) in NOISE_LEVELS.iter().enumerate() {
            let (rms, mx, ns, est) = replay(
                &sc,
                &rec,
                cfg,
                design.observer_velocity_limit,
                noise,
                seed + i as u64,
            );
            rows.push(Row {
                observer: label.to_string(),
                config: text.to_string(),
                noise_std_rad: noise,
                rms_velocity_error: rms,
                max_velocity_error: mx,
                lag_ms: lag_ms(&rec, &est),
                ns_per_update: ns,
                campaign_success_rate: success,
                campaign_runs: runs,
            });
            bar.inc(1);
        }
    }
    bar.finish_and_clear();
    if json {
        println!("{}", serde_json::to_string_pretty(&rows).context("json")?);
        return Ok(true);
    }
    println!("observers on a recorded swing-up ({}, {} samples at Ts = {} s), 5000 counts/rev; velocity errors in rad/s (shoulder / elbow), first 0.2 s left out", sc.name, rec.x.len(), sc.ts);
    println!(
        "{:<26} {:>9} {:>17} {:>17} {:>8} {:>10} {:>12}",
        "observer", "noise rad", "RMS err", "max err", "lag ms", "ns/update", "campaign ok"
    );
    for r in &rows {
        println!(
            "{:<26} {:>9.0e} {:>8.3} / {:<6.3} {:>8.2} / {:<6.2} {:>8.2} {:>10.0} {:>12}",
            r.observer,
            r.noise_std_rad,
            r.rms_velocity_error[0],
            r.rms_velocity_error[1],
            r.max_velocity_error[0],
            r.max_velocity_error[1],
            r.lag_ms,
            r.ns_per_update,
            r.campaign_success_rate.map_or("-".into(), |s| format!(
                "{:.0} % of {}",
                100.0 * s,
                r.campaign_runs
            ))
        );
    }
    // Targets: the best observer's velocity RMS <= 1/5 of FD's under noise; SMO and EKF < 5 µs.
    for &noise in &NOISE_LEVELS[1..] {
        let at: Vec<&Row> = rows.iter().filter(|r| r.noise_std_rad == noise).collect();
        let fd = at.iter().find(|r| r.config.contains("finite_difference"));
        let best = at.iter().min_by(|a, b| {
            (a.rms_velocity_error[0] + a.rms_velocity_error[1])
                .total_cmp(&(b.rms_velocity_error[0] + b.rms_velocity_error[1]))
        });
        if let (Some(fd), Some(best)) = (fd, best) {
            let ratio = (best.rms_velocity_error[0] + best.rms_velocity_error[1])
                / (fd.rms_velocity_error[0] + fd.rms_velocity_error[1]);
            println!(
                "noise {noise:.0e} rad: best = {} with {:.2} x FD's RMS (target <= 0.20)",
                best.observer, ratio
            );
        }
    }
    Ok(true)
}
