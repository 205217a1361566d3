//! Bring-up of a launch through the ROS 2 lifecycle, the driver as a managed node, and the
//! parameter files of a launch config.
//!
//! - **Who brings the managed nodes up.** The managed nodes are the plant/driver and the
//!   controllers. A process started by `pendubot launch` gets [`MODE_ENV`]` = launcher`: its
//!   managed nodes start *unconfigured* and the launcher calls `configure` then `activate` on
//!   each of them over their `change_state` services (what `ros2 lifecycle set` does, so a
//!   `ros2 lifecycle get` user sees the same states), controllers first, the driver last; a
//!   node whose launch-config key `autostart` is false is configured and left inactive. Once
//!   every transition succeeded the launcher creates the file named by [`READY_ENV`]; the plant
//!   waits for it before sample 0, so in lockstep the run is the offline run. A refused
//!   transition (or a node that never answers) stops the launch with the reason.
//!   A process started otherwise (`pendubot node`, `pendubot container`, or a process the
//!   launcher restarted: [`MODE_ENV`]` = self`) brings its own managed nodes to the launch's
//!   target state at start (configure, then activate unless `autostart: false`).
//! - **The managed driver** ([`DriverGate`]): at the start of each sample the plant loop applies
//!   the live changes due (its `torque_limit`) and reads its lifecycle state (one atomic). Not
//!   active → the safety layer's safe torque for that sample ([`crate::driver::Safety::gate`]);
//!   in lockstep the sim still steps and the controllers still answer, so the run stays
//!   deterministic. Every change of state is logged with the sample it took effect at.
//! - **Parameter files** (`parameters: [file.yaml, ...]` in the launch config): the YAML
//!   `pendubot param dump` / `ros2 param dump` writes (`/ns/node: ros__parameters: {...}`; keys
//!   may also be the node's base name or `/**`). Validated when the launch is set up (an
//!   unknown node or parameter, a read-only value other than the configuration's, a value the
//!   live `param set` would refuse: an error naming the file and the key path), applied when
//!   each node starts — before it is configured — to take effect at sample 0.

use crate::config::NodeKind;
use crate::driver::Safety;
use crate::graph::Setup;
use crate::lifecycle::{
    state_label, ChangeStateRequest, ChangeStateResponse, Empty, GetStateResponse, Lifecycle,
    State, Transition,
};
use crate::params::{Mailbox, NodeParams, APPLY_AT};
use anyhow::{anyhow, bail, Context as _, Result};
use ros2_client::parameters::{raw, ParameterValue};
use ros2_client::service::{Client, ServiceMapping};
use ros2_client::{Name, ServiceTypeName};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};
use tracing::info;

/// Set by the launcher on the processes it starts: `launcher` (wait for the launcher's
/// configure → activate) or `self` (a restarted process: bring yourself up).
pub const MODE_ENV: &str = "PENDUBOT_LIFECYCLE";
/// The file the launcher creates once every managed node reached its target state.
pub const READY_ENV: &str = "PENDUBOT_LIFECYCLE_READY";

/// Whether the launcher drives this process's lifecycle transitions.
pub fn by_launcher() -> bool {
    std::env::var(MODE_ENV).is_ok_and(|v| v == "launcher")
}

/// Plant, before sample 0: in a launch whose launcher drives the lifecycle, waits until it
/// reports every managed node up (at most `timeout`). Returns false when `stop` was raised.
pub fn wait_for_bringup(timeout: Duration, stop: &AtomicBool) -> Result<bool> {
    if !by_launcher() {
        return Ok(true);
    }
    let Some(file) = std::env::var_os(READY_ENV).filter(|f| !f.is_empty()) else {
        return Ok(true);
    };
    let file = PathBuf::from(file);
    let t0 = Instant::now();
    while !file.exists() {
        if stop.load(Ordering::Relaxed) {
            return Ok(false);
        }
        if t0.elapsed() > timeout {
            bail!(
                "the launcher did not bring the managed nodes up within {:.1} s (no {}): see the launcher's lifecycle lines",
                timeout.as_secs_f64(),
                file.display()
            );
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    info!(
        "lifecycle: the launcher brought every managed node up after {:.2} s: starting at sample 0",
        t0.elapsed().as_secs_f64()
    );
    Ok(true)
}

/// Whether a node of `kind` is a managed (lifecycle) node.
pub fn managed(kind: NodeKind) -> bool {
    matches!(kind, NodeKind::Plant | NodeKind::Controller)
}

// ---------------------------------------------------------------------------------------------
// The managed driver.

/// The driver's lifecycle state and live parameters, read by the plant loop.
pub struct DriverGate {
    fqn: String,
    ts: f64,
    state: Arc<Lifecycle>,
    was_active: Option<bool>,
    /// (sample, became active) of every change the loop saw (pre-allocated; the log has all).
    pub transitions: u64,
}

impl DriverGate {
    pub fn new(fqn: &str, ts: f64, state: Arc<Lifecycle>) -> Self {
        Self {
            fqn: fqn.into(),
            ts,
            state,
            was_active: None,
            transitions: 0,
        }
    }

    /// At the start of sample `k` (after `services::plant_sample` applied the live changes due:
    /// torque limit, hold): whether the driver is active for this sample. A change of state is logged
    /// with its sample (outside the allocation-counted sections of the loop).
    pub fn start_sample(&mut self, k: u64) -> bool {
        let active = self.state.active();
        if self.was_active != Some(active) {
            if self.was_active.is_some() || !active {
                self.transitions += u64::from(self.was_active.is_some());
                info!(
                    "{}: lifecycle: driver {} from sample {k} (t = {:.4} s){}",
                    self.fqn,
                    state_label(self.state.state()),
                    k as f64 * self.ts,
                    if active {
                        ": applying the controllers' commands"
                    } else {
                        ": applying the safe torque"
                    }
                );
            }
            self.was_active = Some(active);
        }
        active
    }

    /// The exit line's part.
    pub fn summary(&self, safety: &Safety) -> String {
        format!(
            "{}: lifecycle: {} at the end, {} transition(s) during the run, {} sample(s) inactive (safe torque), torque limit {} N·m at the end",
            self.fqn,
            state_label(self.state.state()),
            self.transitions,
            safety.counters.inactive,
            safety.limit()
        )
    }
}

// ---------------------------------------------------------------------------------------------
// Parameter files.

fn from_yaml(v: &serde_yaml::Value) -> Option<ParameterValue> {
    use serde_yaml::Value as Y;
    Some(match v {
        Y::Bool(b) => ParameterValue::Boolean(*b),
        Y::Number(n) if n.is_i64() => ParameterValue::Integer(n.as_i64()?),
        Y::Number(n) => ParameterValue::Double(n.as_f64()?),
        Y::String(s) => ParameterValue::String(s.clone()),
        Y::Sequence(a) if a.is_empty() => ParameterValue::StringArray(vec![]),
        Y::Sequence(a) if a.iter().all(|x| x.is_bool()) => {
            ParameterValue::BooleanArray(a.iter().filter_map(|x| x.as_bool()).collect())
        }
        Y::Sequence(a) if a.iter().all(|x| x.is_i64()) => {
            ParameterValue::IntegerArray(a.iter().filter_map(|x| x.as_i64()).collect())
        }
        Y::Sequence(a) if a.iter().all(|x| x.is_number()) => {
            ParameterValue::DoubleArray(a.iter().filter_map(|x| x.as_f64()).collect())
        }
        Y::Sequence(a) if a.iter().all(|x| x.is_string()) => ParameterValue::StringArray(
            a.iter()
                .filter_map(|x| x.as_str().map(str::to_string))
                .collect(),
        ),
        _ => return None,
    })
}

/// One node entry of a parameter file.
#[derive(Debug, Clone)]
pub struct FileEntry {
    /// The file (as resolved).
    pub file: PathBuf,
    /// The entry's key (`/pendubot/supervisor`, `supervisor` or `/**`).
    pub key: String,
    /// (dotted parameter name, value).
    pub values: Vec<(String, ParameterValue)>,
}

/// Reads a `ros2 param dump` document.
pub fn read_file(path: &Path) -> Result<Vec<FileEntry>> {
    use serde_yaml::Value as Y;
    let text = crate::files::read(path)?;
    let doc: Y = serde_yaml::from_str(&text)
        .map_err(|e| anyhow!("{}: not YAML: {e}", path.display()))?;
    let Y::Mapping(m) = doc else {
        bail!(
            "{}: expected a mapping of node names to {{ros__parameters: ...}} (the `ros2 param dump` layout)",
            path.display()
        );
    };
    let mut out = Vec::new();
    for (k, v) in &m {
        let key = k
            .as_str()
            .ok_or_else(|| anyhow!("{}: a node key is not a string: {k:?}", path.display()))?;
        let Some(params) = v.get("ros__parameters") else {
            bail!("{}: {key}: expected the key ros__parameters", path.display());
        };
        if let Y::Mapping(inner) = v {
            if let Some(other) = inner
                .keys()
                .find(|x| x.as_str() != Some("ros__parameters"))
            {
                bail!(
                    "{}: {key}.{}: unknown key (expected only ros__parameters)",
                    path.display(),
                    other.as_str().unwrap_or("?")
                );
            }
        }
        let mut values = Vec::new();
        fn walk(
            file: &Path,
            key: &str,
            prefix: &str,
            v: &Y,
            out: &mut Vec<(String, ParameterValue)>,
        ) -> Result<()> {
            match v {
                Y::Mapping(m) => {
                    for (k, v) in m {
                        let k = k.as_str().ok_or_else(|| {
                            anyhow!("{}: {key}.ros__parameters.{prefix}: a non-string key", file.display())
                        })?;
                        let name = if prefix.is_empty() {
                            k.to_string()
                        } else {
                            format!("{prefix}.{k}")
                        };
                        walk(file, key, &name, v, out)?;
                    }
                }
                other => out.push((
                    prefix.to_string(),
                    from_yaml(other).ok_or_else(|| {
                        anyhow!(
                            "{}: {key}.ros__parameters.{prefix}: unsupported value {other:?}",
                            file.display()
                        )
                    })?,
                )),
            }
            Ok(())
        }
        walk(path, key, "", params, &mut values)?;
        out.push(FileEntry {
            file: path.to_path_buf(),
            key: key.to_string(),
            values,
        });
    }
    Ok(out)
}

/// Every entry of the launch's parameter files, in file order.
pub fn launch_entries(setup: &Setup) -> Result<Vec<FileEntry>> {
    let mut out = Vec::new();
    for f in &setup.launch.config.parameters {
        let path = setup.launch.resolve_path(f);
        out.extend(read_file(&path).with_context(|| {
            format!(
                "{}: parameters: {f}",
                setup.launch.path.display()
            )
        })?);
    }
    Ok(out)
}

/// Whether entry key `key` names node `name` (fully qualified `fqn`).
fn names(key: &str, name: &str, fqn: &str) -> bool {
    key == "/**" || key == fqn || key == name
}

/// The request that sets the entries of `entries` for node `name` on its parameters `np`:
/// unchanged values are left out; read-only ones must equal the configuration; the changes are
/// scheduled for sample 0 (`apply_at`). Errors name the file and key path.
pub fn request_for(
    entries: &[FileEntry],
    name: &str,
    np: &NodeParams,
) -> Result<Vec<raw::Parameter>> {
    let mut req = Vec::new();
    for e in entries.iter().filter(|e| names(&e.key, name, &np.fqn)) {
        for (p, v) in &e.values {
            let at = || format!("{}: {}.ros__parameters.{p}", e.file.display(), e.key);
            if p == APPLY_AT {
                continue;
            }
            let Some(d) = np.decls.get(p) else {
                if e.key == "/**" {
                    // `/**` applies to every node: only the nodes that declare it.
                    continue;
                }
                bail!("{}: not a parameter of {} (pendubot param list {name})", at(), np.fqn);
            };
            let same = match (&d.value, v) {
                (ParameterValue::Double(a), ParameterValue::Integer(b)) => *a == *b as f64,
                (a, b) => a == b,
            };
            if same {
                continue;
            }
            if let Some(why) = &d.read_only {
                bail!(
                    "{}: read-only parameter: {} differs from the configuration's {} ({why})",
                    at(),
                    crate::params::show(v),
                    crate::params::show(&d.value)
                );
            }
            req.retain(|q: &raw::Parameter| q.name != *p);
            req.push(raw::Parameter {
                name: p.clone(),
                value: v.clone().into(),
            });
        }
    }
    if !req.is_empty() {
        req.push(raw::Parameter {
            name: APPLY_AT.into(),
            value: ParameterValue::Double(0.0).into(),
        });
    }
    Ok(req)
}

/// Where each request entry came from, for an error of the set as a whole.
fn origin(entries: &[FileEntry], name: &str, fqn: &str) -> String {
    let files: Vec<String> = entries
        .iter()
        .filter(|e| names(&e.key, name, fqn))
        .map(|e| format!("{}: {}", e.file.display(), e.key))
        .collect();
    files.join(", ")
}

/// Applies the launch's parameter files to node `name` (before it is configured): the
/// changes take effect at sample 0.
pub fn apply_files(entries: &[FileEntry], name: &str, np: &mut NodeParams) -> Result<()> {
    let req = request_for(entries, name, np)?;
    if req.is_empty() {
        return Ok(());
    }
    np.set(&req).map_err(|why| {
        anyhow!(
            "{}: {}.ros__parameters: {why}",
            origin(entries, name, &np.fqn),
            np.fqn
        )
    })?;
    info!(
        "{}: {} parameter(s) from the launch's parameter files, in effect from sample 0",
        np.fqn,
        req.len() - 1
    );
    Ok(())
}

/// Validates the launch's parameter files (called when a launch is set up): every entry
/// names a node of the launch, every parameter is declared, read-only values equal the
/// configuration's, and the live checks accept the values.
pub fn validate_files(setup: &Setup) -> Result<()> {
    let entries = launch_entries(setup)?;
    if entries.is_empty() {
        return Ok(());
    }
    let cfg = &setup.launch.config;
    for e in &entries {
        let known = e.key == "/**"
            || cfg
                .nodes
                .keys()
                .any(|n| names(&e.key, n, &crate::params::qualified(setup.namespace(), n)));
        if !known {
            bail!(
                "{}: {}: no node of this launch has that name (nodes: {})",
                e.file.display(),
                e.key,
                cfg.nodes.keys().cloned().collect::<Vec<_>>().join(", ")
            );
        }
    }
    for (name, spec) in &cfg.nodes {
        let mb = Arc::new(Mailbox::new(true));
        let mut np = NodeParams::of(setup, name, spec.kind, Some(mb), None)?;
        apply_files(&entries, name, &mut np)?;
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// The launcher's side.

struct Target {
    name: String,
    fqn: String,
    autostart: bool,
    change: Client<ChangeStateRequest, ChangeStateResponse>,
    get: Client<Empty, GetStateResponse>,
}

fn call<Req, Resp>(
    c: &Client<Req, Resp>,
    req: Req,
    wait: Duration,
) -> Result<Option<Resp>>
where
    Req: ros2_client::Message + Clone + 'static,
    Resp: ros2_client::Message + 'static,
{
    let id = c
        .send_request(req)
        .map_err(|e| anyhow!("request: {e:?}"))?;
    let t0 = Instant::now();
    while t0.elapsed() < wait {
        match c.receive_response() {
            Ok(Some((rid, resp))) if rid == id => return Ok(Some(resp)),
            Ok(_) => std::thread::sleep(Duration::from_millis(5)),
            Err(e) => bail!("reply: {e:?}"),
        }
    }
    Ok(None)
}

impl Target {
    fn state(&self, wait: Duration) -> Result<Option<u8>> {
        Ok(call(&self.get, Empty::default(), wait)
            .with_context(|| format!("{}/get_state", self.fqn))?
            .map(|r| r.current_state.id))
    }

    /// The node's state, asked again until it answers (a request or its reply can be lost on
    /// the bus: an unanswered get_state is not "some other state") or `deadline` passes.
    fn known_state(&self, deadline: Instant) -> Result<u8> {
        loop {
            if let Some(s) = self.state(Duration::from_secs(1))? {
                return Ok(s);
            }
            if Instant::now() > deadline {
                bail!("lifecycle: {} did not answer get_state in time", self.fqn);
            }
        }
    }

    /// Runs `transition` (id, label) to `goal`; a lost request is detected with get_state (a
    /// change_state request is never sent twice for a transition that happened).
    fn transition(&self, id: u8, label: &str, goal: u8, deadline: Instant) -> Result<()> {
        loop {
            let req = ChangeStateRequest {
                transition: Transition {
                    id,
                    label: label.into(),
                },
            };
            let r = call(&self.change, req, Duration::from_secs(2))
                .with_context(|| format!("{}/change_state", self.fqn))?;
            if let Some(ChangeStateResponse { success: true }) = r {
                return Ok(());
            }
            // No reply, or a refusal: what state is the node in? (A reply lost after the
            // transition happened is a success; a resent request for it would be refused.)
            let now = self.known_state(deadline)?;
            match r {
                _ if now == goal => return Ok(()),
                Some(ChangeStateResponse { success: false }) => bail!(
                    "lifecycle: {label} of {} refused (its state is {}): see the node's log lines",
                    self.fqn,
                    state_label(now)
                ),
                _ => {}
            }
            if Instant::now() > deadline {
                bail!(
                    "lifecycle: {} did not answer {label} (change_state) in time",
                    self.fqn
                );
            }
        }
    }
}

/// The launcher's bring-up: configure every managed node of the launch (controllers first,
/// the driver last), then activate those with `autostart` (the driver last). `log` gets a line
/// per transition. Errors say which node refused or did not answer.
pub fn bring_up(config: &Path, log: &dyn Fn(String), stop: &AtomicBool) -> Result<()> {
    let setup = Setup::load(config)?;
    let cfg = &setup.launch.config;
    let mut net = setup.network.clone();
    net.security = crate::security::for_tool(Some(&setup.launch), None, "tools")?;
    let ctx = crate::dds::context(&net)?;
    let mut node = crate::dds::tool_node(&ctx, "launch")?;
    let mut order: Vec<(&String, &crate::config::NodeSpec)> = cfg
        .nodes
        .iter()
        .filter(|(_, s)| managed(s.kind))
        .collect();
    order.sort_by_key(|(_, s)| s.kind == NodeKind::Plant);
    let qos = crate::params::service_qos;
    let mut targets = Vec::new();
    for (name, spec) in order {
        let fqn = crate::params::qualified(setup.namespace(), name);
        let client = |what: &str, ty: &str| -> Result<Name> {
            let _ = ty;
            Name::new(&fqn, what).map_err(|e| anyhow!("service name {fqn}/{what}: {e:?}"))
        };
        let change = node
            .create_client(
                ServiceMapping::Enhanced,
                &client("change_state", "ChangeState")?,
                &ServiceTypeName::new("lifecycle_msgs", "ChangeState"),
                qos(),
                qos(),
            )
            .map_err(|e| anyhow!("cannot create a client of {fqn}/change_state: {e:?}"))?;
        let get = node
            .create_client(
                ServiceMapping::Enhanced,
                &client("get_state", "GetState")?,
                &ServiceTypeName::new("lifecycle_msgs", "GetState"),
                qos(),
                qos(),
            )
            .map_err(|e| anyhow!("cannot create a client of {fqn}/get_state: {e:?}"))?;
        targets.push(Target {
            name: name.clone(),
            fqn,
            autostart: spec.autostart,
            change,
            get,
        });
    }
    let wait = Duration::from_secs_f64(cfg.plant.startup_timeout_s);
    // Every node answers get_state (it runs, and our clients matched its servers).
    let t0 = Instant::now();
    for t in &targets {
        loop {
            if stop.load(Ordering::Relaxed) {
                bail!("lifecycle: stopped during bring-up");
            }
            match t.state(Duration::from_millis(500))? {
                Some(s) => {
                    log(format!(
                        "launch: lifecycle: {} is {} [{s}]",
                        t.fqn,
                        state_label(s)
                    ));
                    break;
                }
                None if t0.elapsed() > wait => bail!(
                    "lifecycle: {} did not answer get_state within {:.1} s (plant.startup_timeout_s): not started?",
                    t.fqn,
                    wait.as_secs_f64()
                ),
                None => {}
            }
        }
    }
    // Its change_state server may match a moment after get_state.
    std::thread::sleep(Duration::from_millis(300));
    let deadline = Instant::now() + wait;
    for t in &targets {
        if t.known_state(deadline)? == State::UNCONFIGURED {
            t.transition(Transition::CONFIGURE, "configure", State::INACTIVE, deadline)?;
            log(format!("launch: lifecycle: {}: configure -> inactive", t.fqn));
        }
    }
    for t in targets.iter().filter(|t| t.autostart) {
        if t.known_state(deadline)? == State::INACTIVE {
            t.transition(Transition::ACTIVATE, "activate", State::ACTIVE, deadline)?;
            log(format!("launch: lifecycle: {}: activate -> active", t.fqn));
        }
    }
    // Every node at its target state, confirmed, before the plant may start sample 0.
    for t in &targets {
        let goal = if t.autostart { State::ACTIVE } else { State::INACTIVE };
        let s = t.known_state(deadline)?;
        if s != goal {
            bail!(
                "lifecycle: {} is {} after the bring-up, expected {}",
                t.fqn,
                state_label(s),
                state_label(goal)
            );
        }
    }
    for t in targets.iter().filter(|t| !t.autostart) {
        log(format!(
            "launch: lifecycle: {} ({}) left inactive (autostart: false)",
            t.fqn, t.name
        ));
    }
    Ok(())
}
