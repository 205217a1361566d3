//! The controller stack of one sample, as the DDS graph splits it across nodes:
//! calibration offsets + observer (observer node) → supervisor (supervisor node) →
//! active law (controller nodes) → torque command.

use crate::laws::reset::{AngleOffsets, RestEstimator};
use crate::laws::set::LawSet;
use crate::laws::Law;
use crate::model::{Energies, Params, State};
use crate::observers::Observer;
use crate::supervisor::{Jump, Mode, Supervisor};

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
    pub params: Params,
    pub ts: f64,
    pub torque_limit: f64,
    pub observer: Box<dyn Observer>,
    pub offsets: AngleOffsets,
    rest: RestEstimator,
    pub supervisor: Supervisor,
    pub laws: LawSet,
    u_prev: f64,
    started: bool,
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
        Self {
            params,
            ts,
            torque_limit,
            observer,
            offsets: AngleOffsets::default(),
            rest: RestEstimator::default(),
            supervisor,
            laws,
            u_prev: 0.0,
            started: false,
        }
    }

    /// Starts the observer at a known state instead of the first measurement (for checks that
    /// model a transition entered with a converged estimate).
    pub fn start_estimate_at(&mut self, x: &State) {
        let y = self.offsets.apply([x[0], x[2]]);
        self.observer.reset(y);
        self.observer.initialize(x, self.ts);
        self.started = true;
        let law = self.supervisor.law();
        self.laws.enter(law, x, self.torque_limit);
    }

    /// Length of the end of the calibration over which the rest position is estimated [s]
    /// (the first half lets the release transient pass).
    fn rest_window(&self) -> f64 {
        0.5 * self.supervisor.cfg.timers.t_calib
    }

    /// One sample at time `t` from the raw encoder angles. Jumps are appended to `jumps`
    /// (which allocates only when a jump happens).
    pub fn step(&mut self, t: f64, raw: [f64; 2], jumps: &mut Vec<Jump>) -> ControlSample {
        let y = self.offsets.apply(raw);
        if !self.started {
            self.observer.reset(y);
            self.started = true;
            let x0 = self.observer.update(y, 0.0);
            let law = self.supervisor.law();
            self.laws.enter(law, &x0, self.torque_limit);
            return self.finish(t, x0, jumps);
        }
        let x_hat = self.observer.update(y, self.u_prev);
        self.finish(t, x_hat, jumps)
    }

    fn finish(&mut self, t: f64, mut x_hat: State, jumps: &mut Vec<Jump>) -> ControlSample {
        let mut energies = Energies::of(&self.params, &x_hat);
        let before = self.supervisor.law();
        let outcome = self.supervisor.step(t, &energies);
        if let Some(j) = outcome.path_jump {
            jumps.push(j);
        }
        if let Some(j) = outcome.mode_jump {
            jumps.push(j);
            if j.to == Mode::Reset {
                self.rest
                    .start((self.rest_window() / self.ts).round() as u64);
            }
        }
        if outcome.rezero {
            if let Some(delta) = self.rest.correction() {
                self.offsets.0[0] += delta[0];
                self.offsets.0[1] += delta[1];
                self.observer.shift_angles(delta);
                x_hat[0] -= delta[0];
                x_hat[2] -= delta[1];
                energies = Energies::of(&self.params, &x_hat);
            }
        }
        if self.supervisor.mode() == Mode::Reset {
            // The last part of the calibration window estimates the rest position.
            if self.supervisor.timer() >= self.supervisor.cfg.timers.t_calib - self.rest_window() {
                self.rest.add([x_hat[0], x_hat[2]]);
            }
        }
        let law = self.supervisor.law();
        if law != before || outcome.mode_jump.is_some() || outcome.path_jump.is_some() {
            self.laws.enter(law, &x_hat, self.torque_limit);
        }
        let step = self.supervisor.steps_in_mode() as usize;
        let raw_u = self.laws.torque(law, step, &x_hat);
        let u = if raw_u.is_finite() {
            raw_u.clamp(-self.torque_limit, self.torque_limit)
        } else {
            0.0
        };
        self.u_prev = u;
        ControlSample {
            x_hat,
            energies,
            law,
            u,
        }
    }
}
