//! `pendubot bag record | info | play` (rosbag2 MCAP bags that `ros2 bag`, Foxglove and the
//! Python readers open) and plots of bags.

use crate::plot::{write_figures, Trace};
use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand};
use pendubot_bag::BagReader;
use pendubot_msgs::pendubot_msgs::SupervisorStatus;
use pendubot_msgs::sensor_msgs::JointState;
use pendubot_nodes::config::LoadedLaunch;
use pendubot_nodes::dds::Network;
use std::path::{Path, PathBuf};

#[derive(Args)]
pub struct BagArgs {
    #[command(subcommand)]
    pub what: What,
    /// Launch config whose domain and localhost-only setting to use.
    #[arg(long, global = true, default_value = "launch-configs/default.yaml")]
    pub config: PathBuf,
    /// DDS domain (default: the launch config's, else $ROS_DOMAIN_ID, else 0).
    #[arg(long, global = true)]
    pub domain: Option<u16>,
    /// DDS Security enclave to join with (secured graphs; default: <namespace>/tools, see
    /// docs/security.md).
    #[arg(long, global = true)]
    pub enclave: Option<String>,
}

#[derive(Subcommand)]
pub enum What {
    /// Record topics into a new bag directory until SIGINT/SIGTERM (both finalize the bag).
    Record {
        /// Topics to record (full names); none with --all.
        topics: Vec<String>,
        /// Record every topic with a known type (new ones as they appear).
        #[arg(long)]
        all: bool,
        /// Bag directory to create (must not exist or be empty).
        #[arg(short, long)]
        output: PathBuf,
        /// Stop after this many seconds.
        #[arg(long)]
        duration: Option<f64>,
        /// Create this (empty) file once the required topics are subscribed and matched
        /// (`pendubot launch` passes it so the plant starts at sample 0 only then).
        #[arg(long)]
        ready_file: Option<PathBuf>,
        /// With --ready-file: the topics required before ready (default: the named topics).
        #[arg(long = "wait-for")]
        wait_for: Vec<String>,
    },
    /// Duration, message counts, topics with types and QoS.
    Info { bag: PathBuf },
    /// Re-publish a bag with its original timing.
    Play {
        bag: PathBuf,
        /// Speed factor (2 = twice as fast).
        #[arg(long, default_value_t = 1.0)]
        rate: f64,
        /// Start over at the end.
        #[arg(long = "loop")]
        looping: bool,
    },
}

fn network(a: &BagArgs) -> Result<Network> {
    let launch = match LoadedLaunch::load(&a.config) {
        Ok(l) => Some(l),
        Err(_) if a.config == Path::new("launch-configs/default.yaml") => None,
        Err(e) => return Err(e),
    };
    let (domain, local) = match &launch {
        Some(l) => (a.domain.or(l.config.domain_id), l.config.localhost_only),
        None => (a.domain, None),
    };
    let mut net = Network::resolve(domain, local)?;
    net.security =
        pendubot_nodes::security::for_tool(launch.as_ref(), a.enclave.as_deref(), "tools")?;
    Ok(net)
}

pub fn run(a: BagArgs) -> Result<bool> {
    match &a.what {
        What::Info { bag } => {
            print!(
                "{}",
                pendubot_bag::info(bag)
                    .with_context(|| format!("cannot read the bag {}", bag.display()))?
            );
            Ok(true)
        }
        What::Record {
            topics,
            all,
            output,
            duration,
            ready_file,
            wait_for,
        } => {
            if topics.is_empty() && !all {
                bail!("name the topics to record, or pass --all");
            }
            let net = network(&a)?;
            let stop = pendubot_nodes::stop_flag()?;
            if let Some(d) = *duration {
                let s = stop.clone();
                std::thread::spawn(move || {
                    std::thread::sleep(std::time::Duration::from_secs_f64(d.max(0.0)));
                    s.store(true, std::sync::atomic::Ordering::Relaxed);
                });
            }
            let wanted = if *all { vec![] } else { topics.clone() };
            let ready = ready_file
                .as_ref()
                .map(|f| pendubot_nodes::bagging::Readiness {
                    file: f.clone(),
                    topics: wait_for.clone(),
                });
            let r = pendubot_nodes::bagging::record_ready(
                &net,
                &wanted,
                output,
                ready.as_ref(),
                &stop,
                &mut |l| tracing::info!("{l}"),
            )?;
            println!(
                "bag record: {} messages in {} ({} dropped before recording)",
                r.messages,
                output.display(),
                r.dropped
            );
            if r.read_errors + r.serialize_errors > 0 {
                tracing::warn!(
                    "bag record: {} samples could not be read and {} not re-serialized: not recorded",
                    r.read_errors,
                    r.serialize_errors
                );
            }
            for (name, ty, n, d) in &r.topics {
                println!("  {name:<36} {ty:<38} {n:>8} messages, {d} dropped");
            }
            Ok(true)
        }
        What::Play { bag, rate, looping } => {
            if !(rate.is_finite() && *rate > 0.0) {
                bail!("--rate: {rate}: expected > 0");
            }
            let net = network(&a)?;
            let stop = pendubot_nodes::stop_flag()?;
            let n = pendubot_nodes::bagging::play(&net, bag, *rate, *looping, &stop, &mut |l| {
                tracing::info!("{l}")
            })?;
            println!("bag play: {n} messages published");
            Ok(true)
        }
    }
}

/// The figures of a bag: true angles from `plant/true_state`, mode and energies from
/// `supervisor/status` (the first namespace that has them).
pub fn plot_bag(dir: &Path, out: Option<&Path>) -> Result<bool> {
    let reader =
        BagReader::open(dir).with_context(|| format!("cannot open the bag {}", dir.display()))?;
    let find = |suffix: &str| {
        reader
            .topics()
            .iter()
            .find(|t| t.name.ends_with(suffix))
            .map(|t| t.name.clone())
    };
    let Some(status_topic) = find("/supervisor/status") else {
        bail!("{}: no */supervisor/status topic to plot", dir.display());
    };
    let truth_topic = find("/plant/true_state");
    let mut statuses: Vec<SupervisorStatus> = Vec::new();
    let mut truth: Vec<JointState> = Vec::new();
    for m in reader.messages() {
        let m = m?;
        if *m.topic == *status_topic {
            statuses.push(m.decode()?);
        } else if truth_topic.as_deref() == Some(&*m.topic) {
            truth.push(m.decode()?);
        }
    }
    statuses.sort_by_key(|s| s.sample);
    statuses.dedup_by_key(|s| s.sample);
    // True state by stamp where recorded, else the estimate.
    let by_stamp: std::collections::HashMap<i64, [f64; 4]> = truth
        .iter()
        .filter(|j| j.position.len() >= 2 && j.velocity.len() >= 2)
        .map(|j| {
            (
                j.header.stamp.to_nanos(),
                [j.position[0], j.velocity[0], j.position[1], j.velocity[1]],
            )
        })
        .collect();
    let mut tr = Trace::default();
    for s in &statuses {
        tr.t.push(s.header.stamp.as_secs_f64());
        tr.x.push(
            by_stamp
                .get(&s.header.stamp.to_nanos())
                .copied()
                .unwrap_or(s.x_hat),
        );
        tr.u.push(f64::NAN);
        tr.q.push(s.q);
        tr.w.push([s.w_u, s.w_r, s.w_ur, s.w_ru]);
    }
    let tr = fill_torque(tr, &reader)?;
    let name = dir
        .file_name()
        .map_or("bag".into(), |n| n.to_string_lossy().to_string());
    let out = out
        .map(Path::to_path_buf)
        .unwrap_or_else(|| dir.to_path_buf());
    std::fs::create_dir_all(&out)?;
    for f in write_figures(&out, &name, &tr, None, "")? {
        println!("{}", f.display());
    }
    Ok(true)
}

/// Torque from the recorded commands, matched to the status samples by stamp.
fn fill_torque(mut tr: Trace, reader: &BagReader) -> Result<Trace> {
    use pendubot_msgs::pendubot_msgs::TorqueCommand;
    let Some(topic) = reader
        .topics()
        .iter()
        .find(|t| t.name.ends_with("/torque_command"))
        .map(|t| t.name.clone())
    else {
        tr.u.iter_mut().for_each(|u| *u = 0.0);
        return Ok(tr);
    };
    let mut by_t = std::collections::HashMap::new();
    for m in reader.messages() {
        let m = m?;
        if *m.topic == *topic {
            let c: TorqueCommand = m.decode()?;
            by_t.insert(c.header.stamp.to_nanos(), c.torque);
        }
    }
    for (k, t) in tr.t.iter().enumerate() {
        tr.u[k] = by_t
            .get(&((t * 1e9).round() as i64))
            .copied()
            .unwrap_or(0.0);
    }
    Ok(tr)
}
