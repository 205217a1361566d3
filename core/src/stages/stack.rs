//! The controller of one sample in one process: the three [`crate::stages`] chained exactly as
//! the ROS 2 graph chains them across nodes. A design assembles it for a scenario
//! (`Design::assemble`); the nodes each take their stage out of it.

use super::{ControllerStage, EstimatorStage, SupervisorStage};
use crate::laws::set::LawSet;
use crate::laws::Law;
use crate::model::{Energies, Params, State};
use crate::observers::Observer;
use crate::supervisor::{Jump, Supervisor};

/// Result of one controller sample.
#[derive(Debug, Clone, Copy)]
pub struct ControlSample {
    pub x_hat: State,
    pub energies: Energies,
    pub law: Law,
    /// Torque command, clipped to the configured limit.
    pub u: f64,
}

pub struct ControlStack {
    pub estimator: EstimatorStage,
    pub supervision: SupervisorStage,
    pub controller: ControllerStage,
    u_prev: f64,
}

impl ControlStack {
    pub fn new(
        params: Params,
        ts: f64,
        torque_limit: f64,
        observer: Box<dyn Observer>,
        supervisor: Supervisor,
        laws: LawSet,
    ) -> Self {
        let mut estimator = EstimatorStage::new(observer, ts);
        estimator.set_model(params);
        let mut controller = ControllerStage::new(laws, torque_limit);
        controller.set_model(params, ts);
        Self {
            estimator,
            supervision: SupervisorStage::new(params, ts, supervisor),
            controller,
            u_prev: 0.0,
        }
    }

    /// The automaton (for its mode, path, timer).
    pub fn supervisor(&self) -> &Supervisor {
        &self.supervision.supervisor
    }

    /// Starts the observer at a known state instead of the first measurement.
    pub fn start_estimate_at(&mut self, x: &State) {
        self.estimator.start_at(x);
    }

    /// One sample at time `t` from the raw encoder angles. Jumps are appended to `jumps`
    /// (which allocates only when a jump happens).
    #[inline]
    pub fn step(&mut self, t: f64, raw: [f64; 2], jumps: &mut Vec<Jump>) -> ControlSample {
        let x_hat = self.estimator.step(raw, self.u_prev);
        if let Some(model) = self.estimator.take_model_update() {
            self.controller.set_reswing_model(&model);
        }
        let d = self.supervision.step(t, x_hat);
        jumps.extend(d.path_jump.iter().chain(d.mode_jump.iter()).copied());
        let u = self.controller.step(&d);
        if d.rezeroed {
            self.estimator.apply_offsets(d.offsets);
        }
        self.u_prev = u;
        ControlSample {
            x_hat: d.x_hat,
            energies: d.energies,
            law: d.law,
            u,
        }
    }
}
