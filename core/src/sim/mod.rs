//! The offline closed loop: simulated plant + controller stack at Ts, sample by sample.
//!
//! The controller stack comes assembled (`Design::assemble`), so the simulation knows nothing
//! of designs: the same stack the nodes run.

pub mod feed;

use crate::config::Scenario;
use crate::laws::Law;
use crate::model::{Energies, Equilibrium, Params, State};
use crate::mpc::SetpointTracker;
use crate::plant::SimulatedPlant;
use crate::stages::ControlStack;
use crate::supervisor::{Jump, Mode};
use crate::stages::EstimatorStage;
use feed::{MeasuredVelocity, NoisyEstimate, VelocityCell};
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// One recorded sample of a run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Sample {
    pub t: f64,
    pub x: State,
    pub x_hat: State,
    pub u: f64,
    pub q: i8,
    pub p: u8,
    pub law: Law,
    /// Energies of the estimate (what the supervisor saw).
    pub energies: Energies,
}

/// When a run may stop early.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StopRule {
    /// Run for the scenario's full duration.
    FullDuration,
    /// Stop once the upright catch has been held this long [s].
    HeldFor(f64),
}

/// Outcome of a run (the `--json` of `pendubot sim`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunSummary {
    /// Ends in q = −3, entered at `catch_time_s` and never left, with the true state inside the
    /// catch entry set (true W_u < c_u).
    pub caught: bool,
    pub catch_time_s: Option<f64>,
    pub jumps: Vec<JumpRecord>,
    pub final_state: State,
    pub max_abs_torque: f64,
    pub steps: u64,
    /// Unified mode: each setpoint of the schedule, reached and held or not.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub setpoints: Vec<SetpointRecord>,
}

/// One setpoint of a unified-mode run (`pendubot sim --json`: `setpoints`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SetpointRecord {
    /// The name, or `[φ1, φ2]`.
    pub target: String,
    pub commanded_at_s: f64,
    /// Since when the state stayed at the target (|angle errors| < 0.05 rad, |velocities|
    /// < 0.5 rad/s) until the next change; None: not reached, or not held.
    pub reached_at_s: Option<f64>,
    pub held: bool,
}

/// A jump in report form: `{t, from, to, rule}` with q codes and p.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct JumpRecord {
    pub t: f64,
    pub from: i8,
    pub to: i8,
    pub p: u8,
    pub rule: u8,
}

impl From<&Jump> for JumpRecord {
    fn from(j: &Jump) -> Self {
        Self {
            t: j.t,
            from: j.from.q(),
            to: j.to.q(),
            p: j.to_path.p(),
            rule: j.rule.number(),
        }
    }
}

/// A running closed loop: the scenario's simulated plant and the controller stack.
pub struct Run {
    pub plant: SimulatedPlant,
    pub stack: ControlStack,
    pub jumps: Vec<Jump>,
    pub max_abs_torque: f64,
    catch_since: Option<f64>,
    setpoints: Option<(SetpointTracker, Vec<String>)>,
    /// Measured velocities for a pass-through feed (`plant.sensing.measured_velocity`).
    velocity_cell: Option<Arc<VelocityCell>>,
    /// `controller.nmpc_changes`: (sample, configuration), and the next one due.
    nmpc_changes: Vec<(u64, crate::mpc::NmpcConfig)>,
    nmpc_next: usize,
}

/// The simulated plant of a scenario in closed loop with `stack` (assembled for the scenario).
pub fn build(scenario: &Scenario, mut stack: ControlStack) -> Run {
    let params = scenario.plant.params();
    let pc = &scenario.plant;
    let pulses = scenario
        .random_pulses
        .map(|r| r.draw(scenario.duration, scenario.seed))
        .unwrap_or_default();
    let plant = SimulatedPlant::new(
        params,
        scenario.plant.hardware,
        scenario.ts,
        scenario.initial.state,
        scenario.disturbances.clone(),
        scenario.seed,
    )
    .with_effects(
        pc.true_params(),
        &pc.mismatch,
        pc.actuator,
        pc.sensing,
        pulses,
        scenario.seed,
    );
    let ts = scenario.ts;
    // The delay predictor stays outermost, after any feed wrapping of the observer.
    let predictor = stack.estimator.take_predictor();
    let identifier = stack.estimator.take_identifier();
    let velocity_cell = if pc.sensing.measured_velocity {
        let cell = Arc::new(VelocityCell::default());
        stack.estimator = EstimatorStage::new(Box::new(MeasuredVelocity::new(cell.clone())), ts);
        Some(cell)
    } else {
        if pc.sensing.velocity_noise_std > 0.0 {
            let placeholder = MeasuredVelocity::new(Arc::default());
            let inner =
                std::mem::replace(&mut stack.estimator, EstimatorStage::new(Box::new(placeholder), ts));
            let noisy = NoisyEstimate::new(
                inner,
                pc.sensing.velocity_noise_std,
                scenario.seed ^ 0x7E10_u64.rotate_left(48),
            );
            stack.estimator = EstimatorStage::new(Box::new(noisy), ts);
        }
        None
    };
    stack.estimator.set_predictor(predictor);
    stack.estimator.set_identifier(identifier);
    Run {
        nmpc_changes: scenario.nmpc_schedule().unwrap_or_default(),
        nmpc_next: 0,
        velocity_cell,
        plant,
        stack,
        jumps: Vec::with_capacity(64),
        max_abs_torque: 0.0,
        catch_since: None,
        setpoints: if scenario.unified() {
            Some((
                SetpointTracker::new(scenario.setpoint_schedule().unwrap_or_default()),
                scenario
                    .setpoints
                    .iter()
                    .map(|s| s.target.label())
                    .collect(),
            ))
        } else {
            None
        },
    }
}

impl Run {
    /// One closed-loop sample: measure, control, advance. Returns the sample (for recording).
    #[inline]
    pub fn step(&mut self) -> Sample {
        let t = self.plant.time();
        let y = self.plant.measure();
        if let Some(cell) = &self.velocity_cell {
            cell.set(self.plant.measure_velocities());
        }
        let x = self.plant.state();
        // Scheduled NMPC changes at their sample, before anything of it (as a live parameter
        // change reaches the graph's MPC node).
        while let Some((k, cfg)) = self.nmpc_changes.get(self.nmpc_next).copied() {
            if k > self.plant.steps() {
                break;
            }
            self.nmpc_next += 1;
            if let Some(m) = self.stack.controller.laws.mpc.as_mut() {
                // Built here: the offline run is not timed (the graph builds it off the loop).
                m.reconfigure(cfg, None);
            }
        }
        if let Some((tracker, _)) = self.setpoints.as_mut() {
            if let Some(target) = tracker.change_at(t) {
                if let Some(m) = self.stack.controller.laws.mpc.as_mut() {
                    m.set_target(target);
                }
            }
            tracker.observe(t, &x);
        }
        let c = self.stack.step(t, y, &mut self.jumps);
        let applied = self.plant.advance(c.u);
        self.max_abs_torque = self.max_abs_torque.max(applied.abs());
        let sup = self.stack.supervisor();
        if sup.mode() == Mode::CatchUpright {
            if self.catch_since.is_none() {
                self.catch_since = Some(t);
            }
        } else {
            self.catch_since = None;
        }
        Sample {
            t,
            x,
            x_hat: c.x_hat,
            u: applied,
            q: sup.mode().q(),
            p: sup.path().p(),
            law: c.law,
            energies: c.energies,
        }
    }

    /// Time the current upright catch began, if the supervisor is in q = −3.
    pub fn catch_since(&self) -> Option<f64> {
        self.catch_since
    }

    pub fn summary(&self, params: &Params, upright_threshold: f64) -> RunSummary {
        let x = self.plant.state();
        let upright = crate::model::energy::w(params, Equilibrium::Upright, &x) < upright_threshold;
        let mut caught = self.catch_since.is_some() && upright;
        let setpoints: Vec<SetpointRecord> = match &self.setpoints {
            Some((tracker, labels)) => tracker
                .clone()
                .finish()
                .iter()
                .zip(labels)
                .map(|(o, label)| SetpointRecord {
                    target: label.clone(),
                    commanded_at_s: o.commanded_at_s,
                    reached_at_s: o.reached_at_s,
                    held: o.held,
                })
                .collect(),
            None => Vec::new(),
        };
        if self.setpoints.is_some() {
            // Unified mode: success is every setpoint reached and held.
            caught = setpoints.iter().all(|s| s.held);
        }
        RunSummary {
            setpoints,
            caught,
            catch_time_s: if caught { self.catch_since } else { None },
            jumps: self.jumps.iter().map(JumpRecord::from).collect(),
            final_state: x,
            max_abs_torque: self.max_abs_torque,
            steps: self.plant.steps(),
        }
    }
}

/// Runs a scenario with its assembled controller stack; `record` receives every sample (pass
/// `|_| {}` to record nothing).
pub fn run(
    scenario: &Scenario,
    stack: ControlStack,
    stop: StopRule,
    mut record: impl FnMut(&Sample),
) -> RunSummary {
    let mut r = build(scenario, stack);
    let n = (scenario.duration / scenario.ts).round() as u64;
    for _ in 0..n {
        let s = r.step();
        record(&s);
        if let (StopRule::HeldFor(hold), Some(since)) = (stop, r.catch_since) {
            if s.t - since >= hold {
                break;
            }
        }
    }
    // Caught means physically upright too: the true state inside the catch entry set.
    let entry = r.stack.supervisor().cfg.thresholds.c_u;
    r.summary(&scenario.plant.params(), entry)
}
