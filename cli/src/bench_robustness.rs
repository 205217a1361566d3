//! `pendubot bench robustness`: the pendubot robustness protocol of the RealAIGym
//! double-pendulum benchmark ("robustness v2", `leaderboard/pendubot/robustness_v2` of
//! dfki-ric-underactuated-lab/double_pendulum), run on our controller stack in the offline loop.
//!
//! Every run: swing-up from rest (φ1 = π, hanging), 10 s at the plant file's Ts; success if the
//! final true state is within (0.35, 0.35 rad, 1.0, 1.0 rad/s) of the upright (angles wrapped).
//! Criteria, 21 levels each, the plant changed and the controller kept on the nominal model:
//!
//! | criterion | levels | score |
//! | --- | --- | --- |
//! | model | Ir 0…1e-4; m1r1, I1, m2r2, m2, I2 × 0.75…1.25; b1, b2 −0.1…0.1; cf1, cf2 −0.2…0.2 | successes / 210 |
//! | velocity noise | σ 0…0.5 rad/s, 10 repetitions | levels with > 50 % successes / 21 |
//! | torque noise | σ 0…1.1 N·m, 10 repetitions | same |
//! | torque response | k 0.1…2.0 | successes / 21 |
//! | delay | 0…0.04 s on positions and velocities | successes / 21 |
//! | perturbations | 50 profiles of 3 Gaussian pulses per joint (σ 0.05–0.1 s, \|A\| 0.5–5 N·m) | successes / 50 |
//!
//! Overall = mean of the six. On a plant given by θ only, m1r1, I1 and m2 cannot be separated
//! from l1: the five mass rows become θ1…θ5 × 0.75…1.25.
//!
//! Feeds: `measured` — the benchmark's own: the controller gets measured positions and
//! velocities (`plant.sensing.measured_velocity`, a pass-through observer; velocity noise is on
//! the measured velocities); `observer` — our stack as it runs on encoders: the plant file's
//! observer from the angles only (velocity noise on its velocity estimate).

use anyhow::{anyhow, Context, Result};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use pendubot_core::config::{Initial, ModelSpec, Scenario};
use pendubot_core::design::Design;
use pendubot_core::plant::RandomPulses;
use pendubot_core::sim::{run as run_sim, StopRule};
use pendubot_core::supervisor::{Mode, Path as SupPath};
use pendubot_nodes::files::{load_plant_file, obtain_design, resolve};
use rayon::prelude::*;
use serde::Serialize;
use std::f64::consts::{PI, TAU};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

pub const DEFAULT_PLANT: &str = "launch-configs/plants/realaigym-pendubot.yaml";
/// Success box around the upright: |φ1|, |φ2| [rad], |φ̇1|, |φ̇2| [rad/s].
pub const EPSILON: [f64; 4] = [0.35, 0.35, 1.0, 1.0];
pub const DURATION_S: f64 = 10.0;

/// The six criteria.
pub const CRITERIA: [&str; 6] = [
    "model",
    "velocity_noise",
    "torque_noise",
    "torque_response",
    "delay",
    "perturbation",
];

/// How the controller is fed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Feed {
    /// Measured positions and velocities (pass-through), like the benchmark.
    Measured,
    /// The plant file's observer from the angles only.
    Observer,
}

impl Feed {
    pub fn parse(s: &str) -> Result<Self> {
        match s {
            "measured" => Ok(Self::Measured),
            "observer" => Ok(Self::Observer),
            _ => Err(anyhow!("--feeds: {s}: expected measured or observer")),
        }
    }
    fn label(self) -> &'static str {
        match self {
            Self::Measured => "measured velocity",
            Self::Observer => "observer (angles only)",
        }
    }
}

/// Protocol size: the full one, or a reduced one for the default test run.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Protocol {
    pub levels: usize,
    pub repetitions: usize,
    pub perturbation_profiles: usize,
}

impl Protocol {
    pub const FULL: Self = Self {
        levels: 21,
        repetitions: 10,
        perturbation_profiles: 50,
    };
    pub const QUICK: Self = Self {
        levels: 5,
        repetitions: 3,
        perturbation_profiles: 6,
    };
}

fn linspace(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    if n <= 1 {
        return vec![lo];
    }
    (0..n)
        .map(|i| lo + (hi - lo) * i as f64 / (n - 1) as f64)
        .collect()
}

/// One plant change of a criterion.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Change {
    /// Criterion (one of [`CRITERIA`]).
    pub criterion: &'static str,
    /// Parameter within the criterion (the model's ten; else the criterion).
    pub parameter: &'static str,
    pub level: f64,
}

/// The changes of a criterion for a plant (θ plant or not), in level order per parameter.
pub fn changes(criterion: &'static str, theta_plant: bool, p: &Protocol) -> Vec<Change> {
    let n = p.levels;
    let ch = |parameter, level| Change {
        criterion,
        parameter,
        level,
    };
    match criterion {
        "model" => {
            let mass: [&'static str; 5] = if theta_plant {
                ["theta1", "theta2", "theta3", "theta4", "theta5"]
            } else {
                ["m1r1", "I1", "m2r2", "m2", "I2"]
            };
            let mut out = Vec::new();
            out.extend(linspace(0.0, 1e-4, n).into_iter().map(|l| ch("Ir", l)));
            for (i, name) in mass.iter().enumerate() {
                out.extend(linspace(0.75, 1.25, n).into_iter().map(|l| ch(name, l)));
                // Keep the benchmark's order: Ir, m1r1, I1, b1, cf1, m2r2, m2, I2, b2, cf2.
                if i == 1 {
                    out.extend(linspace(-0.1, 0.1, n).into_iter().map(|l| ch("b1", l)));
                    out.extend(linspace(-0.2, 0.2, n).into_iter().map(|l| ch("cf1", l)));
                }
            }
            out.extend(linspace(-0.1, 0.1, n).into_iter().map(|l| ch("b2", l)));
            out.extend(linspace(-0.2, 0.2, n).into_iter().map(|l| ch("cf2", l)));
            out
        }
        "velocity_noise" => linspace(0.0, 0.5, n)
            .into_iter()
            .map(|l| ch("velocity_noise", l))
            .collect(),
        "torque_noise" => linspace(0.0, 1.1, n)
            .into_iter()
            .map(|l| ch("torque_noise", l))
            .collect(),
        "torque_response" => linspace(0.1, 2.0, n)
            .into_iter()
            .map(|l| ch("torque_response", l))
            .collect(),
        "delay" => linspace(0.0, 0.04, n)
            .into_iter()
            .map(|l| ch("delay", l))
            .collect(),
        "perturbation" => (0..p.perturbation_profiles)
            .map(|i| ch("perturbation", i as f64))
            .collect(),
        _ => Vec::new(),
    }
}

/// Repetitions of each change (noise criteria repeat with other seeds).
fn repetitions(criterion: &str, p: &Protocol) -> usize {
    match criterion {
        "velocity_noise" | "torque_noise" => p.repetitions,
        _ => 1,
    }
}

/// The seed of one run (reproducible from the campaign seed).
fn run_seed(seed: u64, criterion: usize, index: usize, rep: usize) -> u64 {
    let mut z = seed
        ^ (criterion as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (index as u64).wrapping_mul(0xBF58_476D_1CE4_E5B9)
        ^ (rep as u64).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    z
}

/// The scenario of one run: the base (swing-up from rest, nominal plant) with `change` applied.
pub fn scenario_for(base: &Scenario, feed: Feed, change: &Change, seed: u64) -> Scenario {
    let mut s = base.clone();
    s.seed = seed;
    s.plant.sensing.measured_velocity = feed == Feed::Measured;
    let m = &mut s.plant.mismatch;
    let l = change.level;
    match change.parameter {
        "Ir" => m.motor_inertia = l,
        "m1r1" => m.m1r1 = l,
        "I1" => m.i1 = l,
        "m2r2" => m.m2r2 = l,
        "m2" => m.m2 = l,
        "I2" => m.i2 = l,
        "theta1" => m.theta_scale[0] = l,
        "theta2" => m.theta_scale[1] = l,
        "theta3" => m.theta_scale[2] = l,
        "theta4" => m.theta_scale[3] = l,
        "theta5" => m.theta_scale[4] = l,
        "b1" => m.viscous[0] = l,
        "b2" => m.viscous[1] = l,
        "cf1" => m.coulomb[0] = l,
        "cf2" => m.coulomb[1] = l,
        "velocity_noise" => s.plant.sensing.velocity_noise_std = l,
        "torque_noise" => s.plant.actuator.torque_noise_std = l,
        "torque_response" => s.plant.actuator.response = l,
        "delay" => s.plant.sensing.delay = l,
        "perturbation" => s.random_pulses = Some(RandomPulses::default()),
        _ => {}
    }
    s
}

fn wrap(a: f64) -> f64 {
    let w = (a + PI).rem_euclid(TAU) - PI;
    if w <= -PI {
        w + TAU
    } else {
        w
    }
}

/// The benchmark's success: the final state within [`EPSILON`] of the upright.
pub fn success(x: &[f64; 4]) -> bool {
    wrap(x[0]).abs() < EPSILON[0]
        && wrap(x[2]).abs() < EPSILON[1]
        && x[1].abs() < EPSILON[2]
        && x[3].abs() < EPSILON[3]
}

/// Result of one run.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct RunResult {
    pub feed: Feed,
    pub change: Change,
    pub rep: usize,
    pub seed: u64,
    pub success: bool,
    pub final_state: [f64; 4],
}

/// One run of the protocol.
pub fn run_one(
    base: &Scenario,
    design: &Design,
    feed: Feed,
    change: &Change,
    seed: u64,
    rep: usize,
) -> Result<RunResult> {
    let s = scenario_for(base, feed, change, seed);
    s.validate()
        .map_err(|e| anyhow!("{} {}: {e}", change.parameter, change.level))?;
    let summary = run_sim(&s, design.assemble(&s)?, StopRule::FullDuration, |_| {});
    Ok(RunResult {
        feed,
        change: *change,
        rep,
        seed,
        success: success(&summary.final_state),
        final_state: summary.final_state,
    })
}

/// Success fraction per level of one parameter.
#[derive(Debug, Clone, Serialize)]
pub struct LevelRow {
    pub parameter: &'static str,
    pub levels: Vec<f64>,
    pub success_rate: Vec<f64>,
}

/// Score of one criterion for one feed.
#[derive(Debug, Clone, Serialize)]
pub struct CriterionScore {
    pub criterion: &'static str,
    pub score: f64,
    pub runs: usize,
    pub rows: Vec<LevelRow>,
}

/// The score of a criterion from its runs (benchmark_scores.py).
pub fn score(criterion: &'static str, runs: &[&RunResult]) -> CriterionScore {
    let mut rows: Vec<LevelRow> = Vec::new();
    let mut keyed: Vec<(&'static str, f64, usize, usize)> = Vec::new();
    for r in runs {
        let c = &r.change;
        match keyed
            .iter_mut()
            .find(|k| k.0 == c.parameter && k.1 == c.level)
        {
            Some(k) => {
                k.2 += 1;
                k.3 += r.success as usize;
            }
            None => keyed.push((c.parameter, c.level, 1, r.success as usize)),
        }
    }
    for (p, l, n, ok) in &keyed {
        let rate = *ok as f64 / *n as f64;
        match rows.iter_mut().find(|r| r.parameter == *p) {
            Some(row) => {
                row.levels.push(*l);
                row.success_rate.push(rate);
            }
            None => rows.push(LevelRow {
                parameter: p,
                levels: vec![*l],
                success_rate: vec![rate],
            }),
        }
    }
    let score = match criterion {
        // A level passes when more than half of its repetitions succeed.
        "velocity_noise" | "torque_noise" => {
            let levels: Vec<bool> = keyed.iter().map(|k| k.3 * 2 > k.2).collect();
            levels.iter().filter(|p| **p).count() as f64 / levels.len().max(1) as f64
        }
        _ => runs.iter().filter(|r| r.success).count() as f64 / runs.len().max(1) as f64,
    };
    CriterionScore {
        criterion,
        score,
        runs: runs.len(),
        rows,
    }
}

/// Scores of one feed.
#[derive(Debug, Clone, Serialize)]
pub struct FeedScores {
    pub feed: Feed,
    pub criteria: Vec<CriterionScore>,
    /// Mean of the criteria's scores (all six in the full protocol).
    pub overall: f64,
}

/// Everything the bench reports.
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    pub plant: String,
    pub ts: f64,
    pub duration_s: f64,
    pub seed: u64,
    pub protocol: Protocol,
    pub epsilon: [f64; 4],
    pub observer: String,
    pub feeds: Vec<FeedScores>,
    pub runs: usize,
    pub wall_time_s: f64,
    /// Runs that failed (for replay: feed, criterion, parameter, level, seed).
    pub failures: Vec<RunResult>,
}

/// What to run.
pub struct Options {
    pub plant: PathBuf,
    pub ts: Option<f64>,
    pub seed: u64,
    pub protocol: Protocol,
    pub criteria: Vec<&'static str>,
    pub feeds: Vec<Feed>,
    pub progress: bool,
}

/// The base scenario (swing-up from rest) and the design of a plant file at `ts`.
pub fn base_and_design(plant: &Path, ts: Option<f64>) -> Result<(Scenario, Design, String)> {
    let pf = load_plant_file(plant)?;
    let ts = ts.unwrap_or(pf.ts);
    pendubot_core::config::check_ts(ts).map_err(|e| anyhow!("--ts: {e}"))?;
    let named = pf.controller.design.as_ref().map(|d| resolve(plant, d));
    // A design made for another Ts does not fit: design for this one on the spot.
    let named = named.filter(|p| {
        pendubot_nodes::files::load_design(p)
            .map(|d| d.fits(&pf.plant, &pf.controller, ts).is_ok())
            .unwrap_or(false)
    });
    let design = obtain_design(None, named, &pf.plant, &pf.controller, ts, true)
        .with_context(|| format!("design for {} at Ts = {ts} s", plant.display()))?;
    let base = Scenario {
        name: format!("{}-robustness", pf.name),
        description: String::new(),
        duration: DURATION_S,
        ts,
        seed: 0,
        initial: Initial {
            state: [PI, 0.0, 0.0, 0.0],
            q: Mode::Recovery,
            p: SupPath::FromUprightRest,
        },
        plant: pf.plant,
        controller: pf.controller.clone(),
        disturbances: vec![],
        setpoints: vec![],
        random_pulses: None,
    };
    base.validate().map_err(|e| anyhow!("{}: {e}", plant.display()))?;
    Ok((base, design, pf.name))
}

/// Runs the protocol.
pub fn run_protocol(o: &Options) -> Result<Report> {
    let t0 = std::time::Instant::now();
    let (base, design, name) = base_and_design(&o.plant, o.ts)?;
    let theta_plant = !matches!(base.plant.model, ModelSpec::Physical { .. });
    let mut jobs: Vec<(Feed, Change, usize, u64)> = Vec::new();
    for &feed in &o.feeds {
        for (ci, c) in CRITERIA.iter().enumerate() {
            if !o.criteria.contains(c) {
                continue;
            }
            for (k, ch) in changes(c, theta_plant, &o.protocol).into_iter().enumerate() {
                for rep in 0..repetitions(c, &o.protocol) {
                    // The same plant draw for both feeds (seed independent of the feed).
                    jobs.push((feed, ch, rep, run_seed(o.seed, ci, k, rep)));
                }
            }
        }
    }
    let bar = ProgressBar::new(jobs.len() as u64);
    if !o.progress {
        bar.set_draw_target(ProgressDrawTarget::hidden());
    } else {
        bar.set_draw_target(ProgressDrawTarget::stderr());
    }
    bar.set_style(
        ProgressStyle::with_template(
            "{spinner} [{elapsed_precise}] {bar:40} {pos}/{len} runs ({per_sec}, eta {eta})",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let results: Vec<RunResult> = jobs
        .par_iter()
        .map(|(feed, ch, rep, seed)| {
            let r = run_one(&base, &design, *feed, ch, *seed, *rep);
            bar.inc(1);
            r
        })
        .collect::<Result<_>>()?;
    bar.finish_and_clear();
    let mut feeds = Vec::new();
    for &feed in &o.feeds {
        let mut criteria = Vec::new();
        for c in CRITERIA.iter().filter(|c| o.criteria.contains(c)) {
            let runs: Vec<&RunResult> = results
                .iter()
                .filter(|r| r.feed == feed && r.change.criterion == *c)
                .collect();
            criteria.push(score(c, &runs));
        }
        let overall =
            criteria.iter().map(|c| c.score).sum::<f64>() / criteria.len().max(1) as f64;
        feeds.push(FeedScores {
            feed,
            criteria,
            overall,
        });
    }
    let failures = results.iter().filter(|r| !r.success).copied().collect();
    Ok(Report {
        plant: name,
        ts: base.ts,
        duration_s: DURATION_S,
        seed: o.seed,
        protocol: o.protocol,
        epsilon: EPSILON,
        observer: base.controller.observer.describe(),
        feeds,
        runs: results.len(),
        wall_time_s: t0.elapsed().as_secs_f64(),
        failures,
    })
}

/// The terminal table.
pub fn table(r: &Report) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "robustness (RealAIGym pendubot protocol v2) of {} at Ts = {} s ({:.0} Hz), {} s from rest, seed {}; {} runs in {:.1} s",
        r.plant,
        r.ts,
        1.0 / r.ts,
        r.duration_s,
        r.seed,
        r.runs,
        r.wall_time_s
    );
    let _ = writeln!(
        s,
        "levels {} per criterion, {} repetitions per noise level, {} perturbation profiles; observer row: {}",
        r.protocol.levels, r.protocol.repetitions, r.protocol.perturbation_profiles, r.observer
    );
    let names: Vec<&str> = r
        .feeds
        .first()
        .map(|f| f.criteria.iter().map(|c| c.criterion).collect())
        .unwrap_or_default();
    let _ = write!(s, "{:<24}", "feed");
    for n in &names {
        let _ = write!(s, " {:>15}", n);
    }
    let _ = writeln!(s, " {:>8}", "overall");
    for f in &r.feeds {
        let _ = write!(s, "{:<24}", f.feed.label());
        for c in &f.criteria {
            let _ = write!(s, " {:>14.1}%", 100.0 * c.score);
        }
        let _ = writeln!(s, " {:>8.3}", f.overall);
    }
    s
}

/// Per feed, criterion and parameter: one character per level, `#` where the level passes
/// (noise levels: more than half of the repetitions succeed; else the run succeeded), `.` where
/// it fails, then the count passing and the level range.
pub fn level_table(r: &Report) -> String {
    let mut s = String::new();
    for f in &r.feeds {
        let _ = writeln!(s, "levels passing, {}:", f.feed.label());
        for c in &f.criteria {
            for row in &c.rows {
                let marks: String = row
                    .success_rate
                    .iter()
                    .map(|&v| if v > 0.5 { '#' } else { '.' })
                    .collect();
                let passing = row.success_rate.iter().filter(|&&v| v > 0.5).count();
                let (lo, hi) = (
                    row.levels.first().copied().unwrap_or(0.0),
                    row.levels.last().copied().unwrap_or(0.0),
                );
                let _ = writeln!(
                    s,
                    "  {:<16} {:<16} {} {:>3}/{:<3} levels {lo} … {hi}",
                    c.criterion,
                    row.parameter,
                    marks,
                    passing,
                    row.success_rate.len()
                );
            }
        }
    }
    s
}

/// Success rate against level, one panel per criterion (rows: feeds; the model's parameters
/// on a normalized level axis), as SVG.
pub fn plot(r: &Report) -> String {
    const W: f64 = 330.0;
    const H: f64 = 190.0;
    let colors = [
        "#1f5fbf", "#c0392b", "#2a9d3a", "#8e44ad", "#e67e22", "#16a085", "#7f8c8d", "#d35400",
        "#2c3e50", "#f1c40f",
    ];
    let names: Vec<&str> = r
        .feeds
        .first()
        .map(|f| f.criteria.iter().map(|c| c.criterion).collect())
        .unwrap_or_default();
    let cols = 3usize;
    let panels = names.len() * r.feeds.len();
    let rows = panels.div_ceil(cols).max(1);
    let (tw, th) = (cols as f64 * W, rows as f64 * H + 30.0);
    let mut s = String::new();
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{tw}" height="{th}" font-family="sans-serif" font-size="10"><rect width="100%" height="100%" fill="white"/>"#
    );
    let _ = writeln!(
        s,
        r#"<text x="10" y="18" font-size="13">{} at {:.0} Hz: success rate against level (RealAIGym pendubot robustness v2)</text>"#,
        r.plant,
        1.0 / r.ts
    );
    let mut idx = 0;
    for f in &r.feeds {
        for c in &f.criteria {
            let (ox, oy) = (
                (idx % cols) as f64 * W + 40.0,
                (idx / cols) as f64 * H + 45.0,
            );
            let (pw, ph) = (W - 60.0, H - 60.0);
            let _ = writeln!(
                s,
                r##"<rect x="{ox}" y="{oy}" width="{pw}" height="{ph}" fill="none" stroke="#999"/><text x="{ox}" y="{}">{} — {} ({:.1} %)</text><text x="{}" y="{}" text-anchor="end">1</text><text x="{}" y="{}" text-anchor="end">0</text>"##,
                oy - 4.0,
                f.feed.label(),
                c.criterion,
                100.0 * c.score,
                ox - 3.0,
                oy + 8.0,
                ox - 3.0,
                oy + ph
            );
            for (k, row) in c.rows.iter().enumerate() {
                let (lo, hi) = row
                    .levels
                    .iter()
                    .fold((f64::MAX, f64::MIN), |(a, b), v| (a.min(*v), b.max(*v)));
                let span = if hi > lo { hi - lo } else { 1.0 };
                let pts: Vec<String> = row
                    .levels
                    .iter()
                    .zip(&row.success_rate)
                    .map(|(l, v)| {
                        // Rows of the model criterion are offset a little so they stay apart.
                        let y = oy + ph - v * ph + k as f64 * 1.5;
                        format!("{:.1},{:.1}", ox + (l - lo) / span * pw, y)
                    })
                    .collect();
                let color = colors[k % colors.len()];
                let _ = writeln!(
                    s,
                    r#"<polyline fill="none" stroke="{color}" stroke-width="1.3" points="{}"/>"#,
                    pts.join(" ")
                );
                if c.rows.len() > 1 {
                    let _ = writeln!(
                        s,
                        r#"<text x="{}" y="{}" fill="{color}">{}</text>"#,
                        ox + 4.0 + (k % 5) as f64 * 52.0,
                        oy + ph + 12.0 + (k / 5) as f64 * 10.0,
                        row.parameter
                    );
                } else {
                    let _ = writeln!(
                        s,
                        r#"<text x="{ox}" y="{}">{} … {}</text>"#,
                        oy + ph + 12.0,
                        lo,
                        hi
                    );
                }
            }
            idx += 1;
        }
    }
    s.push_str("</svg>\n");
    s
}

/// `pendubot bench robustness`.
#[allow(clippy::too_many_arguments)]
pub fn run(
    plant: Option<PathBuf>,
    ts: Option<f64>,
    quick: bool,
    criteria: Vec<String>,
    feeds: Vec<String>,
    seed: u64,
    plot_path: Option<PathBuf>,
    levels: bool,
    json: bool,
) -> Result<bool> {
    let mut cs: Vec<&'static str> = Vec::new();
    for c in &criteria {
        match CRITERIA.iter().find(|k| **k == c.as_str()) {
            Some(k) => cs.push(k),
            None => {
                return Err(anyhow!(
                    "--criteria: {c}: expected one of {}",
                    CRITERIA.join(", ")
                ))
            }
        }
    }
    if cs.is_empty() {
        cs = CRITERIA.to_vec();
    }
    let feeds = feeds
        .iter()
        .map(|f| Feed::parse(f))
        .collect::<Result<Vec<_>>>()?;
    let o = Options {
        plant: plant.unwrap_or_else(|| PathBuf::from(DEFAULT_PLANT)),
        ts,
        seed,
        protocol: if quick {
            Protocol::QUICK
        } else {
            Protocol::FULL
        },
        criteria: cs,
        feeds,
        progress: true,
    };
    let report = run_protocol(&o)?;
    if let Some(p) = &plot_path {
        std::fs::write(p, plot(&report)).with_context(|| format!("cannot write {}", p.display()))?;
    }
    if json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print!("{}", table(&report));
        if levels {
            print!("{}", level_table(&report));
        }
        if let Some(p) = &plot_path {
            println!("plot: {}", p.display());
        }
    }
    Ok(true)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_protocol_has_the_benchmark_levels() {
        let p = Protocol::FULL;
        let model = changes("model", false, &p);
        assert_eq!(model.len(), 210);
        let names: Vec<&str> = model.iter().step_by(21).map(|c| c.parameter).collect();
        assert_eq!(
            names,
            ["Ir", "m1r1", "I1", "b1", "cf1", "m2r2", "m2", "I2", "b2", "cf2"]
        );
        assert_eq!(model[20].level, 1e-4);
        assert_eq!(model[21].level, 0.75);
        assert_eq!(model[31].level, 1.0);
        let theta: Vec<&str> = changes("model", true, &p)
            .iter()
            .step_by(21)
            .map(|c| c.parameter)
            .collect();
        assert_eq!(
            theta,
            ["Ir", "theta1", "theta2", "b1", "cf1", "theta3", "theta4", "theta5", "b2", "cf2"]
        );
        let last = |c: &'static str| changes(c, false, &p).last().map(|c| c.level);
        assert_eq!(last("velocity_noise"), Some(0.5));
        assert_eq!(last("torque_noise"), Some(1.1));
        assert_eq!(last("torque_response"), Some(2.0));
        assert_eq!(last("delay"), Some(0.04));
        assert_eq!(changes("perturbation", false, &p).len(), 50);
        assert_eq!(repetitions("velocity_noise", &p), 10);
        assert_eq!(repetitions("delay", &p), 1);
    }

    fn result(parameter: &'static str, level: f64, success: bool) -> RunResult {
        RunResult {
            feed: Feed::Measured,
            change: Change {
                criterion: "torque_noise",
                parameter,
                level,
            },
            rep: 0,
            seed: 0,
            success,
            final_state: [0.0; 4],
        }
    }

    #[test]
    fn noise_levels_pass_above_half_and_others_count_runs() {
        // Level 0: 3/3, level 1: 2/4 (not > 50 %), level 2: 3/4.
        let runs: Vec<RunResult> = [
            (0.0, [true, true, true].as_slice()),
            (1.0, [true, false, true, false].as_slice()),
            (2.0, [true, true, false, true].as_slice()),
        ]
        .iter()
        .flat_map(|(l, s)| s.iter().map(move |ok| result("torque_noise", *l, *ok)))
        .collect();
        let refs: Vec<&RunResult> = runs.iter().collect();
        let s = score("torque_noise", &refs);
        assert_eq!(s.score, 2.0 / 3.0);
        assert_eq!(s.rows[0].success_rate, vec![1.0, 0.5, 0.75]);
        // The same runs as single-run levels: 8 of 11 succeed.
        let d = score("delay", &refs);
        assert_eq!(d.score, 8.0 / 11.0);
    }

    #[test]
    fn success_is_the_benchmark_box_around_the_upright() {
        assert!(success(&[0.3, 0.9, TAU - 0.3, -0.9]));
        assert!(success(&[TAU + 0.1, 0.0, -TAU, 0.0]));
        assert!(!success(&[0.36, 0.0, 0.0, 0.0]));
        assert!(!success(&[0.0, 0.0, 0.0, 1.01]));
        assert!(!success(&[PI, 0.0, 0.0, 0.0]));
    }
}
