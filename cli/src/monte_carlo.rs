//! Global campaign: runs from random starts (angles uniform on the circle, velocities uniform in
//! ±15 rad/s) with quantized, noisy encoders. Success = caught at A_u and held `hold` s within
//! `max_time` s. Run i of campaign S uses seed S + i, so any failure can be replayed.

use crate::sim_output::{finish, SimArgs};
use anyhow::Result;
use indicatif::{ProgressBar, ProgressStyle};
use pendubot_core::config::Scenario;
use pendubot_core::design::Design;
use pendubot_core::rng::Rng;
use pendubot_core::sim::{run as run_sim, RunSummary, StopRule};
use pendubot_core::supervisor::{Mode, Path};
use pendubot_nodes::files::LoadedScenario;
use rayon::prelude::*;
use serde::Serialize;
use std::f64::consts::PI;

/// Angle-noise standard deviation of campaign runs [rad] (on top of 5000-count quantization).
pub const CAMPAIGN_NOISE_STD: f64 = 2e-4;

/// The scenario of run `i` of campaign `seed`.
pub fn campaign_scenario(base: &Scenario, seed: u64, i: usize, max_time: f64) -> Scenario {
    let run_seed = seed.wrapping_add(i as u64);
    let mut rng = Rng::new(run_seed);
    let x0 = [
        rng.range(-PI, PI),
        rng.range(-15.0, 15.0),
        rng.range(-PI, PI),
        rng.range(-15.0, 15.0),
    ];
    let mut s = base.clone();
    s.name = format!("campaign-{seed}-run-{i}");
    s.duration = max_time;
    s.seed = run_seed;
    s.initial.state = x0;
    s.initial.q = Mode::Recovery;
    s.initial.p = Path::FromUprightRest;
    s.disturbances.clear();
    if s.plant.hardware.noise_std == 0.0 {
        s.plant.hardware.noise_std = CAMPAIGN_NOISE_STD;
    }
    s
}

#[derive(Serialize)]
struct Failure {
    run: usize,
    seed: u64,
    initial_state: [f64; 4],
    final_mode: i8,
    jumps: usize,
}

#[derive(Serialize)]
struct Percentiles {
    p50: f64,
    p90: f64,
    p99: f64,
    max: f64,
    mean: f64,
}

#[derive(Serialize)]
struct CampaignReport {
    runs: usize,
    successes: usize,
    success_rate: f64,
    seed: u64,
    max_time_s: f64,
    hold_s: f64,
    noise_std_rad: f64,
    counts_per_rev: u32,
    torque_limit: f64,
    catch_time_s: Option<Percentiles>,
    failures: Vec<Failure>,
    wall_time_s: f64,
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
    let idx = ((sorted.len() as f64 - 1.0) * q).round() as usize;
    sorted[idx.min(sorted.len() - 1)]
}

pub fn run(a: &SimArgs, loaded: &LoadedScenario, design: &Design) -> Result<bool> {
    let base = &loaded.scenario;
    if let Some(i) = a.replay {
        let s = campaign_scenario(base, a.seed, i, a.max_time);
        let mut samples = Vec::new();
        let stack = design.assemble(&s)?;
        let summary = run_sim(&s, stack, StopRule::HeldFor(a.hold), |x| samples.push(*x));
        let th = s
            .controller
            .supervisor
            .unwrap_or(design.supervisor)
            .thresholds;
        return finish(a, &s.name, &summary, &samples, !a.no_output, Some(&th));
    }
    let n = a.monte_carlo.unwrap_or(0);
    if let Some(j) = a.jobs {
        rayon::ThreadPoolBuilder::new()
            .num_threads(j.max(1))
            .build_global()
            .ok();
    }
    let t0 = std::time::Instant::now();
    let bar = ProgressBar::new(n as u64);
    if a.json {
        bar.set_draw_target(indicatif::ProgressDrawTarget::stderr());
    }
    bar.set_style(
        ProgressStyle::with_template(
            "{spinner} [{elapsed_precise}] {bar:40} {pos}/{len} runs ({per_sec}, eta {eta}) {msg}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let results: Vec<(usize, Scenario, RunSummary, bool)> = (0..n)
        .into_par_iter()
        .map(|i| -> Result<_> {
            let s = campaign_scenario(base, a.seed, i, a.max_time);
            let summary = run_sim(&s, design.assemble(&s)?, StopRule::HeldFor(a.hold), |_| {});
            let held = summary.caught
                && summary
                    .catch_time_s
                    .is_some_and(|t| summary.steps as f64 * s.ts - t >= a.hold - 1e-9);
            bar.inc(1);
            Ok((i, s, summary, held))
        })
        .collect::<Result<_>>()?;
    bar.finish_and_clear();
    let successes = results.iter().filter(|r| r.3).count();
    let mut times: Vec<f64> = results
        .iter()
        .filter(|r| r.3)
        .filter_map(|r| r.2.catch_time_s)
        .collect();
    times.sort_by(f64::total_cmp);
    let pct = (!times.is_empty()).then(|| Percentiles {
        p50: percentile(&times, 0.5),
        p90: percentile(&times, 0.9),
        p99: percentile(&times, 0.99),
        max: *times.last().unwrap_or(&0.0),
        mean: times.iter().sum::<f64>() / times.len() as f64,
    });
    let failures: Vec<Failure> = results
        .iter()
        .filter(|r| !r.3)
        .map(|(i, s, summary, _)| Failure {
            run: *i,
            seed: s.seed,
            initial_state: s.initial.state,
            final_mode: summary.jumps.last().map_or(s.initial.q.q(), |j| j.to),
            jumps: summary.jumps.len(),
        })
        .collect();
    let hw = results
        .first()
        .map(|r| r.1.plant.hardware)
        .unwrap_or(base.plant.hardware);
    let report = CampaignReport {
        runs: n,
        successes,
        success_rate: if n == 0 {
            0.0
        } else {
            successes as f64 / n as f64
        },
        seed: a.seed,
        max_time_s: a.max_time,
        hold_s: a.hold,
        noise_std_rad: hw.noise_std,
        counts_per_rev: hw.counts_per_rev,
        torque_limit: hw.torque_limit,
        catch_time_s: pct,
        failures,
        wall_time_s: t0.elapsed().as_secs_f64(),
    };
    if a.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        println!(
            "Monte Carlo: {} runs, seed {}, |u| <= {} N·m, {} counts/rev, noise {:.1e} rad",
            n, a.seed, hw.torque_limit, hw.counts_per_rev, hw.noise_std
        );
        println!(
            "  success (caught at A_u, held {} s within {} s): {}/{} = {:.1} %",
            a.hold,
            a.max_time,
            successes,
            n,
            100.0 * report.success_rate
        );
        if let Some(p) = &report.catch_time_s {
            println!(
                "  catch time [s]: p50 {:.2}  p90 {:.2}  p99 {:.2}  max {:.2}  mean {:.2}",
                p.p50, p.p90, p.p99, p.max, p.mean
            );
        }
        for f in report.failures.iter().take(50) {
            println!("  FAILED run {} (replay: pendubot sim --seed {} --replay {}): x0 = [{:.3}, {:.3}, {:.3}, {:.3}], last mode {}",
                f.run, a.seed, f.run, f.initial_state[0], f.initial_state[1], f.initial_state[2], f.initial_state[3], f.final_mode);
        }
        println!("  wall time {:.1} s", report.wall_time_s);
    }
    Ok(successes == n)
}
