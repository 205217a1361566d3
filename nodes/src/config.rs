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
    /// Running alone (not in a container): SCHED_FIFO priority of its process (wins over the
    /// top-level `realtime_priority`).
    #[serde(default)]
    pub realtime_priority: Option<u8>,
    /// Running alone: the CPUs its process may run on.
    #[serde(default)]
    pub cpu_affinity: Option<Vec<usize>>,
    /// Running alone: lock its process's memory (mlockall).
    #[serde(default)]
    pub lock_memory: Option<bool>,
    /// Managed nodes (plant, controllers): brought to `active` at start (the launcher's
    /// configure → activate); false: configured and left `inactive` (`pendubot lifecycle set
    /// NODE activate` starts it). Only for the managed kinds.
    #[serde(default = "yes")]
    pub autostart: bool,
}

/// The shipped groupings of a graph's nodes into processes (`layout:`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Layout {
    /// Every node its own process (4 DDS hops a sample).
    Distributed,
    /// The plant/driver alone, every other node in one container `control` (one DDS round trip
    /// a sample).
    Split,
    /// Every node in one container `graph` (no DDS on the loop).
    Single,
}

impl Layout {
    pub const ALL: [Layout; 3] = [Layout::Distributed, Layout::Split, Layout::Single];
    pub fn name(self) -> &'static str {
        match self {
            Self::Distributed => "distributed",
            Self::Split => "split",
            Self::Single => "single",
        }
    }
    pub fn from_name(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|l| l.name() == s)
    }
}

/// Several nodes in one process (as a ROS 2 component container): the nodes keep their names
/// and topics; between them messages pass in-process, and every topic is still published on DDS.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ContainerSpec {
    /// Names of the nodes (keys of `nodes`) this container runs.
    pub nodes: Vec<String>,
    /// Absent: `on_failure` if any of its nodes asks for it.
    #[serde(default)]
    pub restart: Option<RestartPolicy>,
    /// Absent: the smallest `max_restarts` of its nodes.
    #[serde(default)]
    pub max_restarts: Option<u32>,
    /// SCHED_FIFO priority of the process (1..=99; wins over the top-level `realtime_priority`).
    #[serde(default)]
    pub realtime_priority: Option<u8>,
    /// CPUs the process may run on (sched_setaffinity).
    #[serde(default)]
    pub cpu_affinity: Option<Vec<usize>>,
    /// Lock the process's memory (mlockall) so the loop never page-faults.
    #[serde(default)]
    pub lock_memory: Option<bool>,
}

/// One process of a launch: a container, or a node running alone.
#[derive(Debug, Clone, PartialEq)]
pub struct ProcessSpec {
    pub name: String,
    /// Started as `pendubot container NAME` (else `pendubot node NAME`).
    pub container: bool,
    pub nodes: Vec<String>,
    pub restart: RestartPolicy,
    pub max_restarts: u32,
    pub realtime_priority: Option<u8>,
    pub cpu_affinity: Option<Vec<usize>>,
    pub lock_memory: bool,
}

fn default_max_restarts() -> u32 {
    3
}

/// Parameters of the plant/driver node.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlantParams {
    /// Lockstep: give up on the command of a sample after this long and apply the safe torque
    /// (reported, never silent) [s]. Absent (the default): wait as long as it takes — sim time
    /// does not advance while a node is away, the stall is reported every second.
    pub command_timeout_s: Option<f64>,
    /// Lockstep: the longest interval between two re-publications of a sample whose command has
    /// not come (the cap of the adaptive retry interval, and the interval before the loop's
    /// round trip is known) [s]. Downstream nodes answer re-publications from their caches.
    pub retry_interval_s: f64,
    /// Lockstep: the shortest re-publication interval [s]; the interval adapts to the measured
    /// loss-free round trip (smoothed round trip + 4 × its deviation, as TCP's RTO).
    pub retry_min_s: f64,
    /// Lockstep: each loop sample that goes to another process is sent this many times over
    /// DDS (1..=4), so that a random loss rarely costs a re-publication; a copy arriving right
    /// after the first is left unanswered, so nothing is stepped or answered twice.
    pub lockstep_copies: u32,
    /// Commands older than this many periods are stale: the driver applies the safe torque.
    pub watchdog_periods: u32,
    /// Torque applied when there is no valid fresh command [N·m].
    pub safe_torque: f64,
    /// Real time: for a sample whose command is missing or late, the driver applies the newest
    /// command's predicted torque for it (`TorqueCommand.horizon`), up to this many samples
    /// after that command (0..=32; 0: ZOH within `watchdog_periods` only, as before).
    pub horizon_periods: u32,
    /// Publish the simulated true state on `plant/true_state`.
    pub publish_true_state: bool,
    /// Lockstep: wait this long for the graph to answer the first sample before the run starts
    /// counting timeouts (discovery takes a few hundred ms) [s].
    pub startup_timeout_s: f64,
    /// Write the run's loop statistics as JSON here at exit (relative to the launch file).
    pub report_file: Option<String>,
    /// Real time: a command for sample k−1 still counts as on time when it arrives within this
    /// fraction of a period after tick k (the plant waits for it, then integrates); a late
    /// wake-up of the plant is never a missed sample if the command was there by then.
    pub deadline_slack: f64,
    /// Wait this long after start-up before the first sample, so that subscribers started
    /// beforehand (a `bag record`) have matched the plant's writers and miss nothing [s].
    pub startup_delay_s: f64,
    /// The highest value the driver's live parameter `torque_limit` may be raised to at run
    /// time [N·m] (at least the scenario's `plant.hardware.torque_limit`). Absent: lowering
    /// only.
    pub torque_limit_max: Option<f64>,
    /// Fault injection for tests (real time): the plant drops every torque command that
    /// reaches it while its sample time is in `[at_s, at_s + for_s)`, as if only the commands
    /// were lost on the bus (estimates and statuses still flow). Absent: off.
    pub test_drop_commands: Option<DropCommands>,
}

/// `plant.test_drop_commands`: a stretch of sample time in which commands are dropped.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DropCommands {
    /// Sample time the drop starts at [s].
    pub at_s: f64,
    /// How long it lasts [s].
    pub for_s: f64,
}

impl DropCommands {
    /// Whether a command reaching the plant at sample time `t` is dropped.
    pub fn drops(&self, t: f64) -> bool {
        t >= self.at_s && t < self.at_s + self.for_s
    }
}

impl Default for PlantParams {
    fn default() -> Self {
        Self {
            command_timeout_s: None,
            retry_interval_s: 0.05,
            retry_min_s: 0.001,
            lockstep_copies: 2,
            watchdog_periods: 2,
            safe_torque: 0.0,
            horizon_periods: 32,
            publish_true_state: true,
            startup_timeout_s: 20.0,
            report_file: None,
            deadline_slack: 0.25,
            startup_delay_s: 0.0,
            test_drop_commands: None,
            torque_limit_max: None,
        }
    }
}

/// Real time: the thresholds of the loop's fault handling (issue 10; lockstep ignores them).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RealtimeParams {
    /// The supervisor's starved-loop fault (rule 12): this long or longer without a fresh
    /// estimate (lost, late, or stale on arrival) abandons a catch or throw for recovery [s].
    pub starved_s: f64,
    /// The supervisor skips an estimate that arrives at least this old (receive time − the
    /// writer's source timestamp: a backlog read after the node was stopped); skipped estimates
    /// count as missing for `starved_s` [s]. 0: off. Assumes the hosts' clocks agree (one
    /// machine, or synchronised clocks).
    pub stale_s: f64,
    /// The observer predicts through at most this long a stretch of missing measurements with
    /// the model; after a longer one it starts over at the next measurement [s]. 0: never.
    pub predict_max_s: f64,
}

impl Default for RealtimeParams {
    fn default() -> Self {
        Self {
            starved_s: pendubot_core::supervisor::STARVED_S,
            stale_s: 0.05,
            predict_max_s: pendubot_core::stages::PREDICT_MAX_S,
        }
    }
}

impl RealtimeParams {
    /// Bounds of each key (the messages name the key path and the range).
    fn validate(&self) -> Result<()> {
        let keys = [
            ("realtime.starved_s", self.starved_s, 0.001, 10.0),
            ("realtime.stale_s", self.stale_s, 0.0, 10.0),
            ("realtime.predict_max_s", self.predict_max_s, 0.0, 1.0),
        ];
        for (key, v, lo, hi) in keys {
            if !(v.is_finite() && v >= lo && v <= hi) {
                bail!("{key}: {v}: expected {lo} <= value <= {hi} s");
            }
        }
        Ok(())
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
    /// Real time: thresholds of the starved-loop fault, stale estimates and the observer's
    /// prediction through missing measurements.
    #[serde(default)]
    pub realtime: RealtimeParams,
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
    /// Lock the memory of every process (mlockall; a warning where not permitted).
    #[serde(default)]
    pub lock_memory: bool,
    /// One of the shipped groupings of the nodes into processes: `distributed` (default),
    /// `split`, `single`. Exclusive with `containers`.
    #[serde(default)]
    pub layout: Option<Layout>,
    /// Nodes grouped into processes by name; nodes in no container run alone.
    #[serde(default)]
    pub containers: BTreeMap<String, ContainerSpec>,
    /// Also start the Foxglove WebSocket bridge (`pendubot foxglove`) with these settings.
    #[serde(default)]
    pub foxglove: Option<FoxgloveParams>,
    /// Record a bag during the launch (`pendubot bag record` started first, stopped last); the
    /// plant waits for the recorder's subscriptions before sample 0.
    #[serde(default)]
    pub record: Option<RecordParams>,
    /// DDS Security (SROS2 keystore, docs/security.md): every process joins with its own
    /// enclave `<keystore>/enclaves/<namespace>/<process>`. Absent: `ROS_SECURITY_ENABLE`,
    /// `ROS_SECURITY_KEYSTORE`, `ROS_SECURITY_STRATEGY`.
    #[serde(default)]
    pub security: Option<SecurityParams>,
    /// Parameter files (the `pendubot param dump` / `ros2 param dump` YAML, relative to this
    /// file), applied to their nodes before they are configured, in effect from sample 0.
    #[serde(default)]
    pub parameters: Vec<String>,
}

/// The `security:` key of a launch config.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SecurityParams {
    /// Keystore directory (relative to the launch file), as made by `pendubot security
    /// create-keystore` / `generate-artifacts`.
    pub keystore: String,
    /// A node whose enclave is missing or invalid refuses to start (SROS2's `Enforce`);
    /// false: it warns and joins without security (`Permissive`).
    #[serde(default = "yes")]
    pub enforce: bool,
}

fn yes() -> bool {
    true
}

/// The bag of a launch (`record:` key; `pendubot launch --record BAG` sets or overrides `path`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RecordParams {
    /// Bag directory to create (relative to the launch file); must not exist or be empty.
    pub path: String,
    /// Topics to record (full names, e.g. /pendubot/joint_states); empty or absent: all.
    #[serde(default)]
    pub topics: Vec<String>,
}

impl RecordParams {
    /// Checks the values; messages start with the key path under `prefix`.
    pub fn validate(&self, prefix: &str) -> Result<()> {
        if self.path.trim().is_empty() {
            bail!("{prefix}.path: expected a bag directory");
        }
        for (i, t) in self.topics.iter().enumerate() {
            let ok = t.starts_with('/')
                && t.len() > 1
                && !t.ends_with('/')
                && !t.contains("//")
                && t[1..]
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '/');
            if !ok {
                bail!("{prefix}.topics[{i}]: {t:?}: expected a full topic name, e.g. /pendubot/joint_states");
            }
        }
        Ok(())
    }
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
        realtime_priority: None,
        cpu_affinity: None,
        lock_memory: None,
        autostart: true,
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

    /// The bag directory of `record:` (relative to the launch file).
    pub fn record_path(&self) -> Option<PathBuf> {
        self.config.record.as_ref().map(|r| self.resolve(&r.path))
    }

    /// The keystore of `security:` (relative to the launch file).
    pub fn keystore_path(&self) -> Option<PathBuf> {
        self.config.security.as_ref().map(|s| self.resolve(&s.keystore))
    }

    pub fn design_path(&self) -> Option<PathBuf> {
        self.config.design.as_deref().map(|d| self.resolve(d))
    }

    fn resolve(&self, p: &str) -> PathBuf {
        files::resolve(&self.path, p)
    }

    /// A path of the launch config, relative to the launch file.
    pub fn resolve_path(&self, p: &str) -> PathBuf {
        self.resolve(p)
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
            (
                "plant.command_timeout_s",
                p.command_timeout_s.unwrap_or(1.0),
                1e-4,
            ),
            ("plant.retry_interval_s", p.retry_interval_s, 1e-4),
            ("plant.retry_min_s", p.retry_min_s, 1e-5),
            ("plant.startup_timeout_s", p.startup_timeout_s, 0.1),
        ] {
            if !(v.is_finite() && v >= lo && v <= 600.0) {
                bail!("{key}: {v}: expected {lo} <= value <= 600 s");
            }
        }
        if !(1..=4).contains(&p.lockstep_copies) {
            bail!(
                "plant.lockstep_copies: {}: expected 1..=4 copies of each loop sample",
                p.lockstep_copies
            );
        }
        if p.retry_min_s > p.retry_interval_s {
            bail!(
                "plant.retry_min_s: {}: expected at most plant.retry_interval_s ({})",
                p.retry_min_s,
                p.retry_interval_s
            );
        }
        if !(p.startup_delay_s.is_finite() && (0.0..=60.0).contains(&p.startup_delay_s)) {
            bail!(
                "plant.startup_delay_s: {}: expected 0..=60 s",
                p.startup_delay_s
            );
        }
        if !(p.deadline_slack.is_finite() && (0.0..=0.9).contains(&p.deadline_slack)) {
            bail!(
                "plant.deadline_slack: {}: expected a fraction of the period in 0..=0.9",
                p.deadline_slack
            );
        }
        if p.horizon_periods as usize > pendubot_core::stages::HORIZON {
            bail!(
                "plant.horizon_periods: {}: expected 0..={} samples",
                p.horizon_periods,
                pendubot_core::stages::HORIZON
            );
        }
        if p.watchdog_periods == 0 {
            bail!("plant.watchdog_periods: 0: expected at least 1 period");
        }
        self.realtime.validate()?;
        if !p.safe_torque.is_finite() {
            bail!("plant.safe_torque: expected a finite torque");
        }
        if let Some(d) = p.test_drop_commands {
            for (key, v) in [
                ("plant.test_drop_commands.at_s", d.at_s),
                ("plant.test_drop_commands.for_s", d.for_s),
            ] {
                if !(v.is_finite() && (0.0..=86400.0).contains(&v)) {
                    bail!("{key}: {v}: expected 0 <= value <= 86400 s");
                }
            }
        }
        if let Some(m) = p.torque_limit_max {
            if !(m.is_finite() && m > 0.0) {
                bail!("plant.torque_limit_max: {m}: expected a finite limit > 0 N·m (absent: the driver's torque_limit may only be lowered)");
            }
        }
        for (i, f) in self.parameters.iter().enumerate() {
            if f.trim().is_empty() {
                bail!("parameters[{i}]: expected a parameter file (pendubot param dump NODE -o FILE)");
            }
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
        if let Some(r) = &self.record {
            r.validate("record")?;
        }
        if let Some(s) = &self.security {
            if s.keystore.trim().is_empty() {
                bail!("security.keystore: expected a keystore directory (pendubot security create-keystore DIR)");
            }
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
            if !spec.autostart && !matches!(spec.kind, NodeKind::Plant | NodeKind::Controller) {
                bail!("nodes.{name}.autostart: only managed nodes (kind plant or controller) have a lifecycle; a {:?} node always runs", spec.kind);
            }
            check_process_options(
                &format!("nodes.{name}"),
                spec.realtime_priority,
                spec.cpu_affinity.as_deref(),
            )?;
        }
        if self.layout.is_some() && !self.containers.is_empty() {
            bail!("layout: give either `layout` (distributed, split, single) or `containers`, not both");
        }
        let mut owner: BTreeMap<&str, &str> = BTreeMap::new();
        for (cname, c) in &self.containers {
            let ok_name = cname
                .chars()
                .next()
                .is_some_and(|c| c.is_ascii_alphabetic())
                && cname.chars().all(|c| c.is_ascii_alphanumeric() || c == '_');
            if !ok_name {
                bail!(
                    "containers.{cname}: expected a name of letters, digits and _ (letter first)"
                );
            }
            if self.nodes.contains_key(cname) {
                bail!("containers.{cname}: a container cannot have the name of a node");
            }
            if c.nodes.is_empty() {
                bail!("containers.{cname}.nodes: expected at least one node");
            }
            for (i, n) in c.nodes.iter().enumerate() {
                if !self.nodes.contains_key(n) {
                    bail!(
                        "containers.{cname}.nodes[{i}]: {n:?}: no such node (nodes: {})",
                        self.nodes.keys().cloned().collect::<Vec<_>>().join(", ")
                    );
                }
                if let Some(other) = owner.insert(n, cname) {
                    bail!(
                        "containers.{cname}.nodes[{i}]: node {n} is already in container {other}"
                    );
                }
            }
            check_process_options(
                &format!("containers.{cname}"),
                c.realtime_priority,
                c.cpu_affinity.as_deref(),
            )?;
        }
        if let Some(l) = self.layout {
            let name = match l {
                Layout::Distributed => None,
                Layout::Split => Some("control"),
                Layout::Single => Some("graph"),
            };
            if let Some(n) = name.filter(|n| self.nodes.contains_key(*n)) {
                bail!("layout: {}: its container {n} has the name of a node; rename the node or give `containers`", l.name());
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

    /// The processes of the launch: the `layout`'s or the `containers`, nodes in none alone.
    pub fn processes(&self) -> Vec<ProcessSpec> {
        let mut groups: Vec<(String, Option<&ContainerSpec>, Vec<String>)> = Vec::new();
        match self.layout {
            Some(Layout::Split) => {
                let rest: Vec<String> = self
                    .nodes
                    .iter()
                    .filter(|(_, s)| s.kind != NodeKind::Plant)
                    .map(|(n, _)| n.clone())
                    .collect();
                groups.push(("control".into(), None, rest));
            }
            Some(Layout::Single) => {
                groups.push(("graph".into(), None, self.nodes.keys().cloned().collect()));
            }
            Some(Layout::Distributed) | None => {
                for (n, c) in &self.containers {
                    groups.push((n.clone(), Some(c), c.nodes.clone()));
                }
            }
        }
        let mut out = Vec::new();
        for (name, spec) in &self.nodes {
            if groups.iter().any(|(_, _, m)| m.contains(name)) {
                continue;
            }
            out.push(ProcessSpec {
                name: name.clone(),
                container: false,
                nodes: vec![name.clone()],
                restart: spec.restart,
                max_restarts: spec.max_restarts,
                realtime_priority: spec.realtime_priority.or(self.realtime_priority),
                cpu_affinity: spec.cpu_affinity.clone(),
                lock_memory: spec.lock_memory.unwrap_or(self.lock_memory),
            });
        }
        for (name, c, members) in groups {
            let specs: Vec<&NodeSpec> = members.iter().filter_map(|m| self.nodes.get(m)).collect();
            let any_restart = specs.iter().any(|s| s.restart == RestartPolicy::OnFailure);
            out.push(ProcessSpec {
                name,
                container: true,
                restart: c.and_then(|c| c.restart).unwrap_or(if any_restart {
                    RestartPolicy::OnFailure
                } else {
                    RestartPolicy::Never
                }),
                max_restarts: c
                    .and_then(|c| c.max_restarts)
                    .unwrap_or_else(|| specs.iter().map(|s| s.max_restarts).min().unwrap_or(3)),
                realtime_priority: c
                    .and_then(|c| c.realtime_priority)
                    .or(self.realtime_priority),
                cpu_affinity: c.and_then(|c| c.cpu_affinity.clone()),
                lock_memory: c.and_then(|c| c.lock_memory).unwrap_or(self.lock_memory),
                nodes: members,
            });
        }
        out
    }

    /// The process named `name` (a container or a node running alone).
    pub fn process(&self, name: &str) -> Result<ProcessSpec> {
        let all = self.processes();
        all.iter().find(|p| p.name == name).cloned().ok_or_else(|| {
            anyhow!(
                "no container named {name:?} in the launch config (processes: {})",
                all.iter()
                    .map(|p| p.name.clone())
                    .collect::<Vec<_>>()
                    .join(", ")
            )
        })
    }

    /// What the processes amount to: `distributed`, `split`, `single`, or `custom`.
    pub fn layout_name(&self) -> &'static str {
        let procs = self.processes();
        let plant_alone = procs.iter().any(|p| {
            p.nodes.len() == 1
                && self
                    .nodes
                    .get(&p.nodes[0])
                    .is_some_and(|s| s.kind == NodeKind::Plant)
        });
        if procs.len() == 1 {
            "single"
        } else if procs.iter().all(|p| p.nodes.len() == 1) {
            "distributed"
        } else if procs.len() == 2 && plant_alone {
            "split"
        } else {
            "custom"
        }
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

fn check_process_options(key: &str, priority: Option<u8>, cpus: Option<&[usize]>) -> Result<()> {
    if let Some(p) = priority {
        if !(1..=99).contains(&p) {
            bail!("{key}.realtime_priority: {p}: expected a SCHED_FIFO priority 1..=99");
        }
    }
    if let Some(c) = cpus {
        if c.is_empty() {
            bail!("{key}.cpu_affinity: expected at least one CPU index");
        }
        if let Some(bad) = c.iter().find(|&&i| i >= 1024) {
            bail!("{key}.cpu_affinity: {bad}: expected CPU indices 0..1024");
        }
    }
    Ok(())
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
    fn lockstep_retry_keys_are_validated() {
        let err = |extra: &str| parse(&format!("{BASE}{extra}")).unwrap_err().to_string();
        let p = parse(BASE).unwrap().plant;
        assert_eq!(
            (
                p.command_timeout_s,
                p.retry_min_s,
                p.retry_interval_s,
                p.lockstep_copies
            ),
            (None, 0.001, 0.05, 2),
            "lockstep waits as long as it takes by default"
        );
        let p = parse(&format!("{BASE}plant: {{ command_timeout_s: 2.5 }}\n"))
            .unwrap()
            .plant;
        assert_eq!(p.command_timeout_s, Some(2.5));
        assert!(err("plant: { command_timeout_s: 0 }\n")
            .starts_with("plant.command_timeout_s: 0: expected 0.0001 <= value <= 600 s"));
        assert!(err("plant: { lockstep_copies: 0 }\n")
            .starts_with("plant.lockstep_copies: 0: expected 1..=4"));
        assert!(err("plant: { lockstep_copies: 5 }\n").starts_with("plant.lockstep_copies: 5"));
        assert!(err("plant: { retry_min_s: 0.1 }\n")
            .starts_with("plant.retry_min_s: 0.1: expected at most plant.retry_interval_s (0.05)"));
        assert!(err("plant: { retry_min_s: 0 }\n").starts_with("plant.retry_min_s: 0: expected"));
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
        assert!(err("record: { path: '' }\n").starts_with("record.path"));
        assert!(err("record: { path: b, topics: [joint_states] }\n")
            .starts_with("record.topics[0]: \"joint_states\""));
        assert!(
            serde_yaml::from_str::<LaunchConfig>(&format!(
                "{BASE}record: {{ path: b, topic: [] }}\n"
            ))
            .is_err(),
            "unknown record keys rejected"
        );
        let r = parse(&format!("{BASE}record: {{ path: bags/run }}\n")).unwrap();
        assert_eq!(
            r.record,
            Some(RecordParams {
                path: "bags/run".into(),
                topics: vec![],
            })
        );
        assert_eq!(parse(BASE).unwrap().record, None);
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

    #[test]
    fn layouts_and_containers_group_the_nodes_into_processes() {
        let names = |c: &LaunchConfig| {
            let mut v: Vec<(String, Vec<String>)> = c
                .processes()
                .into_iter()
                .map(|p| (p.name, p.nodes))
                .collect();
            v.sort();
            v
        };
        let d = parse(BASE).unwrap();
        assert_eq!(d.processes().len(), 5);
        assert_eq!(d.layout_name(), "distributed");
        let s = parse(&format!("{BASE}layout: split\n")).unwrap();
        assert_eq!(s.layout_name(), "split");
        assert_eq!(
            names(&s),
            [
                (
                    "control".to_string(),
                    vec![
                        "catch_controller".to_string(),
                        "observer".into(),
                        "supervisor".into(),
                        "swing_controller".into()
                    ]
                ),
                ("plant".to_string(), vec!["plant".to_string()])
            ]
        );
        let one = parse(&format!("{BASE}layout: single\n")).unwrap();
        assert_eq!(one.processes().len(), 1);
        assert_eq!(one.layout_name(), "single");
        assert!(one.processes()[0].container);
        let c = parse(&format!("{BASE}containers:\n  loop: {{ nodes: [plant, observer], realtime_priority: 40, cpu_affinity: [1], lock_memory: true }}\n")).unwrap();
        let p = c.process("loop").unwrap();
        assert_eq!(
            (p.realtime_priority, p.cpu_affinity.clone(), p.lock_memory),
            (Some(40), Some(vec![1]), true)
        );
        assert_eq!(c.layout_name(), "custom");
        assert!(c.process("nope").unwrap_err().to_string().contains("loop"));
    }

    #[test]
    fn bad_containers_are_explained_with_their_key_path() {
        let err = |extra: &str| parse(&format!("{BASE}{extra}")).unwrap_err().to_string();
        assert!(
            err("layout: split\ncontainers:\n  a: { nodes: [plant] }\n").starts_with("layout: ")
        );
        assert!(err("containers:\n  a: { nodes: [plant, nope] }\n")
            .starts_with("containers.a.nodes[1]: \"nope\": no such node"));
        assert!(
            err("containers:\n  a: { nodes: [plant] }\n  b: { nodes: [plant] }\n")
                .starts_with("containers.b.nodes[0]: node plant is already in container a")
        );
        assert!(err("containers:\n  a: { nodes: [] }\n").starts_with("containers.a.nodes"));
        assert!(err("containers:\n  observer: { nodes: [plant] }\n").contains("name of a node"));
        assert!(
            err("containers:\n  a: { nodes: [plant], realtime_priority: 100 }\n")
                .starts_with("containers.a.realtime_priority: 100")
        );
        assert!(
            err("containers:\n  a: { nodes: [plant], cpu_affinity: [] }\n")
                .starts_with("containers.a.cpu_affinity")
        );
        assert!(err("plant: { deadline_slack: 1.5 }\n").starts_with("plant.deadline_slack"));
        assert_eq!(
            err("plant: { horizon_periods: 33 }\n"),
            "plant.horizon_periods: 33: expected 0..=32 samples"
        );
        assert!(parse(&format!("{BASE}plant: {{ horizon_periods: 0 }}\n")).is_ok());
        assert!(
            serde_yaml::from_str::<LaunchConfig>(&format!(
                "{BASE}containers:\n  a: {{ nodes: [plant], prio: 3 }}\n"
            ))
            .is_err(),
            "unknown container keys rejected"
        );
        assert!(
            serde_yaml::from_str::<LaunchConfig>(&format!("{BASE}layout: star\n")).is_err(),
            "unknown layouts rejected"
        );
    }

    #[test]
    fn realtime_fault_thresholds_are_validated_keys_with_the_documented_defaults() {
        let d = parse(BASE).unwrap().realtime;
        assert_eq!((d.starved_s, d.stale_s, d.predict_max_s), (0.1, 0.05, 0.05));
        let c = parse(&format!(
            "{BASE}realtime: {{ starved_s: 0.25, stale_s: 0, predict_max_s: 0.02 }}\n"
        ))
        .unwrap()
        .realtime;
        assert_eq!((c.starved_s, c.stale_s, c.predict_max_s), (0.25, 0.0, 0.02));
        let err = |extra: &str| parse(&format!("{BASE}{extra}")).unwrap_err().to_string();
        assert_eq!(
            err("realtime: { starved_s: 0 }\n"),
            "realtime.starved_s: 0: expected 0.001 <= value <= 10 s"
        );
        assert_eq!(
            err("realtime: { stale_s: -0.1 }\n"),
            "realtime.stale_s: -0.1: expected 0 <= value <= 10 s"
        );
        assert_eq!(
            err("realtime: { predict_max_s: .nan }\n"),
            "realtime.predict_max_s: NaN: expected 0 <= value <= 1 s"
        );
        let c = parse(&format!(
            "{BASE}plant: {{ test_drop_commands: {{ at_s: 6, for_s: 0.5 }} }}\n"
        ))
        .unwrap();
        let d = c.plant.test_drop_commands.unwrap();
        assert!(!d.drops(5.999) && d.drops(6.0) && d.drops(6.499) && !d.drops(6.5));
        assert_eq!(
            err("plant: { test_drop_commands: { at_s: 6, for_s: -1 } }\n"),
            "plant.test_drop_commands.for_s: -1: expected 0 <= value <= 86400 s"
        );
        assert!(
            serde_yaml::from_str::<LaunchConfig>(&format!("{BASE}realtime: {{ stale: 1 }}\n"))
                .is_err(),
            "unknown realtime keys rejected"
        );
    }
}
