//! `pendubot inject`: asks the (simulated) plant for a disturbance and waits for its
//! acknowledgement, which says at what simulation time it takes effect.

use crate::dds::{self, topics, Network, Reactor};
use anyhow::{bail, Result};
use pendubot_core::plant::Disturbance;
use pendubot_msgs::pendubot_msgs::{DisturbanceAck, DisturbanceRequest};
use std::time::{Duration, Instant};

/// The plant's answer.
#[derive(Debug, Clone, PartialEq)]
pub enum Answer {
    Applied { at: f64 },
    Rejected { reason: String },
}

/// Converts a validated core disturbance into a request (`at < 0`: as soon as possible).
pub fn request(id: u32, d: &Disturbance, asap: bool) -> DisturbanceRequest {
    let at = if asap { -1.0 } else { d.at() };
    let (kind, joint, value, duration) = match *d {
        Disturbance::TorquePulse {
            joint,
            torque,
            duration,
            ..
        } => (
            DisturbanceRequest::TORQUE_PULSE,
            joint.into(),
            torque,
            duration,
        ),
        Disturbance::VelocityKick { joint, delta, .. } => {
            (DisturbanceRequest::VELOCITY_KICK, joint.into(), delta, 0.0)
        }
        Disturbance::EncoderOffset { joint, counts, .. } => (
            DisturbanceRequest::ENCODER_OFFSET,
            joint.into(),
            counts as f64,
            0.0,
        ),
        Disturbance::SensorNoise { std, .. } => (DisturbanceRequest::SENSOR_NOISE, 0, std, 0.0),
    };
    DisturbanceRequest {
        header: Default::default(),
        id,
        kind,
        joint,
        value,
        duration,
        at,
    }
}

/// Publishes the request (again every 200 ms until the plant has seen it; the plant ignores
/// repeated ids) and waits up to `timeout` for the acknowledgement.
pub fn send(
    net: &Network,
    namespace: &str,
    req: DisturbanceRequest,
    timeout: Duration,
) -> Result<Answer> {
    let ctx = dds::context(net)?;
    let mut node = dds::node(&ctx, namespace, &format!("inject_{}", std::process::id()))?;
    let publ = dds::publisher::<DisturbanceRequest>(&mut node, namespace, topics::DISTURBANCE)?;
    let mut ack =
        dds::subscription::<DisturbanceAck>(&mut node, namespace, topics::DISTURBANCE_ACK)?;
    let mut reactor = Reactor::new()?;
    reactor.register(&mut ack, 0)?;
    let t0 = Instant::now();
    let mut last_send: Option<Instant> = None;
    loop {
        if last_send.is_none_or(|t| t.elapsed() >= Duration::from_millis(200)) {
            dds::send(&publ, req.clone(), "plant/disturbance");
            last_send = Some(Instant::now());
        }
        while let Some(a) = dds::take(&ack, "plant/disturbance_ack") {
            if a.id == req.id {
                return Ok(if a.applied {
                    Answer::Applied { at: a.applied_at }
                } else {
                    Answer::Rejected { reason: a.reason }
                });
            }
        }
        if t0.elapsed() >= timeout {
            bail!(
                "no acknowledgement from a plant on {}/plant/disturbance_ack within {:.1} s (is the graph running in namespace {namespace}, domain {}?)",
                namespace,
                timeout.as_secs_f64(),
                net.domain_id
            );
        }
        reactor.wait(Instant::now() + Duration::from_millis(50));
    }
}
