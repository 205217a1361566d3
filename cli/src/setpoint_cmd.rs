//! `pendubot setpoint NAME | --phi1 A --phi2 B`: a new target for the NMPC of a running graph in
//! unified mode (seed 004), published on the `setpoint` topic; the node computing law nmpc
//! takes it at its next sample.

use anyhow::{anyhow, bail, Result};
use clap::Args;
use pendubot_core::mpc::setpoint::NAMED;
use pendubot_core::mpc::SetpointTarget;
use pendubot_msgs::pendubot_msgs::Setpoint;
use pendubot_msgs::std_msgs::Header;
use pendubot_nodes::config::LoadedLaunch;
use pendubot_nodes::dds::{self, topics, Network};
use pendubot_nodes::files::LoadedScenario;
use std::path::PathBuf;
use std::time::{Duration, Instant};

#[derive(Args)]
pub struct SetpointArgs {
    /// Named equilibrium: down_down, down_up, up_up, up_down, forced_up_plus, forced_up_minus,
    /// forced_down_plus, forced_down_minus.
    pub name: Option<String>,
    /// Explicit target: φ1 [rad] from the upward vertical (with --phi2; link 2 vertical).
    #[arg(long, allow_hyphen_values = true)]
    pub phi1: Option<f64>,
    /// Explicit target: φ2 [rad], relative.
    #[arg(long, allow_hyphen_values = true)]
    pub phi2: Option<f64>,
    /// Launch config of the running graph (namespace, domain, localhost-only, plant).
    #[arg(long, default_value = "launch-configs/seed004-unforced.yaml")]
    pub config: PathBuf,
    /// How long to keep publishing (the topic has no acknowledgement) [s].
    #[arg(long, default_value_t = 1.0)]
    pub publish_for: f64,
}

pub fn run(a: SetpointArgs) -> Result<bool> {
    let target = match (&a.name, a.phi1, a.phi2) {
        (Some(n), None, None) => SetpointTarget::Name(n.clone()),
        (None, Some(phi1), Some(phi2)) => SetpointTarget::Angles { phi1, phi2 },
        _ => bail!(
            "give a NAME ({}) or both --phi1 and --phi2",
            NAMED
                .iter()
                .map(|(n, ..)| *n)
                .collect::<Vec<_>>()
                .join(", ")
        ),
    };
    if !(a.publish_for.is_finite() && a.publish_for > 0.0 && a.publish_for <= 60.0) {
        bail!("--publish-for: {}: expected 0 < s <= 60", a.publish_for);
    }
    let launch = LoadedLaunch::load(&a.config)?;
    let scenario = LoadedScenario::load(&launch.scenario_path())?;
    let t = target
        .resolve(&scenario.scenario.plant.params())
        .map_err(|e| anyhow!("setpoint: {e}"))?;
    let c = &launch.config;
    let mut net = Network::resolve(c.domain_id, c.localhost_only)?;
    net.security = pendubot_nodes::security::for_tool(Some(&launch), None, "operator")?;
    let ctx = dds::context(&net)?;
    let ns = c.namespace.clone();
    let mut node = dds::node(&ctx, &ns, &format!("setpoint_{}", std::process::id()))?;
    let publ = dds::publisher::<Setpoint>(&mut node, &ns, topics::SETPOINT)?;
    let (name, phi1, phi2) = match &target {
        SetpointTarget::Name(n) => (n.clone(), t.phi1, t.phi2),
        SetpointTarget::Angles { phi1, phi2 } => (String::new(), *phi1, *phi2),
    };
    let msg = Setpoint {
        header: Header::default(),
        name,
        phi1,
        phi2,
    };
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs_f64(a.publish_for) {
        dds::send(&publ, msg.clone(), "setpoint");
        std::thread::sleep(Duration::from_millis(100));
    }
    println!(
        "setpoint {} (phi1 {:.4} rad, phi2 {:.4} rad, holding torque {:.3} N·m) published on {ns}/setpoint",
        target.label(),
        t.phi1,
        t.phi2,
        t.u_ref
    );
    Ok(true)
}
