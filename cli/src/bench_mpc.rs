//! `pendubot bench mpc`: per-sample cost of NMHE(50) + NMPC(100) by real-time iteration over
//! seed 004's unforced sequence (↓↓ → ↓↑ → ↑↑ → ↓↓, 5 s apart, 5000-count encoders; or the
//! forced one), each QP
//! solver side by side in the same run, beside seed 004's figures.

use anyhow::Result;
use pendubot_core::model::Params;
use pendubot_core::mpc::timing::{
    run_timed, seed004_forced_schedule, seed004_unforced_schedule, TimedRun,
};
use pendubot_core::mpc::{NmheConfig, NmpcConfig, QpSolverKind};
use serde::Serialize;
use std::time::Instant;

/// Seed 004, Table 1, qpDUNES on a 1.6 GHz industrial PC [ms]: (avg, max).
const SEED004: [(&str, f64, f64); 8] = [
    ("nmhe_estimate", 0.205, 1.109),
    ("nmhe_prepare", 1.029, 1.345),
    ("nmhe_rti", 1.254, 2.048),
    ("nmpc_feedback", 0.446, 0.833),
    ("nmpc_prepare", 2.119, 2.711),
    ("nmpc_rti", 2.567, 3.200),
    ("total_sequential", 3.751, 4.968),
    ("total_parallel", 2.877, 4.630),
];

#[derive(Serialize, Clone, Copy)]
struct Stat {
    mean_ms: f64,
    p99_ms: f64,
    max_ms: f64,
}

fn stat(mut v: Vec<f64>) -> Stat {
    v.sort_by(f64::total_cmp);
    let n = v.len().max(1);
    let mean = v.iter().sum::<f64>() / n as f64;
    let p99 = v
        .get(((n as f64 * 0.99).ceil() as usize).saturating_sub(1))
        .copied()
        .unwrap_or(0.0);
    Stat {
        mean_ms: mean,
        p99_ms: p99,
        max_ms: v.last().copied().unwrap_or(0.0),
    }
}

#[derive(Serialize)]
struct SetpointRow {
    target: [f64; 2],
    commanded_at_s: f64,
    reached_at_s: Option<f64>,
    held: bool,
}

#[derive(Serialize)]
struct SolverRow {
    solver: &'static str,
    samples: usize,
    nmhe_estimate: Stat,
    nmhe_prepare: Stat,
    nmhe_rti: Stat,
    nmpc_feedback: Stat,
    nmpc_prepare: Stat,
    nmpc_rti: Stat,
    total: Stat,
    nmhe_qp_iterations_mean: f64,
    nmhe_qp_iterations_max: usize,
    nmpc_qp_iterations_mean: f64,
    nmpc_qp_iterations_max: usize,
    qp_failures: u64,
    allocations_in_loop: u64,
    max_abs_torque: f64,
    velocity_rms_error: f64,
    setpoints: Vec<SetpointRow>,
    goal_met: bool,
}

#[derive(Serialize)]
struct Report {
    scenario: &'static str,
    seconds: f64,
    torque_limit: f64,
    nmpc_horizon: usize,
    nmhe_horizon: usize,
    ts: f64,
    repetitions: usize,
    deterministic_across_repetitions: bool,
    /// The first repetition, as measured.
    solvers: Vec<SolverRow>,
    /// Each phase of each sample at its fastest over the repetitions.
    per_sample_min_over_repetitions: Vec<SolverRow>,
    goal: &'static str,
    seed004_qpdunes_ms: Vec<(&'static str, f64, f64)>,
}

fn row(name: &'static str, run: &TimedRun, allocs: u64) -> SolverRow {
    let ms = |f: &dyn Fn(&pendubot_core::mpc::timing::SampleRecord) -> u64| -> Vec<f64> {
        run.samples.iter().map(|s| f(s) as f64 * 1e-6).collect()
    };
    let n = run.samples.len().max(1) as f64;
    let total = stat(ms(&|s| s.times.total()));
    SolverRow {
        solver: name,
        samples: run.samples.len(),
        nmhe_estimate: stat(ms(&|s| s.times.mhe_estimate)),
        nmhe_prepare: stat(ms(&|s| s.times.mhe_prepare)),
        nmhe_rti: stat(ms(&|s| s.times.mhe_estimate + s.times.mhe_prepare)),
        nmpc_feedback: stat(ms(&|s| s.times.mpc_feedback)),
        nmpc_prepare: stat(ms(&|s| s.times.mpc_prepare)),
        nmpc_rti: stat(ms(&|s| s.times.mpc_feedback + s.times.mpc_prepare)),
        total,
        nmhe_qp_iterations_mean: run
            .samples
            .iter()
            .map(|s| s.mhe_iterations as f64)
            .sum::<f64>()
            / n,
        nmhe_qp_iterations_max: run.mhe.qp_iterations_max,
        nmpc_qp_iterations_mean: run
            .samples
            .iter()
            .map(|s| s.mpc_iterations as f64)
            .sum::<f64>()
            / n,
        nmpc_qp_iterations_max: run.mpc.qp_iterations_max,
        qp_failures: run.mpc.failures + run.mhe.failures,
        allocations_in_loop: allocs,
        max_abs_torque: run.max_abs_u,
        velocity_rms_error: run.velocity_rms_error,
        setpoints: run
            .setpoints
            .iter()
            .map(|s| SetpointRow {
                target: [s.target.phi1, s.target.phi2],
                commanded_at_s: s.commanded_at_s,
                reached_at_s: s.reached_at_s,
                held: s.held,
            })
            .collect(),
        goal_met: total.mean_ms <= 1.0 && total.max_ms <= 2.0,
    }
}

pub fn run(
    torque_limit: f64,
    repeat: usize,
    sequence: &str,
    seconds: Option<f64>,
    json: bool,
) -> Result<bool> {
    let params = Params::p1();
    let (full, default_secs, scenario): (Vec<_>, f64, &'static str) = match sequence {
        "unforced" => (seed004_unforced_schedule(), 15.0, "seed004-unforced (rest; ↓↑ at 0 s, ↑↑ at 5 s, ↓↓ at 10 s; 5000-count encoders; plant = model)"),
        "forced" => (seed004_forced_schedule(&params), 28.0, "seed004-forced (rest; link 1 at 3π/4, π/4, −π/4, −3π/4 with link 2 up, 5 s apart; rest at 20 s; 5000-count encoders; plant = model)"),
        other => anyhow::bail!("--sequence {other}: expected unforced or forced"),
    };
    let seconds = seconds.unwrap_or(default_secs);
    if !(seconds.is_finite() && seconds > 0.0 && seconds <= 3600.0) {
        anyhow::bail!("--seconds {seconds}: expected 0 < seconds <= 3600");
    }
    if !(torque_limit.is_finite() && torque_limit > 0.0) {
        anyhow::bail!("--torque-limit {torque_limit}: expected a limit > 0 N·m");
    }
    let duration = seconds;
    let schedule: Vec<_> = full.into_iter().filter(|(at, _)| *at < duration).collect();
    let solvers = [
        ("riccati", QpSolverKind::Riccati),
        ("clarabel", QpSolverKind::Clarabel),
    ];
    let mut runs: Vec<Vec<(TimedRun, u64)>> = vec![Vec::new(), Vec::new()];
    // Repetitions alternate the solvers (the machine's speed drifts).
    for _ in 0..repeat.max(1) {
        for (i, (_, kind)) in solvers.iter().enumerate() {
            let mpc = NmpcConfig {
                torque_limit,
                qp_solver: *kind,
                ..NmpcConfig::default()
            };
            let mhe = NmheConfig {
                qp_solver: *kind,
                ..NmheConfig::default()
            };
            let origin = Instant::now();
            let mut now = || origin.elapsed().as_nanos() as u64;
            let mut allocs = crate::bench::allocation_count;
            let r = run_timed(
                params,
                mpc,
                mhe,
                &schedule,
                duration,
                5000,
                &mut now,
                &mut allocs,
            )
            .map_err(|e| anyhow::anyhow!("{e}"))?;
            let a: u64 = r.samples.iter().map(|s| s.allocations).sum();
            runs[i].push((r, a));
        }
    }
    let mut rows = Vec::new();
    let mut filtered = Vec::new();
    let mut deterministic = true;
    for (i, (name, _)) in solvers.iter().enumerate() {
        let reps = &runs[i];
        let Some((first, a)) = reps.first() else {
            continue;
        };
        rows.push(row(name, first, *a));
        // The run is deterministic (same work every repetition): the per-sample minimum over
        // repetitions removes preemption by other processes on this shared machine.
        let mut min = first.clone();
        for (r, _) in reps.iter().skip(1) {
            deterministic &= r
                .samples
                .iter()
                .zip(&first.samples)
                .all(|(x, y)| x.u == y.u);
            for (m, s) in min.samples.iter_mut().zip(&r.samples) {
                m.times.mhe_estimate = m.times.mhe_estimate.min(s.times.mhe_estimate);
                m.times.mhe_prepare = m.times.mhe_prepare.min(s.times.mhe_prepare);
                m.times.mpc_feedback = m.times.mpc_feedback.min(s.times.mpc_feedback);
                m.times.mpc_prepare = m.times.mpc_prepare.min(s.times.mpc_prepare);
            }
        }
        filtered.push(row(name, &min, *a));
    }
    let nmpc = NmpcConfig::default();
    let report = Report {
        scenario,
        seconds: duration,
        torque_limit,
        nmpc_horizon: nmpc.horizon,
        nmhe_horizon: NmheConfig::default().horizon,
        ts: nmpc.ts,
        repetitions: repeat.max(1),
        deterministic_across_repetitions: deterministic,
        solvers: rows,
        per_sample_min_over_repetitions: filtered,
        goal: "NMHE(50) + NMPC(100) per sample on one core: mean <= 1.0 ms, max <= 2.0 ms",
        seed004_qpdunes_ms: SEED004.to_vec(),
    };
    let ok = report
        .solvers
        .iter()
        .all(|r| r.qp_failures == 0 && r.setpoints.iter().all(|s| s.held));
    if json {
        println!("{}", serde_json::to_string_pretty(&report)?);
        return Ok(ok);
    }
    println!(
        "NMHE({}) + NMPC({}) by RTI, Ts = {} s, |u| <= {} N·m, {}",
        report.nmhe_horizon, report.nmpc_horizon, report.ts, torque_limit, report.scenario
    );
    print_table(
        "per-sample cost [ms], mean / p99 / max (one core of this machine), first repetition:",
        &report.solvers,
    );
    if report.repetitions > 1 {
        print_table(
            &format!(
                "per-sample minimum over {} repetitions (deterministic runs: {}), mean / p99 / max:",
                report.repetitions, report.deterministic_across_repetitions
            ),
            &report.per_sample_min_over_repetitions,
        );
    }
    println!();
    for r in &report.solvers {
        println!(
            "{}: QP iterations NMHE mean {:.1} max {}, NMPC mean {:.1} max {}; QP failures {}; allocations in the loop {}; max |u| {:.3} N·m; velocity RMS error {:.4} rad/s; goal {}",
            r.solver,
            r.nmhe_qp_iterations_mean,
            r.nmhe_qp_iterations_max,
            r.nmpc_qp_iterations_mean,
            r.nmpc_qp_iterations_max,
            r.qp_failures,
            r.allocations_in_loop,
            r.max_abs_torque,
            r.velocity_rms_error,
            if r.goal_met { "met" } else { "MISSED" }
        );
        if let Some(f) = report
            .per_sample_min_over_repetitions
            .iter()
            .find(|f| f.solver == r.solver)
        {
            if report.repetitions > 1 {
                println!(
                    "    per-sample min over repetitions: total mean {:.3} max {:.3} ms, goal {}",
                    f.total.mean_ms,
                    f.total.max_ms,
                    if f.goal_met { "met" } else { "MISSED" }
                );
            }
        }
        for s in &r.setpoints {
            println!(
                "    setpoint [{:.3}, {:.3}] at {:.1} s: reached {} held {}",
                s.target[0],
                s.target[1],
                s.commanded_at_s,
                s.reached_at_s
                    .map_or("never".into(), |t| format!("at {t:.2} s")),
                s.held
            );
        }
    }
    println!("(seed 004: ACADO + qpDUNES on a 1.6 GHz industrial PC; absolute times on this shared machine drift up to ~40 % between runs: compare solvers within one run)");
    Ok(ok)
}

fn print_table(title: &str, rows: &[SolverRow]) {
    println!("{title}");
    let f = |s: &Stat| format!("{:.3} / {:.3} / {:.3}", s.mean_ms, s.p99_ms, s.max_ms);
    print!("{:<22}", "phase");
    for r in rows {
        print!("{:<28}", r.solver);
    }
    println!("seed 004 qpDUNES avg / max");
    type Line = (&'static str, fn(&SolverRow) -> Stat, usize);
    let lines: [Line; 7] = [
        ("NMHE estimation", |r| r.nmhe_estimate, 0),
        ("NMHE preparation", |r| r.nmhe_prepare, 1),
        ("NMHE RTI", |r| r.nmhe_rti, 2),
        ("NMPC feedback", |r| r.nmpc_feedback, 3),
        ("NMPC preparation", |r| r.nmpc_prepare, 4),
        ("NMPC RTI", |r| r.nmpc_rti, 5),
        ("total", |r| r.total, 6),
    ];
    for (name, get, si) in lines {
        print!("{name:<22}");
        for r in rows {
            print!("{:<28}", f(&get(r)));
        }
        let (_, a, m) = SEED004[si];
        println!("{a:.3} / {m:.3}");
    }
    println!(
        "{:<w$}2.877 / 4.630 (parallel)",
        "",
        w = 22 + 28 * rows.len()
    );
}
