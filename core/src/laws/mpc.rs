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
//!
//! Two ways to run the solves, one law:
//! - **inline** (offline sim, lockstep graph, design): the solve runs inside the sample that
//!   asks for it, as described above;
//! - **detached** (real-time graph, [`MpcLaw::detach`]): the heavy half ([`MpcSolver`]) moves to
//!   whoever runs it (the controller node's worker thread). At a solve sample the law leaves a
//!   [`SolveRequest`] in its outbox ([`MpcLaw::take_request`]) and answers the sample at once
//!   from the newest plan plus its first-stage feedback; a finished [`MpcPlan`] is handed back
//!   with [`MpcLaw::offer_plan`] whenever it is ready, and the prediction is advanced from the
//!   plan's sample to the present. No sample ever waits for a solve: a solve that outlasts a loop
//!   sample (or Ts_mpc) only makes the plan older; the next request goes out when the plan of
//!   the last one is back. Before the first plan of an entry the law answers with its fallback
//!   (κ_u at the upright through [`crate::laws::set::LawSet`], else the target's feed-forward).
//!   The inline way is the detached one with every plan back within its own sample.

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

impl CatchLaw {
    pub fn is_kappa_u(&self) -> bool {
        *self == Self::KappaU
    }
    /// What it is, for messages and tables.
    pub fn describe(&self) -> &'static str {
        match self {
            Self::KappaU => "the saturated LQR kappa_u",
            Self::Nmpc => "the NMPC (law nmpc)",
        }
    }
    /// Its value of `pendubot design --catch-law`.
    pub fn flag(&self) -> &'static str {
        match self {
            Self::KappaU => "kappa-u",
            Self::Nmpc => "nmpc",
        }
    }
}

/// The heavy half of [`MpcLaw`]: the NMPC and its solve. Owned by the law (inline) or by a
/// worker ([`MpcLaw::detach`]); `Send`, allocation-free per solve.
pub struct MpcSolver {
    nmpc: Option<Nmpc>,
    entry_iterations: usize,
}

impl std::fmt::Debug for MpcSolver {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MpcSolver")
            .field("entry_iterations", &self.entry_iterations)
            .finish_non_exhaustive()
    }
}

/// What the law asks of one solve (its feedback phase).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolveRequest {
    /// The estimate, in the law's local angles (offsets of the entry removed).
    pub x: State,
    /// Mean torque the law applied over the previous interval (0 at entry).
    pub u_applied: f64,
    /// First solve after the law was entered: forget the plan, re-seed, iterate.
    pub entry: bool,
    pub target: Target,
    /// Torque limit of the entry.
    pub limit: f64,
    /// Law sample (counted from the entry) the estimate belongs to.
    pub sample: u64,
    /// Entry this request belongs to (plans of an older entry are dropped).
    pub generation: u64,
}

/// Intervals of the planned trajectory a plan carries: a detached law whose plan came back
/// late (or whose next one is late) follows the plan's own trajectory, interval by interval.
pub const PLAN_STAGES: usize = 4;

/// What one solve returns: the torque for the interval from the request's sample, the
/// first-stage feedback gain, and the next intervals of the planned trajectory.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MpcPlan {
    /// Torque (finite, within the request's limit).
    pub u: f64,
    pub gain: [f64; 5],
    /// The request's estimate (local angles): the prediction starts here.
    pub x: State,
    /// Interval j of the plan (j·Ts_mpc after the request's sample): its torque and the
    /// planned state at its start (local angles); entry 0 is (`u`, `x`).
    pub stages: [(f64, State); PLAN_STAGES],
    pub sample: u64,
    pub generation: u64,
    pub stats: Option<NmpcStats>,
}

impl MpcSolver {
    fn new(params: &Params, cfg: NmpcConfig, target: Target, entry_iterations: usize) -> Self {
        let mut nmpc = Nmpc::new(*params, cfg).ok();
        if let Some(n) = nmpc.as_mut() {
            n.set_target(target);
        }
        Self {
            nmpc,
            entry_iterations,
        }
    }

    fn enter(&mut self, target: Target) {
        if let Some(n) = self.nmpc.as_mut() {
            n.reset();
            n.set_target(target);
            n.set_applied_torque(0.0);
        }
    }

    fn set_target(&mut self, target: Target) {
        if let Some(n) = self.nmpc.as_mut() {
            n.set_target(target);
        }
    }

    /// The model of the plans from the next solve on ([`Nmpc::set_params`]).
    pub fn set_params(&mut self, params: &Params) -> bool {
        self.nmpc
            .as_mut()
            .is_some_and(|n| n.set_params(*params).is_ok())
    }

    /// The feedback phase of `r` (at entry with the extra Gauss–Newton iterations). Call
    /// [`prepare`](Self::prepare) after handing the plan on.
    pub fn solve(&mut self, r: &SolveRequest) -> MpcPlan {
        if r.entry {
            self.enter(r.target);
        } else {
            self.set_target(r.target);
        }
        self.feedback(r)
    }

    fn feedback(&mut self, r: &SolveRequest) -> MpcPlan {
        let Some(n) = self.nmpc.as_mut() else {
            return MpcPlan {
                u: 0.0,
                gain: [0.0; 5],
                x: r.x,
                stages: [(0.0, r.x); PLAN_STAGES],
                sample: r.sample,
                generation: r.generation,
                stats: None,
            };
        };
        n.set_applied_torque(r.u_applied);
        let mut plan = n.feedback(&r.x);
        if r.entry {
            for _ in 0..self.entry_iterations {
                n.prepare_in_place();
                n.set_applied_torque(r.u_applied);
                plan = n.feedback(&r.x);
            }
        }
        let u = super::finite_within(plan.u, r.limit);
        let mut stages = [(u, r.x); PLAN_STAGES];
        let z = n.trajectory();
        for j in 1..PLAN_STAGES {
            stages[j] = match (z.get(j), z.get(j + 1)) {
                // Node j relative to the embedded node 0 (which is the request's estimate up to
                // whole turns), and the torque state at the end of interval j.
                (Some(zj), Some(zn)) => {
                    let x = [
                        r.x[0] + (zj[0] - z[0][0]),
                        r.x[1] + (zj[1] - z[0][1]),
                        r.x[2] + (zj[2] - z[0][2]),
                        r.x[3] + (zj[3] - z[0][3]),
                    ];
                    if x.iter().all(|v| v.is_finite()) {
                        (super::finite_within(zn[4], r.limit), x)
                    } else {
                        stages[j - 1]
                    }
                }
                _ => stages[j - 1],
            };
        }
        MpcPlan {
            u,
            gain: n.feedback_gain(),
            x: r.x,
            stages,
            sample: r.sample,
            generation: r.generation,
            stats: Some(n.stats()),
        }
    }

    /// The preparation phase of the next problem (shift, weights, linearization).
    pub fn prepare(&mut self) {
        if let Some(n) = self.nmpc.as_mut() {
            n.prepare();
        }
    }

    pub fn stats(&self) -> Option<NmpcStats> {
        self.nmpc.as_ref().map(|n| n.stats())
    }

    /// Live reconfiguration (issue 15): `fresh` (built elsewhere for the new configuration,
    /// e.g. off the loop) takes over the running plan of the current controller
    /// ([`Nmpc::warm_from`]: truncated or extended to its horizon) and replaces it. Returns the
    /// old controller, to be dropped off the loop. Call between solves (a sample boundary).
    pub fn reconfigure(&mut self, mut fresh: Nmpc) -> Option<Nmpc> {
        if let Some(old) = self.nmpc.as_ref() {
            fresh.warm_from(old);
        }
        self.nmpc.replace(fresh)
    }
}

/// Where the solves run.
enum Solves {
    Inline(Box<MpcSolver>),
    Detached {
        outbox: Option<SolveRequest>,
        /// A request of the current entry is out and its plan not back yet.
        awaiting: bool,
        stats: Option<NmpcStats>,
    },
}

pub struct MpcLaw {
    params: Params,
    cfg: NmpcConfig,
    target: Target,
    solves: Solves,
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
    // Detached only:
    /// Law samples since the entry.
    n: u64,
    /// Law sample of `x_pred`.
    pred_sample: u64,
    next_solve: u64,
    u_count: u32,
    have_plan: bool,
    generation: u64,
    /// The plan's intervals and the one followed now.
    stages: [(f64, State); PLAN_STAGES],
    stage: usize,
    plan_sample: u64,
}

impl std::fmt::Debug for MpcLaw {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MpcLaw")
            .field("cfg", &self.cfg)
            .field("target", &self.target)
            .field("ratio", &self.ratio)
            .field("detached", &self.is_detached())
            .finish_non_exhaustive()
    }
}

/// A clone starts fresh (same configuration, no plan, inline).
impl Clone for MpcLaw {
    fn clone(&self) -> Self {
        let mut m = Self::new(&self.params, self.cfg, self.target, self.ts);
        m.set_entry_iterations(self.entry_iterations);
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
        Self {
            params: *params,
            cfg,
            target,
            solves: Solves::Inline(Box::new(MpcSolver::new(params, cfg, target, 0))),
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
            n: 0,
            pred_sample: 0,
            next_solve: 0,
            u_count: 0,
            have_plan: false,
            generation: 0,
            stages: [(0.0, [0.0; 4]); PLAN_STAGES],
            stage: 0,
            plan_sample: 0,
        }
    }

    fn set_entry_iterations(&mut self, k: usize) {
        self.entry_iterations = k;
        if let Solves::Inline(s) = &mut self.solves {
            s.entry_iterations = k;
        }
    }

    /// The upright catch (with [`ENTRY_ITERATIONS`]).
    pub fn upright(params: &Params, cfg: NmpcConfig, ts: f64) -> Self {
        let mut m = Self::new(params, cfg, Target::upright(), ts);
        m.set_entry_iterations(ENTRY_ITERATIONS);
        m
    }

    /// Unified mode: the NMPC alone, from `target` (no entry iterations: seed 004's RTI).
    pub fn unified(params: &Params, cfg: NmpcConfig, target: Target, ts: f64) -> Self {
        Self::new(params, cfg, target, ts)
    }

    /// Runs the solves elsewhere from now on: returns the solver (its plan forgotten, current
    /// target set) for the caller's worker, or `None` if already detached. The law then answers
    /// every sample without solving; the caller moves [`take_request`](Self::take_request) to
    /// the solver and [`MpcSolver::solve`]'s plans back with [`offer_plan`](Self::offer_plan)
    /// (then calls [`MpcSolver::prepare`]). Call before the law is entered.
    pub fn detach(&mut self) -> Option<MpcSolver> {
        if self.is_detached() {
            return None;
        }
        let solver = MpcSolver::new(&self.params, self.cfg, self.target, self.entry_iterations);
        self.solves = Solves::Detached {
            outbox: None,
            awaiting: false,
            stats: None,
        };
        self.have_plan = false;
        Some(solver)
    }

    /// A new model for the plans and the law's own prediction (an identified one); inline,
    /// the solver's too (detached, whoever runs the solver sets it there). Refused (false,
    /// nothing changed) if the model is invalid.
    pub fn set_params(&mut self, params: &Params) -> bool {
        if params.check().is_err() {
            return false;
        }
        if let Solves::Inline(s) = &mut self.solves {
            if !s.set_params(params) {
                return false;
            }
        }
        self.params = *params;
        true
    }

    /// The NMPC configuration in effect.
    pub fn config(&self) -> &NmpcConfig {
        &self.cfg
    }

    /// Live reconfiguration (issue 15) at a sample boundary: `cfg` (validated, with the same
    /// `ts`, torque limit, bounds and solver kind as before: the parameters that can change
    /// live) from now on. Inline, the solver's controller is replaced by `fresh` (built for
    /// `cfg` off the loop; built here if `None`), warm-started from the running plan
    /// ([`MpcSolver::reconfigure`]); the old controller is returned to be dropped off the loop.
    /// Detached, only the law's copy changes: whoever runs the solver reconfigures it.
    pub fn reconfigure(&mut self, cfg: NmpcConfig, fresh: Option<Nmpc>) -> Option<Nmpc> {
        self.cfg = cfg;
        match &mut self.solves {
            Solves::Inline(s) => {
                let fresh = match fresh {
                    Some(f) => f,
                    None => Nmpc::new(self.params, cfg).ok()?,
                };
                s.reconfigure(fresh)
            }
            Solves::Detached { .. } => fresh,
        }
    }

    pub fn is_detached(&self) -> bool {
        matches!(self.solves, Solves::Detached { .. })
    }

    /// Detached: the request left at a solve sample, if any (taken once).
    pub fn take_request(&mut self) -> Option<SolveRequest> {
        match &mut self.solves {
            Solves::Detached { outbox, .. } => outbox.take(),
            Solves::Inline(_) => None,
        }
    }

    /// Detached: a finished solve. Plans of an earlier entry are dropped (returns false).
    pub fn offer_plan(&mut self, p: MpcPlan) -> bool {
        let Solves::Detached {
            awaiting, stats, ..
        } = &mut self.solves
        else {
            return false;
        };
        if p.generation != self.generation {
            return false;
        }
        *awaiting = false;
        if p.stats.is_some() {
            *stats = p.stats;
        }
        self.u_plan = super::finite_within(p.u, self.limit);
        self.gain = if p.gain.iter().all(|g| g.is_finite()) {
            p.gain
        } else {
            [0.0; 5]
        };
        self.x_pred = p.x;
        self.pred_sample = p.sample;
        self.plan_sample = p.sample;
        self.stages = p.stages;
        self.stage = 0;
        self.have_plan = p.x.iter().all(|v| v.is_finite());
        true
    }

    /// Detached: a plan of the current entry has arrived since it was entered.
    pub fn has_plan(&self) -> bool {
        match self.solves {
            Solves::Inline(_) => true,
            Solves::Detached { .. } => self.have_plan,
        }
    }

    /// A new target (a setpoint); the plan continues and the weights restart from the swing
    /// set ([`Nmpc::set_target`]). Detached: it reaches the solver with the next request.
    pub fn set_target(&mut self, target: Target) {
        self.target = target;
        if let Solves::Inline(s) = &mut self.solves {
            s.set_target(target);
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
        match &self.solves {
            Solves::Inline(s) => s.stats(),
            Solves::Detached { stats, .. } => *stats,
        }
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
        self.generation = self.generation.wrapping_add(1);
        self.n = 0;
        self.u_count = 0;
        self.have_plan = false;
        if let Solves::Inline(s) = &mut self.solves {
            s.enter(self.target);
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
        } else if self.is_detached() {
            if self.u_count > 0 {
                self.u_sum / self.u_count as f64
            } else {
                0.0
            }
        } else {
            self.u_sum / self.ratio as f64
        };
        self.u_sum = 0.0;
        self.u_count = 0;
        let req = SolveRequest {
            x: xs,
            u_applied,
            entry,
            target: self.target,
            limit: self.limit,
            sample: self.n,
            generation: self.generation,
        };
        match &mut self.solves {
            Solves::Inline(s) => {
                self.x_pred = xs;
                let plan = s.feedback(&req);
                self.u_plan = plan.u;
                self.gain = plan.gain;
                s.prepare();
            }
            Solves::Detached {
                outbox, awaiting, ..
            } => {
                *outbox = Some(req);
                *awaiting = true;
                self.next_solve = self.n + self.ratio as u64;
            }
        }
    }

    /// Torque at estimate `x` (within the limit, finite); before the first plan of a detached
    /// entry, the target's feed-forward torque.
    #[inline]
    pub fn torque(&mut self, x: &State) -> f64 {
        let ff = self.target.u_ref;
        self.torque_or(x, |_| ff)
    }

    /// As [`torque`](Self::torque), with `fallback` answering (detached) samples before the
    /// entry's first plan is back.
    #[inline]
    pub fn torque_or(&mut self, x: &State, fallback: impl FnOnce(&State) -> f64) -> f64 {
        if !x.iter().all(|v| v.is_finite()) {
            return 0.0;
        }
        if self.is_detached() {
            return self.torque_detached(x, fallback);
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

    fn torque_detached(&mut self, x: &State, fallback: impl FnOnce(&State) -> f64) -> f64 {
        let awaiting = matches!(self.solves, Solves::Detached { awaiting: true, .. });
        if self.n >= self.next_solve && !awaiting {
            self.solve(x, false);
        }
        let u = if self.have_plan {
            // A plan older than Ts_mpc: follow its next interval from the planned state there.
            let j = ((self.n.saturating_sub(self.plan_sample) / self.ratio as u64) as usize)
                .min(PLAN_STAGES - 1);
            if j > self.stage {
                self.stage = j;
                self.u_plan = super::finite_within(self.stages[j].0, self.limit);
                self.x_pred = self.stages[j].1;
                self.pred_sample = self.plan_sample + j as u64 * self.ratio as u64;
            }
            // The prediction from the plan's sample to this one (several steps when the plan
            // came back late).
            while self.pred_sample < self.n {
                self.x_pred = rk4_step(&self.params, &self.x_pred, self.u_plan, [0.0; 2], self.ts);
                self.pred_sample += 1;
            }
            let xs = self.local(x);
            let mut u = self.u_plan;
            for ((g, a), b) in self.gain.iter().zip(xs.iter()).zip(self.x_pred.iter()) {
                u += g * (a - b);
            }
            u
        } else {
            fallback(x)
        };
        self.n += 1;
        let u = if u.is_finite() {
            u.clamp(-self.limit, self.limit)
        } else {
            0.0
        };
        self.u_sum += u;
        self.u_count += 1;
        u
    }
}
