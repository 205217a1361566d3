//! `pendubot sim SCENARIO.yaml` and `pendubot sim --monte-carlo N`.

use crate::config_file::LoadedScenario;
use crate::design_cmd::obtain;
use crate::plot;
use anyhow::{Context, Result};
use clap::Args;
use pendubot_core::sim::{run as run_sim, RunSummary, Sample, StopRule};
use pendubot_core::supervisor::Thresholds;
use std::io::Write;
use std::path::{Path, PathBuf};

#[derive(Args)]
pub struct SimArgs {
    /// Scenario file (YAML). Default: launch-configs/scenarios/swing-up-from-rest.yaml.
    pub scenario: Option<PathBuf>,
    /// Design file to use instead of the scenario's `controller.design`.
    #[arg(long)]
    pub design: Option<PathBuf>,
    /// Print the run summary as JSON on stdout.
    #[arg(long)]
    pub json: bool,
    /// Directory for trajectory.csv and plot.svg (default: runs/<scenario name>).
    #[arg(short, long)]
    pub out: Option<PathBuf>,
    /// Do not write the trajectory and plot.
    #[arg(long)]
    pub no_output: bool,
    /// Run a Monte Carlo campaign of N runs from random starts instead of the scenario's start.
    #[arg(long, value_name = "N")]
    pub monte_carlo: Option<usize>,
    /// Campaign seed (run i uses seed S + i; replay one with --replay).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Replay run I of a campaign (same seed S) as a single scenario with output.
    #[arg(long, value_name = "I")]
    pub replay: Option<usize>,
    /// Worker threads of a campaign (default: all cores).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Campaign: time limit of each run [s].
    #[arg(long, default_value_t = 60.0)]
    pub max_time: f64,
    /// Campaign: how long the upright catch must hold [s].
    #[arg(long, default_value_t = 5.0)]
    pub hold: f64,
}

pub fn run(a: SimArgs) -> Result<bool> {
    let path = a.scenario.clone().unwrap_or_else(crate::default_scenario);
    let loaded = LoadedScenario::load(&path)?;
    let sc = &loaded.scenario;
    let design = obtain(
        a.design.as_deref(),
        loaded.design_path(),
        &sc.plant,
        &sc.controller,
        sc.ts,
        a.json,
    )?;
    if a.monte_carlo.is_some() || a.replay.is_some() {
        return crate::monte_carlo::run(&a, &loaded, &design);
    }
    let mut samples: Vec<Sample> = Vec::new();
    let keep = !a.no_output;
    let summary = run_sim(sc, &design, StopRule::FullDuration, |s| {
        if keep {
            samples.push(*s)
        }
    });
    let th = sc
        .controller
        .supervisor
        .unwrap_or(design.supervisor)
        .thresholds;
    finish(&a, &sc.name, &summary, &samples, keep, Some(&th))
}

/// Prints the summary (JSON or text) and writes the outputs of a single run.
pub fn finish(
    a: &SimArgs,
    name: &str,
    summary: &RunSummary,
    samples: &[Sample],
    write: bool,
    th: Option<&Thresholds>,
) -> Result<bool> {
    if write {
        let dir = a
            .out
            .clone()
            .unwrap_or_else(|| PathBuf::from("runs").join(name));
        std::fs::create_dir_all(&dir)
            .with_context(|| format!("cannot create {}", dir.display()))?;
        let csv = dir.join("trajectory.csv");
        write_csv(&csv, samples)?;
        let run = serde_json::json!({ "name": name, "summary": summary, "thresholds": th });
        std::fs::write(dir.join("run.json"), serde_json::to_string_pretty(&run)?)
            .with_context(|| format!("cannot write {}", dir.display()))?;
        let suffix = match summary.catch_time_s {
            Some(t) => format!(": caught at the upright at {t:.2} s"),
            None => ": not caught".to_string(),
        };
        let figs =
            plot::write_figures(&dir, name, &plot::Trace::from_samples(samples), th, &suffix)?;
        eprintln!(
            "wrote {} and {}",
            csv.display(),
            figs.iter()
                .map(|p| p.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    if a.json {
        println!("{}", serde_json::to_string_pretty(summary)?);
    } else {
        print_text(name, summary);
    }
    Ok(summary.caught)
}

pub fn print_text(name: &str, s: &RunSummary) {
    println!("scenario {name}: {} samples", s.steps);
    println!(
        "{:>9}  {:>5} -> {:<5} {:>2}  {:>4}  why",
        "t [s]", "from", "to", "p", "rule"
    );
    for j in &s.jumps {
        let why = pendubot_core::supervisor::Rule(j.rule).description();
        println!(
            "{:>9.4}  {:>5} -> {:<5} {:>2}  {:>4}  {why}",
            j.t, j.from, j.to, j.p, j.rule
        );
    }
    match s.catch_time_s {
        Some(t) => println!(
            "caught at the upright at {t:.3} s; max |u| = {:.2} N·m",
            s.max_abs_torque
        ),
        None => println!(
            "NOT caught at the upright; max |u| = {:.2} N·m",
            s.max_abs_torque
        ),
    }
    let x = s.final_state;
    println!(
        "final state [phi1, dphi1, phi2, dphi2] = [{:.4}, {:.4}, {:.4}, {:.4}]",
        x[0], x[1], x[2], x[3]
    );
}

fn write_csv(path: &Path, samples: &[Sample]) -> Result<()> {
    let f =
        std::fs::File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
    let mut w = std::io::BufWriter::new(f);
    writeln!(
        w,
        "t,phi1,dphi1,phi2,dphi2,phi1_hat,dphi1_hat,phi2_hat,dphi2_hat,u,q,p,law,w_u,w_r,w_ur,w_ru"
    )?;
    for s in samples {
        let (x, e) = (&s.x, &s.x_hat);
        writeln!(
            w,
            "{:.4},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.5},{},{},{},{:.6},{:.6},{:.6},{:.6}",
            s.t, x[0], x[1], x[2], x[3], e[0], e[1], e[2], e[3], s.u, s.q, s.p, s.law.name(),
            s.energies.w_u, s.energies.w_r, s.energies.w_ur, s.energies.w_ru
        )?;
    }
    w.flush()
        .with_context(|| format!("cannot write {}", path.display()))
}
