//! The NMHE ([`crate::mpc::Nmhe`], SPEC §5, seed 004) as a loop-rate observer.
//!
//! The NMHE runs on its own grid Ts_mhe (default 10 ms), the loop at Ts (e.g. 0.5 ms):
//! `m = round(Ts_mhe / Ts)` loop samples per window step (at least 1). At every m-th sample the
//! window takes the measurement and the mean of the m torques applied since the last window
//! step (the zero-order hold over Ts_mhe that best matches the loop's torques) and one RTI step
//! gives x̂. In between, x̂ is predicted from the newest estimate with the model (one RK4 step
//! of Ts with the torque applied over the sample), so an estimate is available every sample.
//! Allocation-free per update (the window is allocated at construction).

use super::Observer;
use crate::model::integrate::rk4_step;
use crate::model::{Params, State};
use crate::mpc::{Nmhe, NmheConfig};

pub struct MovingHorizon {
    params: Params,
    ts: f64,
    /// Loop samples per NMHE step.
    ratio: u32,
    /// Loop samples since the last NMHE step.
    count: u32,
    /// Sum of the torques applied since the last NMHE step.
    u_sum: f64,
    x: State,
    /// `None` only if the NMHE could not be built (parameters rejected; unreachable with a
    /// validated configuration): the observer then only predicts and takes the angles.
    nmhe: Option<Nmhe>,
}

impl MovingHorizon {
    /// `cfg` must have passed [`NmheConfig::validate`].
    pub fn new(params: &Params, cfg: NmheConfig, ts: f64) -> Self {
        let ratio = if ts > 0.0 && ts.is_finite() {
            ((cfg.ts / ts).round() as u32).max(1)
        } else {
            1
        };
        Self {
            params: *params,
            ts,
            ratio,
            count: 0,
            u_sum: 0.0,
            x: [0.0; 4],
            nmhe: Nmhe::new(*params, cfg, &[0.0; 4]).ok(),
        }
    }

    /// Loop samples per NMHE step.
    pub fn ratio(&self) -> u32 {
        self.ratio
    }

    /// The estimator's counters (solves, QP failures, iterations).
    pub fn nmhe(&self) -> Option<&Nmhe> {
        self.nmhe.as_ref()
    }

    fn restart(&mut self, x: State) {
        self.x = x;
        self.count = 0;
        self.u_sum = 0.0;
        if let Some(n) = self.nmhe.as_mut() {
            n.reset(&x);
        }
    }
}

impl Observer for MovingHorizon {
    fn name(&self) -> &'static str {
        "mhe"
    }
    fn reset(&mut self, y: [f64; 2]) {
        self.restart([y[0], 0.0, y[1], 0.0]);
    }
    fn initialize(&mut self, x: &State, _ts: f64) {
        self.restart(*x);
    }
    #[inline]
    fn update(&mut self, y: [f64; 2], u_prev: f64) -> State {
        let u = if u_prev.is_finite() { u_prev } else { 0.0 };
        self.count += 1;
        self.u_sum += u;
        if self.count >= self.ratio {
            let u_mean = self.u_sum / self.count as f64;
            self.count = 0;
            self.u_sum = 0.0;
            if let Some(n) = self.nmhe.as_mut() {
                let x = n.update(y, u_mean);
                if x.iter().all(|v| v.is_finite()) {
                    self.x = x;
                    return x;
                }
                // A non-finite window: restart it from the prediction.
                let xp = rk4_step(&self.params, &self.x, u, [0.0; 2], self.ts);
                self.x = [y[0], xp[1], y[1], xp[3]];
                n.reset(&self.x);
                return self.x;
            }
        }
        let xp = rk4_step(&self.params, &self.x, u, [0.0; 2], self.ts);
        self.x = if xp.iter().all(|v| v.is_finite()) {
            xp
        } else {
            [y[0], 0.0, y[1], 0.0]
        };
        if self.nmhe.is_none() {
            self.x[0] = y[0];
            self.x[2] = y[1];
        }
        self.x
    }
    fn shift_angles(&mut self, delta: [f64; 2]) {
        // Same convention as the other observers: the measured angles drop by `delta`.
        self.x[0] -= delta[0];
        self.x[2] -= delta[1];
        if let Some(n) = self.nmhe.as_mut() {
            n.shift_angles([-delta[0], -delta[1]]);
        }
    }
}
