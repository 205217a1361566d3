//! The NMPC ([`crate::mpc::Nmpc`], SPEC §6) as a law of the hybrid supervisor: the catch at
//! the upright (q = −3) when `controller.catch_law: nmpc`.
//!
//! The MPC solves on its own grid Ts_mpc (`controller.nmpc.ts`, default 10 ms), the loop runs
//! at Ts: `m = round(Ts_mpc / Ts)` samples per solve (at least 1). At the sample the law is
//! entered, and every m samples after, one RTI step runs (feedback on x̂, then the preparation
//! of the next problem); at entry a few more Gauss–Newton iterations on the same problem
//! ([`ENTRY_ITERATIONS`]) replace the rest-to-rest first guess by a plan for the actual state.
//! Every loop sample is answered from the newest plan: its torque ū plus the first-stage
//! feedback gain ([`Nmpc::feedback_gain`]) on the deviation of x̂ from the plan's prediction
//! (the plan's state advanced by RK4 at Ts with ū). The MPC's own torque state is the mean of
//! the torques this law applied over the previous interval (0 at entry: the law only knows its
//! own outputs, so that a controller node serving it alone computes what the offline stack
//! computes). No clocks, no threads: deterministic.

use crate::model::integrate::rk4_step;
use crate::model::{Params, State};
use crate::mpc::{Nmpc, NmpcConfig, NmpcStats, Target};
use serde::{Deserialize, Serialize};
use std::f64::consts::TAU;

/// Extra Gauss–Newton iterations at entry.
pub const ENTRY_ITERATIONS: usize = 10;

/// Which law catches at the upright (`controller.catch_law`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum CatchLaw {
    /// The saturated LQR κ_u (seed 002).
    #[default]
    KappaU,
    /// The NMPC (`controller.nmpc`).
    Nmpc,
}

pub struct MpcLaw {
    params: Params,
    cfg: NmpcConfig,
    target: Target,
    nmpc: Option<Nmpc>,
    ts: f64,
    ratio: u32,
    count: u32,
    u_plan: f64,
    gain: [f64; 5],
    x_pred: State,
    offsets: [f64; 2],
    u_sum: f64,
    limit: f64,
    entry_iterations: usize,
}

impl std::fmt::Debug for MpcLaw {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MpcLaw")
            .field("cfg", &self.cfg)
            .field("target", &self.target)
            .field("ratio", &self.ratio)
            .finish_non_exhaustive()
    }
}

/// A clone starts fresh (same configuration, no plan).
impl Clone for MpcLaw {
    fn clone(&self) -> Self {
        let mut m = Self::new(&self.params, self.cfg, self.target, self.ts);
        m.entry_iterations = self.entry_iterations;
        m
    }
}

impl MpcLaw {
    /// `cfg` must have passed [`NmpcConfig::validate`]; `ts` is the loop sample time.
    pub fn new(params: &Params, cfg: NmpcConfig, target: Target, ts: f64) -> Self {
        let ratio = if ts > 0.0 && ts.is_finite() {
            ((cfg.ts / ts).round() as u32).max(1)
        } else {
            1
        };
        let mut nmpc = Nmpc::new(*params, cfg).ok();
        if let Some(n) = nmpc.as_mut() {
            n.set_target(target);
        }
        Self {
            params: *params,
            cfg,
            target,
            nmpc,
            ts,
            ratio,
            count: 0,
            u_plan: 0.0,
            gain: [0.0; 5],
            x_pred: [0.0; 4],
            offsets: [0.0; 2],
            u_sum: 0.0,
            limit: cfg.torque_limit,
            entry_iterations: 0,
        }
    }

    /// The upright catch (with [`ENTRY_ITERATIONS`]).
    pub fn upright(params: &Params, cfg: NmpcConfig, ts: f64) -> Self {
        let mut m = Self::new(params, cfg, Target::upright(), ts);
        m.entry_iterations = ENTRY_ITERATIONS;
        m
    }

    /// Unified mode: the NMPC alone, from `target` (no entry iterations: seed 004's RTI).
    pub fn unified(params: &Params, cfg: NmpcConfig, target: Target, ts: f64) -> Self {
        Self::new(params, cfg, target, ts)
    }

    /// A new target (a setpoint); the plan continues and the weights restart from the swing
    /// set ([`Nmpc::set_target`]).
    pub fn set_target(&mut self, target: Target) {
        self.target = target;
        if let Some(n) = self.nmpc.as_mut() {
            n.set_target(target);
        }
    }

    pub fn target(&self) -> Target {
        self.target
    }

    /// Loop samples per solve.
    pub fn ratio(&self) -> u32 {
        self.ratio
    }

    pub fn stats(&self) -> Option<NmpcStats> {
        self.nmpc.as_ref().map(|n| n.stats())
    }

    /// The law becomes active at estimate `x` with the torque limit `limit`.
    pub fn enter(&mut self, x: &State, limit: f64) {
        self.offsets = [TAU * (x[0] / TAU).round(), TAU * (x[2] / TAU).round()];
        if !(self.offsets[0].is_finite() && self.offsets[1].is_finite()) {
            self.offsets = [0.0; 2];
        }
        self.count = 0;
        self.u_sum = 0.0;
        self.limit = if limit.is_finite() && limit > 0.0 {
            limit.min(self.cfg.torque_limit)
        } else {
            self.cfg.torque_limit
        };
        if let Some(n) = self.nmpc.as_mut() {
            n.reset();
            n.set_target(self.target);
            n.set_applied_torque(0.0);
        }
        self.solve(x, true);
    }

    fn local(&self, x: &State) -> State {
        [x[0] - self.offsets[0], x[1], x[2] - self.offsets[1], x[3]]
    }

    fn solve(&mut self, x: &State, entry: bool) {
        let xs = self.local(x);
        let u_applied = if entry {
            0.0
        } else {
            self.u_sum / self.ratio as f64
        };
        self.u_sum = 0.0;
        self.x_pred = xs;
        let Some(n) = self.nmpc.as_mut() else {
            self.u_plan = 0.0;
            self.gain = [0.0; 5];
            return;
        };
        n.set_applied_torque(u_applied);
        let mut plan = n.feedback(&xs);
        if entry {
            for _ in 0..self.entry_iterations {
                n.prepare_in_place();
                n.set_applied_torque(u_applied);
                plan = n.feedback(&xs);
            }
        }
        self.u_plan = super::finite_within(plan.u, self.limit);
        self.gain = n.feedback_gain();
        n.prepare();
    }

    /// Torque at estimate `x` (within the limit, finite).
    #[inline]
    pub fn torque(&mut self, x: &State) -> f64 {
        if !x.iter().all(|v| v.is_finite()) {
            return 0.0;
        }
        if self.count >= self.ratio {
            self.count = 0;
            self.solve(x, false);
        }
        let u = if self.count == 0 {
            self.u_plan
        } else {
            self.x_pred = rk4_step(&self.params, &self.x_pred, self.u_plan, [0.0; 2], self.ts);
            let xs = self.local(x);
            let mut u = self.u_plan;
            for ((g, a), b) in self.gain.iter().zip(xs.iter()).zip(self.x_pred.iter()) {
                u += g * (a - b);
            }
            u
        };
        self.count += 1;
        let u = if u.is_finite() {
            u.clamp(-self.limit, self.limit)
        } else {
            0.0
        };
        self.u_sum += u;
        u
    }
}
