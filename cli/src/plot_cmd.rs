//! `pendubot plot RUN`: the figures of a run (a `pendubot sim` output directory or its
//! trajectory.csv; a bag directory once recorded): angles and mode against time, the path in the
//! (φ1, φ2) plane coloured by mode with the equilibria, energies against their thresholds.

use crate::plot::{trace_from_csv, write_figures};
use anyhow::{bail, Context, Result};
use clap::Args;
use pendubot_core::supervisor::Thresholds;
use std::path::PathBuf;

#[derive(Args)]
pub struct PlotArgs {
    /// Run directory (with trajectory.csv), a trajectory CSV, or a bag directory.
    pub input: PathBuf,
    /// Where to write plot.svg, phase.svg, energies.svg (default: next to the input).
    #[arg(short, long)]
    pub out: Option<PathBuf>,
}

pub fn run(a: PlotArgs) -> Result<bool> {
    let (dir, csv) = if a.input.is_dir() {
        let csv = a.input.join("trajectory.csv");
        if !csv.exists() {
            if a.input.join("metadata.yaml").exists() {
                return crate::bag_cmd::plot_bag(&a.input, a.out.as_deref());
            }
            bail!(
                "{}: no trajectory.csv or metadata.yaml (not a run or bag directory)",
                a.input.display()
            );
        }
        (a.input.clone(), csv)
    } else {
        (
            a.input.parent().map(PathBuf::from).unwrap_or_default(),
            a.input.clone(),
        )
    };
    let trace = trace_from_csv(&csv)?;
    // Thresholds and the run's name come from run.json when `pendubot sim` wrote one.
    let meta: Option<serde_json::Value> = std::fs::read_to_string(dir.join("run.json"))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok());
    let th: Option<Thresholds> = meta
        .as_ref()
        .and_then(|m| serde_json::from_value(m["thresholds"].clone()).ok());
    let name = meta
        .as_ref()
        .and_then(|m| m["name"].as_str().map(String::from))
        .unwrap_or_else(|| {
            dir.file_name()
                .map_or("run".into(), |n| n.to_string_lossy().to_string())
        });
    let out = a.out.unwrap_or(dir);
    std::fs::create_dir_all(&out).with_context(|| format!("cannot create {}", out.display()))?;
    let figs = write_figures(&out, &name, &trace, th.as_ref(), "")?;
    for f in figs {
        println!("{}", f.display());
    }
    Ok(true)
}
