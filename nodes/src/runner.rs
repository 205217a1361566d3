//! One node runner for every process of the graph.
//!
//! Every loop node (observer, supervisor, controllers) is a [`Stage`]: one loop topic in, one
//! loop sample out of `step`. A [`Host`] runs the stages of one process — a node alone, or a
//! container of several (as a ROS 2 component container) — and owns what the hand-written loops
//! each repeated: the subscriptions, the duplicate cache (a re-published sample is answered from
//! cache, never stepped twice), statistics and `/diagnostics`.
//!
//! Passing: a sample whose consumer is in the same process is handed over in-process,
//! synchronously, as a plain `Copy` value (no DDS, no allocation). Every topic is still
//! published on DDS so tools and foreign peers see the same graph: synchronously from the loop
//! thread when a node of another process consumes it on the loop, otherwise (real time) from the
//! process's *mirror* thread (a bounded queue; the loop never waits for it) or (lockstep, not
//! timed) from the loop thread too, at the loop's pace. The plant/driver loop
//! (`plant_node.rs`) is the clock of the process that hosts it and drives the host.

use crate::config::{NodeKind, ProcessSpec};
use crate::convert;
use crate::dds::{self, topics, Reactor};
use crate::graph::{SampleClock, Setup};
use crate::logging;
use crate::stats::{LatSnap, Latency};
use crate::warn_limited;
use crate::writer_filter::{FilterSnap, WriterFilter};
use anyhow::{anyhow, Result};
use pendubot_core::laws::Law;
use pendubot_core::model::State;
use pendubot_core::stages::Decision;
use pendubot_core::supervisor::Jump;
use pendubot_msgs::diagnostic_msgs::{DiagnosticArray, DiagnosticStatus, KeyValue};
use pendubot_msgs::pendubot_msgs::{
    self as pm, Setpoint, StateEstimate, SupervisorStatus, TorqueCommand,
};
use pendubot_msgs::rosgraph_msgs::Clock;
use pendubot_msgs::sensor_msgs::JointState;
use ros2_client::{Publisher, Subscription};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{sync_channel, Receiver, SyncSender};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};
use tracing::{info, warn};

const IDLE_WAKE: Duration = Duration::from_millis(100);
/// Samples queued for the mirror thread (a few periods; a full queue drops, counted).
const MIRROR_QUEUE: usize = 1024;
/// How often the mirror thread looks at its queue.
const MIRROR_PERIOD: Duration = Duration::from_millis(1);
/// Lockstep: a duplicate input arriving this soon after the node sent its answer is one of the
/// redundant copies (`plant.lockstep_copies`), left unanswered; re-publications come at least
/// `plant.retry_min_s` apart (and the reactor's wait is 1 ms at the least).
const COPY_HOLDOFF: Duration = Duration::from_micros(200);
/// Commands a local plant can receive between two of its ticks.
const INBOX: usize = 256;
pub const JOINTS: [&str; 2] = ["shoulder", "elbow"];

pub fn wall_nanos() -> i64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as i64)
}

/// The loop topics (the ones passed in-process inside a container).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Topic {
    Joints,
    Estimate,
    Status,
    Command,
}

impl Topic {
    /// The node kind publishing it.
    fn producer(self) -> NodeKind {
        match self {
            Self::Joints => NodeKind::Plant,
            Self::Estimate => NodeKind::Observer,
            Self::Status => NodeKind::Supervisor,
            Self::Command => NodeKind::Controller,
        }
    }
    /// Whether a node of `kind` reads it.
    fn consumed_by(self, kind: NodeKind) -> bool {
        matches!(
            (self, kind),
            (Self::Joints, NodeKind::Observer)
                | (Self::Estimate, NodeKind::Supervisor)
                | (Self::Status, NodeKind::Observer)
                | (Self::Status, NodeKind::Controller)
                | (Self::Command, NodeKind::Plant)
        )
    }
    const ALL: [Topic; 4] = [Self::Joints, Self::Estimate, Self::Status, Self::Command];
}

/// One loop sample, as passed in-process (the DDS messages are made from it at the boundary).
#[derive(Debug, Clone, Copy)]
pub enum Sample {
    /// joint_states: raw encoder angles, the torque applied over the previous sample, and the
    /// simulated true state (plant/true_state) where published.
    Joints {
        k: u64,
        y: [f64; 2],
        effort: f64,
        truth: Option<State>,
    },
    /// state_estimate.
    Estimate { k: u64, x_hat: State },
    /// supervisor/status (+ its jumps), with the most recent jump so far.
    Status {
        k: u64,
        d: Decision,
        last_jump: Option<Jump>,
    },
    /// torque_command of the process's node `from` (its index in the host), with the
    /// controller's predicted next torques (real time; NaN-padded, all NaN in lockstep).
    Command {
        k: u64,
        torque: f64,
        law: Option<Law>,
        from: usize,
        horizon: Horizon,
    },
}

/// A command's predicted next torques (`TorqueCommand.horizon`), NaN-padded: a `Copy` value.
pub type Horizon = [f64; pendubot_core::stages::HORIZON];

/// No prediction.
pub const NO_HORIZON: Horizon = [f64::NAN; pendubot_core::stages::HORIZON];

/// The horizon of a received message: its leading finite values, at most [`HORIZON`] of them
/// (a non-finite value ends it; the rest NaN).
///
/// [`HORIZON`]: pendubot_core::stages::HORIZON
pub fn horizon_of(values: &[f64]) -> Horizon {
    let mut h = NO_HORIZON;
    for (slot, v) in h.iter_mut().zip(values.iter()) {
        if !v.is_finite() {
            break;
        }
        *slot = *v;
    }
    h
}

impl Sample {
    pub fn k(&self) -> u64 {
        match *self {
            Self::Joints { k, .. }
            | Self::Estimate { k, .. }
            | Self::Status { k, .. }
            | Self::Command { k, .. } => k,
        }
    }
    pub fn topic(&self) -> Topic {
        match self {
            Self::Joints { .. } => Topic::Joints,
            Self::Estimate { .. } => Topic::Estimate,
            Self::Status { .. } => Topic::Status,
            Self::Command { .. } => Topic::Command,
        }
    }
}

/// A node's core as the runner hosts it: one loop topic in, one sample out.
pub trait Stage: Send {
    /// The loop topic whose samples it steps on.
    fn input(&self) -> Topic;
    /// Loop topics it also reads without stepping (the observer: the calibration offsets of
    /// the supervisor's status).
    fn side_inputs(&self) -> &'static [Topic] {
        &[]
    }
    fn on_side(&mut self, _s: &Sample) {}
    /// Whether it serves this input sample (a controller: one of its laws). A sample it does
    /// not serve ends its stretch (gaps are counted within stretches only).
    fn serves(&mut self, _s: &Sample) -> bool {
        true
    }
    /// Lockstep: whether input sample `k` can be stepped now (the observer needs the status of
    /// k − 1). The host holds the sample until it can (sim time does not advance meanwhile) and
    /// asks again for what it waits on: each arrival of the held sample re-sends this node's
    /// output of k − 1, which downstream nodes answer from their caches (the status of k − 1
    /// among the answers).
    fn ready(&self, _k: u64) -> bool {
        true
    }
    /// Real time: whether new input sample `k`, `age_ns` old on arrival (receive time − the
    /// writer's source timestamp; None in-process), is stepped at all (the supervisor skips
    /// stale estimates, `realtime.stale_s`). A sample not admitted is not stepped, not cached
    /// and counts as missing for the next one.
    fn admit(&mut self, _k: u64, _age_ns: Option<u64>) -> bool {
        true
    }
    /// The new sample's output (None: nothing to publish).
    fn step(&mut self, s: &Sample) -> Option<Sample>;
    /// Whether it takes live targets from the setpoint topic (the node computing the NMPC).
    fn wants_setpoints(&self) -> bool {
        false
    }
    fn on_setpoint(&mut self, _sp: &Setpoint) {}
    /// Said once at exit after the statistics.
    fn finish(&self) {}
    /// Appended to the statistics line at exit.
    fn label(&self) -> String {
        String::new()
    }
    /// A live parameter change, at the start of the sample it takes effect at (computed and
    /// checked off the loop by `params`; must not allocate).
    fn apply(&mut self, _c: &crate::params::LiveChange) {}
    /// The node computing the NMPC: where the parameter thread leaves the controllers it builds
    /// for live reconfigurations (`params`).
    fn nmpc_workspaces(&self) -> Option<std::sync::Arc<crate::mpc_worker::Workspaces>> {
        None
    }
}

/// Per-node statistics (reported on /diagnostics at 1 Hz and at exit).
struct NodeStats {
    /// One-way DDS latency of the input topic (zero-cost in-process samples are not counted).
    hop: Latency,
    /// Time spent in the core stage per sample.
    cost: Latency,
    processed: u64,
    /// Input samples that never arrived (gaps in k; real time only, lockstep re-sends).
    skipped: u64,
    duplicates: u64,
    /// Lockstep: outputs of the previous sample re-sent to recover a lost dependency (the
    /// observer's supervisor status).
    rerequests: u64,
    /// Real time: input samples not admitted (stale on arrival).
    stale: u64,
}

impl NodeStats {
    fn new() -> Self {
        Self {
            hop: Latency::default(),
            cost: Latency::default(),
            processed: 0,
            skipped: 0,
            duplicates: 0,
            rerequests: 0,
            stale: 0,
        }
    }
    fn input(&mut self, hop: Option<u64>, k: u64, last: Option<u64>) {
        if let Some(h) = hop {
            self.hop.record(h);
        }
        if let Some(l) = last {
            self.skipped += k.saturating_sub(l + 1);
        }
    }
    fn snap(&self) -> NodeSnap {
        NodeSnap {
            hop: self.hop.snap(),
            cost: self.cost.snap(),
            processed: self.processed,
            skipped: self.skipped,
            duplicates: self.duplicates,
            rerequests: self.rerequests,
            stale: self.stale,
        }
    }
}

/// What /diagnostics says of a loop node (made in the loop thread without allocating).
#[derive(Debug, Clone, Copy)]
pub struct NodeSnap {
    hop: LatSnap,
    cost: LatSnap,
    processed: u64,
    skipped: u64,
    duplicates: u64,
    rerequests: u64,
    stale: u64,
}

impl NodeSnap {
    fn summary(&self) -> String {
        let mut line = format!(
            "{} samples, input hop latency {}, stage cost {}, skipped {}, duplicates answered {}",
            self.processed,
            self.hop.summary(),
            self.cost.summary(),
            self.skipped,
            self.duplicates
        );
        if self.rerequests > 0 {
            line += &format!(", re-requests {}", self.rerequests);
        }
        if self.stale > 0 {
            line += &format!(", stale on arrival (skipped) {}", self.stale);
        }
        line
    }
}

enum MirrorMsg {
    Sample {
        s: Sample,
        synced: bool,
        fresh: bool,
    },
    NodeDiag {
        node: usize,
        snap: NodeSnap,
        last: bool,
    },
    /// The plant's status (built by the plant's closure from a `Copy` snapshot).
    Plant(crate::plant_node::PlantSnap),
    Stop,
}

/// Sample ↔ message conversions shared by the loop and mirror threads.
#[derive(Clone)]
struct Convert {
    clock: SampleClock,
    namespace: String,
    names: Vec<String>,
    observer_name: String,
}

impl Convert {
    fn joints(&self, k: u64, y: [f64; 2], effort: f64) -> JointState {
        JointState {
            header: self.clock.header(k),
            name: JOINTS.iter().map(|s| s.to_string()).collect(),
            position: y.to_vec(),
            velocity: vec![],
            effort: vec![effort, 0.0],
        }
    }
    fn estimate(&self, k: u64, x_hat: State) -> StateEstimate {
        StateEstimate {
            header: self.clock.header(k),
            sample: k,
            observer: self.observer_name.clone(),
            x_hat,
        }
    }
    fn command(
        &self,
        k: u64,
        torque: f64,
        law: Option<Law>,
        from: usize,
        horizon: &Horizon,
    ) -> TorqueCommand {
        TorqueCommand {
            header: self.clock.header(k),
            sample: k,
            torque,
            source: self.names.get(from).cloned().unwrap_or_default(),
            law: law.map_or(String::new(), |l| l.name().to_string()),
            horizon: horizon.iter().take_while(|v| v.is_finite()).copied().collect(),
        }
    }
}

/// Publishers of the loop topics used from the loop thread (a node of another process
/// consumes them on the loop).
#[derive(Default)]
struct SyncPubs {
    joints: Option<Publisher<JointState>>,
    estimate: Option<Publisher<StateEstimate>>,
    status: Option<Publisher<SupervisorStatus>>,
    /// By host node index.
    commands: Vec<Option<Publisher<TorqueCommand>>>,
    /// Lockstep: second writers of the same topics that send a redundant copy of each sample
    /// (`plant.lockstep_copies`). A second *writer*, because RustDDS coalesces the samples
    /// queued in one writer into one datagram, which one loss would take whole.
    copy: Option<Box<SyncPubs>>,
}

impl SyncPubs {
    /// Publishes `s` (and its redundant copies: lockstep sends each loop sample more than once
    /// so that a random loss rarely costs a re-publication).
    fn publish(&self, c: &Convert, s: &Sample) -> bool {
        let sent = match *s {
            Sample::Joints { k, y, effort, .. } => self.joints.as_ref().is_some_and(|p| {
                dds::send(p, c.joints(k, y, effort), "joint_states");
                true
            }),
            Sample::Estimate { k, x_hat } => self.estimate.as_ref().is_some_and(|p| {
                dds::send(p, c.estimate(k, x_hat), "state_estimate");
                true
            }),
            Sample::Status { k, d, last_jump } => self.status.as_ref().is_some_and(|p| {
                dds::send(
                    p,
                    convert::status(&c.clock, k, &d, last_jump.as_ref()),
                    "supervisor/status",
                );
                true
            }),
            Sample::Command {
                k,
                torque,
                law,
                from,
                horizon,
            } => self
                .commands
                .get(from)
                .and_then(|p| p.as_ref())
                .is_some_and(|p| {
                    dds::send(p, c.command(k, torque, law, from, &horizon), "torque_command");
                    true
                }),
        };
        if let Some(copy) = &self.copy {
            copy.publish(c, s);
        }
        sent
    }
}

/// What the mirror thread publishes (every topic not published from the loop thread).
struct MirrorPubs {
    joints: Option<Publisher<JointState>>,
    clock: Option<Publisher<Clock>>,
    truth: Option<Publisher<JointState>>,
    estimate: Option<Publisher<StateEstimate>>,
    status: Option<Publisher<SupervisorStatus>>,
    jumps: Option<Publisher<pm::Jump>>,
    commands: Vec<Option<Publisher<TorqueCommand>>>,
    /// /diagnostics of each node (by host index) and of the plant.
    diag: Vec<Publisher<DiagnosticArray>>,
    plant_diag: Option<Publisher<DiagnosticArray>>,
    plant_name: String,
    /// Print the jump lines (the supervisor's process).
    print_jumps: bool,
}

/// Publishes what the loop hands over (a thread of its own in real time; inline, on the loop
/// thread, in lockstep).
struct Mirror {
    c: Convert,
    p: MirrorPubs,
    lockstep: bool,
}

/// The mirror thread (real time). It drains its queue every millisecond, so the loop's
/// `try_send` never has a waiting receiver to wake (no syscall on the loop path).
fn mirror_loop(rx: Receiver<MirrorMsg>, mirror: Mirror) {
    crate::rt::normal_thread();
    loop {
        let m = match rx.try_recv() {
            Ok(m) => m,
            Err(std::sync::mpsc::TryRecvError::Empty) => {
                std::thread::sleep(MIRROR_PERIOD);
                continue;
            }
            Err(std::sync::mpsc::TryRecvError::Disconnected) => break,
        };
        if !mirror.handle(m) {
            break;
        }
    }
}

impl Mirror {
    /// Publishes one hand-over; false at the end.
    fn handle(&self, m: MirrorMsg) -> bool {
        let (c, p, lockstep) = (&self.c, &self.p, self.lockstep);
        let diag = |publ: &Publisher<DiagnosticArray>, status: DiagnosticStatus| {
            dds::send(
                publ,
                DiagnosticArray {
                    header: c.clock.header(0),
                    status: vec![status],
                },
                "/diagnostics",
            );
        };
        match m {
            MirrorMsg::Stop => return false,
            MirrorMsg::Sample { s, synced, fresh } => match s {
                Sample::Joints {
                    k,
                    y,
                    effort,
                    truth,
                } => {
                    if let (false, Some(pb)) = (synced, &p.joints) {
                        dds::send(pb, c.joints(k, y, effort), "joint_states");
                    }
                    if let Some(pb) = &p.clock {
                        dds::send(
                            pb,
                            Clock {
                                clock: c.clock.stamp(k),
                            },
                            "/clock",
                        );
                    }
                    if let (Some(x), Some(pb)) = (truth, &p.truth) {
                        let t = JointState {
                            header: c.clock.header(k),
                            name: JOINTS.iter().map(|s| s.to_string()).collect(),
                            position: vec![x[0], x[2]],
                            velocity: vec![x[1], x[3]],
                            effort: vec![effort, 0.0],
                        };
                        dds::send(pb, t, "plant/true_state");
                    }
                }
                Sample::Estimate { k, x_hat } => {
                    if let (false, Some(pb)) = (synced, &p.estimate) {
                        dds::send(pb, c.estimate(k, x_hat), "state_estimate");
                    }
                }
                Sample::Status { k, d, last_jump } => {
                    if let (false, Some(pb)) = (synced, &p.status) {
                        dds::send(
                            pb,
                            convert::status(&c.clock, k, &d, last_jump.as_ref()),
                            "supervisor/status",
                        );
                    }
                    if fresh && p.print_jumps {
                        for j in d.path_jump.iter().chain(d.mode_jump.iter()) {
                            let line = convert::jump_line(j);
                            println!("supervisor: {line}");
                            info!(target: logging::ROSOUT_ONLY, "{line}");
                            if let Some(pb) = &p.jumps {
                                dds::send(pb, convert::jump(&c.clock, k, j), "supervisor/jumps");
                            }
                        }
                    }
                }
                Sample::Command {
                    k,
                    torque,
                    law,
                    from,
                    horizon,
                } => {
                    if let (false, Some(Some(pb))) = (synced, p.commands.get(from)) {
                        dds::send(
                            pb,
                            c.command(k, torque, law, from, &horizon),
                            "torque_command",
                        );
                    }
                }
            },
            MirrorMsg::NodeDiag { node, snap, last } => {
                let Some(pb) = p.diag.get(node) else {
                    return true;
                };
                let kv = |k: &str, v: String| KeyValue {
                    key: k.into(),
                    value: v,
                };
                let mut values = snap.hop.key_values("input_hop_");
                values.extend(snap.cost.key_values("stage_cost_"));
                values.extend([
                    kv("processed", snap.processed.to_string()),
                    kv("skipped", snap.skipped.to_string()),
                    kv("duplicates_answered", snap.duplicates.to_string()),
                    kv("rerequests", snap.rerequests.to_string()),
                    kv("stale_skipped", snap.stale.to_string()),
                    kv("final", last.to_string()),
                ]);
                let status = DiagnosticStatus {
                    level: if snap.skipped > 0 || snap.stale > 0 {
                        DiagnosticStatus::WARN
                    } else {
                        DiagnosticStatus::OK
                    },
                    name: format!("{}/{}", c.namespace, c.names[node]),
                    message: snap.summary(),
                    hardware_id: String::new(),
                    values,
                };
                diag(pb, status);
            }
            MirrorMsg::Plant(snap) => {
                if let Some(pb) = &p.plant_diag {
                    diag(pb, snap.status(&c.namespace, &p.plant_name, lockstep));
                }
            }
        }
        true
    }
}

/// How a node reacts to input sample k, given the last sample it processed.
enum Step {
    New,
    Duplicate,
    Old,
}

fn classify(k: u64, last: Option<u64>) -> Step {
    match last {
        None => Step::New,
        Some(l) if k > l => Step::New,
        Some(l) if k == l => Step::Duplicate,
        _ => Step::Old,
    }
}

struct Hosted {
    idx: usize,
    name: String,
    stage: Box<dyn Stage>,
    stats: NodeStats,
    last: Option<u64>,
    cached: Option<Sample>,
    run_broken: bool,
    pending: Option<(Sample, Option<u64>, Instant)>,
    waited_warned: bool,
    lockstep: bool,
    /// Lockstep: the first input sample offered (a node whose first step is a later sample
    /// joined a run under way: restarted).
    first_seen: Option<u64>,
    /// When this node last sent its output of sample k (fresh or from cache): a copy of an input
    /// arriving within `COPY_HOLDOFF` of it is a redundant copy, not a re-publication.
    last_out: Option<(u64, Instant)>,
    /// Redundant copies of inputs left unanswered.
    copies_dropped: u64,
    /// Real time: the age on arrival of the sample being offered (its own DDS hop, or that of
    /// the DDS sample it was computed from in this process), for [`Stage::admit`].
    arrival_age: Option<u64>,
    /// Live parameter changes for this node (`params`).
    mailbox: Option<std::sync::Arc<crate::params::Mailbox>>,
    /// Managed node (`lifecycle`): steps and publishes only while active.
    lifecycle: Option<std::sync::Arc<crate::lifecycle::Lifecycle>>,
}

impl Hosted {
    /// An input sample; returns the output to emit and whether it is new (not a duplicate).
    ///
    /// Only a new sample is shown to the stage (`serves`): a late duplicate of an older sample
    /// must not end a controller's stretch (that would restart its law: not the offline run).
    fn offer(&mut self, s: Sample, hop: Option<u64>, lockstep: bool) -> Option<(Sample, bool)> {
        if self.lifecycle.as_ref().is_some_and(|l| !l.active()) {
            // Not active: no command (the plant applies its safe torque for these samples).
            self.run_broken = true;
            return None;
        }
        let k = s.k();
        if lockstep && self.first_seen.is_none() {
            self.first_seen = Some(k);
        }
        match classify(k, self.last) {
            Step::Duplicate => {
                let c = self.cached?;
                // (Lockstep only: real time answers every duplicate, e.g. the plant's second
                // publication of sample 0 when its clock starts.)
                if lockstep && self.just_sent(k) {
                    self.copies_dropped += 1;
                    return None;
                }
                self.stats.duplicates += 1;
                self.last_out = Some((k, Instant::now()));
                Some((c, false))
            }
            Step::Old => None,
            Step::New => {
                // Live parameter changes due at this sample, before anything of it is computed
                // (a controller takes them also at samples of laws it does not serve).
                if let Some(mb) = &self.mailbox {
                    let stage = &mut self.stage;
                    mb.start_sample(k, &mut |c| stage.apply(c));
                }
                if !self.stage.serves(&s) {
                    self.run_broken = true;
                    return None;
                }
                if self.pending.as_ref().is_some_and(|(p, _, _)| p.k() > k) {
                    return None;
                }
                if lockstep && !self.stage.ready(k) {
                    if self.pending.as_ref().is_none_or(|(p, _, _)| p.k() < k) {
                        self.pending = Some((s, hop, Instant::now()));
                        self.waited_warned = false;
                    }
                    // What it waits on answers the previous sample: re-send this node's output
                    // of k − 1 (answered from the caches downstream, so nothing runs twice).
                    let again = self.cached.filter(|c| c.k() + 1 == k)?;
                    if self.just_sent(k - 1) {
                        return None;
                    }
                    self.stats.rerequests += 1;
                    self.last_out = Some((k - 1, Instant::now()));
                    return Some((again, false));
                }
                self.pending = None;
                self.process(s, hop)
            }
        }
    }

    /// Whether the output of sample `k` was sent less than `COPY_HOLDOFF` ago.
    fn just_sent(&self, k: u64) -> bool {
        self.last_out
            .is_some_and(|(o, t)| o == k && t.elapsed() < COPY_HOLDOFF)
    }

    fn process(&mut self, s: Sample, hop: Option<u64>) -> Option<(Sample, bool)> {
        let k = s.k();
        if self.lockstep && self.last.is_none() && k > 0 && self.first_seen.is_some_and(|f| f > 0) {
            // Its first step, and the first input it was offered, came after sample 0: the
            // samples before were stepped by a process that is gone (the lockstep plant starts
            // only when the graph answers sample 0, so a node of the launch that was there from
            // the start was offered sample 0, even a controller that serves later samples only).
            warn!(
                "{}: the first input sample is {k}: this node joined a lockstep run under way (restarted) and starts from a fresh state: from here the run is no longer the offline run",
                self.name
            );
        }
        if !self.lockstep && !self.stage.admit(k, self.arrival_age) {
            self.stats.stale += 1;
            return None;
        }
        self.stats
            .input(hop, k, if self.run_broken { None } else { self.last });
        self.run_broken = false;
        let t0 = Instant::now();
        let mut out = self.stage.step(&s)?;
        self.stats.cost.record(t0.elapsed().as_nanos() as u64);
        self.stats.processed += 1;
        if let Sample::Command { from, .. } = &mut out {
            *from = self.idx;
        }
        self.cached = Some(out);
        self.last = Some(k);
        self.last_out = Some((k, Instant::now()));
        Some((out, true))
    }
}

/// A loop-topic subscription of samples produced in another process.
enum DdsIn {
    Joints(Subscription<JointState>),
    Estimate(Subscription<StateEstimate>),
    Status(Subscription<SupervisorStatus>),
    Command(Subscription<TorqueCommand>),
}

type Taken = Option<(Sample, Option<u64>, i64)>;

fn timing(info: &ros2_client::MessageInfo) -> (Option<u64>, i64) {
    let rx = info.received_timestamp().map(|t| t.to_nanos());
    let hop = match (info.source_timestamp(), rx) {
        (Some(s), Some(r)) => Some((r - s.to_nanos()).max(0) as u64),
        _ => None,
    };
    (hop, rx.unwrap_or_else(wall_nanos))
}

impl DdsIn {
    /// The next sample (outer None: none queued; inner None: one that is skipped). Commands
    /// pass `filter` (their writer must be a controller node of the launch); samples that cannot
    /// be read (malformed CDR) are counted in `errors`.
    fn take(
        &self,
        c: &Convert,
        filter: Option<&mut WriterFilter>,
        errors: &mut u64,
    ) -> Option<Taken> {
        let mut next_err = |what: &str, e: &dyn std::fmt::Debug| {
            *errors += 1;
            warn_limited!("reading {what}: {e:?}");
            Some(None)
        };
        macro_rules! next {
            ($sub:expr, $what:expr) => {
                match $sub.take() {
                    Ok(Some(v)) => v,
                    Ok(None) => return None,
                    Err(e) => return next_err($what, &e),
                }
            };
        }
        match self {
            Self::Joints(sub) => {
                let (js, info) = next!(sub, "joint_states");
                let k = c.clock.sample_of(js.header.stamp);
                let (hop, rx) = timing(&info);
                if js.position.len() < 2 {
                    warn_limited!(
                        "joint_states sample {k} has {} positions, expected 2: ignored",
                        js.position.len()
                    );
                    return Some(None);
                }
                let s = Sample::Joints {
                    k,
                    y: [js.position[0], js.position[1]],
                    effort: js.effort.first().copied().unwrap_or(0.0),
                    truth: None,
                };
                Some(Some((s, hop, rx)))
            }
            Self::Estimate(sub) => {
                let (e, info) = next!(sub, "state_estimate");
                let (hop, rx) = timing(&info);
                Some(Some((
                    Sample::Estimate {
                        k: e.sample,
                        x_hat: e.x_hat,
                    },
                    hop,
                    rx,
                )))
            }
            Self::Status(sub) => {
                let (st, info) = next!(sub, "supervisor/status");
                let (hop, rx) = timing(&info);
                match convert::decision(&st, &c.clock) {
                    Ok(d) => Some(Some((
                        Sample::Status {
                            k: st.sample,
                            d,
                            last_jump: None,
                        },
                        hop,
                        rx,
                    ))),
                    Err(e) => {
                        warn_limited!("supervisor/status sample {}: {e}: ignored", st.sample);
                        Some(None)
                    }
                }
            }
            Self::Command(sub) => {
                let (cmd, info) = next!(sub, "torque_command");
                // Commands of this process's own controllers were handed over in-process.
                if c.names.contains(&cmd.source) {
                    return Some(None);
                }
                // Only the writers of the launch's controller nodes drive the motor.
                if let Some(f) = filter {
                    if !f.admit(info.publisher_gid().to_bytes16()) {
                        return Some(None);
                    }
                }
                let (hop, rx) = timing(&info);
                Some(Some((
                    Sample::Command {
                        k: cmd.sample,
                        torque: cmd.torque,
                        law: Law::from_name(&cmd.law),
                        from: usize::MAX,
                        horizon: horizon_of(&cmd.horizon),
                    },
                    hop,
                    rx,
                )))
            }
        }
    }
}

/// A subscription registered with the reactor under `token`.
fn subscribe<M: pendubot_msgs::RosMessage + 'static>(
    node: &mut ros2_client::Node,
    ns: &str,
    t: (&str, dds::QosClass),
    reactor: &Reactor,
    token: usize,
) -> Result<Subscription<M>> {
    let mut s = dds::subscription(node, ns, t)?;
    reactor.register(&mut s, token)?;
    Ok(s)
}

/// A command that reached the process's plant (in-process or over DDS).
#[derive(Debug, Clone, Copy)]
pub struct Received {
    pub k: u64,
    pub torque: f64,
    /// The law the command says it computed (which names its controller node).
    pub law: Option<Law>,
    /// Reception time (wall clock, ns).
    pub rx_wall: i64,
    /// The controller's predicted next torques (real time).
    pub horizon: Horizon,
}

/// The runner of one process.
pub struct Host {
    /// Operator requests for the plant's loop (`services`: the driver's `hold`).
    pub plant_mailbox: Option<std::sync::Arc<crate::params::Mailbox>>,
    pub lockstep: bool,
    /// The process hosts more than one node (lines at exit name their node).
    pub container: bool,
    /// `distributed`, `split`, `single` or `custom`.
    pub layout: &'static str,
    conv: Convert,
    nodes: Vec<Hosted>,
    inputs: Vec<DdsIn>,
    sync: SyncPubs,
    mirror_tx: Option<SyncSender<MirrorMsg>>,
    /// Lockstep: the mirror runs on the loop thread.
    inline: Option<Mirror>,
    mirror: Option<std::thread::JoinHandle<()>>,
    pub reactor: Reactor,
    /// Commands for the local plant, drained by its loop.
    pub inbox: Vec<Received>,
    pub inbox_dropped: u64,
    has_plant: bool,
    /// A node of another process computes commands (the plant may wait for them).
    pub remote_commands: bool,
    /// The plant's filter of DDS commands by writer (a plant with remote controllers).
    pub filter: Option<WriterFilter>,
    /// Loop-topic samples that could not be read (malformed CDR, wrong type under our name).
    pub read_errors: u64,
    /// Real time: the arrival age of the DDS sample being delivered, inherited by what the
    /// local nodes compute from it in-process (a stopped container's backlog is stale all the
    /// way down its chain).
    upstream_age: Option<u64>,
    setpoints: Option<(usize, Subscription<Setpoint>)>,
    pub mirror_dropped: u64,
    last_diag: Instant,
    /// The plant/driver's lifecycle state and live parameters (`bringup`), set by
    /// `params::serve` in the plant's process.
    pub driver: Option<crate::bringup::DriverGate>,
}

/// The DDS side of a process: its context and one ROS 2 node per hosted node (names kept).
pub struct Endpoints {
    // (Fields drop in this order: /rosout, nodes, context.)
    pub rosout: Option<logging::RosoutHandle>,
    pub nodes: Vec<(String, ros2_client::Node)>,
    pub ctx: ros2_client::Context,
}

impl Endpoints {
    pub fn node(&mut self, name: &str) -> Result<&mut ros2_client::Node> {
        self.nodes
            .iter_mut()
            .find(|(n, _)| n == name)
            .map(|(_, n)| n)
            .ok_or_else(|| anyhow!("node {name} is not in this process"))
    }
}

impl Host {
    /// Builds the stages, subscriptions and publishers of process `proc`.
    pub fn new(setup: &Setup, proc: &ProcessSpec, ep: &mut Endpoints) -> Result<Self> {
        let cfg = &setup.launch.config;
        let ns = setup.namespace().to_string();
        let members: Vec<(String, NodeKind)> = proc
            .nodes
            .iter()
            .map(|n| cfg.node(n).map(|s| (n.clone(), s.kind)))
            .collect::<Result<_>>()?;
        let local = |kind_of: &dyn Fn(NodeKind) -> bool| members.iter().any(|(_, k)| kind_of(*k));
        let remote = |kind_of: &dyn Fn(NodeKind) -> bool| {
            cfg.nodes
                .iter()
                .any(|(n, s)| !proc.nodes.contains(n) && kind_of(s.kind))
        };
        let has_plant = local(&|k| k == NodeKind::Plant);
        let plant_name = members
            .iter()
            .find(|(_, k)| *k == NodeKind::Plant)
            .map(|(n, _)| n.clone());
        let mut nodes = Vec::new();
        let mut observer_name = String::new();
        for (name, kind) in &members {
            let stage: Box<dyn Stage> = match kind {
                NodeKind::Plant => continue,
                NodeKind::Observer => {
                    let st = ObserverNode::new(setup)?;
                    observer_name = st.stage.observer_name().to_string();
                    info!("{name}: estimating with the {observer_name} observer");
                    Box::new(st)
                }
                NodeKind::Supervisor => Box::new(SupervisorNode::new(setup)?),
                NodeKind::Controller => {
                    Box::new(ControllerNode::new(setup, name, &cfg.node(name)?.laws)?)
                }
            };
            nodes.push(Hosted {
                idx: nodes.len(),
                name: name.clone(),
                stage,
                stats: NodeStats::new(),
                last: None,
                cached: None,
                run_broken: false,
                pending: None,
                waited_warned: false,
                lockstep: setup.lockstep(),
                first_seen: None,
                last_out: None,
                copies_dropped: 0,
                arrival_age: None,
                mailbox: None,
                lifecycle: None,
            });
        }
        let conv = Convert {
            clock: setup.clock,
            namespace: ns.clone(),
            names: nodes.iter().map(|n| n.name.clone()).collect(),
            observer_name,
        };
        let reactor = Reactor::new()?;
        // Subscriptions: loop topics read here and produced in another process.
        let mut inputs = Vec::new();
        let mut filter = None;
        let ctx = ep.ctx.clone();
        for t in Topic::ALL {
            let reads = local(&|k| t.consumed_by(k));
            if !reads || !remote(&|k| k == t.producer()) {
                continue;
            }
            let reader = members
                .iter()
                .find(|(_, k)| t.consumed_by(*k))
                .map(|(n, _)| n.clone())
                .unwrap_or_default();
            let node = ep.node(&reader)?;
            let token = inputs.len();
            let r = &reactor;
            let input = match t {
                Topic::Joints => {
                    DdsIn::Joints(subscribe(node, &ns, topics::JOINT_STATES, r, token)?)
                }
                Topic::Estimate => {
                    DdsIn::Estimate(subscribe(node, &ns, topics::STATE_ESTIMATE, r, token)?)
                }
                Topic::Status => DdsIn::Status(subscribe(node, &ns, topics::STATUS, r, token)?),
                Topic::Command => {
                    let controllers = cfg
                        .nodes
                        .iter()
                        .filter(|(_, s)| s.kind == NodeKind::Controller)
                        .map(|(n, _)| n.clone())
                        .collect();
                    filter = Some(WriterFilter::new(&ctx, &ns, controllers)?);
                    DdsIn::Command(subscribe(node, &ns, topics::TORQUE_COMMAND, r, token)?)
                }
            };
            inputs.push(input);
        }
        // Publishers: from the loop thread when another process reads the topic on the loop,
        // else from the mirror thread.
        let remote_reader = |t: Topic| remote(&|k| t.consumed_by(k));
        let mut sync = SyncPubs::default();
        let mut mp = MirrorPubs {
            joints: None,
            clock: None,
            truth: None,
            estimate: None,
            status: None,
            jumps: None,
            commands: Vec::new(),
            diag: Vec::new(),
            plant_diag: None,
            plant_name: plant_name.clone().unwrap_or_default(),
            print_jumps: false,
        };
        if let Some(pn) = &plant_name {
            let node = ep.node(pn)?;
            let js = dds::publisher(node, &ns, topics::JOINT_STATES)?;
            if remote_reader(Topic::Joints) {
                sync.joints = Some(js);
            } else {
                mp.joints = Some(js);
            }
            mp.clock = Some(dds::publisher(node, &ns, topics::CLOCK)?);
            if cfg.plant.publish_true_state {
                mp.truth = Some(dds::publisher(node, &ns, topics::TRUE_STATE)?);
            }
            mp.plant_diag = Some(dds::publisher(node, &ns, topics::DIAGNOSTICS)?);
        }
        let mut setpoints = None;
        for h in &nodes {
            let kind = cfg.node(&h.name)?.kind;
            let node = ep.node(&h.name)?;
            mp.diag
                .push(dds::publisher(node, &ns, topics::DIAGNOSTICS)?);
            let mut cmd = None;
            match kind {
                NodeKind::Observer => {
                    let p = dds::publisher(node, &ns, topics::STATE_ESTIMATE)?;
                    if remote_reader(Topic::Estimate) {
                        sync.estimate = Some(p);
                    } else {
                        mp.estimate = Some(p);
                    }
                }
                NodeKind::Supervisor => {
                    let p = dds::publisher(node, &ns, topics::STATUS)?;
                    if remote_reader(Topic::Status) {
                        sync.status = Some(p);
                    } else {
                        mp.status = Some(p);
                    }
                    mp.jumps = Some(dds::publisher(node, &ns, topics::JUMPS)?);
                    mp.print_jumps = true;
                    if !setup.lockstep() {
                        if let Some(pn) = cfg.nodes.iter().find(|(_, s)| s.kind == NodeKind::Plant) {
                            let sub = dds::subscription(node, &ns, topics::DIAGNOSTICS)?;
                            crate::command_watch::spawn(sub, format!("{ns}/{}", pn.0));
                        }
                    }
                }
                NodeKind::Controller => {
                    cmd = Some(dds::publisher(node, &ns, topics::TORQUE_COMMAND)?);
                    if h.stage.wants_setpoints() {
                        let s = dds::subscription::<Setpoint>(node, &ns, topics::SETPOINT)?;
                        setpoints = Some((h.idx, s));
                    }
                }
                NodeKind::Plant => {}
            }
            if remote_reader(Topic::Command) {
                sync.commands.push(cmd);
                mp.commands.push(None);
            } else {
                sync.commands.push(None);
                mp.commands.push(cmd);
            }
        }
        // Lockstep: the writers of the redundant copies (the same topics, the same nodes).
        let copies = if setup.lockstep() {
            cfg.plant.lockstep_copies
        } else {
            1
        };
        let of_kind = |kind: NodeKind| {
            members
                .iter()
                .find(|(_, k)| *k == kind)
                .map(|(n, _)| n.clone())
                .unwrap_or_default()
        };
        for _ in 1..copies {
            let mut c = SyncPubs {
                copy: sync.copy.take(),
                ..SyncPubs::default()
            };
            if sync.joints.is_some() {
                let node = ep.node(&of_kind(NodeKind::Plant))?;
                c.joints = Some(dds::publisher(node, &ns, topics::JOINT_STATES)?);
            }
            if sync.estimate.is_some() {
                let node = ep.node(&of_kind(NodeKind::Observer))?;
                c.estimate = Some(dds::publisher(node, &ns, topics::STATE_ESTIMATE)?);
            }
            if sync.status.is_some() {
                let node = ep.node(&of_kind(NodeKind::Supervisor))?;
                c.status = Some(dds::publisher(node, &ns, topics::STATUS)?);
            }
            for (i, h) in nodes.iter().enumerate() {
                let p = match sync.commands.get(i) {
                    Some(Some(_)) => Some(dds::publisher(
                        ep.node(&h.name)?,
                        &ns,
                        topics::TORQUE_COMMAND,
                    )?),
                    _ => None,
                };
                c.commands.push(p);
            }
            sync.copy = Some(Box::new(c));
        }
        let mirror = Mirror {
            c: conv.clone(),
            p: mp,
            lockstep: setup.lockstep(),
        };
        // Lockstep (not timed) publishes from the loop thread at the loop's pace, as one loop
        // did before containers; real time hands over to the mirror thread.
        let (mirror_tx, inline, thread) = if setup.lockstep() {
            (None, Some(mirror), None)
        } else {
            let (tx, rx) = sync_channel(MIRROR_QUEUE);
            let t = std::thread::Builder::new()
                .name("dds-mirror".into())
                .spawn(move || mirror_loop(rx, mirror))
                .map_err(|e| anyhow!("cannot start the DDS mirror thread: {e}"))?;
            (Some(tx), None, Some(t))
        };
        Ok(Self {
            plant_mailbox: None,
            lockstep: setup.lockstep(),
            container: members.len() > 1,
            layout: cfg.layout_name(),
            conv,
            nodes,
            inputs,
            sync,
            mirror_tx,
            inline,
            mirror: thread,
            reactor,
            inbox: Vec::with_capacity(INBOX),
            inbox_dropped: 0,
            has_plant,
            remote_commands: has_plant && remote(&|k| k == NodeKind::Controller),
            filter,
            read_errors: 0,
            upstream_age: None,
            setpoints,
            mirror_dropped: 0,
            last_diag: Instant::now(),
            driver: None,
        })
    }

    /// Hands over to the mirror: inline in lockstep; in real time without waiting (a full queue
    /// drops, counted) unless `must` (jumps, final diagnostics), which yields until there is
    /// room (no allocation, unlike a blocking send's first waiter registration).
    fn to_mirror(&mut self, mut m: MirrorMsg, must: bool) {
        if let Some(mirror) = &self.inline {
            mirror.handle(m);
            return;
        }
        let Some(tx) = &self.mirror_tx else {
            return;
        };
        loop {
            match tx.try_send(m) {
                Ok(()) => return,
                Err(std::sync::mpsc::TrySendError::Full(back)) if must => {
                    m = back;
                    std::thread::yield_now();
                }
                Err(_) => {
                    self.mirror_dropped += 1;
                    return;
                }
            }
        }
    }

    /// Hands live parameter changes of hosted node `name` to its loop through `mb`.
    pub fn attach_mailbox(&mut self, name: &str, mb: std::sync::Arc<crate::params::Mailbox>) -> bool {
        match self.nodes.iter_mut().find(|n| n.name == name) {
            Some(n) => {
                n.mailbox = Some(mb);
                true
            }
            None => false,
        }
    }

    /// Hosted node `name`'s workspaces of live NMPC reconfigurations, if it computes the NMPC.
    pub fn nmpc_workspaces(&self, name: &str) -> Option<std::sync::Arc<crate::mpc_worker::Workspaces>> {
        self.nodes.iter().find(|n| n.name == name).and_then(|n| n.stage.nmpc_workspaces())
    }

    /// Makes hosted node `name` a managed node whose loop follows `state`.
    pub fn attach_lifecycle(
        &mut self,
        name: &str,
        state: std::sync::Arc<crate::lifecycle::Lifecycle>,
    ) -> bool {
        match self.nodes.iter_mut().find(|n| n.name == name) {
            Some(n) => {
                n.lifecycle = Some(state);
                true
            }
            None => false,
        }
    }

    /// Publishes a sample of the local plant (in-process to the local nodes, which run now).
    pub fn publish(&mut self, s: Sample) {
        self.emit(None, s, true);
    }

    /// Re-publishes a sample (lockstep recovery: answered from the caches downstream).
    pub fn republish(&mut self, s: Sample) {
        self.emit(None, s, false);
    }

    fn emit(&mut self, origin: Option<usize>, s: Sample, fresh: bool) {
        let synced = self.sync.publish(&self.conv, &s);
        let m = MirrorMsg::Sample { s, synced, fresh };
        // Real time never waits for the mirror, except for a sample with jumps, which must be
        // reported.
        let jumped = fresh
            && matches!(s, Sample::Status { d, .. } if d.mode_jump.is_some() || d.path_jump.is_some());
        self.to_mirror(m, jumped);
        let rx = if self.has_plant && matches!(s, Sample::Command { .. }) {
            wall_nanos()
        } else {
            0
        };
        self.deliver(s, None, rx, origin);
    }

    fn deliver(&mut self, s: Sample, hop: Option<u64>, rx: i64, origin: Option<usize>) {
        let topic = s.topic();
        if topic == Topic::Command && self.has_plant {
            if let Sample::Command {
                k,
                torque,
                law,
                horizon,
                ..
            } = s
            {
                if self.inbox.len() < self.inbox.capacity() {
                    self.inbox.push(Received {
                        k,
                        torque,
                        law,
                        rx_wall: rx,
                        horizon,
                    });
                } else {
                    self.inbox_dropped += 1;
                }
            }
        }
        for i in 0..self.nodes.len() {
            if origin == Some(i) {
                continue;
            }
            if self.nodes[i].stage.side_inputs().contains(&topic) {
                self.nodes[i].stage.on_side(&s);
                if self.nodes[i].pending.is_some() {
                    self.retry(i);
                }
            }
            if self.nodes[i].stage.input() == topic {
                self.nodes[i].arrival_age = hop.or(self.upstream_age);
                if let Some((out, fresh)) = self.nodes[i].offer(s, hop, self.lockstep) {
                    self.emit(Some(i), out, fresh);
                }
            }
        }
    }

    fn retry(&mut self, i: usize) {
        let n = &mut self.nodes[i];
        let Some((s, hop, since)) = n.pending else {
            return;
        };
        let k = s.k();
        if !n.stage.ready(k) {
            // Lockstep waits as long as it takes (the sample stays held; each re-publication
            // asks again); said once per held sample after 1 s.
            if since.elapsed() >= Duration::from_secs(1) && !n.waited_warned {
                warn!(
                    "{}: input sample {k} has waited 1 s for what it depends on (the supervisor status of sample {}); still waiting (sim time is held)",
                    n.name,
                    k.saturating_sub(1)
                );
                n.waited_warned = true;
            }
            return;
        }
        n.pending = None;
        if let Some((out, fresh)) = n.process(s, hop) {
            self.emit(Some(i), out, fresh);
        }
    }

    /// Takes everything that arrived over DDS and runs the local nodes on it.
    pub fn pump(&mut self) {
        for i in 0..self.inputs.len() {
            while let Some(got) =
                self.inputs[i].take(&self.conv, self.filter.as_mut(), &mut self.read_errors)
            {
                if let Some((s, hop, rx)) = got {
                    self.upstream_age = hop;
                    self.deliver(s, hop, rx, None);
                    self.upstream_age = None;
                }
            }
        }
        if let Some((i, sub)) = &self.setpoints {
            while let Some(sp) = dds::take(sub, "setpoint") {
                self.nodes[*i].stage.on_setpoint(&sp);
            }
        }
        for i in 0..self.nodes.len() {
            if self.nodes[i].pending.is_some() {
                self.retry(i);
            }
        }
    }

    /// The writer filter's counts (zeros without DDS commands).
    pub fn filter_snap(&self) -> FilterSnap {
        self.filter.as_ref().map(|f| f.snap()).unwrap_or_default()
    }

    /// When the loop should look again at the latest (pending lockstep inputs: 1 ms).
    pub fn next_wake(&self, now: Instant) -> Instant {
        if self.nodes.iter().any(|n| n.pending.is_some()) {
            now + Duration::from_millis(1)
        } else {
            now + IDLE_WAKE
        }
    }

    /// /diagnostics of the hosted loop nodes (1 Hz; `last`: at exit).
    pub fn diagnostics(&mut self, last: bool) {
        if !last && self.last_diag.elapsed() < Duration::from_secs(1) {
            return;
        }
        self.last_diag = Instant::now();
        for node in 0..self.nodes.len() {
            let m = MirrorMsg::NodeDiag {
                node,
                snap: self.nodes[node].stats.snap(),
                last,
            };
            self.to_mirror(m, last);
        }
    }

    /// The plant's /diagnostics status (published by the mirror thread).
    pub fn plant_diagnostics(&mut self, snap: crate::plant_node::PlantSnap, last: bool) {
        self.to_mirror(MirrorMsg::Plant(snap), last);
    }

    /// Runs a process without a plant: wakes on its subscriptions until stopped.
    pub fn spin(&mut self, stop: &AtomicBool) {
        while !stop.load(Ordering::Relaxed) {
            self.pump();
            self.diagnostics(false);
            let wake = self.next_wake(Instant::now());
            self.reactor.wait(wake);
        }
    }

    /// Final diagnostics, the mirror drained and stopped, the statistics of every node said.
    pub fn finish(&mut self) {
        self.diagnostics(true);
        // The final messages must not be dropped: block on the queue now.
        if let Some(tx) = self.mirror_tx.take() {
            let _ = tx.send(MirrorMsg::Stop);
        }
        if let Some(t) = self.mirror.take() {
            let _ = t.join();
        }
        if self.mirror_dropped > 0 {
            warn!(
                "{} samples were not mirrored on DDS (mirror queue full)",
                self.mirror_dropped
            );
        }
        for n in &self.nodes {
            let mut line = n.stats.snap().summary();
            if n.copies_dropped > 0 {
                line += &format!(", redundant copies left unanswered {}", n.copies_dropped);
            }
            let label = n.stage.label();
            if !label.is_empty() {
                line += &format!(" ({label})");
            }
            if self.container {
                info!("{}: {line}", n.name);
            } else {
                info!("{line}");
            }
            n.stage.finish();
        }
    }
}

// ---------------------------------------------------------------------------------------------
// The stages of the loop nodes.

/// Observer node: joint_states (+ calibration offsets from the supervisor status) → state_estimate.
struct ObserverNode {
    stage: pendubot_core::stages::EstimatorStage,
    status_k: Option<u64>,
    /// The last sample this node estimated.
    estimated: Option<u64>,
    /// Real time: measurements that never arrived are predicted through with the model.
    realtime: bool,
    /// Samples predicted through, and restarts after a stretch too long to predict.
    predicted: u64,
    restarts: u64,
}

impl ObserverNode {
    fn new(setup: &Setup) -> Result<Self> {
        let mut stage = setup.stack()?.estimator;
        stage.set_predict_max(setup.launch.config.realtime.predict_max_s);
        Ok(Self {
            stage,
            status_k: None,
            estimated: None,
            realtime: !setup.lockstep(),
            predicted: 0,
            restarts: 0,
        })
    }
}

impl Stage for ObserverNode {
    fn input(&self) -> Topic {
        Topic::Joints
    }
    fn side_inputs(&self) -> &'static [Topic] {
        &[Topic::Status]
    }
    fn on_side(&mut self, s: &Sample) {
        if let Sample::Status { k, d, .. } = s {
            if self.status_k.is_none_or(|s| *k >= s) {
                self.status_k = Some(*k);
                // Offsets are cumulative; only the newest status may change them.
                self.stage.apply_offsets(d.offsets);
            }
        }
    }
    /// Lockstep: the estimate of k needs the calibration decided at k − 1. A status for k − 1
    /// comes only if this node estimated k − 1: after a sample it never saw (a lockstep
    /// timeout, e.g. while it was stopped) none will.
    fn ready(&self, k: u64) -> bool {
        k.checked_sub(1)
            .filter(|n| self.estimated == Some(*n))
            .is_none_or(|need| self.status_k.is_some_and(|s| s >= need))
    }
    fn step(&mut self, s: &Sample) -> Option<Sample> {
        let Sample::Joints { k, y, effort, .. } = *s else {
            return None;
        };
        if let (true, Some(last)) = (self.realtime, self.estimated) {
            match self.stage.bridge(k.saturating_sub(last + 1), effort) {
                pendubot_core::stages::Bridge::None => {}
                pendubot_core::stages::Bridge::Predicted(n) => self.predicted += n,
                pendubot_core::stages::Bridge::Restarted(n) => {
                    self.restarts += 1;
                    warn_limited!("{n} measurements missing before sample {k}: too long to predict through: the observer starts over at this measurement");
                }
            }
        }
        self.estimated = Some(k);
        Some(Sample::Estimate {
            k,
            x_hat: self.stage.step(y, effort),
        })
    }
    fn label(&self) -> String {
        if self.realtime {
            format!(
                "{}; missing measurements predicted through {}, started over {}",
                self.stage.observer_name(),
                self.predicted,
                self.restarts
            )
        } else {
            self.stage.observer_name().to_string()
        }
    }
    fn apply(&mut self, c: &crate::params::LiveChange) {
        if let crate::params::LiveChange::Observer(cfg) = c {
            // (Only kinds that retune are accepted by `params`.)
            let _ = self.stage.retune(cfg);
        }
    }
}

/// Supervisor node: state_estimate → supervisor/status (+ supervisor/jumps, printed as they happen).
struct SupervisorNode {
    stage: pendubot_core::stages::SupervisorStage,
    clock: SampleClock,
    last_jump: Option<Jump>,
    jumps: usize,
    /// Real time: estimates stale on arrival are skipped (`realtime.stale_s`); a gap of lost,
    /// late or skipped estimates of `starved_after` samples or more is rule 12; how often it
    /// fired.
    realtime: bool,
    fresh: pendubot_core::stages::Freshness,
    /// What [`Stage::admit`] decided for the sample about to be stepped.
    admitted: pendubot_core::stages::Admit,
    starved_after: u64,
    starved: u64,
}

impl SupervisorNode {
    fn new(setup: &Setup) -> Result<Self> {
        let sc = &setup.scenario;
        println!(
            "supervisor: start in q = {} ({}), p = {}",
            sc.initial.q.q(),
            sc.initial.q.name(),
            sc.initial.p.p()
        );
        let stage = setup.stack()?.supervision;
        let rt = setup.launch.config.realtime;
        Ok(Self {
            starved_after: stage.starved_samples_after(rt.starved_s),
            stage,
            clock: setup.clock,
            last_jump: None,
            jumps: 0,
            realtime: !setup.lockstep(),
            fresh: pendubot_core::stages::Freshness::new(rt.stale_s),
            admitted: pendubot_core::stages::Admit::Skip,
            starved: 0,
        })
    }
}

impl Stage for SupervisorNode {
    fn input(&self) -> Topic {
        Topic::Estimate
    }
    fn admit(&mut self, k: u64, age_ns: Option<u64>) -> bool {
        use pendubot_core::stages::Admit;
        self.admitted = self.fresh.admit(k, age_ns.map(|a| a as f64 * 1e-9));
        !matches!(self.admitted, Admit::Skip)
    }
    fn step(&mut self, s: &Sample) -> Option<Sample> {
        use pendubot_core::stages::Admit;
        let Sample::Estimate { k, x_hat } = *s else {
            return None;
        };
        let (missed, stale, oldest) = match (self.realtime, self.admitted) {
            (
                true,
                Admit::Step {
                    missed,
                    stale,
                    oldest_stale_s,
                },
            ) => (missed, stale, oldest_stale_s),
            _ => (0, 0, 0.0),
        };
        let d = self
            .stage
            .step_after_gap(self.clock.t(k), x_hat, missed, self.starved_after);
        let ms = |n: u64| n as f64 * self.clock.ts * 1e3;
        if let Some(j) = d.mode_jump.filter(|j| j.rule == pendubot_core::supervisor::Rule::Starved) {
            self.starved += 1;
            let why = if stale > 0 {
                format!(
                    ": {stale} of them stale on arrival (up to {:.0} ms old: this node was stopped or stalled), {} lost",
                    oldest * 1e3,
                    missed - stale
                )
            } else {
                String::new()
            };
            warn!(
                "loop starved: no estimate for {missed} samples ({:.0} ms) before sample {k}{why}: {} -> {} (rule 12)",
                ms(missed),
                j.from.name(),
                j.to.name()
            );
        } else if stale > 0 {
            warn_limited!(
                "supervisor: {stale} estimates before sample {k} were stale on arrival (up to {:.0} ms old, stale after {:.0} ms) and skipped; gap {:.0} ms (rule 12 from {:.0} ms)",
                oldest * 1e3,
                self.fresh.stale_s() * 1e3,
                ms(missed),
                ms(self.starved_after)
            );
        }
        for j in d.path_jump.iter().chain(d.mode_jump.iter()) {
            self.last_jump = Some(*j);
            self.jumps += 1;
        }
        Some(Sample::Status {
            k,
            d,
            last_jump: self.last_jump,
        })
    }
    fn apply(&mut self, c: &crate::params::LiveChange) {
        match c {
            crate::params::LiveChange::Supervisor(cfg) => self.stage.supervisor.cfg = *cfg,
            // The `calibrate` service: this sample jumps to q = 4 (rule 16).
            crate::params::LiveChange::Calibrate => self.stage.supervisor.request_calibration(),
            _ => {}
        }
    }
    fn finish(&self) {
        let s = &self.stage.supervisor;
        if self.realtime {
            println!(
                "supervisor: starved-loop faults (rule 12) {}, stale estimates skipped {}, stale-command stretches reported by the plant {}",
                self.starved,
                self.fresh.skipped_total,
                crate::command_watch::REPORTED.load(std::sync::atomic::Ordering::Relaxed)
            );
        }
        println!(
            "supervisor: {} jumps; final q = {} ({}), p = {}, tau = {:.3} s",
            self.jumps,
            s.mode().q(),
            s.mode().name(),
            s.path().p(),
            s.timer()
        );
    }
}

/// Controller node: computes its `laws` from supervisor/status → torque_command.
struct ControllerNode {
    name: String,
    laws: Vec<Law>,
    stage: pendubot_core::stages::ControllerStage,
    params: pendubot_core::model::Params,
    /// Unified mode: the node computing the NMPC follows the scenario's setpoint schedule by
    /// sample time, as the offline run does (changes take effect at the sample of their time).
    schedule: Option<pendubot_core::mpc::SetpointTracker>,
    /// Real time: the MPC solves on a worker thread, every sample answered at once from the
    /// newest plan (lockstep keeps the solve inside its sample: lockstep == offline).
    worker: Option<crate::mpc_worker::MpcWorker>,
    /// The node computing the NMPC: controllers built off the loop for live reconfigurations.
    workspaces: Option<std::sync::Arc<crate::mpc_worker::Workspaces>>,
    /// Real time with `plant.horizon_periods` > 0: commands carry a predicted horizon.
    predict: bool,
}

impl ControllerNode {
    fn new(setup: &Setup, name: &str, laws: &[Law]) -> Result<Self> {
        let schedule = if setup.scenario.unified() && laws.contains(&Law::Mpc) {
            Some(pendubot_core::mpc::SetpointTracker::new(
                setup
                    .scenario
                    .setpoint_schedule()
                    .map_err(|e| anyhow!("{name}: setpoints: {e}"))?,
            ))
        } else {
            None
        };
        info!(
            "{name}: computes {}",
            laws.iter().map(|l| l.name()).collect::<Vec<_>>().join(", ")
        );
        let mut stage = setup.stack()?.controller;
        let workspaces = (stage.laws.mpc.is_some() && laws.contains(&Law::Mpc))
            .then(|| std::sync::Arc::new(crate::mpc_worker::Workspaces::default()));
        let worker = match (stage.laws.mpc.as_mut(), &workspaces) {
            (Some(m), Some(ws)) if !setup.lockstep() => {
                let w = crate::mpc_worker::MpcWorker::start(m, name, ws.clone())?;
                info!("{name}: the MPC solves on a worker thread; every sample is answered from the newest plan");
                w
            }
            _ => None,
        };
        Ok(Self {
            name: name.to_string(),
            laws: laws.to_vec(),
            stage,
            params: setup.params,
            schedule,
            worker,
            workspaces,
            predict: !setup.lockstep() && setup.launch.config.plant.horizon_periods > 0,
        })
    }
}

impl Stage for ControllerNode {
    fn input(&self) -> Topic {
        Topic::Status
    }
    fn serves(&mut self, s: &Sample) -> bool {
        let serves = matches!(s, Sample::Status { d, .. } if self.laws.contains(&d.law));
        if !serves {
            self.stage.skip();
        }
        serves
    }
    fn step(&mut self, s: &Sample) -> Option<Sample> {
        let Sample::Status { k, d, .. } = *s else {
            return None;
        };
        if let Some(tr) = self.schedule.as_mut() {
            if let Some(target) = tr.change_at(d.t) {
                if let Some(m) = self.stage.laws.mpc.as_mut() {
                    m.set_target(target);
                }
            }
        }
        if let (Some(w), Some(m)) = (self.worker.as_mut(), self.stage.laws.mpc.as_mut()) {
            w.collect(m);
        }
        let torque = self.stage.step(&d);
        if let (Some(w), Some(m)) = (self.worker.as_mut(), self.stage.laws.mpc.as_mut()) {
            w.dispatch(m);
        }
        // Real time: the next torques predicted with the model, for the driver to use while
        // commands are missing (lockstep applies only the command of each sample: none).
        let mut horizon = NO_HORIZON;
        if self.predict {
            self.stage.horizon(&d, torque, &mut horizon);
        }
        Some(Sample::Command {
            k,
            torque,
            law: Some(d.law),
            from: 0,
            horizon,
        })
    }
    fn wants_setpoints(&self) -> bool {
        self.laws.contains(&Law::Mpc)
    }
    fn apply(&mut self, c: &crate::params::LiveChange) {
        if let crate::params::LiveChange::Laws {
            energy_removal_gain,
            catch_upright,
            catch_rest,
            torque_limit,
        } = *c
        {
            let laws = &mut self.stage.laws;
            laws.energy_removal_gain = energy_removal_gain;
            laws.catch_upright = catch_upright;
            laws.catch_rest = catch_rest;
            self.stage.set_torque_limit(torque_limit);
        }
        if let crate::params::LiveChange::Nmpc { cfg, ticket } = *c {
            let (Some(m), Some(ws)) = (self.stage.laws.mpc.as_mut(), self.workspaces.as_ref()) else {
                return;
            };
            match self.worker.as_mut() {
                // Real time: the worker swaps the new controller in before its next solve.
                Some(w) => {
                    m.reconfigure(cfg, None);
                    w.reconfigure(ticket);
                }
                // Lockstep: the solver is here; the controller was built off the loop.
                None => {
                    let fresh = ws.take(ticket);
                    if fresh.is_none() {
                        warn!("{}: reconfiguration #{ticket}: no workspace built off the loop: building it here", self.name);
                    }
                    if let Some(old) = m.reconfigure(cfg, fresh) {
                        ws.retire(old);
                    }
                }
            }
        }
        // The `set_setpoint` service (resolved off the loop).
        if let crate::params::LiveChange::Setpoint(t) = *c {
            if let Some(m) = self.stage.laws.mpc.as_mut() {
                m.set_target(t);
            }
        }
    }
    fn nmpc_workspaces(&self) -> Option<std::sync::Arc<crate::mpc_worker::Workspaces>> {
        self.workspaces.clone()
    }
    fn finish(&self) {
        if let Some(w) = self.worker.as_ref() {
            info!("{}: MPC worker: {} plans taken", self.name, w.plans_taken);
        }
    }
    fn on_setpoint(&mut self, sp: &Setpoint) {
        let target = if sp.name.is_empty() {
            pendubot_core::mpc::SetpointTarget::Angles {
                phi1: sp.phi1,
                phi2: sp.phi2,
            }
        } else {
            pendubot_core::mpc::SetpointTarget::Name(sp.name.clone())
        };
        match target.resolve(&self.params) {
            Ok(t) => {
                if let Some(m) = self.stage.laws.mpc.as_mut().filter(|m| m.target() != t) {
                    // (The command repeats its message; only a change is applied.)
                    m.set_target(t);
                    info!(
                        "{}: setpoint {} (phi1 {:.4}, phi2 {:.4}, u_ref {:.3} N·m)",
                        self.name,
                        target.label(),
                        t.phi1,
                        t.phi2,
                        t.u_ref
                    );
                }
            }
            Err(e) => warn!("{}: setpoint: {e}: ignored", self.name),
        }
    }
}

/// Runs process `proc` of the launch (a node alone or a container) until it finishes (the
/// plant, at the end of the scenario) or is stopped. Returns whether it completed its job.
pub fn run_process(setup: &Setup, proc: &ProcessSpec, stop: &AtomicBool) -> Result<bool> {
    // Before the DDS participant exists, so that its threads inherit the settings.
    crate::rt::apply(proc);
    let ns = setup.namespace().to_string();
    let mut net = setup.network.clone();
    net.security = crate::security::for_process(&setup.launch, &proc.name)?;
    let ctx = dds::context(&net).map_err(|e| e.context(format!("process {}", proc.name)))?;
    let mut ep = Endpoints {
        nodes: proc
            .nodes
            .iter()
            .map(|n| dds::node(&ctx, &ns, n).map(|node| (n.clone(), node)))
            .collect::<Result<_>>()?,
        rosout: None,
        ctx,
    };
    // /rosout of the process from its first node, logger named after the process.
    ep.rosout = Some(logging::attach_rosout(
        &ep.ctx,
        &ep.nodes[0].1,
        &ns,
        &proc.name,
    )?);
    let mut host = Host::new(setup, proc, &mut ep)?;
    // Parameters (and the lifecycle and operator services) of every hosted node, served from
    // a thread of their own.
    let services = crate::params::serve(setup, proc, &mut ep, &mut host)?;
    if proc.container {
        info!(
            "container {}: {} in one process ({} layout), in-process passing between them",
            proc.name,
            proc.nodes.join(", "),
            host.layout
        );
    }
    let plant = proc
        .nodes
        .iter()
        .find(|n| setup.launch.config.nodes[*n].kind == NodeKind::Plant)
        .cloned();
    let finished = match plant {
        Some(name) => crate::plant_node::run(setup, &name, &mut host, &mut ep, stop)?,
        None => {
            host.spin(stop);
            true
        }
    };
    drop(services);
    host.finish();
    // Drop order: /rosout (publishes what is queued), endpoints, nodes, context (disposes the
    // participant).
    drop(ep.rosout.take());
    drop(host);
    drop(ep);
    Ok(finished)
}
