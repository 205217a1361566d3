//! `pendubot inject`: disturbances on a running graph, acknowledged by the plant.

use anyhow::{anyhow, Result};
use clap::{Args, Subcommand};
use pendubot_core::plant::{Disturbance, Joint};
use pendubot_nodes::config::LoadedLaunch;
use pendubot_nodes::dds::Network;
use pendubot_nodes::inject::{request, send, Answer};
use std::path::PathBuf;
use std::time::Duration;

#[derive(Args)]
pub struct InjectArgs {
    #[command(subcommand)]
    pub what: What,
    /// Launch config of the running graph (namespace, domain, localhost-only).
    #[arg(long, global = true, default_value = "launch-configs/default.yaml")]
    pub config: PathBuf,
    /// Simulation time to apply it [s] (default: as soon as possible).
    #[arg(long, global = true)]
    pub at: Option<f64>,
    /// How long to wait for the plant's acknowledgement [s].
    #[arg(long, global = true, default_value_t = 5.0)]
    pub timeout: f64,
    /// DDS Security enclave to join with (secured graphs; default: <namespace>/operator, see
    /// docs/security.md).
    #[arg(long, global = true)]
    pub enclave: Option<String>,
}

#[derive(Subcommand)]
pub enum What {
    /// External torque pulse on a joint.
    Torque {
        /// 1 = shoulder, 2 = elbow.
        #[arg(long)]
        joint: u8,
        /// Torque [N·m], |torque| <= 100.
        #[arg(long, allow_hyphen_values = true)]
        torque: f64,
        /// Duration [s], 0 < duration <= 10.
        #[arg(long, default_value_t = 0.05)]
        duration: f64,
    },
    /// Instantaneous velocity change of a joint (simulated plant).
    Kick {
        #[arg(long)]
        joint: u8,
        /// Velocity change [rad/s], |delta| <= 50.
        #[arg(long, allow_hyphen_values = true)]
        delta: f64,
    },
    /// Encoder miscount: the reading jumps by COUNTS and stays wrong until a calibration.
    Encoder {
        #[arg(long)]
        joint: u8,
        #[arg(long, allow_hyphen_values = true)]
        counts: i64,
    },
    /// Sensor noise level (0 turns it off).
    Noise {
        /// Standard deviation of the angle noise [rad], 0..=0.5.
        #[arg(long)]
        std: f64,
    },
}

fn joint(j: u8) -> Result<Joint> {
    Joint::try_from(j).map_err(|e| anyhow!("--joint: {e}"))
}

pub fn run(a: InjectArgs) -> Result<bool> {
    let at = a.at.unwrap_or(0.0);
    let d = match a.what {
        What::Torque {
            joint: j,
            torque,
            duration,
        } => Disturbance::TorquePulse {
            at,
            joint: joint(j)?,
            torque,
            duration,
        },
        What::Kick { joint: j, delta } => Disturbance::VelocityKick {
            at,
            joint: joint(j)?,
            delta,
        },
        What::Encoder { joint: j, counts } => Disturbance::EncoderOffset {
            at,
            joint: joint(j)?,
            counts,
        },
        What::Noise { std } => Disturbance::SensorNoise { at, std },
    };
    d.check()
        .map_err(|e| anyhow!("--{}: {}", e.path, e.message))?;
    if !(a.timeout.is_finite() && a.timeout > 0.0) {
        return Err(anyhow!("--timeout: {}: expected > 0 s", a.timeout));
    }
    let launch = LoadedLaunch::load(&a.config)?;
    let c = &launch.config;
    let mut net = Network::resolve(c.domain_id, c.localhost_only)?;
    net.security =
        pendubot_nodes::security::for_tool(Some(&launch), a.enclave.as_deref(), "operator")?;
    let id = (std::process::id()
        ^ (std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.subsec_nanos())))
        & 0x7fff_ffff;
    let req = request(id, &d, a.at.is_none());
    match send(&net, &c.namespace, req, Duration::from_secs_f64(a.timeout))? {
        Answer::Applied { at } => {
            println!("applied at t = {at:.4} s (request {id})");
            Ok(true)
        }
        Answer::Rejected { reason } => {
            tracing::warn!("rejected by the plant: {reason}");
            Ok(false)
        }
    }
}
