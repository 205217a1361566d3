//! The observer, supervisor and controller nodes: each wakes on its input topic, runs its core
//! stage for the new sample, publishes, and answers a re-published (duplicate) sample from its
//! cache so that lockstep recovery never runs a stage twice for one sample.

use crate::convert;
use crate::dds::{self, topics, Reactor};
use crate::graph::Setup;
use crate::stats::Latency;
use anyhow::Result;
use pendubot_core::laws::Law;
use pendubot_core::stages::{ControllerStage, EstimatorStage, SupervisorStage};
use pendubot_core::supervisor::Supervisor;
use pendubot_msgs::pendubot_msgs::{Jump, StateEstimate, SupervisorStatus, TorqueCommand};
use pendubot_msgs::sensor_msgs::JointState;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

const IDLE_WAKE: Duration = Duration::from_millis(100);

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
    let mut js_sub = dds::subscription::<JointState>(&mut node, &ns, topics::JOINT_STATES)?;
    let mut status_sub = dds::subscription::<SupervisorStatus>(&mut node, &ns, topics::STATUS)?;
    let est_pub = dds::publisher::<StateEstimate>(&mut node, &ns, topics::STATE_ESTIMATE)?;
    let mut reactor = Reactor::new()?;
    reactor.register(&mut js_sub, 0)?;
    reactor.register(&mut status_sub, 1)?;
    let mut stage = EstimatorStage::new(
        setup.scenario.controller.observer.build(setup.clock.ts),
        setup.clock.ts,
    );
    let observer_name = stage.observer_name().to_string();
    eprintln!("observer: {observer_name}");
    let lockstep = setup.lockstep();
    let mut last: Option<u64> = None;
    let mut cached: Option<StateEstimate> = None;
    let mut status_k: Option<u64> = None;
    let mut pending: Option<(u64, JointState, Instant)> = None;
    let mut cost = Latency::default();
    let mut waited_warned = false;
    while !stop.load(Ordering::Relaxed) {
        while let Some(s) = dds::take(&status_sub, "supervisor/status") {
            if status_k.is_none_or(|k| s.sample >= k) {
                status_k = Some(s.sample);
                // Offsets are cumulative; only the newest status may change them.
                stage.apply_offsets(s.angle_offsets);
            }
        }
        while let Some(js) = dds::take(&js_sub, "joint_states") {
            let k = setup.clock.sample_of(js.header.stamp);
            if pending.as_ref().is_none_or(|(pk, _, _)| k >= *pk) {
                pending = Some((k, js, Instant::now()));
            }
        }
        if let Some((k, js, since)) = pending.take() {
            match classify(k, last) {
                Step::Duplicate => {
                    if let Some(c) = &cached {
                        dds::send(&est_pub, c.clone(), "state_estimate");
                    }
                }
                Step::Old => {}
                Step::New => {
                    // Lockstep: the estimate of k needs the calibration decided at k−1.
                    let need = k.checked_sub(1);
                    let have = need.is_none() || status_k.is_some_and(|s| Some(s) >= need);
                    if lockstep && !have && since.elapsed() < Duration::from_secs(1) {
                        pending = Some((k, js, since));
                    } else {
                        if lockstep && !have && !waited_warned {
                            eprintln!("observer: WARNING no supervisor status for sample {} within 1 s; estimating sample {k} without it", k.saturating_sub(1));
                            waited_warned = true;
                        }
                        if js.position.len() < 2 {
                            eprintln!("observer: joint_states sample {k} has {} positions, expected 2: ignored", js.position.len());
                        } else {
                            let t0 = Instant::now();
                            let u_prev = js.effort.first().copied().unwrap_or(0.0);
                            let x_hat = stage.step([js.position[0], js.position[1]], u_prev);
                            cost.record(t0.elapsed().as_nanos() as u64);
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
        let deadline = if pending.is_some() {
            Instant::now() + Duration::from_millis(1)
        } else {
            Instant::now() + IDLE_WAKE
        };
        reactor.wait(deadline);
    }
    eprintln!(
        "observer: {} samples, update cost {}",
        cost.count(),
        cost.summary()
    );
    Ok(true)
}

/// Supervisor node: state_estimate → supervisor/status (+ supervisor/jumps, printed as they happen).
pub fn supervisor(setup: &Setup, name: &str, stop: &AtomicBool) -> Result<bool> {
    let ns = setup.namespace().to_string();
    let ctx = dds::context(&setup.network)?;
    let mut node = dds::node(&ctx, &ns, name)?;
    let mut est_sub = dds::subscription::<StateEstimate>(&mut node, &ns, topics::STATE_ESTIMATE)?;
    let status_pub = dds::publisher::<SupervisorStatus>(&mut node, &ns, topics::STATUS)?;
    let jump_pub = dds::publisher::<Jump>(&mut node, &ns, topics::JUMPS)?;
    let mut reactor = Reactor::new()?;
    reactor.register(&mut est_sub, 0)?;
    let sc = &setup.scenario;
    let cfg = sc.controller.supervisor.unwrap_or(setup.design.supervisor);
    let automaton = Supervisor::new(cfg, sc.ts, sc.initial.q, sc.initial.p);
    let mut stage = SupervisorStage::new(setup.params, sc.ts, automaton);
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
    while !stop.load(Ordering::Relaxed) {
        while let Some(est) = dds::take(&est_sub, "state_estimate") {
            let k = est.sample;
            match classify(k, last) {
                Step::Duplicate => {
                    if let Some(c) = &cached {
                        dds::send(&status_pub, c.clone(), "supervisor/status");
                    }
                }
                Step::Old => {}
                Step::New => {
                    let d = stage.step(setup.clock.t(k), est.x_hat);
                    for j in d.path_jump.iter().chain(d.mode_jump.iter()) {
                        println!("supervisor: {}", convert::jump_line(j));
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
        reactor.wait(Instant::now() + IDLE_WAKE);
    }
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
    let mut status_sub = dds::subscription::<SupervisorStatus>(&mut node, &ns, topics::STATUS)?;
    let cmd_pub = dds::publisher::<TorqueCommand>(&mut node, &ns, topics::TORQUE_COMMAND)?;
    let mut reactor = Reactor::new()?;
    reactor.register(&mut status_sub, 0)?;
    let sc = &setup.scenario;
    let law_set = setup.design.law_set(&setup.params, &sc.controller);
    let mut stage = ControllerStage::new(law_set, sc.plant.hardware.torque_limit);
    eprintln!(
        "{name}: computes {}",
        laws.iter().map(|l| l.name()).collect::<Vec<_>>().join(", ")
    );
    let mut last: Option<u64> = None;
    let mut cached: Option<TorqueCommand> = None;
    let mut last_law: Option<Law> = None;
    let mut last_steps = 0u64;
    let mut cost = Latency::default();
    while !stop.load(Ordering::Relaxed) {
        while let Some(status) = dds::take(&status_sub, "supervisor/status") {
            let k = status.sample;
            let mut d = match convert::decision(&status, &setup.clock) {
                Ok(d) => d,
                Err(e) => {
                    eprintln!("{name}: supervisor/status sample {k}: {e}: ignored");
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
                    }
                }
                Step::Old => {}
                Step::New => {
                    // A law whose start this node missed (lost samples in real time) starts now.
                    if last_law != Some(d.law) || d.steps_in_mode < last_steps {
                        d.law_entered = true;
                    }
                    let t0 = Instant::now();
                    let u = stage.step(&d);
                    cost.record(t0.elapsed().as_nanos() as u64);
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
        reactor.wait(Instant::now() + IDLE_WAKE);
    }
    eprintln!(
        "{name}: {} commands, compute cost {}",
        cost.count(),
        cost.summary()
    );
    Ok(true)
}
