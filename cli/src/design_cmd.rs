//! `pendubot design CONFIG`.

use anyhow::{anyhow, Context, Result};
use clap::Args;
use pendubot_core::design::{design, Design, DesignOptions, ThrowMethod};
use pendubot_core::laws::mpc::CatchLaw;
use pendubot_nodes::files::load_plant_file;
use std::path::PathBuf;
use std::time::Instant;

#[derive(Args)]
pub struct DesignArgs {
    /// Plant file or scenario (YAML).
    pub config: PathBuf,
    /// Write the design here (YAML). Default: print a summary only.
    #[arg(short, long)]
    pub output: Option<PathBuf>,
    /// Print the whole design as JSON on stdout.
    #[arg(long)]
    pub json: bool,
    /// Closed-loop trials per throw in the evidence.
    #[arg(long, default_value_t = DesignOptions::default().closed_loop_trials)]
    pub trials: usize,
    /// How the throws are made: `optimized` (minimum-time trajectory optimization with the PFL
    /// search's throw as initial guess and fallback, the default) or `pfl` (the PFL gain search
    /// only).
    #[arg(long, value_enum, default_value_t = ThrowsArg::Optimized)]
    pub throws: ThrowsArg,
    /// Fraction of the torque limit the nominal throws may use.
    #[arg(long, default_value_t = DesignOptions::default().throw_torque_fraction)]
    pub torque_fraction: f64,
    /// Optional bound on the optimized nominal's torque rate [N·m/s].
    #[arg(long)]
    pub rate_limit: Option<f64>,
    /// Optional bound on the joint speeds of the optimized nominals [rad/s] (default: none, as
    /// fast as the torque bound allows).
    #[arg(long)]
    pub velocity_limit: Option<f64>,
    /// A high-gain observer with `velocity_limit: auto` saturates its velocity estimate at this
    /// factor times the fastest joint speed of the throws' nominals.
    #[arg(long, default_value_t = DesignOptions::default().observer_velocity_margin)]
    pub observer_velocity_margin: f64,
    /// The upright catch whose basin is estimated and c_u / c_u_exit proposed from: `kappa-u`
    /// (the saturated LQR) or `nmpc` (the NMPC catch law, `controller.nmpc`). Default: the
    /// input's `controller.catch_law` (κ_u for a plant file).
    #[arg(long, value_enum)]
    pub catch_law: Option<CatchLawArg>,
}

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum CatchLawArg {
    KappaU,
    Nmpc,
}

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ThrowsArg {
    Optimized,
    Pfl,
}

pub fn run(a: DesignArgs) -> Result<bool> {
    let mut pf = load_plant_file(&a.config)?;
    match a.catch_law {
        Some(CatchLawArg::KappaU) => pf.controller.catch_law = CatchLaw::KappaU,
        Some(CatchLawArg::Nmpc) => pf.controller.catch_law = CatchLaw::Nmpc,
        None => {}
    }
    if !(a.torque_fraction > 0.0 && a.torque_fraction <= 1.0) {
        return Err(anyhow!(
            "--torque-fraction must be in (0, 1], got {}",
            a.torque_fraction
        ));
    }
    if let Some(r) = a.rate_limit {
        if !(r > 0.0 && r.is_finite()) {
            return Err(anyhow!(
                "--rate-limit must be a positive rate [N·m/s], got {r}"
            ));
        }
    }
    if let Some(v) = a.velocity_limit {
        if !(v > 0.0 && v.is_finite()) {
            return Err(anyhow!(
                "--velocity-limit must be a positive speed [rad/s], got {v}"
            ));
        }
    }
    let m = a.observer_velocity_margin;
    if !(m >= 1.0 && m.is_finite()) {
        return Err(anyhow!("--observer-velocity-margin must be at least 1 (below, the estimate would saturate on the nominal throws themselves), got {m}"));
    }
    let opts = DesignOptions {
        closed_loop_trials: a.trials,
        throws: match a.throws {
            ThrowsArg::Optimized => ThrowMethod::Optimized,
            ThrowsArg::Pfl => ThrowMethod::Pfl,
        },
        throw_torque_fraction: a.torque_fraction,
        throw_rate_limit: a.rate_limit,
        throw_velocity_limit: a.velocity_limit,
        observer_velocity_margin: a.observer_velocity_margin,
        ..DesignOptions::default()
    };
    let t0 = Instant::now();
    let label = if pf.name.is_empty() {
        a.config.display().to_string()
    } else {
        format!("{} ({})", pf.name, pf.description)
    };
    tracing::info!("design: {label}");
    let d = design(&pf.plant, &pf.controller, pf.ts, &opts, |stage| {
        tracing::info!("design: {stage} ...")
    })
    .map_err(|e| anyhow!("{}: {e}", a.config.display()))?;
    tracing::info!("design: done in {:.1} s", t0.elapsed().as_secs_f64());
    if let Some(out) = &a.output {
        let text = serde_yaml::to_string(&d)?;
        std::fs::write(out, text).with_context(|| format!("cannot write {}", out.display()))?;
        tracing::info!("design: wrote {}", out.display());
    }
    if a.json {
        println!("{}", serde_json::to_string_pretty(&d)?);
    } else {
        print_summary(&d);
    }
    let ok = d.evidence.as_ref().is_some_and(|e| {
        e.throws
            .iter()
            .all(|t| t.margin > 0.0 && t.closed_loop.landed == t.closed_loop.trials)
    });
    if !ok {
        tracing::warn!("design: not every throw lands with a positive margin from every trial start (see the table)");
    }
    Ok(true)
}

pub fn print_summary(d: &Design) {
    let Some(e) = &d.evidence else { return };
    let th = &d.supervisor.thresholds;
    let tm = &d.supervisor.timers;
    println!("catch laws (u = u_eq - K dx):");
    println!(
        "  K_u = [{}]   |eig(A-BK)| max {:.5}",
        fmt4(&e.catch_upright_gain),
        max4(&e.catch_upright_moduli)
    );
    println!(
        "  K_r = [{}]   |eig(A-BK)| max {:.5}",
        fmt4(&e.catch_rest_gain),
        max4(&e.catch_rest_moduli)
    );
    println!(
        "basin of the upright catch, {} ({} samples per level, |u| <= {} N·m):",
        e.catch_law.describe(),
        e.basin.samples_per_level,
        d.plant.torque_limit
    );
    let row: Vec<String> = e
        .basin
        .levels
        .iter()
        .map(|l| format!("{:.2}:{:.0}%", l.w_u, 100.0 * l.caught_fraction))
        .collect();
    println!("  W_u level:caught  {}", row.join("  "));
    println!("  verified basin W_u < {:.3}", e.basin.c_basin);
    println!(
        "  c_u = min(c_basin / 2, {:.3}), c_u_exit = max(c_even_odds {:.3}, 2 c_u)",
        pendubot_core::supervisor::Thresholds::default().c_u,
        e.basin.c_even_odds
    );
    println!("proposed thresholds: c_u {:.3}  c_u_exit {:.3}  c_r {:.3}  c_r_exit {:.3}  c_r_to_u {:.3}  c_ur_to_r {:.3}  c_ru_to_r {:.3}",
        th.c_u, th.c_u_exit, th.c_r, th.c_r_exit, th.c_r_to_u, th.c_ur_to_r, th.c_ru_to_r);
    println!("proposed timers: T_r_to_u {:.2} s  T_ur_to_r {:.2} s  T_ru_to_r {:.2} s  T_reset {:.1} s  T_calib {:.1} s",
        tm.t_r_to_u, tm.t_ur_to_r, tm.t_ru_to_r, tm.t_reset, tm.t_calib);
    if let Some(v) = d.observer_velocity_limit {
        println!("observer velocity limit (velocity_limit: auto): {v:.1} rad/s");
    }
    println!(
        "{:<11} {:>8} {:>7} {:>8} {:>10} {:>9} {:>9} {:>9} {:>10} {:>11}",
        "throw",
        "J_P",
        "J_D",
        "ref",
        "min W",
        "thresh",
        "margin",
        "peak u",
        "landing s",
        "closed loop"
    );
    for t in &e.throws {
        println!("{:<11} {:>8.2} {:>7.2} {:>8.3} {:>10.5} {:>9.3} {:>9.4} {:>9.2} {:>10.3} {:>5}/{:<5} worst {:.2} s",
            t.name, t.jp, t.jd, t.phi1_ref_offset, t.min_w_target, t.threshold, t.margin, t.peak_torque, t.landing_time_s,
            t.closed_loop.landed, t.closed_loop.trials, t.closed_loop.worst_throw_time_s);
    }
}

fn fmt4(v: &[f64; 4]) -> String {
    v.iter()
        .map(|x| format!("{x:.3}"))
        .collect::<Vec<_>>()
        .join(", ")
}
fn max4(v: &[f64; 4]) -> f64 {
    v.iter().cloned().fold(0.0, f64::max)
}
