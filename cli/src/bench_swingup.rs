//! `pendubot bench swingup`: a swing-up from rest in the figures the pendubot leaderboards use,
//! for the scenario's design (its throws, by default the minimum-time optimized ones) beside the
//! PFL-search throws designed for the same plant in the same run.
//!
//! Figures over the whole run (the scenario's duration), from the true state `x_k` at `t_k = k·Ts`
//! and the torque `u_k` applied over `[t_k, t_k + Ts)` (left Riemann sums):
//!
//! * **swing-up time** — the first `t_k` from which the tip height `h = l1 cos φ1 + l2 cos(φ1 +
//!   φ2)` (above the shoulder; φ1 = 0 is up) stays above 90 % of its maximum `l1 + l2` until the
//!   end; none if the run ends below it;
//! * **energy** `Σ |u_k φ̇1_k| Ts`, **torque cost** `Σ u_k² Ts`, **velocity cost**
//!   `Σ (φ̇1_k² + φ̇2_k²) Ts`;
//! * **smoothness** — the (population) standard deviation of `Δu_k = u_k − u_{k−1}`;
//! * **max |u|**, and the supervisor's catch time (q = −3 entered and held) beside them.
//!
//! Tip geometry: a plant given by physical links uses their lengths; a plant given by θ only
//! (the P-1) has `l1 = θ3/θ5` exactly (m2 l1 lc2 / m2 lc2) but no link-2 length, so the tip is
//! taken at link 2's equivalent simple-pendulum length `l2 = θ2/θ5` ((m2 lc2² + I2)/(m2 lc2)).

use anyhow::{anyhow, Result};
use pendubot_core::config::{ModelSpec, PlantConfig, Scenario};
use pendubot_core::design::{design, Design, DesignOptions, ThrowMethod};
use pendubot_core::model::State;
use pendubot_core::sim::{run as run_sim, StopRule};
use pendubot_nodes::files::LoadedScenario;
use serde::Serialize;
use std::path::PathBuf;

/// Where the tip is (see the module documentation).
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Tip {
    pub l1: f64,
    pub l2: f64,
    /// `links` (physical lengths) or `theta` (l1 = θ3/θ5, l2 = θ2/θ5).
    pub source: &'static str,
}

impl Tip {
    pub fn of(plant: &PlantConfig) -> Self {
        match plant.model {
            ModelSpec::Physical { link1, link2, .. } => Self {
                l1: link1.length,
                l2: link2.length,
                source: "links",
            },
            _ => {
                let th = plant.params().theta;
                Self {
                    l1: th[2] / th[4],
                    l2: th[1] / th[4],
                    source: "theta",
                }
            }
        }
    }
    fn height(&self, x: &State) -> f64 {
        self.l1 * x[0].cos() + self.l2 * (x[0] + x[2]).cos()
    }
}

/// The figures of one run.
#[derive(Debug, Clone, Serialize)]
pub struct Figures {
    pub swing_up_time_s: Option<f64>,
    pub energy_j: f64,
    pub torque_cost: f64,
    pub smoothness: f64,
    pub velocity_cost: f64,
    pub max_abs_torque: f64,
}

/// The figures of a run recorded as `(t_k, x_k, u_k)` at sample time `ts`.
pub fn figures(samples: &[(f64, State, f64)], ts: f64, tip: &Tip) -> Figures {
    let top = 0.9 * (tip.l1 + tip.l2);
    let last_below = samples.iter().rposition(|(_, x, _)| tip.height(x) <= top);
    let swing_up_time_s = match last_below {
        None => samples.first().map(|s| s.0),
        Some(k) => samples.get(k + 1).map(|s| s.0),
    };
    let (mut energy, mut torque, mut velocity, mut peak) = (0.0, 0.0, 0.0, 0.0f64);
    for (_, x, u) in samples {
        energy += (u * x[1]).abs() * ts;
        torque += u * u * ts;
        velocity += (x[1] * x[1] + x[3] * x[3]) * ts;
        peak = peak.max(u.abs());
    }
    let du: Vec<f64> = samples.windows(2).map(|w| w[1].2 - w[0].2).collect();
    let smoothness = if du.is_empty() {
        0.0
    } else {
        let n = du.len() as f64;
        let mean = du.iter().sum::<f64>() / n;
        (du.iter().map(|d| (d - mean) * (d - mean)).sum::<f64>() / n).sqrt()
    };
    Figures {
        swing_up_time_s,
        energy_j: energy,
        torque_cost: torque,
        smoothness,
        velocity_cost: velocity,
        max_abs_torque: peak,
    }
}

#[derive(Serialize)]
struct Row {
    throws: String,
    /// Nominal landing time of the throw up [s] (design evidence).
    throw_up_landing_s: Option<f64>,
    caught: bool,
    catch_time_s: Option<f64>,
    #[serde(flatten)]
    figures: Figures,
}

#[derive(Serialize)]
struct Report {
    scenario: String,
    duration_s: f64,
    ts: f64,
    tip: Tip,
    rows: Vec<Row>,
}

fn row(label: String, sc: &Scenario, d: &Design, tip: &Tip) -> Result<Row> {
    let mut rec = Vec::with_capacity((sc.duration / sc.ts) as usize + 1);
    let summary = run_sim(sc, d.assemble(sc)?, StopRule::FullDuration, |s| {
        rec.push((s.t, s.x, s.u))
    });
    Ok(Row {
        throws: label,
        throw_up_landing_s: d
            .evidence
            .as_ref()
            .and_then(|e| e.throws.first())
            .map(|t| t.landing_time_s),
        caught: summary.caught,
        catch_time_s: summary.catch_time_s,
        figures: figures(&rec, sc.ts, tip),
    })
}

pub fn run(scenario: Option<PathBuf>, trials: usize, json: bool) -> Result<bool> {
    let path = scenario.unwrap_or_else(crate::default_scenario);
    let loaded = LoadedScenario::load(&path)?;
    let sc = loaded.scenario.clone();
    if sc.unified() {
        return Err(anyhow!(
            "{}: a unified-mode scenario has no throws to compare",
            path.display()
        ));
    }
    let tip = Tip::of(&sc.plant);
    let ours = loaded.design(None, true)?;
    let named = loaded.design_path().map_or_else(
        || "computed".to_string(),
        |p| {
            p.file_name()
                .map_or_else(|| p.display().to_string(), |f| f.to_string_lossy().into())
        },
    );
    if !json {
        eprintln!("bench swingup: designing the PFL-search throws for the same plant ...");
    }
    let opts = DesignOptions {
        throws: ThrowMethod::Pfl,
        closed_loop_trials: trials,
        ..DesignOptions::default()
    };
    let pfl = design(&sc.plant, &sc.controller, sc.ts, &opts, |_| {})
        .map_err(|e| anyhow!("design with the PFL search: {e}"))?;
    let rows = vec![
        row(format!("design ({named})"), &sc, &ours, &tip)?,
        row("PFL search".into(), &sc, &pfl, &tip)?,
    ];
    let report = Report {
        scenario: sc.name.clone(),
        duration_s: sc.duration,
        ts: sc.ts,
        tip,
        rows,
    };
    if json {
        println!("{}", serde_json::to_string_pretty(&report)?);
        return Ok(true);
    }
    println!(
        "swing-up from {} ({} s at Ts = {} s); tip l1 = {:.4} m, l2 = {:.4} m ({}), swing-up: h > 90 % of l1 + l2 until the end",
        report.scenario, report.duration_s, report.ts, tip.l1, tip.l2, tip.source
    );
    println!(
        "{:<32} {:>9} {:>9} {:>9} {:>10} {:>10} {:>10} {:>10} {:>7}",
        "throws",
        "landing s",
        "catch s",
        "swing-up",
        "energy J",
        "int u^2",
        "std du",
        "int v^2",
        "max|u|"
    );
    let opt = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.3}"));
    for r in &report.rows {
        let f = &r.figures;
        println!(
            "{:<32} {:>9} {:>9} {:>9} {:>10.3} {:>10.3} {:>10.5} {:>10.1} {:>7.2}",
            r.throws,
            opt(r.throw_up_landing_s),
            opt(r.catch_time_s),
            opt(f.swing_up_time_s),
            f.energy_j,
            f.torque_cost,
            f.smoothness,
            f.velocity_cost,
            f.max_abs_torque
        );
    }
    Ok(true)
}
