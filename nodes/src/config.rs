//! The launch configuration: which nodes run, their parameters, namespace, domain, clock mode,
//! and the scenario (plant, controller, initial state, disturbances) they share.

use crate::files;
use anyhow::{anyhow, bail, Result};
use pendubot_core::config::{check_domain_id, check_duration, check_ts};
use pendubot_core::laws::throw::ThrowKind;
use pendubot_core::laws::Law;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// How time advances.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ClockMode {
    /// The plant advances only when the command for the current sample has arrived:
    /// deterministic, as fast as the loop allows.
    Lockstep,
    /// Wall clock at the configured rate, zero-order hold of the latest command.
    Realtime,
}

/// What a node is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NodeKind {
    Plant,
    Observer,
    Supervisor,
    Controller,
}

/// When the launcher restarts a node that exited.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum RestartPolicy {
    #[default]
    Never,
    OnFailure,
}

/// One node of the graph.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NodeSpec {
    pub kind: NodeKind,
    /// Controller nodes: the laws this node computes.
    #[serde(default)]
    pub laws: Vec<Law>,
    #[serde(default)]
    pub restart: RestartPolicy,
    /// Restarts allowed before the launcher gives up on the node.
    #[serde(default = "default_max_restarts")]
    pub max_restarts: u32,
}

fn default_max_restarts() -> u32 {
    3
}

/// Parameters of the plant/driver node.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlantParams {
    /// Lockstep: how long to wait for the command of a sample before applying the safe torque
    /// (reported, never silent) [s].
    pub command_timeout_s: f64,
    /// Lockstep: re-publish the joint states of a sample if no command came within this [s]
    /// (covers discovery races and lost samples; downstream nodes answer duplicates from cache).
    pub retry_interval_s: f64,
    /// Commands older than this many periods are stale: the driver applies the safe torque.
    pub watchdog_periods: u32,
    /// Torque applied when there is no valid fresh command [N·m].
    pub safe_torque: f64,
    /// Publish the simulated true state on `plant/true_state`.
    pub publish_true_state: bool,
    /// Lockstep: wait this long for the graph to answer the first sample before the run starts
    /// counting timeouts (discovery takes a few hundred ms) [s].
    pub startup_timeout_s: f64,
    /// Write the run's loop statistics as JSON here at exit (relative to the launch file).
    pub report_file: Option<String>,
    /// Wait this long after start-up before the first sample, so that subscribers started
    /// beforehand (a `bag record`) have matched the plant's writers and miss nothing [s].
    pub startup_delay_s: f64,
}

impl Default for PlantParams {
    fn default() -> Self {
        Self {
            command_timeout_s: 1.0,
            retry_interval_s: 0.05,
            watchdog_periods: 2,
            safe_torque: 0.0,
            publish_true_state: true,
            startup_timeout_s: 20.0,
            report_file: None,
            startup_delay_s: 0.0,
        }
    }
}

/// The launch file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LaunchConfig {
    pub name: String,
    #[serde(default)]
    pub description: String,
    /// ROS namespace of every node and topic.
    #[serde(default = "default_namespace")]
    pub namespace: String,
    /// DDS domain; absent: `ROS_DOMAIN_ID`, else 0.
    #[serde(default)]
    pub domain_id: Option<u16>,
    /// Discovery and traffic on 127.0.0.1 only; absent: from `ROS_AUTOMATIC_DISCOVERY_RANGE`
    /// (`LOCALHOST`) or `ROS_LOCALHOST_ONLY=1`, else off.
    #[serde(default)]
    pub localhost_only: Option<bool>,
    pub clock: ClockMode,
    /// Real time: loop rate [Hz]; must equal 1/ts of the scenario (the laws are designed for
    /// that sample time). Absent: 1/ts.
    #[serde(default)]
    pub rate_hz: Option<f64>,
    /// Scenario file (relative to this file): plant, controller, initial state, disturbances.
    pub scenario: String,
    /// Overrides the scenario's duration [s].
    #[serde(default)]
    pub duration: Option<f64>,
    /// Overrides the scenario's sample time [s] (then `design` must be made for it).
    #[serde(default)]
    pub ts: Option<f64>,
    /// Design file (relative to this file) instead of the scenario's `controller.design`.
    #[serde(default)]
    pub design: Option<String>,
    #[serde(default)]
    pub plant: PlantParams,
    /// The graph; absent: plant, observer, supervisor, catch_controller (κ_u, κ_r),
    /// swing_controller (κ_e, α, κ_0).
    #[serde(default = "default_nodes")]
    pub nodes: BTreeMap<String, NodeSpec>,
    /// Run every node with SCHED_FIFO at this priority (1..=99; needs CAP_SYS_NICE, otherwise
    /// a warning and the default scheduler). Set before the DDS participant exists, so its
    /// threads inherit it.
    #[serde(default)]
    pub realtime_priority: Option<u8>,
    /// On shutdown, SIGKILL what has not exited this long after SIGTERM [s].
    #[serde(default = "default_shutdown_timeout")]
    pub shutdown_timeout_s: f64,
    /// Also start the Foxglove WebSocket bridge (`pendubot foxglove`) with these settings.
    #[serde(default)]
    pub foxglove: Option<FoxgloveParams>,
}

/// The Foxglove bridge of a launch (`foxglove:` key; `pendubot foxglove` defaults).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FoxgloveParams {
    /// TCP port of the WebSocket server.
    pub port: u16,
    /// Address to listen on (default loopback only).
    pub address: String,
    /// Per client, best-effort (loop) topics are down-sampled to at most this rate [Hz].
    pub max_rate_hz: f64,
}

impl Default for FoxgloveParams {
    fn default() -> Self {
        Self {
            port: 8765,
            address: "127.0.0.1".into(),
            max_rate_hz: 200.0,
        }
    }
}

impl FoxgloveParams {
    /// Checks the values; messages start with the key path under `prefix`.
    pub fn validate(&self, prefix: &str) -> Result<()> {
        if self.port == 0 {
            bail!("{prefix}.port: 0: expected a TCP port 1..=65535");
        }
        if self.address.parse::<std::net::IpAddr>().is_err() {
            bail!(
                "{prefix}.address: {:?}: expected an IP address, e.g. 127.0.0.1 (loopback only) or 0.0.0.0 (every interface)",
                self.address
            );
        }
        let r = self.max_rate_hz;
        if !(r.is_finite() && (0.1..=20000.0).contains(&r)) {
            bail!("{prefix}.max_rate_hz: {r}: expected 0.1..=20000 Hz");
        }
        Ok(())
    }
}

fn default_namespace() -> String {
    "/pendubot".into()
}
fn default_shutdown_timeout() -> f64 {
    3.0
}

pub const CATCH_LAWS: [Law; 2] = [Law::KappaU, Law::KappaR];
pub const SWING_LAWS: [Law; 5] = [
    Law::KappaE,
    Law::Throw(ThrowKind::DownFromUr),
    Law::Throw(ThrowKind::DownFromRu),
    Law::Throw(ThrowKind::Up),
    Law::Kappa0,
];

pub fn default_nodes() -> BTreeMap<String, NodeSpec> {
    let node = |kind, laws: &[Law]| NodeSpec {
        kind,
        laws: laws.to_vec(),
        restart: RestartPolicy::Never,
        max_restarts: 3,
    };
    BTreeMap::from([
        ("plant".to_string(), node(NodeKind::Plant, &[])),
        ("observer".to_string(), node(NodeKind::Observer, &[])),
        ("supervisor".to_string(), node(NodeKind::Supervisor, &[])),
        (
            "catch_controller".to_string(),
            node(NodeKind::Controller, &CATCH_LAWS),
        ),
        (
            "swing_controller".to_string(),
            node(NodeKind::Controller, &SWING_LAWS),
        ),
    ])
}

/// A launch file with its location (relative paths resolve against it).
#[derive(Debug, Clone)]
pub struct LoadedLaunch {
    pub config: LaunchConfig,
    pub path: PathBuf,
}

impl LoadedLaunch {
    pub fn load(path: &Path) -> Result<Self> {
        let config: LaunchConfig = files::parse_yaml(&files::read(path)?, path)?;
        config.validate().map_err(files::in_file(path))?;
        Ok(Self {
            config,
            path: path.to_path_buf(),
        })
    }

    pub fn scenario_path(&self) -> PathBuf {
        self.resolve(&self.config.scenario)
    }

    pub fn report_path(&self) -> Option<PathBuf> {
        self.config
            .plant
            .report_file
            .as_deref()
            .map(|d| self.resolve(d))
    }

    pub fn design_path(&self) -> Option<PathBuf> {
        self.config.design.as_deref().map(|d| self.resolve(d))
    }

    fn resolve(&self, p: &str) -> PathBuf {
        files::resolve(&self.path, p)
    }
}

impl LaunchConfig {
    /// Checks the graph and the values; messages start with the key path.
    pub fn validate(&self) -> Result<()> {
        let ns = &self.namespace;
        let ok_ns = ns.len() > 1
            && ns.starts_with('/')
            && !ns.ends_with('/')
            && !ns.contains("//")
            && ns
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '/')
            && ns
                .split('/')
                .skip(1)
                .all(|seg| seg.chars().next().is_some_and(|c| !c.is_ascii_digit()));
        if !ok_ns {
            bail!("namespace: {ns:?}: expected an absolute ROS namespace other than \"/\", e.g. /pendubot (letters, digits, _ and /, no segment starting with a digit)");
        }
        if let Some(d) = self.domain_id {
            check_domain_id(d.into())?;
        }
        if let Some(r) = self.rate_hz {
            if !(r.is_finite() && (1.0..=20000.0).contains(&r)) {
                bail!("rate_hz: {r}: expected 1..=20000 Hz");
            }
        }
        // The same bounds as the scenario's; the scenario with the overrides applied is
        // validated again when a launch is set up (`graph::Setup::load`).
        if let Some(ts) = self.ts {
            check_ts(ts)?;
        }
        if let Some(d) = self.duration {
            check_duration(d)?;
        }
        let p = &self.plant;
        for (key, v, lo) in [
            ("plant.command_timeout_s", p.command_timeout_s, 1e-4),
            ("plant.retry_interval_s", p.retry_interval_s, 1e-4),
            ("plant.startup_timeout_s", p.startup_timeout_s, 0.1),
        ] {
            if !(v.is_finite() && v >= lo && v <= 600.0) {
                bail!("{key}: {v}: expected {lo} <= value <= 600 s");
            }
        }
        if !(p.startup_delay_s.is_finite() && (0.0..=60.0).contains(&p.startup_delay_s)) {
            bail!(
                "plant.startup_delay_s: {}: expected 0..=60 s",
                p.startup_delay_s
            );
        }
        if p.watchdog_periods == 0 {
            bail!("plant.watchdog_periods: 0: expected at least 1 period");
        }
        if !p.safe_torque.is_finite() {
            bail!("plant.safe_torque: expected a finite torque");
        }
        if let Some(p) = self.realtime_priority {
            if !(1..=99).contains(&p) {
                bail!("realtime_priority: {p}: expected a SCHED_FIFO priority 1..=99");
            }
        }
        if !(self.shutdown_timeout_s.is_finite() && self.shutdown_timeout_s > 0.0) {
            bail!(
                "shutdown_timeout_s: {}: expected > 0",
                self.shutdown_timeout_s
            );
        }
        if let Some(f) = &self.foxglove {
            f.validate("foxglove")?;
        }
        for (name, spec) in &self.nodes {
            let ok_name = name.chars().next().is_some_and(|c| c.is_ascii_alphabetic())
                && name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_');
            if !ok_name {
                bail!("nodes.{name}: expected a ROS node name (letter first, then letters, digits, _)");
            }
            if spec.kind != NodeKind::Controller && !spec.laws.is_empty() {
                bail!("nodes.{name}.laws: only controller nodes compute laws");
            }
            if spec.kind == NodeKind::Controller && spec.laws.is_empty() {
                bail!("nodes.{name}.laws: a controller must compute at least one law");
            }
        }
        for kind in [NodeKind::Plant, NodeKind::Observer, NodeKind::Supervisor] {
            let n = self.nodes.values().filter(|s| s.kind == kind).count();
            if n != 1 {
                bail!("nodes: expected exactly one {kind:?} node, found {n}");
            }
        }
        let mpc_owners = self
            .nodes
            .values()
            .filter(|s| s.laws.contains(&Law::Mpc))
            .count();
        if mpc_owners > 1 {
            bail!(
                "nodes: law {} must be computed by at most one controller, found {mpc_owners}",
                Law::Mpc.name()
            );
        }
        for law in Law::ALL {
            let owners: Vec<&String> = self
                .nodes
                .iter()
                .filter(|(_, s)| s.laws.contains(&law))
                .map(|(n, _)| n)
                .collect();
            if owners.len() != 1 {
                bail!(
                    "nodes: law {} must be computed by exactly one controller, found {} ({})",
                    law.name(),
                    owners.len(),
                    owners
                        .iter()
                        .map(|s| s.as_str())
                        .collect::<Vec<_>>()
                        .join(", ")
                );
            }
        }
        Ok(())
    }

    /// Name and spec of a node.
    pub fn node(&self, name: &str) -> Result<&NodeSpec> {
        self.nodes.get(name).ok_or_else(|| {
            anyhow!(
                "no node named {name:?} in the launch config (nodes: {})",
                self.nodes.keys().cloned().collect::<Vec<_>>().join(", ")
            )
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<LaunchConfig> {
        let c: LaunchConfig = serde_yaml::from_str(text)?;
        c.validate()?;
        Ok(c)
    }
    const BASE: &str = "name: t\nclock: lockstep\nscenario: s.yaml\n";

    #[test]
    fn defaults_give_the_five_node_graph() {
        let c = parse(BASE).unwrap();
        assert_eq!(c.namespace, "/pendubot");
        assert_eq!(c.nodes.len(), 5);
        assert_eq!(
            c.node("catch_controller").unwrap().laws,
            CATCH_LAWS.to_vec()
        );
        assert!(c.node("nope").unwrap_err().to_string().contains("plant, "));
    }

    #[test]
    fn bad_graphs_and_values_are_explained() {
        let err = |extra: &str| parse(&format!("{BASE}{extra}")).unwrap_err().to_string();
        assert!(err("namespace: /\n").starts_with("namespace:"));
        assert!(err("namespace: pendubot\n").contains("absolute"));
        assert!(err("domain_id: 300\n").contains("0..=232"));
        // The scenario's bounds (core config), for the overrides too.
        assert!(err("ts: 1.0\n").starts_with("ts: 1: expected a sample time in [1e-5, 0.05] s"));
        assert!(err("duration: 0\n").starts_with("duration: 0: expected 0 < duration <= 3600 s"));
        assert!(err("plant: { watchdog_periods: 0 }\n").starts_with("plant.watchdog_periods"));
        assert!(err("realtime_priority: 0\n").starts_with("realtime_priority"));
        assert!(err("foxglove: { port: 0 }\n").starts_with("foxglove.port: 0"));
        assert!(err("foxglove: { address: localhost }\n").starts_with("foxglove.address"));
        assert!(err("foxglove: { max_rate_hz: 0 }\n").starts_with("foxglove.max_rate_hz"));
        assert!(
            serde_yaml::from_str::<LaunchConfig>(&format!("{BASE}foxglove: {{ prot: 1 }}\n"))
                .is_err(),
            "unknown foxglove keys rejected"
        );
        let f = parse(&format!("{BASE}foxglove: {{ port: 9000 }}\n")).unwrap();
        assert_eq!(
            f.foxglove,
            Some(FoxgloveParams {
                port: 9000,
                ..FoxgloveParams::default()
            })
        );
        assert_eq!(parse(BASE).unwrap().foxglove, None);
        let two_owners = "nodes:\n  plant: {kind: plant}\n  observer: {kind: observer}\n  supervisor: {kind: supervisor}\n  a: {kind: controller, laws: [kappa_u, kappa_r, kappa_e, alpha_ur_r, alpha_ru_r, alpha_r_u, kappa_0]}\n  b: {kind: controller, laws: [kappa_u]}\n";
        assert!(err(two_owners)
            .contains("law kappa_u must be computed by exactly one controller, found 2 (a, b)"));
        let unowned = "nodes:\n  plant: {kind: plant}\n  observer: {kind: observer}\n  supervisor: {kind: supervisor}\n  a: {kind: controller, laws: [kappa_u]}\n";
        assert!(err(unowned)
            .contains("law kappa_r must be computed by exactly one controller, found 0"));
        let no_plant = "nodes:\n  observer: {kind: observer}\n  supervisor: {kind: supervisor}\n";
        assert!(err(no_plant).contains("exactly one Plant node"));
        assert!(
            serde_yaml::from_str::<LaunchConfig>(&format!("{BASE}colck: realtime\n")).is_err(),
            "unknown keys rejected"
        );
    }
}
