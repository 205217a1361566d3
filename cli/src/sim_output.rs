//! The arguments of `pendubot sim` (a single run and a campaign share them) and what a finished
//! run prints and writes: summary, trajectory.csv, run.json, figures, bag.

use crate::plot;
use anyhow::{Context, Result};
use clap::Args;
use pendubot_core::sim::{RunSummary, Sample};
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
        let bag = dir.join("bag");
        let ts = samples.get(1).map_or(5e-4, |s| s.t);
        write_bag(&bag, summary, samples, ts)?;
        tracing::info!(
            "wrote {}, {} and {}",
            csv.display(),
            bag.display(),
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
        let why = pendubot_core::supervisor::Rule::describe_number(j.rule);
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

/// The run as a rosbag2 MCAP bag with the graph's topic names and types (true state, supervisor
/// status, torque command, jumps), so offline and live runs share `bag info`, `plot`, Foxglove.
fn write_bag(dir: &Path, summary: &RunSummary, samples: &[Sample], ts: f64) -> Result<()> {
    use pendubot_bag::{BagWriter, Qos, WriterOptions};
    use pendubot_msgs::builtin_interfaces::Time;
    use pendubot_msgs::pendubot_msgs::{Jump, SupervisorStatus, TorqueCommand};
    use pendubot_msgs::sensor_msgs::JointState;
    use pendubot_msgs::std_msgs::Header;
    if dir.exists() {
        std::fs::remove_dir_all(dir)
            .with_context(|| format!("cannot replace {}", dir.display()))?;
    }
    let mut w = BagWriter::create(dir, WriterOptions::default())
        .with_context(|| format!("cannot create {}", dir.display()))?;
    let loop_qos = [Qos::keep_last(4).best_effort()];
    let truth = w.add_msg_topic::<JointState>("/pendubot/plant/true_state", &loop_qos)?;
    let status = w.add_msg_topic::<SupervisorStatus>("/pendubot/supervisor/status", &loop_qos)?;
    let cmd = w.add_msg_topic::<TorqueCommand>("/pendubot/torque_command", &loop_qos)?;
    let jumps = w.add_msg_topic::<Jump>(
        "/pendubot/supervisor/jumps",
        &[Qos::keep_last(100).reliable().transient_local()],
    )?;
    let ts_ns = (ts * 1e9).round() as i64;
    let mut last_jump: Option<&pendubot_core::sim::JumpRecord> = None;
    let mut next_jump = 0;
    for (k, s) in samples.iter().enumerate() {
        let t_ns = k as i64 * ts_ns;
        let header = Header {
            stamp: Time::from_nanos(t_ns),
            frame_id: String::new(),
        };
        let log = t_ns as u64;
        let x = s.x;
        let js = JointState {
            header: header.clone(),
            name: vec!["shoulder".into(), "elbow".into()],
            position: vec![x[0], x[2]],
            velocity: vec![x[1], x[3]],
            effort: vec![s.u, 0.0],
        };
        w.write_msg(truth, log, log, &js)?;
        let mut jumped = false;
        while let Some(j) = summary
            .jumps
            .get(next_jump)
            .filter(|j| (j.t - s.t).abs() < 0.25 * ts)
        {
            let jm = Jump {
                header: header.clone(),
                sample: k as u64,
                from_q: j.from,
                to_q: j.to,
                from_p: j.p,
                to_p: j.p,
                rule: j.rule,
                reason: pendubot_core::supervisor::Rule::describe_number(j.rule).into(),
            };
            w.write_msg(jumps, log, log, &jm)?;
            last_jump = Some(j);
            jumped = true;
            next_jump += 1;
        }
        let e = &s.energies;
        let st = SupervisorStatus {
            header: header.clone(),
            sample: k as u64,
            x_hat: s.x_hat,
            q: s.q,
            p: s.p,
            tau: last_jump.map_or(s.t, |j| s.t - j.t),
            steps_in_mode: last_jump.map_or(k as u64, |j| ((s.t - j.t) / ts).round() as u64),
            active_law: s.law.name().into(),
            law_entered: jumped,
            w_u: e.w_u,
            w_r: e.w_r,
            w_ur: e.w_ur,
            w_ru: e.w_ru,
            last_jump_time: last_jump.map_or(0.0, |j| j.t),
            last_jump_from: last_jump.map_or(0, |j| j.from),
            last_jump_to: last_jump.map_or(0, |j| j.to),
            last_jump_rule: last_jump.map_or(0, |j| j.rule),
            jumped,
            angle_offsets: [0.0; 2],
            rezeroed: false,
        };
        w.write_msg(status, log, log, &st)?;
        let c = TorqueCommand {
            header,
            sample: k as u64,
            torque: s.u,
            source: "sim".into(),
            law: s.law.name().into(),
            horizon: Vec::new(),
        };
        w.write_msg(cmd, log, log, &c)?;
    }
    w.finish()?;
    Ok(())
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
