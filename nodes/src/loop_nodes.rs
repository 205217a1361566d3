//! The observer, supervisor and controller nodes: each wakes on its input topic, runs its core
//! stage for the new sample, publishes, and answers a re-published (duplicate) sample from its
//! cache so that lockstep recovery never runs a stage twice for one sample.

use crate::convert;
use crate::dds::{self, topics, Reactor};
use crate::graph::Setup;
use crate::logging;
use crate::stats::Latency;
use crate::warn_limited;
use anyhow::Result;
use pendubot_core::laws::Law;
use pendubot_msgs::diagnostic_msgs::{DiagnosticArray, DiagnosticStatus, KeyValue};
use pendubot_msgs::pendubot_msgs::{Jump, StateEstimate, SupervisorStatus, TorqueCommand};
use pendubot_msgs::sensor_msgs::JointState;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};
use tracing::{info, warn};

const IDLE_WAKE: Duration = Duration::from_millis(100);

/// What every loop node reports on /diagnostics (1 Hz and at exit) and on stderr at exit.
struct NodeStats {
    name: String,
    namespace: String,
    /// One-way DDS latency of the input topic (writer's source timestamp → reception).
    hop: Latency,
    /// Time spent in the core stage per sample.
    cost: Latency,
    processed: u64,
    /// Input samples that never arrived (gaps in k; real time only, lockstep re-sends).
    skipped: u64,
    duplicates: u64,
    last_diag: Instant,
    diag: ros2_client::Publisher<DiagnosticArray>,
}

impl NodeStats {
    fn new(node: &mut ros2_client::Node, namespace: &str, name: &str) -> Result<Self> {
        Ok(Self {
            name: name.to_string(),
            namespace: namespace.to_string(),
            hop: Latency::default(),
            cost: Latency::default(),
            processed: 0,
            skipped: 0,
            duplicates: 0,
            last_diag: Instant::now(),
            diag: dds::publisher(node, namespace, topics::DIAGNOSTICS)?,
        })
    }
    fn input(&mut self, hop: Option<u64>, k: u64, last: Option<u64>) {
        if let Some(h) = hop {
            self.hop.record(h);
        }
        if let Some(l) = last {
            self.skipped += k.saturating_sub(l + 1);
        }
    }
    fn summary(&self) -> String {
        format!(
            "{} samples, input hop latency {}, stage cost {}, skipped {}, duplicates answered {}",
            self.processed,
            self.hop.summary(),
            self.cost.summary(),
            self.skipped,
            self.duplicates
        )
    }
    fn publish(&mut self, last: bool) {
        if !last && self.last_diag.elapsed() < Duration::from_secs(1) {
            return;
        }
        self.last_diag = Instant::now();
        let kv = |k: &str, v: String| KeyValue {
            key: k.into(),
            value: v,
        };
        let mut values = self.hop.key_values("input_hop_");
        values.extend(self.cost.key_values("stage_cost_"));
        values.extend([
            kv("processed", self.processed.to_string()),
            kv("skipped", self.skipped.to_string()),
            kv("duplicates_answered", self.duplicates.to_string()),
            kv("final", last.to_string()),
        ]);
        let status = DiagnosticStatus {
            level: if self.skipped > 0 {
                DiagnosticStatus::WARN
            } else {
                DiagnosticStatus::OK
            },
            name: format!("{}/{}", self.namespace, self.name),
            message: self.summary(),
            hardware_id: String::new(),
            values,
        };
        dds::send(
            &self.diag,
            DiagnosticArray {
                header: Default::default(),
                status: vec![status],
            },
            "/diagnostics",
        );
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

/// Observer node: joint_states (+ calibration offsets from the supervisor status) → state_estimate.
pub fn observer(setup: &Setup, name: &str, stop: &AtomicBool) -> Result<bool> {
    let ns = setup.namespace().to_string();
    let ctx = dds::context(&setup.network)?;
    let mut node = dds::node(&ctx, &ns, name)?;
    let _rosout = logging::attach_rosout(&ctx, &node, &ns, name)?;
    let mut js_sub = dds::subscription::<JointState>(&mut node, &ns, topics::JOINT_STATES)?;
    let mut status_sub = dds::subscription::<SupervisorStatus>(&mut node, &ns, topics::STATUS)?;
    let est_pub = dds::publisher::<StateEstimate>(&mut node, &ns, topics::STATE_ESTIMATE)?;
    let mut reactor = Reactor::new()?;
    reactor.register(&mut js_sub, 0)?;
    reactor.register(&mut status_sub, 1)?;
    let mut stage = setup.stack()?.estimator;
    let observer_name = stage.observer_name().to_string();
    info!("estimating with the {observer_name} observer");
    let lockstep = setup.lockstep();
    let mut last: Option<u64> = None;
    let mut cached: Option<StateEstimate> = None;
    let mut status_k: Option<u64> = None;
    let mut pending: Option<(u64, JointState, Instant, Option<u64>)> = None;
    let mut stats = NodeStats::new(&mut node, &ns, name)?;
    let mut waited_warned = false;
    while !stop.load(Ordering::Relaxed) {
        while let Some(s) = dds::take(&status_sub, "supervisor/status") {
            if status_k.is_none_or(|k| s.sample >= k) {
                status_k = Some(s.sample);
                // Offsets are cumulative; only the newest status may change them.
                stage.apply_offsets(s.angle_offsets);
            }
        }
        while let Some((js, hop)) = dds::take_timed(&js_sub, "joint_states") {
            let k = setup.clock.sample_of(js.header.stamp);
            if pending.as_ref().is_none_or(|(pk, _, _, _)| k >= *pk) {
                // A re-publication of the pending sample keeps its wait's start.
                let since = match &pending {
                    Some((pk, _, since, _)) if *pk == k => *since,
                    _ => Instant::now(),
                };
                pending = Some((k, js, since, hop));
            }
        }
        if let Some((k, js, since, hop)) = pending.take() {
            match classify(k, last) {
                Step::Duplicate => {
                    if let Some(c) = &cached {
                        dds::send(&est_pub, c.clone(), "state_estimate");
                        stats.duplicates += 1;
                    }
                }
                Step::Old => {}
                Step::New => {
                    // Lockstep: the estimate of k needs the calibration decided at k−1.
                    // A status for k−1 comes only if this node estimated k−1: after a sample
                    // it never saw (a lockstep timeout, e.g. while it was stopped) none will.
                    let need = k.checked_sub(1).filter(|n| last == Some(*n));
                    let have = need.is_none() || status_k.is_some_and(|s| Some(s) >= need);
                    if lockstep && !have && since.elapsed() < Duration::from_secs(1) {
                        pending = Some((k, js, since, hop));
                    } else {
                        if lockstep && !have && !waited_warned {
                            warn!("no supervisor status for sample {} within 1 s; estimating sample {k} without it", k.saturating_sub(1));
                            waited_warned = true;
                        }
                        if js.position.len() < 2 {
                            warn_limited!(
                                "joint_states sample {k} has {} positions, expected 2: ignored",
                                js.position.len()
                            );
                        } else {
                            stats.input(hop, k, last);
                            let t0 = Instant::now();
                            let u_prev = js.effort.first().copied().unwrap_or(0.0);
                            let x_hat = stage.step([js.position[0], js.position[1]], u_prev);
                            stats.cost.record(t0.elapsed().as_nanos() as u64);
                            stats.processed += 1;
                            let msg = StateEstimate {
                                header: js.header.clone(),
                                sample: k,
                                observer: observer_name.clone(),
                                x_hat,
                            };
                            dds::send(&est_pub, msg.clone(), "state_estimate");
                            cached = Some(msg);
                            last = Some(k);
                        }
                    }
                }
            }
        }
        stats.publish(false);
        let deadline = if pending.is_some() {
            Instant::now() + Duration::from_millis(1)
        } else {
            Instant::now() + IDLE_WAKE
        };
        reactor.wait(deadline);
    }
    stats.publish(true);
    info!("{} ({observer_name})", stats.summary());
    Ok(true)
}

/// Supervisor node: state_estimate → supervisor/status (+ supervisor/jumps, printed as they happen).
pub fn supervisor(setup: &Setup, name: &str, stop: &AtomicBool) -> Result<bool> {
    let ns = setup.namespace().to_string();
    let ctx = dds::context(&setup.network)?;
    let mut node = dds::node(&ctx, &ns, name)?;
    let _rosout = logging::attach_rosout(&ctx, &node, &ns, name)?;
    let mut est_sub = dds::subscription::<StateEstimate>(&mut node, &ns, topics::STATE_ESTIMATE)?;
    let status_pub = dds::publisher::<SupervisorStatus>(&mut node, &ns, topics::STATUS)?;
    let jump_pub = dds::publisher::<Jump>(&mut node, &ns, topics::JUMPS)?;
    let mut reactor = Reactor::new()?;
    reactor.register(&mut est_sub, 0)?;
    let sc = &setup.scenario;
    let mut stage = setup.stack()?.supervision;
    println!(
        "supervisor: start in q = {} ({}), p = {}",
        sc.initial.q.q(),
        sc.initial.q.name(),
        sc.initial.p.p()
    );
    let mut last: Option<u64> = None;
    let mut cached: Option<SupervisorStatus> = None;
    let mut last_jump = None;
    let mut jumps = 0usize;
    let mut stats = NodeStats::new(&mut node, &ns, name)?;
    while !stop.load(Ordering::Relaxed) {
        while let Some((est, hop)) = dds::take_timed(&est_sub, "state_estimate") {
            let k = est.sample;
            match classify(k, last) {
                Step::Duplicate => {
                    if let Some(c) = &cached {
                        dds::send(&status_pub, c.clone(), "supervisor/status");
                        stats.duplicates += 1;
                    }
                }
                Step::Old => {}
                Step::New => {
                    stats.input(hop, k, last);
                    let t0 = Instant::now();
                    let d = stage.step(setup.clock.t(k), est.x_hat);
                    stats.cost.record(t0.elapsed().as_nanos() as u64);
                    stats.processed += 1;
                    for j in d.path_jump.iter().chain(d.mode_jump.iter()) {
                        let line = convert::jump_line(j);
                        println!("supervisor: {line}");
                        info!(target: logging::ROSOUT_ONLY, "{line}");
                        dds::send(
                            &jump_pub,
                            convert::jump(&setup.clock, k, j),
                            "supervisor/jumps",
                        );
                        last_jump = Some(*j);
                        jumps += 1;
                    }
                    let status = convert::status(&setup.clock, k, &d, last_jump.as_ref());
                    dds::send(&status_pub, status.clone(), "supervisor/status");
                    cached = Some(status);
                    last = Some(k);
                }
            }
        }
        stats.publish(false);
        reactor.wait(Instant::now() + IDLE_WAKE);
    }
    stats.publish(true);
    info!("{}", stats.summary());
    let s = &stage.supervisor;
    println!(
        "supervisor: {jumps} jumps; final q = {} ({}), p = {}, tau = {:.3} s",
        s.mode().q(),
        s.mode().name(),
        s.path().p(),
        s.timer()
    );
    Ok(true)
}

/// Controller node: computes `laws` from supervisor/status → torque_command.
pub fn controller(setup: &Setup, name: &str, laws: &[Law], stop: &AtomicBool) -> Result<bool> {
    let ns = setup.namespace().to_string();
    let ctx = dds::context(&setup.network)?;
    let mut node = dds::node(&ctx, &ns, name)?;
    let _rosout = logging::attach_rosout(&ctx, &node, &ns, name)?;
    let mut status_sub = dds::subscription::<SupervisorStatus>(&mut node, &ns, topics::STATUS)?;
    let cmd_pub = dds::publisher::<TorqueCommand>(&mut node, &ns, topics::TORQUE_COMMAND)?;
    let mut reactor = Reactor::new()?;
    reactor.register(&mut status_sub, 0)?;
    // The node computing the NMPC takes live targets from the setpoint topic.
    let setpoint_sub = if laws.contains(&Law::Mpc) {
        Some(dds::subscription::<pendubot_msgs::pendubot_msgs::Setpoint>(
            &mut node,
            &ns,
            topics::SETPOINT,
        )?)
    } else {
        None
    };
    let mut stage = setup.stack()?.controller;
    // Unified mode: the node computing the NMPC follows the scenario's setpoint schedule by
    // sample time, as the offline run does (changes take effect at the sample of their time).
    let mut schedule = if setup.scenario.unified() && laws.contains(&Law::Mpc) {
        Some(pendubot_core::mpc::SetpointTracker::new(
            setup
                .scenario
                .setpoint_schedule()
                .map_err(|e| anyhow::anyhow!("{name}: setpoints: {e}"))?,
        ))
    } else {
        None
    };
    info!(
        "computes {}",
        laws.iter().map(|l| l.name()).collect::<Vec<_>>().join(", ")
    );
    // Real time: the MPC solves on a worker thread, every sample answered at once from the
    // newest plan (lockstep keeps the solve inside its sample: lockstep == offline).
    let mut worker = match stage.laws.mpc.as_mut() {
        Some(m) if !setup.lockstep() && laws.contains(&Law::Mpc) => {
            let w = crate::mpc_worker::MpcWorker::start(m, name)?;
            info!(
                "the MPC solves on a worker thread; every sample is answered from the newest plan"
            );
            w
        }
        _ => None,
    };
    let mut last: Option<u64> = None;
    let mut cached: Option<TorqueCommand> = None;
    let mut last_law: Option<Law> = None;
    let mut last_steps = 0u64;
    let mut stats = NodeStats::new(&mut node, &ns, name)?;
    while !stop.load(Ordering::Relaxed) {
        if let Some(sub) = setpoint_sub.as_ref() {
            while let Some(sp) = dds::take(sub, "setpoint") {
                let target = if sp.name.is_empty() {
                    pendubot_core::mpc::SetpointTarget::Angles {
                        phi1: sp.phi1,
                        phi2: sp.phi2,
                    }
                } else {
                    pendubot_core::mpc::SetpointTarget::Name(sp.name.clone())
                };
                match target.resolve(&setup.params) {
                    Ok(t) => {
                        if let Some(m) = stage.laws.mpc.as_mut().filter(|m| m.target() != t) {
                            // (The command repeats its message; only a change is applied.)
                            m.set_target(t);
                            info!(
                                "setpoint {} (phi1 {:.4}, phi2 {:.4}, u_ref {:.3} N·m)",
                                target.label(),
                                t.phi1,
                                t.phi2,
                                t.u_ref
                            );
                        }
                    }
                    Err(e) => warn!("setpoint: {e}: ignored"),
                }
            }
        }
        while let Some((status, hop)) = dds::take_timed(&status_sub, "supervisor/status") {
            let k = status.sample;
            let mut d = match convert::decision(&status, &setup.clock) {
                Ok(d) => d,
                Err(e) => {
                    warn_limited!("supervisor/status sample {k}: {e}: ignored");
                    continue;
                }
            };
            if !laws.contains(&d.law) {
                last_law = None;
                continue;
            }
            match classify(k, last) {
                Step::Duplicate => {
                    if let Some(c) = &cached {
                        dds::send(&cmd_pub, c.clone(), "torque_command");
                        stats.duplicates += 1;
                    }
                }
                Step::Old => {}
                Step::New => {
                    // A law whose start this node missed (lost samples in real time) starts now.
                    if last_law != Some(d.law) || d.steps_in_mode < last_steps {
                        d.law_entered = true;
                    }
                    // Gaps count only within this node's own laws' stretches.
                    stats.input(hop, k, if last_law.is_some() { last } else { None });
                    if let Some(tr) = schedule.as_mut() {
                        if let Some(target) = tr.change_at(d.t) {
                            if let Some(m) = stage.laws.mpc.as_mut() {
                                m.set_target(target);
                            }
                        }
                    }
                    let t0 = Instant::now();
                    if let (Some(w), Some(m)) = (worker.as_mut(), stage.laws.mpc.as_mut()) {
                        w.collect(m);
                    }
                    let u = stage.step(&d);
                    if let (Some(w), Some(m)) = (worker.as_mut(), stage.laws.mpc.as_mut()) {
                        w.dispatch(m);
                    }
                    stats.cost.record(t0.elapsed().as_nanos() as u64);
                    stats.processed += 1;
                    let cmd = TorqueCommand {
                        header: status.header.clone(),
                        sample: k,
                        torque: u,
                        source: name.to_string(),
                        law: d.law.name().to_string(),
                    };
                    dds::send(&cmd_pub, cmd.clone(), "torque_command");
                    cached = Some(cmd);
                    last = Some(k);
                    last_law = Some(d.law);
                    last_steps = d.steps_in_mode;
                }
            }
        }
        stats.publish(false);
        reactor.wait(Instant::now() + IDLE_WAKE);
    }
    stats.publish(true);
    info!("{}", stats.summary());
    if let Some(w) = worker.as_ref() {
        info!("MPC worker: {} plans taken", w.plans_taken);
    }
    Ok(true)
}
