//! ROS 2 parameters of the loop nodes, served through the standard `rcl_interfaces` services
//! (`list_parameters`, `get_parameters`, `get_parameter_types`, `set_parameters`,
//! `set_parameters_atomically`, `describe_parameters`) and announced on `/parameter_events`.
//!
//! ros2-client 0.12 implements these services in its spinner, but describes every parameter
//! as "(description missing, not implemented)" without ranges or read-only flags, and a
//! spinner per node would steal the events of the other spinners of a container's context
//! (docs/parameters.md). So the nodes are created without the crate's services
//! (`dds::node`) and this module serves them itself, with the same service names, types and
//! mapping (`ServiceMapping::Enhanced`, as the crate and Fast DDS), from one thread per
//! process that polls the servers of every hosted node — never the loop thread.
//!
//! A change is validated here, off the loop, with the same checks as the config file (so the
//! reasons are the config file's messages, e.g. `controller.supervisor.thresholds: c_u_exit =
//! 0.05 must exceed c_u = 0.08 (hysteresis)`); derived quantities (LQR gains from new catch
//! weights) are computed here too. The loop receives the new values as one `Copy`
//! [`LiveChange`] through a [`Mailbox`] it looks at when it starts a sample (`try_lock` in real
//! time, so it never waits; in lockstep, which is not timed, a plain lock so a change is never
//! skipped). The change takes effect at
//! - the sample `round(apply_at / Ts)` when the request also sets the pseudo-parameter
//!   `apply_at` (sim time [s]): deterministic, a request for a sample already processed is
//!   refused; this is what lockstep tests and reproducible experiments use
//!   (`pendubot param set NODE NAME VALUE --at T`);
//! - otherwise the next sample the node processes (in lockstep that depends on how far the
//!   graph had run when the request arrived: not reproducible across runs).
//!
//! Either way the node logs the sample it took effect at.

use crate::config::NodeKind;
use crate::graph::Setup;
use anyhow::{anyhow, Result};
use pendubot_core::config::ControllerConfig;
use pendubot_core::laws::lqr::Lqr;
use pendubot_core::laws::Law;
use pendubot_core::model::Params;
use pendubot_core::observers::ObserverConfig;
use pendubot_core::mpc::{Nmpc, NmpcConfig};
use pendubot_core::supervisor::SupervisorConfig;
use crate::mpc_worker::Workspaces;
use ros2_client::parameters::{raw, ParameterValue};
use ros2_client::rcl_interfaces as ri;
use ros2_client::service::{Server, ServiceMapping};
use ros2_client::{Name, Node, Publisher, QosProfile, ServiceTypeName};
use serde_json::Value as Json;
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tracing::{info, warn};

/// Name of the pseudo-parameter that schedules the other changes of its request.
pub const APPLY_AT: &str = "apply_at";
/// Name of the supervisor's switch that allows thresholds outside the design's basin.
pub const ALLOW_OUTSIDE_DESIGN: &str = "allow_outside_design";

/// New values for the loop, computed off the loop (fixed size, no allocation to apply).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LiveChange {
    /// Thresholds and timers of the supervisor.
    Supervisor(SupervisorConfig),
    /// Observer gains (same kind).
    Observer(ObserverConfig),
    /// A controller's laws: λ of κ_e, the catch laws (recomputed from new weights) and its
    /// torque limit.
    Laws {
        energy_removal_gain: f64,
        catch_upright: Lqr,
        catch_rest: Lqr,
        torque_limit: f64,
    },
    /// The NMPC of the node computing law nmpc: its configuration from this sample on; the
    /// controller built for it off the loop waits in the node's [`Workspaces`] under `ticket`.
    Nmpc { cfg: NmpcConfig, ticket: u64 },
    /// Operator services (`services`): the supervisor's `calibrate` (enter q = 4).
    Calibrate,
    /// The driver's `hold` (true: the safe torque whatever is sent; false: release).
    Hold(bool),
    /// The NMPC's `set_setpoint` (resolved off the loop).
    Setpoint(pendubot_core::mpc::Target),
    /// The driver's saturation limit [N·m] (`torque_limit` of the plant/driver node).
    DriverLimit(f64),
}

const SLOTS: usize = 16;

#[derive(Debug, Clone, Copy)]
struct Pending {
    seq: u64,
    /// None: the next sample processed.
    at: Option<u64>,
    change: LiveChange,
}

#[derive(Debug, Default)]
struct Slots {
    pending: [Option<Pending>; SLOTS],
    /// (request seq, sample it took effect at), read by the parameter thread.
    applied: [Option<(u64, u64)>; SLOTS],
    /// The sample the loop last started (with this lock held).
    last_k: Option<u64>,
}

/// Hand-over of accepted changes to one node's loop.
#[derive(Debug)]
pub struct Mailbox {
    slots: Mutex<Slots>,
    lockstep: bool,
}

impl Mailbox {
    pub fn new(lockstep: bool) -> Self {
        Self {
            slots: Mutex::new(Slots::default()),
            lockstep,
        }
    }

    /// Loop side, at the start of sample `k`: applies every change due (in request order)
    /// with `apply`. Real time: skipped when the parameter thread holds the lock this instant
    /// (the change lands at a later sample); lockstep waits for it. No allocation.
    #[inline]
    pub fn start_sample(&self, k: u64, apply: &mut dyn FnMut(&LiveChange)) {
        let guard = if self.lockstep {
            match self.slots.lock() {
                Ok(g) => g,
                Err(p) => p.into_inner(),
            }
        } else {
            match self.slots.try_lock() {
                Ok(g) => g,
                Err(std::sync::TryLockError::Poisoned(p)) => p.into_inner(),
                Err(std::sync::TryLockError::WouldBlock) => return,
            }
        };
        let mut s = guard;
        if s.last_k.is_some_and(|l| k < l) {
            // An old sample (real time: out of order): what is due was applied already.
            return;
        }
        s.last_k = Some(k);
        loop {
            let mut best: Option<usize> = None;
            for i in 0..SLOTS {
                if let Some(p) = s.pending[i] {
                    let due = p.at.is_none_or(|a| a <= k);
                    if due && best.is_none_or(|b| s.pending[b].is_some_and(|q| p.seq < q.seq)) {
                        best = Some(i);
                    }
                }
            }
            let Some(i) = best else {
                break;
            };
            let Some(p) = s.pending[i].take() else {
                break;
            };
            apply(&p.change);
            if let Some(j) = s.applied.iter().position(|a| a.is_none()) {
                s.applied[j] = Some((p.seq, k));
            }
        }
    }

    /// Parameter-thread side: queues the changes of one request for sample `at` (None: the
    /// next one), all or none. A change pending for the same sample and of the same kind is
    /// superseded (changes carry complete values): the superseded seqs are returned.
    pub(crate) fn post(&self, at: Option<u64>, changes: &[(u64, LiveChange)]) -> Result<Vec<u64>, String> {
        let mut s = self.slots.lock().map_err(|_| "the node's loop failed".to_string())?;
        if let (Some(a), Some(last)) = (at, s.last_k) {
            if a <= last {
                return Err(format!(
                    "{APPLY_AT}: sample {a} has already been processed (the node is at sample {last}); nothing changed"
                ));
            }
        }
        // Changes carry the complete resulting values: they must take effect in request order.
        let latest = s.pending.iter().flatten().filter_map(|p| p.at).max();
        let next = s.last_k.map_or(0, |l| l + 1);
        if let Some(l) = latest {
            if at.unwrap_or(next) < l {
                return Err(format!(
                    "a change for sample {l} is pending: later requests must take effect at or after it; nothing changed"
                ));
            }
        }
        let same = |p: &Pending, c: &LiveChange| p.at == at && std::mem::discriminant(&p.change) == std::mem::discriminant(c);
        let free = s.pending.iter().filter(|p| p.is_none()).count();
        let fresh = changes
            .iter()
            .filter(|(_, c)| !s.pending.iter().flatten().any(|p| same(p, c)))
            .count();
        if fresh > free {
            return Err(format!(
                "{SLOTS} changes are pending already; nothing changed"
            ));
        }
        let mut superseded = Vec::new();
        for (seq, change) in changes {
            if let Some(p) = s.pending.iter_mut().flatten().find(|p| same(p, change)) {
                superseded.push(p.seq);
                *p = Pending { seq: *seq, at, change: *change };
            } else if let Some(slot) = s.pending.iter_mut().find(|p| p.is_none()) {
                *slot = Some(Pending { seq: *seq, at, change: *change });
            }
        }
        Ok(superseded)
    }

    fn take_applied(&self) -> Vec<(u64, u64)> {
        let Ok(mut s) = self.slots.lock() else {
            return Vec::new();
        };
        s.applied.iter_mut().filter_map(|a| a.take()).collect()
    }

    /// The sample the node last started, if any.
    pub fn last_sample(&self) -> Option<u64> {
        self.slots.lock().ok().and_then(|s| s.last_k)
    }
}

/// One declared parameter.
#[derive(Debug, Clone)]
pub struct Decl {
    pub value: ParameterValue,
    pub description: String,
    pub constraints: String,
    /// Some(reason): read-only, rejected with the reason.
    pub read_only: Option<String>,
    pub float_range: Option<(f64, f64)>,
    pub int_range: Option<(i64, i64)>,
    /// Its key in the owner's JSON image (live parameters).
    key: Option<Vec<String>>,
}

impl Decl {
    fn fixed(value: ParameterValue, description: &str, why: &str) -> Self {
        Self {
            value,
            description: description.into(),
            constraints: String::new(),
            read_only: Some(why.into()),
            float_range: None,
            int_range: None,
            key: None,
        }
    }
    pub fn ptype(&self) -> u8 {
        ParameterValue::to_parameter_type_raw(&self.value)
    }
    pub fn descriptor(&self, name: &str) -> raw::ParameterDescriptor {
        raw::ParameterDescriptor {
            name: name.into(),
            r#type: self.ptype(),
            description: self.description.clone(),
            additional_constraints: self.constraints.clone(),
            read_only: self.read_only.is_some(),
            dynamic_typing: false,
            floating_point_range: self
                .float_range
                .map(|(from_value, to_value)| raw::FloatingPointRange {
                    from_value,
                    to_value,
                    step: 0.0,
                })
                .into_iter()
                .collect(),
            integer_range: self
                .int_range
                .map(|(from_value, to_value)| raw::IntegerRange { from_value, to_value, step: 1 })
                .into_iter()
                .collect(),
        }
    }
}

/// What the live parameters of a node change.
#[derive(Debug, Clone)]
enum Owner {
    #[allow(dead_code)]
    None,
    Supervisor {
        cfg: SupervisorConfig,
        /// The design's verified basin level of the upright catch [J].
        c_basin: Option<f64>,
        allow_outside: bool,
    },
    Observer {
        cfg: ObserverConfig,
    },
    Controller {
        cfg: ControllerConfig,
        laws: LawParams,
        params: Params,
        ts: f64,
        /// The hardware torque limit (the laws' limit may only go down from it).
        hardware_limit: f64,
        /// The node computing law nmpc: its NMPC.
        nmpc: Option<NmpcOwner>,
    },
    /// The plant/driver node: its saturation limit.
    Driver {
        params: DriverParams,
        /// `plant.torque_limit_max` of the launch config: raising allowed up to it; None:
        /// lowering only.
        max: Option<f64>,
    },
}

/// The live parameters of the driver node.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct DriverParams {
    torque_limit: f64,
}

/// The NMPC of the node computing law nmpc, as the parameter thread knows it.
#[derive(Clone)]
struct NmpcOwner {
    /// The configuration of the last accepted change (or of the start).
    cfg: NmpcConfig,
    /// Where the controllers built for accepted changes wait for the loop (or worker).
    store: Arc<Workspaces>,
    /// The catch mode: the design's basin and thresholds were verified with the NMPC as
    /// configured at start (refused unless `allow_outside_design`).
    guarded: bool,
    allow_outside: bool,
}

impl std::fmt::Debug for NmpcOwner {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("NmpcOwner")
            .field("cfg", &self.cfg)
            .field("guarded", &self.guarded)
            .field("allow_outside", &self.allow_outside)
            .finish_non_exhaustive()
    }
}

/// One NMPC weight set as parameters (`terminal`: the terminal weights in effect; while the
/// configuration gives none they follow `q`).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct LiveWeights {
    q: [f64; 7],
    r: f64,
    terminal: [f64; 7],
}

/// The NMPC's live parameters (`nmpc.…`; the rest of `controller.nmpc` is read-only).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct NmpcLive {
    horizon: i64,
    swing: LiveWeights,
    balance: LiveWeights,
    switch_radius: f64,
    switch_exit_radius: f64,
    initial_push: f64,
    initial_push_time: f64,
}

impl NmpcLive {
    fn of(c: &NmpcConfig) -> Self {
        let w = |w: &pendubot_core::mpc::WeightSet| LiveWeights { q: w.q, r: w.r, terminal: w.terminal_weights() };
        Self {
            horizon: c.horizon as i64,
            swing: w(&c.swing),
            balance: w(&c.balance),
            switch_radius: c.switch_radius,
            switch_exit_radius: c.switch_exit_radius,
            initial_push: c.initial_push,
            initial_push_time: c.initial_push_time,
        }
    }

    /// `old` with these values (not validated); a terminal left as it was keeps following q.
    fn apply(&self, old: &NmpcConfig) -> Result<NmpcConfig, String> {
        let w = |l: &LiveWeights, o: &pendubot_core::mpc::WeightSet| pendubot_core::mpc::WeightSet {
            q: l.q,
            r: l.r,
            terminal: if l.terminal == o.terminal_weights() { o.terminal } else { Some(l.terminal) },
        };
        let horizon = usize::try_from(self.horizon).map_err(|_| {
            format!("controller.nmpc.horizon: {}: expected 2..=2000 intervals; nothing changed", self.horizon)
        })?;
        Ok(NmpcConfig {
            horizon,
            swing: w(&self.swing, &old.swing),
            balance: w(&self.balance, &old.balance),
            switch_radius: self.switch_radius,
            switch_exit_radius: self.switch_exit_radius,
            initial_push: self.initial_push,
            initial_push_time: self.initial_push_time,
            ..*old
        })
    }
}

/// The live parameters of a controller node (their JSON image is the parameter tree).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct LawParams {
    energy_removal_gain: f64,
    catch_weights: pendubot_core::laws::lqr::LqrWeights,
    torque_limit: f64,
    /// The node computing law nmpc only.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    nmpc: Option<NmpcLive>,
}

/// The parameters of one node and their rules.
pub struct NodeParams {
    /// Fully qualified node name (`/pendubot/supervisor`).
    pub fqn: String,
    pub decls: BTreeMap<String, Decl>,
    owner: Owner,
    /// Prefix of the owner's keys in parameter names (`observer.` for the observer).
    prefix: String,
    ts: f64,
    mailbox: Option<Arc<Mailbox>>,
    seq: u64,
    /// Accepted, not yet applied: request seq → what it changes.
    waiting: BTreeMap<u64, String>,
    /// The sample a request setting `apply_at` alone armed for the node's next operator service
    /// request (`services`: std_srvs requests have no field for it).
    operator_at: Option<u64>,
}

fn double(v: f64) -> ParameterValue {
    ParameterValue::Double(v)
}

/// The parameter leaves of a JSON image: (dotted name, path, value).
fn leaves(prefix: &str, v: &Json, path: &mut Vec<String>, out: &mut Vec<(String, Vec<String>, ParameterValue)>) {
    match v {
        Json::Object(m) => {
            for (k, v) in m {
                path.push(k.clone());
                leaves(prefix, v, path, out);
                path.pop();
            }
        }
        other => {
            let value = match other {
                Json::Bool(b) => ParameterValue::Boolean(*b),
                Json::Number(n) if n.is_f64() => double(n.as_f64().unwrap_or(f64::NAN)),
                Json::Number(n) => ParameterValue::Integer(n.as_i64().unwrap_or(0)),
                Json::String(s) => ParameterValue::String(s.clone()),
                Json::Array(a) if a.iter().all(|x| x.is_number()) => ParameterValue::DoubleArray(
                    a.iter().map(|x| x.as_f64().unwrap_or(f64::NAN)).collect(),
                ),
                _ => return,
            };
            out.push((format!("{prefix}{}", path.join(".")), path.clone(), value));
        }
    }
}

fn set_leaf(root: &mut Json, path: &[String], v: Json) -> bool {
    let mut cur = root;
    for k in path {
        match cur.get_mut(k) {
            Some(next) => cur = next,
            None => return false,
        }
    }
    *cur = v;
    true
}

/// `value` as the JSON of a parameter of type `decl` (integers are taken for doubles, as
/// `ros2 param set NODE x 2` sends an integer).
fn coerce(decl: &Decl, name: &str, value: &ParameterValue) -> Result<(ParameterValue, Json), String> {
    let wrong = || {
        format!(
            "parameter '{name}' is of type {:?}, got {:?}; nothing changed",
            decl.value.to_parameter_type(),
            value.to_parameter_type()
        )
    };
    let v = match (&decl.value, value) {
        (ParameterValue::Double(_), ParameterValue::Double(d)) => double(*d),
        (ParameterValue::Double(_), ParameterValue::Integer(i)) => double(*i as f64),
        (ParameterValue::Integer(_), ParameterValue::Integer(i)) => ParameterValue::Integer(*i),
        (ParameterValue::Boolean(_), ParameterValue::Boolean(b)) => ParameterValue::Boolean(*b),
        (ParameterValue::String(_), ParameterValue::String(s)) => ParameterValue::String(s.clone()),
        (ParameterValue::DoubleArray(old), ParameterValue::DoubleArray(a)) => {
            if a.len() != old.len() {
                return Err(format!(
                    "parameter '{name}' takes {} values, got {}; nothing changed",
                    old.len(),
                    a.len()
                ));
            }
            ParameterValue::DoubleArray(a.clone())
        }
        (ParameterValue::DoubleArray(old), ParameterValue::IntegerArray(a)) => {
            if a.len() != old.len() {
                return Err(format!(
                    "parameter '{name}' takes {} values, got {}; nothing changed",
                    old.len(),
                    a.len()
                ));
            }
            ParameterValue::DoubleArray(a.iter().map(|i| *i as f64).collect())
        }
        _ => return Err(wrong()),
    };
    let json = match &v {
        ParameterValue::Double(d) => serde_json::Number::from_f64(*d)
            .map(Json::Number)
            .ok_or_else(|| format!("parameter '{name}' = {d}: expected a finite number; nothing changed"))?,
        ParameterValue::Integer(i) => Json::from(*i),
        ParameterValue::Boolean(b) => Json::Bool(*b),
        ParameterValue::String(s) => Json::String(s.clone()),
        ParameterValue::DoubleArray(a) => {
            let mut out = Vec::with_capacity(a.len());
            for (i, d) in a.iter().enumerate() {
                out.push(serde_json::Number::from_f64(*d).map(Json::Number).ok_or_else(|| {
                    format!("parameter '{name}'[{i}] = {d}: expected a finite number; nothing changed")
                })?);
            }
            Json::Array(out)
        }
        _ => return Err(wrong()),
    };
    Ok((v, json))
}

/// Text of a value as `ros2 param get` prints it.
pub fn show(v: &ParameterValue) -> String {
    match v {
        ParameterValue::NotSet => "(not set)".into(),
        ParameterValue::Boolean(b) => format!("Boolean value is: {}", if *b { "True" } else { "False" }),
        ParameterValue::Integer(i) => format!("Integer value is: {i}"),
        ParameterValue::Double(d) => format!("Double value is: {d:?}"),
        ParameterValue::String(s) => format!("String value is: {s}"),
        ParameterValue::ByteArray(a) => format!("Byte values are: {a:?}"),
        ParameterValue::BooleanArray(a) => format!("Boolean values are: {a:?}"),
        ParameterValue::IntegerArray(a) => format!("Integer values are: {a:?}"),
        ParameterValue::DoubleArray(a) => format!("Double values are: {a:?}"),
        ParameterValue::StringArray(a) => format!("String values are: {a:?}"),
    }
}

impl NodeParams {
    /// The parameter table of node `name` (of `kind`) of the launch.
    pub fn of(
        setup: &Setup,
        name: &str,
        kind: NodeKind,
        mailbox: Option<Arc<Mailbox>>,
        workspaces: Option<Arc<Workspaces>>,
    ) -> Result<Self> {
        let sc = &setup.scenario;
        let ns = setup.namespace();
        let fqn = qualified(ns, name);
        let ts = sc.ts;
        let mut decls = BTreeMap::new();
        decls.insert(
            "ts".to_string(),
            Decl::fixed(double(ts), "Control sample time Ts [s]", "the laws, the observer and the design are discretized at Ts; restart with another scenario ts"),
        );
        decls.insert(
            "namespace".to_string(),
            Decl::fixed(ParameterValue::String(ns.to_string()), "ROS namespace of the graph", "topic and service names are fixed at start-up"),
        );
        decls.insert(
            "plant.theta".to_string(),
            Decl::fixed(
                ParameterValue::DoubleArray(setup.params.theta.to_vec()),
                "Plant model: lumped parameters theta1..theta7",
                "the plant model is fixed for the run: the design (gains, throws, basin) was made for it; re-run the design and restart",
            ),
        );
        decls.insert(
            "plant.g".to_string(),
            Decl::fixed(double(setup.params.g), "Plant model: gravity [m/s^2]", "the plant model is fixed for the run"),
        );
        decls.insert(
            "use_sim_time".to_string(),
            Decl::fixed(
                ParameterValue::Boolean(setup.lockstep()),
                "Whether the node runs on sample time (lockstep) rather than the wall clock",
                "the clock mode is fixed by the launch config",
            ),
        );
        let (owner, prefix, image) = match kind {
            NodeKind::Supervisor => {
                let cfg = setup.stack()?.supervision.supervisor.cfg;
                let c_basin = setup.design.evidence.as_ref().map(|e| e.basin.c_basin);
                let mut d = Decl::fixed(
                    ParameterValue::Boolean(false),
                    "Allow catch thresholds outside the design's verified basin (c_u above its basin level)",
                    "",
                );
                d.read_only = None;
                decls.insert(ALLOW_OUTSIDE_DESIGN.to_string(), d);
                let image = serde_json::to_value(cfg)?;
                (Owner::Supervisor { cfg, c_basin, allow_outside: false }, String::new(), Some(image))
            }
            NodeKind::Observer => {
                let cfg = sc.controller.observer;
                let image = serde_json::to_value(cfg)?;
                (Owner::Observer { cfg }, "observer.".to_string(), Some(image))
            }
            NodeKind::Controller => {
                let laws: &[Law] = &setup.launch.config.node(name)?.laws;
                let stack = setup.stack()?;
                let nmpc = match (workspaces, sc.nmpc_config()) {
                    (Some(store), Some(cfg)) if laws.contains(&Law::Mpc) => {
                        let guarded = !sc.unified();
                        if guarded {
                            let mut d = Decl::fixed(
                                ParameterValue::Boolean(false),
                                "Allow NMPC changes outside the design (the catch's basin and thresholds were verified with the NMPC as configured at start)",
                                "",
                            );
                            d.read_only = None;
                            decls.insert(ALLOW_OUTSIDE_DESIGN.to_string(), d);
                        }
                        let fixed = "fixed for the run: changes the problem's grid, bounds or solver (only horizon, weights, switch radii and the first guess change live); restart with another controller.nmpc";
                        decls.insert("nmpc.ts".into(), Decl::fixed(double(cfg.ts), "NMPC: interval length Ts_mpc [s]", fixed));
                        decls.insert("nmpc.torque_limit".into(), Decl::fixed(double(cfg.torque_limit), "NMPC: |u| bound of the predicted inputs [N·m] (lower the node's torque_limit to clip its output)", fixed));
                        decls.insert("nmpc.qp_solver".into(), Decl::fixed(ParameterValue::String(format!("{:?}", cfg.qp_solver).to_lowercase()), "NMPC: QP solver", fixed));
                        decls.insert("nmpc.link2_angle".into(), Decl::fixed(ParameterValue::String(format!("{:?}", cfg.link2_angle).to_lowercase()), "NMPC: angle of link 2 in the cost", fixed));
                        if let Some(r) = cfg.rate_limit {
                            decls.insert("nmpc.rate_limit".into(), Decl::fixed(double(r), "NMPC: |du/dt| bound [N·m/s]", fixed));
                        }
                        if let Some(b) = cfg.phi1_bounds {
                            decls.insert("nmpc.phi1_bounds".into(), Decl::fixed(ParameterValue::DoubleArray(b.to_vec()), "NMPC: bounds on phi1 [rad]", fixed));
                        }
                        Some(NmpcOwner { cfg, store, guarded, allow_outside: false })
                    }
                    _ => None,
                };
                let lp = LawParams {
                    energy_removal_gain: stack.controller.laws.energy_removal_gain,
                    catch_weights: sc.controller.catch_weights,
                    torque_limit: sc.plant.hardware.torque_limit,
                    nmpc: nmpc.as_ref().map(|n| NmpcLive::of(&n.cfg)),
                };
                let image = serde_json::to_value(lp)?;
                (
                    Owner::Controller {
                        cfg: sc.controller.clone(),
                        laws: lp,
                        params: setup.params,
                        ts,
                        hardware_limit: sc.plant.hardware.torque_limit,
                        nmpc,
                    },
                    String::new(),
                    Some(image),
                )
            }
            NodeKind::Plant => {
                decls.insert(
                    "safe_torque".to_string(),
                    Decl::fixed(double(setup.launch.config.plant.safe_torque), "Torque applied without a valid command [N·m]", "a safety setting of the driver"),
                );
                let dp = DriverParams { torque_limit: sc.plant.hardware.torque_limit };
                let max = setup.launch.config.plant.torque_limit_max;
                (Owner::Driver { params: dp, max }, String::new(), Some(serde_json::to_value(dp)?))
            }
        };
        if let Some(image) = &image {
            let mut out = Vec::new();
            leaves(&prefix, image, &mut Vec::new(), &mut out);
            for (pname, path, value) in out {
                let mut d = Decl {
                    value,
                    description: describe_key(&pname),
                    constraints: String::new(),
                    read_only: None,
                    float_range: None,
                    int_range: None,
                    key: Some(path),
                };
                match &owner {
                    Owner::Observer { cfg } => {
                        if pname == "observer.kind" {
                            d.read_only = Some("the observer kind is fixed for the run (a new kind needs a new design check); restart".into());
                        } else if !cfg.retunable() {
                            d.read_only = Some(format!("the {} observer does not change gains live (finite_difference and high_gain do)", cfg.kind()));
                        }
                    }
                    Owner::Supervisor { c_basin: Some(c), .. } if pname == "thresholds.c_u" => {
                        d.constraints = format!("c_u <= {c} J (the design's verified basin) unless {ALLOW_OUTSIDE_DESIGN}; c_u < c_u_exit");
                        d.float_range = Some((0.0, *c));
                    }
                    Owner::Controller { hardware_limit, .. } if pname == "torque_limit" => {
                        d.constraints = format!("lowering only: 0 < torque_limit <= {hardware_limit} (the hardware limit)");
                        d.float_range = Some((0.0, *hardware_limit));
                    }
                    Owner::Controller { nmpc: Some(n), .. } if pname.starts_with("nmpc.") => {
                        let (desc, constraints) = describe_nmpc(&pname, n.guarded);
                        d.description = desc;
                        d.constraints = constraints;
                        if pname == "nmpc.horizon" {
                            d.int_range = Some((2, 2000));
                        }
                    }
                    Owner::Driver { params, max } if pname == "torque_limit" => {
                        d.description = "Driver saturation [N·m]: every torque written to the motor is clipped to it (applied at a sample boundary)".into();
                        match max {
                            Some(m) => {
                                d.constraints = format!("0 < torque_limit <= {m} (plant.torque_limit_max); lowering always allowed");
                                d.float_range = Some((0.0, *m));
                            }
                            None => {
                                d.constraints = format!("lowering only: 0 < torque_limit <= the current limit (start: {}); raising needs plant.torque_limit_max in the launch config", params.torque_limit);
                                d.float_range = Some((0.0, params.torque_limit));
                            }
                        }
                    }
                    _ => {}
                }
                if let Owner::Controller { .. } = owner {
                    let _ = &d;
                }
                decls.insert(pname, d);
            }
        }
        let mut d = Decl::fixed(
            double(-1.0),
            "Sim time [s] at which the other changes of the same request take effect (sample round(apply_at/Ts)); -1: the next sample. Only meaningful inside a request; reads -1",
            "",
        );
        d.read_only = None;
        decls.insert(APPLY_AT.to_string(), d);
        Ok(Self {
            fqn,
            decls,
            owner,
            prefix,
            ts,
            mailbox,
            seq: 0,
            waiting: BTreeMap::new(),
            operator_at: None,
        })
    }

    pub fn list(&self, prefixes: &[String], depth: u64) -> ri::ListParametersResult {
        let within = |s: &str| depth == 0 || (s.matches('.').count() as u64) < depth;
        let mut names = Vec::new();
        let mut pfx: Vec<String> = Vec::new();
        for name in self.decls.keys() {
            let all = prefixes.is_empty() && within(name);
            let by_prefix = prefixes.iter().any(|p| {
                name == p
                    || name
                        .strip_prefix(p.as_str())
                        .and_then(|r| r.strip_prefix('.'))
                        .is_some_and(|r| within(&format!(".{r}")))
            });
            if all || by_prefix {
                names.push(name.clone());
                if let Some((n, _)) = name.rsplit_once('.') {
                    if !pfx.iter().any(|p| p == n) {
                        pfx.push(n.to_string());
                    }
                }
            }
        }
        ri::ListParametersResult { names, prefixes: pfx }
    }

    pub fn get(&self, name: &str) -> ParameterValue {
        self.decls.get(name).map_or(ParameterValue::NotSet, |d| d.value.clone())
    }

    /// One all-or-nothing request. Returns the changed parameters (for the event).
    pub fn set(&mut self, req: &[raw::Parameter]) -> Result<Vec<raw::Parameter>, String> {
        let mut at = None;
        let mut allow = None;
        let mut changes: Vec<(String, ParameterValue, Json)> = Vec::new();
        for p in req {
            let value = ParameterValue::from(p.value.clone());
            let name = p.name.as_str();
            let Some(decl) = self.decls.get(name) else {
                return Err(format!("parameter '{name}' is not declared by {}; nothing changed", self.fqn));
            };
            if let Some(why) = &decl.read_only {
                return Err(format!("parameter '{name}' is read-only: {why}; nothing changed"));
            }
            let (v, json) = coerce(decl, name, &value)?;
            if name == APPLY_AT {
                let ParameterValue::Double(t) = v else { unreachable!() };
                if t >= 0.0 {
                    at = Some((t / self.ts).round() as u64);
                }
            } else if name == ALLOW_OUTSIDE_DESIGN {
                let ParameterValue::Boolean(b) = v else { unreachable!() };
                allow = Some(b);
            } else {
                changes.push((name.to_string(), v, json));
            }
        }
        // The candidate values, checked as the config file is.
        let mut owner = self.owner.clone();
        match (allow, &mut owner) {
            (Some(b), Owner::Supervisor { allow_outside, .. }) => *allow_outside = b,
            (Some(b), Owner::Controller { nmpc: Some(n), .. }) => n.allow_outside = b,
            _ => {}
        }
        if changes.is_empty() && allow.is_none() {
            if let Some(k) = at {
                // `apply_at` alone: the sample of the node's next operator service request.
                if let Some(last) = self.mailbox.as_ref().and_then(|m| m.last_sample()) {
                    if k <= last {
                        return Err(format!(
                            "{APPLY_AT}: sample {k} has already been processed (the node is at sample {last}); nothing changed"
                        ));
                    }
                }
                self.operator_at = Some(k);
                info!(
                    "{}: the next operator request takes effect at sample {k} (t = {:.4} s)",
                    self.fqn,
                    k as f64 * self.ts
                );
            }
        }
        let pieces = if changes.is_empty() {
            Vec::new()
        } else {
            let mut image = match &owner {
                Owner::Supervisor { cfg, .. } => serde_json::to_value(cfg),
                Owner::Observer { cfg } => serde_json::to_value(cfg),
                Owner::Controller { laws, .. } => serde_json::to_value(laws),
                Owner::Driver { params, .. } => serde_json::to_value(params),
                Owner::None => return Err(format!("{} has no live parameters; nothing changed", self.fqn)),
            }
            .map_err(|e| e.to_string())?;
            for (name, _, json) in &changes {
                let path = self.decls[name].key.clone().unwrap_or_default();
                if !set_leaf(&mut image, &path, json.clone()) {
                    return Err(format!("parameter '{name}' is not live; nothing changed"));
                }
            }
            candidate(&mut owner, image)?
        };
        if !pieces.is_empty() {
            let what: Vec<String> = changes.iter().map(|(n, v, _)| format!("{n} = {}", brief(v))).collect();
            self.post_pieces(at, pieces, what.join(", "))?;
        }
        self.owner = owner;
        self.refresh();
        let mut out = Vec::new();
        for (name, v, _) in changes {
            if let Some(d) = self.decls.get_mut(&name) {
                d.value = v.clone();
            }
            out.push(raw::Parameter { name, value: v.into() });
        }
        if let Some(b) = allow {
            if let Some(d) = self.decls.get_mut(ALLOW_OUTSIDE_DESIGN) {
                d.value = ParameterValue::Boolean(b);
            }
            out.push(raw::Parameter {
                name: ALLOW_OUTSIDE_DESIGN.into(),
                value: ParameterValue::Boolean(b).into(),
            });
        }
        Ok(out)
    }

    /// Posts the changes of one accepted request (each with its seq; an NMPC change's
    /// controller, built off the loop, goes to the node's workspaces under that seq first).
    fn post_pieces(&mut self, at: Option<u64>, pieces: Vec<(LiveChange, Option<Nmpc>)>, what: String) -> Result<(), String> {
        let Some(mb) = self.mailbox.clone() else {
            return Err(format!("{} does not run a loop here; nothing changed", self.fqn));
        };
        let store = match &self.owner {
            Owner::Controller { nmpc: Some(n), .. } => Some(n.store.clone()),
            _ => None,
        };
        let mut posted = Vec::new();
        let mut tickets = Vec::new();
        let mut seq = self.seq;
        for (mut c, built) in pieces {
            seq += 1;
            if let LiveChange::Nmpc { ticket, .. } = &mut c {
                *ticket = seq;
                if let (Some(st), Some(n)) = (&store, built) {
                    st.deposit(seq, n)?;
                    tickets.push(seq);
                }
            }
            posted.push((seq, c));
        }
        let superseded = match mb.post(at, &posted) {
            Ok(s) => s,
            Err(e) => {
                if let Some(st) = &store {
                    for t in tickets {
                        st.discard(t);
                    }
                }
                return Err(e);
            }
        };
        self.seq = seq;
        for old in superseded {
            if let Some(st) = &store {
                st.discard(old);
            }
            if let Some(w) = self.waiting.remove(&old) {
                info!("{}: parameter change #{old} ({w}) superseded by #{} before it took effect (same sample)", self.fqn, self.seq);
            }
        }
        let when = match at {
            Some(k) => format!("at sample {k} (t = {:.4} s)", k as f64 * self.ts),
            None => "at the next sample".to_string(),
        };
        for (seq, _) in &posted {
            info!("{}: parameter change #{seq} accepted ({what}), takes effect {when}", self.fqn);
            self.waiting.insert(*seq, what.clone());
        }
        Ok(())
    }

    /// The declared values from the owner's values (derived ones, e.g. a terminal weight
    /// that follows q, change with what they derive from).
    fn refresh(&mut self) {
        let image = match &self.owner {
            Owner::Supervisor { cfg, .. } => serde_json::to_value(cfg),
            Owner::Observer { cfg } => serde_json::to_value(cfg),
            Owner::Controller { laws, .. } => serde_json::to_value(laws),
            Owner::Driver { .. } | Owner::None => return,
        };
        let Ok(image) = image else { return };
        let mut out = Vec::new();
        leaves(&self.prefix, &image, &mut Vec::new(), &mut out);
        for (name, _, value) in out {
            if let Some(d) = self.decls.get_mut(&name) {
                if d.key.is_some() && d.ptype() == ParameterValue::to_parameter_type_raw(&value) {
                    d.value = value;
                }
            }
        }
    }

    /// The scenario's `controller.nmpc_changes` (sample, configuration), posted at start as
    /// live changes at their samples: the graph runs them through the same path as `param set
    /// --at` (and the offline run applies them at the same samples).
    pub fn schedule_nmpc(&mut self, schedule: &[(u64, NmpcConfig)]) -> Result<()> {
        for (k, cfg) in schedule {
            let Owner::Controller { params, nmpc: Some(n), laws, .. } = &mut self.owner else {
                return Err(anyhow!("{}: controller.nmpc_changes: this node does not compute the NMPC", self.fqn));
            };
            let built = Nmpc::new(*params, *cfg).map_err(|e| anyhow!("{}: controller.nmpc_changes: {e}", self.fqn))?;
            n.cfg = *cfg;
            laws.nmpc = Some(NmpcLive::of(cfg));
            let what = format!("controller.nmpc_changes: nmpc from t = {:.4} s", *k as f64 * self.ts);
            self.post_pieces(Some(*k), vec![(LiveChange::Nmpc { cfg: *cfg, ticket: 0 }, Some(built))], what)
                .map_err(|e| anyhow!("{}: controller.nmpc_changes: {e}", self.fqn))?;
        }
        self.refresh();
        Ok(())
    }

    /// Logs the changes the loop has applied since the last call; returns (seq, sample).
    pub fn report_applied(&mut self) -> Vec<(u64, u64)> {
        if let Owner::Controller { nmpc: Some(n), .. } = &self.owner {
            n.store.drain_retired();
        }
        let Some(mb) = &self.mailbox else {
            return Vec::new();
        };
        let applied = mb.take_applied();
        for (seq, k) in &applied {
            let what = self.waiting.remove(seq).unwrap_or_default();
            info!(
                "{}: parameter change #{seq} ({what}) took effect at sample {k} (t = {:.4} s)",
                self.fqn,
                *k as f64 * self.ts
            );
        }
        applied
    }

    pub fn prefix(&self) -> &str {
        &self.prefix
    }

    /// Sample time [s].
    pub fn ts(&self) -> f64 {
        self.ts
    }

    /// An operator service request (`services`): queues `change` for sample `at` — or, if
    /// None, the sample armed by `apply_at` alone, or else the next sample — through the same
    /// mailbox as parameter changes, logged the same way. Returns when it takes effect.
    pub fn post_operator(&mut self, change: LiveChange, at: Option<u64>, what: &str) -> Result<String, String> {
        let Some(mb) = self.mailbox.clone() else {
            return Err(format!("{} does not run a loop here; nothing done", self.fqn));
        };
        let at = at.or(self.operator_at);
        self.seq += 1;
        match mb.post(at, &[(self.seq, change)]) {
            Ok(old) => {
                self.operator_at = None;
                if let Some(what) = old.first().and_then(|o| self.waiting.remove(o)) {
                    info!("{}: request ({what}) superseded by #{} before it took effect (same sample)", self.fqn, self.seq);
                }
            }
            Err(e) => {
                self.seq -= 1;
                return Err(e);
            }
        }
        let when = match at {
            Some(k) => format!("at sample {k} (t = {:.4} s)", k as f64 * self.ts),
            None => "at the next sample".to_string(),
        };
        info!("{}: request #{} accepted ({what}), takes effect {when}", self.fqn, self.seq);
        self.waiting.insert(self.seq, what.to_string());
        Ok(format!("{what}: takes effect {when}"))
    }

    /// The `redesign` service of a controller: the catch laws recomputed for the plant
    /// parameters and the current catch weights, here (off the loop), swapped in at a sample
    /// boundary by the parameters' path.
    pub fn redesign(&mut self, at: Option<u64>) -> Result<String, String> {
        let Owner::Controller { laws, params, ts, .. } = &self.owner else {
            return Err(format!("{} owns no design (a controller node does)", self.fqn));
        };
        // Recomputed whether or not a value changed (a parameter change only recomputes the
        // catch laws when their weights change).
        let up = Lqr::design(params, 0.0, 0.0, *ts, &laws.catch_weights)
            .map_err(|e| format!("redesign: kappa_u: {e}; nothing changed"))?;
        let rest = Lqr::design(params, std::f64::consts::PI, 0.0, *ts, &laws.catch_weights)
            .map_err(|e| format!("redesign: kappa_r: {e}; nothing changed"))?;
        let what = format!("redesign: kappa_u K = {:?}", up.k);
        let change = LiveChange::Laws {
            energy_removal_gain: laws.energy_removal_gain,
            catch_upright: up,
            catch_rest: rest,
            torque_limit: laws.torque_limit,
        };
        self.post_operator(change, at, &what)
    }

}

fn brief(v: &ParameterValue) -> String {
    match v {
        ParameterValue::Double(d) => format!("{d}"),
        ParameterValue::Integer(i) => format!("{i}"),
        ParameterValue::Boolean(b) => format!("{b}"),
        ParameterValue::String(s) => s.clone(),
        ParameterValue::DoubleArray(a) => format!("{a:?}"),
        other => format!("{other:?}"),
    }
}

/// Checks the candidate `image` of `owner` as the config file is checked, computes what the
/// loop needs (off the loop) and stores the new typed values in `owner`.
fn candidate(owner: &mut Owner, image: Json) -> Result<Vec<(LiveChange, Option<Nmpc>)>, String> {
    match owner {
        Owner::Supervisor { cfg, c_basin, allow_outside } => {
            let new: SupervisorConfig = serde_json::from_value(image).map_err(|e| e.to_string())?;
            new.check()
                .map_err(|e| format!("{}; nothing changed", e.under("controller.supervisor")))?;
            if let (Some(c), false) = (*c_basin, *allow_outside) {
                if new.thresholds.c_u > c {
                    return Err(format!(
                        "controller.supervisor.thresholds.c_u = {}: outside the design's verified basin of the upright catch (W_u <= {c} J): catches entered there may fail; set {ALLOW_OUTSIDE_DESIGN} to true (in the same request or before) to force; nothing changed",
                        new.thresholds.c_u
                    ));
                }
            }
            *cfg = new;
            Ok(vec![(LiveChange::Supervisor(new), None)])
        }
        Owner::Observer { cfg } => {
            let new: ObserverConfig = serde_json::from_value(image).map_err(|e| e.to_string())?;
            new.check()
                .map_err(|e| format!("{}; nothing changed", e.under("controller.observer")))?;
            *cfg = new;
            Ok(vec![(LiveChange::Observer(new), None)])
        }
        Owner::Controller { cfg, laws, params, ts, hardware_limit, nmpc } => {
            let new: LawParams = serde_json::from_value(image).map_err(|e| e.to_string())?;
            let mut out = Vec::new();
            if (LawParams { nmpc: None, ..new }) != (LawParams { nmpc: None, ..*laws }) {
                let mut c = cfg.clone();
                c.catch_weights = new.catch_weights;
                c.energy_removal_gain = new.energy_removal_gain;
                c.validate("controller").map_err(|e| format!("{e}; nothing changed"))?;
                let l = new.torque_limit;
                if !(l.is_finite() && l > 0.0) {
                    return Err(format!("plant.hardware.torque_limit: {l}: expected a limit > 0 N·m; nothing changed"));
                }
                if l > *hardware_limit {
                    return Err(format!(
                        "torque_limit = {l}: may only be lowered (the hardware limit is {hardware_limit} N·m); nothing changed"
                    ));
                }
                // The catch laws from the new weights, here (off the loop).
                let up = Lqr::design(params, 0.0, 0.0, *ts, &new.catch_weights)
                    .map_err(|e| format!("controller.catch_weights: kappa_u: {e}; nothing changed"))?;
                let rest = Lqr::design(params, std::f64::consts::PI, 0.0, *ts, &new.catch_weights)
                    .map_err(|e| format!("controller.catch_weights: kappa_r: {e}; nothing changed"))?;
                *cfg = c;
                out.push((
                    LiveChange::Laws {
                        energy_removal_gain: new.energy_removal_gain,
                        catch_upright: up,
                        catch_rest: rest,
                        torque_limit: l,
                    },
                    None,
                ));
            }
            let mut laws_new = new;
            if let (Some(live), Some(n)) = (new.nmpc, nmpc.as_mut()) {
                if Some(live) != laws.nmpc {
                    // Checked as controller.nmpc is in the scenario file.
                    let c = live.apply(&n.cfg)?;
                    c.validate("controller.nmpc").map_err(|e| format!("{e}; nothing changed"))?;
                    if n.guarded && !n.allow_outside {
                        return Err(format!(
                            "controller.nmpc: the design's upright-catch basin and thresholds (c_u, c_u_exit) were verified with the NMPC as configured at start: a changed catch NMPC is outside the verified design; set {ALLOW_OUTSIDE_DESIGN} to true (in the same request or before) to force; nothing changed"
                        ));
                    }
                    // The new controller (plan, QP, solver workspace for the new horizon),
                    // here: off the loop.
                    let built = Nmpc::new(*params, c).map_err(|e| format!("{e}; nothing changed"))?;
                    n.cfg = c;
                    laws_new.nmpc = Some(NmpcLive::of(&c));
                    out.push((LiveChange::Nmpc { cfg: c, ticket: 0 }, Some(built)));
                }
            }
            *laws = laws_new;
            Ok(out)
        }
        Owner::Driver { params, max } => {
            let new: DriverParams = serde_json::from_value(image).map_err(|e| e.to_string())?;
            let (l, now) = (new.torque_limit, params.torque_limit);
            if !(l.is_finite() && l > 0.0) {
                return Err(format!("torque_limit = {l}: expected a limit > 0 N·m; nothing changed"));
            }
            if l > now {
                match max {
                    None => {
                        return Err(format!(
                            "torque_limit = {l}: raising the driver's limit (now {now} N·m) is not allowed: the launch config has no plant.torque_limit_max (lowering only); nothing changed"
                        ))
                    }
                    Some(m) if l > *m => {
                        return Err(format!(
                            "torque_limit = {l}: above plant.torque_limit_max = {m} N·m of the launch config; nothing changed"
                        ))
                    }
                    Some(_) => {}
                }
            }
            *params = new;
            Ok(vec![(LiveChange::DriverLimit(l), None)])
        }
        Owner::None => Err("no live parameters".into()),
    }
}

/// Description and constraints of an NMPC parameter.
fn describe_nmpc(name: &str, guarded: bool) -> (String, String) {
    let rest = name.strip_prefix("nmpc.").unwrap_or(name);
    let set = if rest.starts_with("swing.") { "swing weight set (far from the target)" } else { "balance weight set (near the target)" };
    let guard = if guarded { format!("; refused unless {ALLOW_OUTSIDE_DESIGN} (the catch design was verified with the NMPC as started)") } else { String::new() };
    let (d, c) = match rest {
        "horizon" => (
            "NMPC: shooting intervals N (a new controller is built off the loop and warm-started from the running plan: truncated, or extended holding the last torque)".to_string(),
            "2..=2000 intervals".to_string(),
        ),
        "switch_radius" => ("NMPC: switch to the balance weights when both angle errors are below this [rad]".to_string(), ">= 0; <= switch_exit_radius".to_string()),
        "switch_exit_radius" => ("NMPC: back to the swing weights when one angle error exceeds this [rad] (hysteresis)".to_string(), ">= switch_radius".to_string()),
        "initial_push" => ("NMPC: torque of the first guess from rest [N·m]".to_string(), "|initial_push| <= nmpc.torque_limit".to_string()),
        "initial_push_time" => ("NMPC: duration of the first guess's push [s]".to_string(), ">= 0".to_string()),
        r if r.ends_with(".q") => (
            format!("NMPC {set}: stage weights on [cos phi1, sin phi1, dphi1, cos th2, sin th2, dphi2, u - u_ref]"),
            "7 values >= 0; q[0], q[1], q[3], q[4] > 0 (positive definite in both angles)".to_string(),
        ),
        r if r.ends_with(".r") => (format!("NMPC {set}: weight R on the torque rate"), ">= 0".to_string()),
        r if r.ends_with(".terminal") => (
            format!("NMPC {set}: terminal weights (follow q while never set)"),
            "7 values >= 0".to_string(),
        ),
        _ => (format!("controller.{name} (see docs/configuration.md)"), String::new()),
    };
    (d, format!("{c}{guard}"))
}

fn describe_key(name: &str) -> String {
    let last = name.rsplit('.').next().unwrap_or(name);
    let d = match last {
        "c_u" => "Supervisor: enter the upright catch when W_u < c_u [J] (rule 4)",
        "c_u_exit" => "Supervisor: leave the upright catch when W_u > c_u_exit [J] (rule 8)",
        "c_r" => "Supervisor: enter the rest catch when W_r < c_r [J] (rule 2)",
        "c_r_exit" => "Supervisor: leave the rest catch when W_r > c_r_exit [J] (rule 6)",
        "c_r_to_u" => "Supervisor: throw up when settled with W_r < c_r_to_u [J] (rule 3)",
        "c_ur_to_r" => "Supervisor: near A_ur within c_ur_to_r [J]: throw down (rules 1, 11)",
        "c_ru_to_r" => "Supervisor: near A_ru within c_ru_to_r [J]: throw down (rules 1, 11)",
        "t_r_to_u" => "Supervisor: throw-up timeout [s] (rule 7)",
        "t_ur_to_r" => "Supervisor: throw-down timeout from A_ur [s] (rule 5)",
        "t_ru_to_r" => "Supervisor: throw-down timeout from A_ru [s] (rule 5)",
        "t_reset" => "Supervisor: no progress for t_reset [s]: recalibrate (rule 10)",
        "t_calib" => "Supervisor: calibration length [s] (rule 9)",
        "energy_removal_gain" => "kappa_e: lambda of u = -lambda * dphi1 (controller.energy_removal_gain)",
        "q" => "Catch LQR state weights diag(Q) of kappa_u and kappa_r (gains recomputed off the loop, swapped at a sample boundary)",
        "r" => "Catch LQR input weight R of kappa_u and kappa_r (gains recomputed off the loop)",
        "torque_limit" => "Torque limit the controller clips its laws to [N·m] (lowering only)",
        "kind" => "Observer kind",
        "pole" => "Finite-difference observer: filter pole omega [rad/s]",
        "epsilon" => "High-gain observer: epsilon (error poles at lambda/epsilon)",
        "h_p" => "High-gain observer: h_p per joint",
        "h_v" => "High-gain observer: h_v per joint",
        _ => "",
    };
    if d.is_empty() {
        format!("controller.{name} (see docs/configuration.md)")
    } else {
        d.to_string()
    }
}

// ---------------------------------------------------------------------------------------------
// The services.

type Srv<Req, Resp> = Server<Req, Resp>;

/// The six parameter services of one node and its /parameter_events writer.
pub struct Servers {
    get: Srv<ri::GetParametersRequest, ri::GetParametersResponse>,
    types: Srv<ri::GetParameterTypesRequest, ri::GetParameterTypesResponse>,
    set: Srv<ri::SetParametersRequest, ri::SetParametersResponse>,
    atomic: Srv<ri::SetParametersRequest, ri::SetParametersAtomicallyResponse>,
    list: Srv<ri::ListParametersRequest, ri::ListParametersResponse>,
    describe: Srv<ri::DescribeParametersRequest, ri::DescribeParametersResponse>,
    events: Publisher<raw::ParameterEvent>,
}

/// QoS of service requests and replies (ROS's services default: reliable, volatile, keep
/// last 10).
pub fn service_qos() -> QosProfile {
    QosProfile::publisher_default()
        .reliability_reliable(ros2_client::qos::WhenFull::Wait(Duration::from_millis(20)))
        .durability(ros2_client::qos::Durability::Volatile)
        .history(ros2_client::qos::History::KeepLast { depth: 10 })
}

/// A server of service `fqn/what` of type `pkg/srv/Type` (Enhanced mapping, as ROS 2 over Fast
/// DDS and ros2-client's own parameter services).
pub fn server<Req, Resp>(node: &mut Node, fqn: &str, what: &str, pkg: &str, ty: &str) -> Result<Server<Req, Resp>>
where
    Req: ros2_client::Message + Clone + 'static,
    Resp: ros2_client::Message + 'static,
{
    let name = Name::new(fqn, what).map_err(|e| anyhow!("service name {fqn}/{what}: {e:?}"))?;
    node.create_server(
        ServiceMapping::Enhanced,
        &name,
        &ServiceTypeName::new(pkg, ty),
        service_qos(),
        service_qos(),
    )
    .map_err(|e| anyhow!("cannot create service {fqn}/{what}: {e:?}"))
}

impl Servers {
    pub fn new(ctx: &ros2_client::Context, node: &mut Node, fqn: &str) -> Result<Self> {
        let pkg = "rcl_interfaces";
        let topic = ctx.get_parameter_events_topic();
        Ok(Self {
            get: server(node, fqn, "get_parameters", pkg, "GetParameters")?,
            types: server(node, fqn, "get_parameter_types", pkg, "GetParameterTypes")?,
            set: server(node, fqn, "set_parameters", pkg, "SetParameters")?,
            atomic: server(node, fqn, "set_parameters_atomically", pkg, "SetParametersAtomically")?,
            list: server(node, fqn, "list_parameters", pkg, "ListParameters")?,
            describe: server(node, fqn, "describe_parameters", pkg, "DescribeParameters")?,
            events: node
                .create_publisher(&topic, None)
                .map_err(|e| anyhow!("cannot publish /parameter_events: {e:?}"))?,
        })
    }

    /// Answers every queued request; true if there was any.
    pub fn serve(&self, p: &mut NodeParams) -> bool {
        let mut any = false;
        while let Some((id, req)) = take(&self.get, "get_parameters", &p.fqn) {
            any = true;
            let values = req.names.iter().map(|n| p.get(n).into()).collect();
            reply(&self.get, id, ri::GetParametersResponse { values }, &p.fqn);
        }
        while let Some((id, req)) = take(&self.types, "get_parameter_types", &p.fqn) {
            any = true;
            let values = req
                .names
                .iter()
                .map(|n| ParameterValue::to_parameter_type_raw(&p.get(n)))
                .collect();
            reply(&self.types, id, ri::GetParameterTypesResponse { values }, &p.fqn);
        }
        while let Some((id, req)) = take(&self.list, "list_parameters", &p.fqn) {
            any = true;
            let result = p.list(&req.prefixes, req.depth);
            reply(&self.list, id, ri::ListParametersResponse { result }, &p.fqn);
        }
        while let Some((id, req)) = take(&self.describe, "describe_parameters", &p.fqn) {
            any = true;
            let values = req
                .names
                .iter()
                .map(|n| match p.decls.get(n) {
                    Some(d) => d.descriptor(n),
                    None => raw::ParameterDescriptor {
                        name: n.clone(),
                        r#type: 0,
                        description: String::new(),
                        additional_constraints: String::new(),
                        read_only: false,
                        dynamic_typing: false,
                        floating_point_range: vec![],
                        integer_range: vec![],
                    },
                })
                .collect();
            reply(&self.describe, id, ri::DescribeParametersResponse { values }, &p.fqn);
        }
        while let Some((id, req)) = take(&self.set, "set_parameters", &p.fqn) {
            any = true;
            // Each parameter on its own (ROS semantics); `apply_at` schedules the others.
            let at: Vec<raw::Parameter> = req.parameter.iter().filter(|q| q.name == APPLY_AT).cloned().collect();
            let mut results = Vec::new();
            let mut changed = Vec::new();
            for q in &req.parameter {
                if q.name == APPLY_AT && req.parameter.len() > 1 {
                    results.push(raw::SetParametersResult { successful: true, reason: String::new() });
                    continue;
                }
                let mut one = at.clone();
                one.push(q.clone());
                if q.name == APPLY_AT {
                    one.truncate(1);
                }
                match p.set(&one) {
                    Ok(c) => {
                        changed.extend(c);
                        results.push(raw::SetParametersResult { successful: true, reason: String::new() });
                    }
                    Err(reason) => {
                        warn!("{}: set {} refused: {reason}", p.fqn, q.name);
                        results.push(raw::SetParametersResult { successful: false, reason });
                    }
                }
            }
            reply(&self.set, id, ri::SetParametersResponse { results }, &p.fqn);
            self.event(p, changed);
        }
        while let Some((id, req)) = take(&self.atomic, "set_parameters_atomically", &p.fqn) {
            any = true;
            let result = match p.set(&req.parameter) {
                Ok(c) => {
                    self.event(p, c);
                    raw::SetParametersResult { successful: true, reason: String::new() }
                }
                Err(reason) => {
                    warn!("{}: atomic set refused: {reason}", p.fqn);
                    raw::SetParametersResult { successful: false, reason }
                }
            };
            reply(&self.atomic, id, ri::SetParametersAtomicallyResponse { result }, &p.fqn);
        }
        any
    }

    fn event(&self, p: &NodeParams, changed: Vec<raw::Parameter>) {
        if changed.is_empty() {
            return;
        }
        let ev = raw::ParameterEvent {
            stamp: ros2_client::builtin_interfaces::Time::now(),
            node: p.fqn.clone(),
            new_parameters: vec![],
            changed_parameters: changed,
            deleted_parameters: vec![],
        };
        if let Err(e) = self.events.publish(ev) {
            warn!("{}: /parameter_events: {e:?}", p.fqn);
        }
    }

    /// Announces every declared parameter as new (as rclcpp does when a node declares them).
    pub fn announce(&self, p: &NodeParams) {
        let ev = raw::ParameterEvent {
            stamp: ros2_client::builtin_interfaces::Time::now(),
            node: p.fqn.clone(),
            new_parameters: p
                .decls
                .iter()
                .map(|(n, d)| raw::Parameter { name: n.clone(), value: d.value.clone().into() })
                .collect(),
            changed_parameters: vec![],
            deleted_parameters: vec![],
        };
        if let Err(e) = self.events.publish(ev) {
            warn!("{}: /parameter_events: {e:?}", p.fqn);
        }
    }
}

fn take<Req: ros2_client::Message + Clone + 'static, Resp: ros2_client::Message + 'static>(
    s: &Server<Req, Resp>,
    what: &str,
    fqn: &str,
) -> Option<(ros2_client::service::RmwRequestId, Req)> {
    match s.receive_request() {
        Ok(r) => r,
        Err(e) => {
            warn!("{fqn}: {what} request: {e:?}");
            None
        }
    }
}

fn reply<Req: ros2_client::Message + Clone + 'static, Resp: ros2_client::Message + 'static>(
    s: &Server<Req, Resp>,
    id: ros2_client::service::RmwRequestId,
    r: Resp,
    fqn: &str,
) {
    if let Err(e) = s.send_response(id, r) {
        warn!("{fqn}: service reply: {e:?}");
    }
}

/// Something the service thread polls besides the parameter services (lifecycle, operator
/// services).
pub trait Extra: Send {
    /// Answers what is queued; true if there was anything.
    fn poll(&mut self) -> bool;
    /// The same, with the parameters of the process's nodes at hand (the operator services
    /// post through their mailboxes).
    fn poll_with(&mut self, _nodes: &mut [(NodeParams, Servers)]) -> bool {
        self.poll()
    }
}

/// The service thread of one process.
pub struct ServiceThread {
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl ServiceThread {
    pub fn start(mut nodes: Vec<(NodeParams, Servers)>, mut extras: Vec<Box<dyn Extra>>) -> Result<Self> {
        let stop = Arc::new(AtomicBool::new(false));
        let s = stop.clone();
        for (p, srv) in &nodes {
            srv.announce(p);
        }
        let thread = std::thread::Builder::new()
            .name("params".into())
            .spawn(move || {
                crate::rt::normal_thread();
                while !s.load(Ordering::Relaxed) {
                    let mut any = false;
                    for (p, srv) in nodes.iter_mut() {
                        any |= srv.serve(p);
                        p.report_applied();
                    }
                    for e in extras.iter_mut() {
                        any |= e.poll_with(&mut nodes);
                    }
                    if !any {
                        std::thread::sleep(Duration::from_millis(2));
                    }
                }
                for (p, _) in nodes.iter_mut() {
                    p.report_applied();
                }
            })
            .map_err(|e| anyhow!("cannot start the parameter service thread: {e}"))?;
        Ok(Self { stop, thread: Some(thread) })
    }
}

impl Drop for ServiceThread {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// Declares the parameters of every node of process `proc`, gives the loop nodes their
/// mailboxes and starts the service thread.
pub fn serve(
    setup: &Setup,
    proc: &crate::config::ProcessSpec,
    ep: &mut crate::runner::Endpoints,
    host: &mut crate::runner::Host,
) -> Result<ServiceThread> {
    let mut nodes = Vec::new();
    let mut extras: Vec<Box<dyn Extra>> = Vec::new();
    // The launch's parameter files (validated by the launcher), applied before configure.
    let files = crate::bringup::launch_entries(setup)?;
    for name in &proc.nodes {
        let spec = setup.launch.config.node(name)?;
        let kind = spec.kind;
        let fqn = qualified(setup.namespace(), name);
        let mb = Arc::new(Mailbox::new(setup.lockstep()));
        // Managed nodes (lifecycle_msgs): the controllers and the plant/driver.
        let mut managed = None;
        if crate::bringup::managed(kind) {
            let state = Arc::new(crate::lifecycle::Lifecycle::new());
            let attached = if kind == NodeKind::Plant {
                host.driver = Some(crate::bringup::DriverGate::new(&fqn, setup.scenario.ts, state.clone()));
                true
            } else {
                host.attach_lifecycle(name, state.clone())
            };
            if attached {
                let m = crate::lifecycle::Managed::new(ep.node(name)?, &fqn, state)?;
                managed = Some(if kind == NodeKind::Plant { m.driver() } else { m });
            }
        }
        let mb = if kind == NodeKind::Plant {
            // One mailbox for the plant: live parameters (torque_limit) and operator
            // requests (`hold`), applied at the start of a sample by `services::plant_sample`.
            host.plant_mailbox = Some(mb.clone());
            Some(mb)
        } else {
            host.attach_mailbox(name, mb.clone()).then_some(mb)
        };
        let mut np = NodeParams::of(setup, name, kind, mb, host.nmpc_workspaces(name))?;
        if kind == NodeKind::Controller {
            let schedule = setup.scenario.nmpc_schedule()?;
            if !schedule.is_empty() && host.nmpc_workspaces(name).is_some() {
                np.schedule_nmpc(&schedule)?;
            }
        }
        crate::bringup::apply_files(&files, name, &mut np)?;
        let srv = {
            let ctx = ep.ctx.clone();
            let node = ep.node(name)?;
            Servers::new(&ctx, node, &fqn)?
        };
        if let Some(op) = crate::services::Operator::new(setup, name, kind, &fqn, ep.node(name)?)? {
            extras.push(Box::new(op));
        }
        nodes.push((np, srv));
        if let Some(m) = managed {
            if crate::bringup::by_launcher() {
                info!("{fqn}: lifecycle: unconfigured, waiting for the launcher's configure -> activate");
            } else {
                // Started alone (or restarted): what the launcher does, to the launch's target.
                m.transition(crate::lifecycle::Transition::CONFIGURE, "configure");
                if spec.autostart {
                    m.transition(crate::lifecycle::Transition::ACTIVATE, "activate");
                } else {
                    info!("{fqn}: lifecycle: left inactive (autostart: false)");
                }
            }
            extras.push(Box::new(m));
        }
    }
    ServiceThread::start(nodes, extras)
}

pub fn qualified(ns: &str, name: &str) -> String {
    if ns == "/" {
        format!("/{name}")
    } else {
        format!("{ns}/{name}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use pendubot_core::supervisor::Thresholds;

    fn p(name: &str, v: ParameterValue) -> raw::Parameter {
        raw::Parameter { name: name.into(), value: v.into() }
    }

    fn supervisor(c_basin: Option<f64>) -> (NodeParams, Arc<Mailbox>) {
        let mb = Arc::new(Mailbox::new(true));
        let cfg = SupervisorConfig::default();
        let image = serde_json::to_value(cfg).unwrap();
        let mut out = Vec::new();
        leaves("", &image, &mut Vec::new(), &mut out);
        let mut decls = BTreeMap::new();
        for (n, path, value) in out {
            decls.insert(n.clone(), Decl { value, description: describe_key(&n), constraints: String::new(), read_only: None, float_range: None, int_range: None, key: Some(path) });
        }
        decls.insert("ts".into(), Decl::fixed(double(0.001), "", "fixed"));
        let mut at = Decl::fixed(double(-1.0), "", "");
        at.read_only = None;
        decls.insert(APPLY_AT.into(), at);
        let mut allow = Decl::fixed(ParameterValue::Boolean(false), "", "");
        allow.read_only = None;
        decls.insert(ALLOW_OUTSIDE_DESIGN.into(), allow);
        let np = test_node("/t/supervisor", decls, Owner::Supervisor { cfg, c_basin, allow_outside: false }, 0.001, &mb);
        (np, mb)
    }

    /// A node's parameters over `decls`, as `NodeParams::of` would set them up, for the tests.
    fn test_node(fqn: &str, decls: BTreeMap<String, Decl>, owner: Owner, ts: f64, mb: &Arc<Mailbox>) -> NodeParams {
        NodeParams {
            fqn: fqn.into(),
            decls,
            owner,
            prefix: String::new(),
            ts,
            mailbox: Some(mb.clone()),
            seq: 0,
            waiting: BTreeMap::new(),
            operator_at: None,
        }
    }

    fn driver(max: Option<f64>) -> (NodeParams, Arc<Mailbox>) {
        let mb = Arc::new(Mailbox::new(true));
        let mut decls = BTreeMap::new();
        let mut d = Decl::fixed(double(10.0), "", "");
        d.read_only = None;
        d.key = Some(vec!["torque_limit".into()]);
        decls.insert("torque_limit".into(), d);
        let mut at = Decl::fixed(double(-1.0), "", "");
        at.read_only = None;
        decls.insert(APPLY_AT.into(), at);
        let np = test_node("/t/plant", decls, Owner::Driver { params: DriverParams { torque_limit: 10.0 }, max }, 0.001, &mb);
        (np, mb)
    }

    #[test]
    fn the_driver_limit_is_lowered_always_and_raised_only_within_torque_limit_max() {
        let (mut np, mb) = driver(None);
        let e = np.set(&[p("torque_limit", double(10.5))]).unwrap_err();
        assert_eq!(e, "torque_limit = 10.5: raising the driver's limit (now 10 N·m) is not allowed: the launch config has no plant.torque_limit_max (lowering only); nothing changed");
        assert!(np.set(&[p("torque_limit", double(0.0))]).unwrap_err().contains("expected a limit > 0"));
        assert!(np.set(&[p("torque_limit", double(f64::NAN))]).is_err());
        np.set(&[p("torque_limit", double(6.0)), p(APPLY_AT, double(0.005))]).unwrap();
        assert_eq!(applied_at(&mb, 4), vec![]);
        assert_eq!(applied_at(&mb, 5), vec![LiveChange::DriverLimit(6.0)]);
        // Back to the start value is a raise from 6.
        assert!(np.set(&[p("torque_limit", double(10.0))]).unwrap_err().contains("now 6 N·m"));
        let (mut np, mb) = driver(Some(12.0));
        np.set(&[p("torque_limit", double(12.0))]).unwrap();
        assert_eq!(applied_at(&mb, 0), vec![LiveChange::DriverLimit(12.0)]);
        assert_eq!(
            np.set(&[p("torque_limit", double(12.5))]).unwrap_err(),
            "torque_limit = 12.5: above plant.torque_limit_max = 12 N·m of the launch config; nothing changed"
        );
        assert_eq!(np.get("torque_limit"), double(12.0), "a refused value changes nothing");
    }

    fn applied_at(mb: &Mailbox, k: u64) -> Vec<LiveChange> {
        let mut got = Vec::new();
        mb.start_sample(k, &mut |c| got.push(*c));
        got
    }

    #[test]
    fn a_threshold_takes_effect_at_the_requested_sample() {
        let (mut np, mb) = supervisor(None);
        assert!(applied_at(&mb, 0).is_empty());
        let changed = np
            .set(&[p(APPLY_AT, double(0.5)), p("thresholds.c_u", double(0.05))])
            .unwrap();
        assert_eq!(changed.len(), 1);
        assert_eq!(np.get("thresholds.c_u"), double(0.05));
        for k in 1..500 {
            assert!(applied_at(&mb, k).is_empty(), "sample {k}");
        }
        let got = applied_at(&mb, 500);
        let want = SupervisorConfig { thresholds: Thresholds { c_u: 0.05, ..Default::default() }, ..Default::default() };
        assert_eq!(got, vec![LiveChange::Supervisor(want)]);
        assert_eq!(np.report_applied(), vec![(1, 500)]);
        assert!(applied_at(&mb, 501).is_empty());
    }

    #[test]
    fn without_apply_at_a_change_lands_on_the_next_sample() {
        let (mut np, mb) = supervisor(None);
        applied_at(&mb, 7);
        np.set(&[p("timers.t_calib", ParameterValue::Integer(5))]).unwrap();
        assert_eq!(np.get("timers.t_calib"), double(5.0));
        assert_eq!(applied_at(&mb, 8).len(), 1);
        assert_eq!(np.report_applied(), vec![(1, 8)]);
    }

    #[test]
    fn invalid_values_are_refused_with_the_config_message_and_nothing_changes() {
        let (mut np, mb) = supervisor(Some(0.1));
        let e = np.set(&[p("thresholds.c_u_exit", double(0.05))]).unwrap_err();
        assert_eq!(e, "controller.supervisor.thresholds: c_u_exit = 0.05 must exceed c_u = 0.08 (hysteresis); nothing changed");
        let e = np.set(&[p("timers.t_reset", double(-1.0))]).unwrap_err();
        assert_eq!(e, "controller.supervisor.timers: t_reset = -1: expected a finite duration > 0 [s]; nothing changed");
        let e = np.set(&[p("ts", double(0.002))]).unwrap_err();
        assert_eq!(e, "parameter 'ts' is read-only: fixed; nothing changed");
        let e = np.set(&[p("thresholds.c_u", ParameterValue::String("x".into()))]).unwrap_err();
        assert!(e.starts_with("parameter 'thresholds.c_u' is of type Double, got String"), "{e}");
        let e = np.set(&[p("nope", double(1.0))]).unwrap_err();
        assert_eq!(e, "parameter 'nope' is not declared by /t/supervisor; nothing changed");
        // Atomic: one bad value refuses the good one too.
        let e = np.set(&[p("thresholds.c_r", double(0.3)), p("thresholds.c_u", double(0.0))]).unwrap_err();
        assert!(e.contains("c_u = 0: expected a finite energy > 0 [J]"), "{e}");
        // Outside the verified basin: refused unless forced.
        let e = np.set(&[p("thresholds.c_u", double(0.2))]).unwrap_err();
        assert!(e.contains("outside the design's verified basin"), "{e}");
        assert_eq!(np.get("thresholds.c_r"), double(0.2));
        assert_eq!(np.get("thresholds.c_u"), double(0.08));
        assert!(applied_at(&mb, 1).is_empty());
        np.set(&[p(ALLOW_OUTSIDE_DESIGN, ParameterValue::Boolean(true)), p("thresholds.c_u", double(0.2))]).unwrap();
        assert_eq!(applied_at(&mb, 2).len(), 1);
    }

    #[test]
    fn a_sample_already_processed_or_out_of_order_is_refused() {
        let (mut np, mb) = supervisor(None);
        applied_at(&mb, 100);
        let e = np.set(&[p(APPLY_AT, double(0.1)), p("thresholds.c_r", double(0.3))]).unwrap_err();
        assert_eq!(e, "apply_at: sample 100 has already been processed (the node is at sample 100); nothing changed");
        np.set(&[p(APPLY_AT, double(0.3)), p("thresholds.c_r", double(0.3))]).unwrap();
        let e = np.set(&[p(APPLY_AT, double(0.2)), p("thresholds.c_r", double(0.4))]).unwrap_err();
        assert!(e.starts_with("a change for sample 300 is pending"), "{e}");
        assert_eq!(np.get("thresholds.c_r"), double(0.3));
    }

    #[test]
    fn changes_for_the_same_sample_supersede_each_other() {
        let (mut np, mb) = supervisor(None);
        for i in 0..40 {
            np.set(&[p("timers.t_reset", double(10.0 + i as f64))]).unwrap();
        }
        let got = applied_at(&mb, 0);
        assert_eq!(got.len(), 1);
        let LiveChange::Supervisor(cfg) = got[0] else { panic!("{got:?}") };
        assert_eq!(cfg.timers.t_reset, 49.0);
        assert_eq!(np.report_applied(), vec![(40, 0)]);
        assert!(np.waiting.is_empty());
    }

    /// The node computing the NMPC (unified mode unless `guarded`: the catch mode, where the
    /// design was verified with the NMPC as started).
    fn mpc_node(guarded: bool) -> (NodeParams, Arc<Mailbox>, Arc<Workspaces>) {
        let mb = Arc::new(Mailbox::new(true));
        let store = Arc::new(Workspaces::default());
        let cfg = NmpcConfig::default();
        let laws = LawParams {
            energy_removal_gain: 0.2,
            catch_weights: Default::default(),
            torque_limit: 10.0,
            nmpc: Some(NmpcLive::of(&cfg)),
        };
        let image = serde_json::to_value(laws).unwrap();
        let mut out = Vec::new();
        leaves("", &image, &mut Vec::new(), &mut out);
        let mut decls = BTreeMap::new();
        for (n, path, value) in out {
            decls.insert(n.clone(), Decl { value, description: String::new(), constraints: String::new(), read_only: None, float_range: None, int_range: None, key: Some(path) });
        }
        decls.insert("nmpc.ts".into(), Decl::fixed(double(0.01), "", "fixed for the run"));
        let mut at = Decl::fixed(double(-1.0), "", "");
        at.read_only = None;
        decls.insert(APPLY_AT.into(), at);
        let mut allow = Decl::fixed(ParameterValue::Boolean(false), "", "");
        allow.read_only = None;
        decls.insert(ALLOW_OUTSIDE_DESIGN.into(), allow);
        let np = test_node("/t/mpc_controller", decls, Owner::Controller {
                cfg: ControllerConfig::default(),
                laws,
                params: Params::p1(),
                ts: 0.0005,
                hardware_limit: 10.0,
                nmpc: Some(NmpcOwner { cfg, store: store.clone(), guarded, allow_outside: false }),
            }, 0.0005, &mb);
        (np, mb, store)
    }

    #[test]
    fn an_nmpc_change_is_built_off_the_loop_and_posted_with_its_workspace() {
        let (mut np, mb, store) = mpc_node(false);
        applied_at(&mb, 0);
        let q = vec![300.0, 300.0, 1.0, 200.0, 200.0, 1.0, 1.5];
        np.set(&[p(APPLY_AT, double(1.0)), p("nmpc.swing.q", ParameterValue::DoubleArray(q.clone()))]).unwrap();
        // The terminal weights followed q (none configured).
        assert_eq!(np.get("nmpc.swing.terminal"), ParameterValue::DoubleArray(q.clone()));
        np.set(&[p(APPLY_AT, double(1.0)), p("nmpc.horizon", ParameterValue::Integer(60))]).unwrap();
        // The second request superseded the first (same sample, same kind): its workspace is
        // gone, the second's carries both values.
        assert!(store.take(1).is_none());
        for k in 1..2000 {
            assert!(applied_at(&mb, k).is_empty(), "sample {k}");
        }
        let got = applied_at(&mb, 2000);
        let [LiveChange::Nmpc { cfg, ticket }] = got[..] else { panic!("{got:?}") };
        assert_eq!(ticket, 2);
        assert_eq!(cfg.horizon, 60);
        assert_eq!(cfg.swing.q.to_vec(), q);
        assert_eq!(cfg.swing.terminal, None);
        let n = store.take(2).expect("the workspace built off the loop");
        assert_eq!(n.config(), &cfg);
        assert_eq!(n.trajectory().len(), 61);
        assert_eq!(np.report_applied(), vec![(2, 2000)]);
        // A request of both the laws and the NMPC posts both, each of its kind.
        np.set(&[p("energy_removal_gain", double(0.3)), p("nmpc.switch_radius", double(0.2))]).unwrap();
        let got = applied_at(&mb, 2001);
        assert_eq!(got.len(), 2, "{got:?}");
        assert!(matches!(got[0], LiveChange::Laws { energy_removal_gain, .. } if energy_removal_gain == 0.3));
        assert!(matches!(got[1], LiveChange::Nmpc { cfg, ticket: 4 } if cfg.switch_radius == 0.2 && cfg.horizon == 60));
    }

    #[test]
    fn bad_nmpc_values_are_refused_with_the_config_message() {
        let (mut np, mb, store) = mpc_node(false);
        let cases: [(&str, ParameterValue, &str); 6] = [
            ("nmpc.horizon", ParameterValue::Integer(1), "controller.nmpc.horizon: 1: expected 2..=2000 intervals; nothing changed"),
            ("nmpc.horizon", ParameterValue::Integer(-5), "controller.nmpc.horizon: -5: expected 2..=2000 intervals; nothing changed"),
            ("nmpc.swing.q", ParameterValue::DoubleArray(vec![200.0, 200.0, 1.0, 0.0, 200.0, 1.0, 1.5]),
             "controller.nmpc.swing.q: q[3] = 0, q[4] = 200: expected both > 0 (the cos and sin weights of the link-2 angle: with one of them zero the cost is not positive definite in the link-2 angle at every angle); nothing changed"),
            ("nmpc.balance.r", double(-1.0), "controller.nmpc.balance.r: -1: expected a finite value >= 0; nothing changed"),
            ("nmpc.switch_exit_radius", double(0.1), "controller.nmpc.switch_exit_radius: 0.1: expected a finite value >= switch_radius (0.3); nothing changed"),
            ("nmpc.ts", double(0.02), "parameter 'nmpc.ts' is read-only: fixed for the run; nothing changed"),
        ];
        for (name, v, want) in cases {
            assert_eq!(np.set(&[p(name, v)]).unwrap_err(), want);
        }
        assert_eq!(np.get("nmpc.horizon"), ParameterValue::Integer(100));
        assert!(applied_at(&mb, 0).is_empty());
        assert!((1..20).all(|t| store.take(t).is_none()));
    }

    #[test]
    fn the_catch_nmpc_changes_only_when_forced() {
        let (mut np, mb, _) = mpc_node(true);
        let e = np.set(&[p("nmpc.horizon", ParameterValue::Integer(40))]).unwrap_err();
        assert!(e.starts_with("controller.nmpc: the design's upright-catch basin and thresholds (c_u, c_u_exit) were verified with the NMPC as configured at start"), "{e}");
        assert!(e.ends_with("set allow_outside_design to true (in the same request or before) to force; nothing changed"), "{e}");
        assert_eq!(np.get("nmpc.horizon"), ParameterValue::Integer(100));
        np.set(&[p(ALLOW_OUTSIDE_DESIGN, ParameterValue::Boolean(true)), p("nmpc.horizon", ParameterValue::Integer(40))]).unwrap();
        let got = applied_at(&mb, 0);
        assert!(matches!(got[..], [LiveChange::Nmpc { cfg, .. }] if cfg.horizon == 40), "{got:?}");
    }

    #[test]
    fn operator_requests_take_apply_at_alone_and_never_supersede_other_kinds() {
        let (mut np, mb) = supervisor(None);
        applied_at(&mb, 0);
        // apply_at alone: nothing changes, the next operator request is armed for sample 300.
        assert!(np.set(&[p(APPLY_AT, double(0.3))]).unwrap().is_empty());
        np.set(&[p(APPLY_AT, double(0.3)), p("thresholds.c_r", double(0.3))]).unwrap();
        let r = np.post_operator(LiveChange::Calibrate, None, "calibrate").unwrap();
        assert_eq!(r, "calibrate: takes effect at sample 300 (t = 0.3000 s)");
        for k in 1..300 {
            assert!(applied_at(&mb, k).is_empty(), "sample {k}");
        }
        // Both at 300, in request order: the threshold change is not replaced by the calibrate.
        let got = applied_at(&mb, 300);
        assert_eq!(got.len(), 2, "{got:?}");
        assert!(matches!(got[0], LiveChange::Supervisor(_)));
        assert_eq!(got[1], LiveChange::Calibrate);
        // Disarmed: the next one lands on the next sample; a past sample is refused.
        np.post_operator(LiveChange::Calibrate, None, "calibrate").unwrap();
        assert_eq!(applied_at(&mb, 301), vec![LiveChange::Calibrate]);
        let e = np.set(&[p(APPLY_AT, double(0.1))]).unwrap_err();
        assert!(e.contains("sample 100 has already been processed (the node is at sample 301)"), "{e}");
    }

    #[test]
    fn list_follows_rclcpp() {
        let (np, _) = supervisor(None);
        let all = np.list(&[], 0);
        assert!(all.names.contains(&"thresholds.c_u".to_string()));
        assert!(all.prefixes.contains(&"timers".to_string()));
        let t = np.list(&["timers".into()], 0);
        assert_eq!(t.names, ["timers.t_calib", "timers.t_r_to_u", "timers.t_reset", "timers.t_ru_to_r", "timers.t_ur_to_r"]);
        let top = np.list(&[], 1);
        assert_eq!(top.names, [ALLOW_OUTSIDE_DESIGN, APPLY_AT, "ts"]);
    }
}
