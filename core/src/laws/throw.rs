//! α: throws between equilibrium neighbourhoods, built from collocated PFL (SPEC §3).
//!
//! A throw is designed once (see `design`) as a recorded torque schedule from the exact start
//! equilibrium. At run time it executes in one of three modes:
//! * `replay` — the recorded schedule open loop, as seed 002 does;
//! * `live_pfl` — the PFL law with the designed gains and reference, closed loop;
//! * `tracking` — the nominal trajectory of the schedule tracked with time-varying LQR.

use super::lqr::LqrWeights;
use super::pfl::{pfl_torque, PflGains};
use crate::linalg::lqr_gain;
use crate::model::integrate::rk4_step;
use crate::model::linearize::discrete_jacobians;
use crate::model::{Equilibrium, Params, State};
use nalgebra::{Matrix4, Vector4};
use serde::{Deserialize, Serialize};
use std::f64::consts::TAU;

/// The three throws of the automaton, one name for each throughout the stack (modes, laws,
/// design file, evidence). [`ThrowKind::name`] is the seed's law name on the wire.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ThrowKind {
    /// α_{r→u}: from rest up to the upright (q = 2).
    Up,
    /// α_{ur→r}: from A_ur down to rest (q = 1, p = 1).
    DownFromUr,
    /// α_{ru→r}: from A_ru down to rest (q = 1, p = 2).
    DownFromRu,
}

impl ThrowKind {
    pub const ALL: [ThrowKind; 3] = [ThrowKind::Up, ThrowKind::DownFromUr, ThrowKind::DownFromRu];
    /// The seed's name of the law (`alpha_r_u`, ...), as messages and reports carry it.
    pub fn name(self) -> &'static str {
        match self {
            Self::Up => "alpha_r_u",
            Self::DownFromUr => "alpha_ur_r",
            Self::DownFromRu => "alpha_ru_r",
        }
    }
    /// Position in arrays indexed by throw ([`ThrowKind::ALL`] order).
    pub fn index(self) -> usize {
        match self {
            Self::Up => 0,
            Self::DownFromUr => 1,
            Self::DownFromRu => 2,
        }
    }
    /// The equilibrium the throw starts from.
    pub fn from(self) -> Equilibrium {
        match self {
            Self::Up => Equilibrium::Rest,
            Self::DownFromUr => Equilibrium::UprightRest,
            Self::DownFromRu => Equilibrium::RestUpright,
        }
    }
    /// The equilibrium the throw lands at.
    pub fn to(self) -> Equilibrium {
        match self {
            Self::Up => Equilibrium::Upright,
            Self::DownFromUr | Self::DownFromRu => Equilibrium::Rest,
        }
    }
}

/// How a throw is executed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ThrowMode {
    Replay,
    LivePfl,
    #[default]
    Tracking,
}

/// A designed throw: what `pendubot design` records and the supervisor loads.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ThrowSchedule {
    pub from: Equilibrium,
    pub to: Equilibrium,
    /// Sample time the schedule was recorded at [s].
    pub ts: f64,
    /// PFL outer-loop gains that produced the schedule.
    pub gains: PflGains,
    /// Link-1 reference relative to the start equilibrium's φ1 [rad].
    pub phi1_ref_offset: f64,
    /// Sample at which the nominal trajectory enters the target set deepest (the landing).
    pub landing_step: usize,
    /// Recorded torque, one value per sample: PFL up to the landing, then the target's
    /// catch law on the nominal (so the nominal ends at the target equilibrium).
    pub torque: Vec<f64>,
}

/// Runtime throw law.
#[derive(Debug, Clone)]
pub struct Throw {
    pub schedule: ThrowSchedule,
    pub mode: ThrowMode,
    params: Params,
    /// Nominal states x_nom[k] (reproduced from the schedule), for tracking.
    nominal: Vec<State>,
    /// Time-varying LQR gains along the nominal, for tracking.
    gains: Vec<[f64; 4]>,
    /// Multiples of 2π that map the start equilibrium onto the equivalent the throw began at.
    anchor: [f64; 2],
    /// Execute the mirror image of the throw (x ↦ 2e − x, u ↦ −u about the start equilibrium e;
    /// the dynamics are odd about every unforced equilibrium). Chosen at entry.
    mirrored: bool,
    /// Tracking gave up (the state left the nominal by more than [`TRACKING_ABANDON_RAD`]).
    abandoned: bool,
    /// Damping applied once tracking has given up (κ_e's λ): a time-varying LQR far from its
    /// nominal commands meaningless saturated torque that can spin link 1 up to hundreds of
    /// rad/s before the throw timer expires; removing energy instead hands the supervisor's
    /// recovery a calmer arm.
    pub fallback_damping: f64,
}

/// Angle deviation from the nominal beyond which a tracking throw is considered lost [rad].
pub const TRACKING_ABANDON_RAD: f64 = 0.8;

/// Look-ahead used at entry to choose between the throw and its mirror image [s].
const MIRROR_LOOKAHEAD_S: f64 = 0.3;

impl Throw {
    /// Prepares a throw: replays the schedule from the start equilibrium to rebuild the nominal
    /// trajectory and runs the backward Riccati recursion for the tracking gains, with the
    /// target's catch cost-to-go `terminal_p` as terminal cost.
    pub fn new(
        params: &Params,
        schedule: ThrowSchedule,
        mode: ThrowMode,
        weights: &LqrWeights,
        terminal_p: &[[f64; 4]; 4],
    ) -> Self {
        let nominal = nominal_trajectory(params, &schedule);
        let gains = if mode == ThrowMode::Tracking {
            tracking_gains(params, &schedule, &nominal, weights, terminal_p)
        } else {
            Vec::new()
        };
        Self {
            schedule,
            mode,
            params: *params,
            nominal,
            gains,
            anchor: [0.0; 2],
            mirrored: false,
            abandoned: false,
            fallback_damping: 0.2,
        }
    }

    /// Nominal trajectory (one state per sample, plus the final one).
    pub fn nominal(&self) -> &[State] {
        &self.nominal
    }

    /// Whether the running throw is the mirror image of the recorded one.
    pub fn is_mirrored(&self) -> bool {
        self.mirrored
    }

    /// Call when the throw starts: picks the 2π-equivalent of the start equilibrium nearest to
    /// `x`, and whichever of the throw and its mirror image the model predicts to track better
    /// from `x` over a short look-ahead (a small start deviation decides which way link 2 falls).
    pub fn enter(&mut self, x: &State, limit: f64) {
        let s = self.schedule.from.state();
        self.anchor = [
            TAU * ((x[0] - s[0]) / TAU).round(),
            TAU * ((x[2] - s[2]) / TAU).round(),
        ];
        let n = ((MIRROR_LOOKAHEAD_S / self.schedule.ts) as usize).min(self.schedule.torque.len());
        let cost = |mirrored: bool| {
            let probe = self.clone_light(mirrored);
            let mut xs = *x;
            let mut total = 0.0;
            for k in 0..n {
                let u = probe.torque(k, &xs).clamp(-limit, limit);
                xs = rk4_step(&self.params, &xs, u, [0.0; 2], self.schedule.ts);
                let d = probe.deviation(k + 1, &xs);
                total += d[0] * d[0] + 0.1 * d[1] * d[1] + d[2] * d[2] + 0.1 * d[3] * d[3];
            }
            total
        };
        let plain = cost(false);
        let mirror = cost(true);
        self.mirrored = mirror < plain;
        self.abandoned = false;
    }

    /// Whether a tracking throw has given up on its nominal.
    pub fn is_abandoned(&self) -> bool {
        self.abandoned
    }

    /// A view sharing nothing mutable, for look-ahead rollouts (no allocation: borrows).
    fn clone_light(&self, mirrored: bool) -> ThrowView<'_> {
        ThrowView {
            throw: self,
            mirrored,
        }
    }

    /// [`Self::torque`] without its side effect (the abandon check): for predictions.
    pub fn predict(&self, step: usize, x: &State) -> f64 {
        if self.abandoned {
            return -self.fallback_damping * x[1];
        }
        ThrowView {
            throw: self,
            mirrored: self.mirrored,
        }
        .torque(step, x)
    }

    /// Torque at sample `step` since the throw started.
    #[inline]
    pub fn torque(&mut self, step: usize, x: &State) -> f64 {
        let view = ThrowView {
            throw: self,
            mirrored: self.mirrored,
        };
        if self.mode == ThrowMode::Tracking && !self.abandoned {
            let d = view.deviation(step.min(self.schedule.torque.len().saturating_sub(1)), x);
            if d[0].abs() > TRACKING_ABANDON_RAD || d[2].abs() > TRACKING_ABANDON_RAD {
                self.abandoned = true;
            }
        }
        if self.abandoned {
            return -self.fallback_damping * x[1];
        }
        ThrowView {
            throw: self,
            mirrored: self.mirrored,
        }
        .torque(step, x)
    }
}

/// A throw executed as recorded or mirrored.
struct ThrowView<'a> {
    throw: &'a Throw,
    mirrored: bool,
}

impl ThrowView<'_> {
    /// Nominal state at `k` mapped onto the anchored (and possibly mirrored) throw.
    #[inline]
    fn nominal_at(&self, k: usize) -> State {
        let t = self.throw;
        let xn = t.nominal[k.min(t.nominal.len() - 1)];
        let e = t.schedule.from.state();
        let xn = if self.mirrored {
            [2.0 * e[0] - xn[0], -xn[1], 2.0 * e[2] - xn[2], -xn[3]]
        } else {
            xn
        };
        [xn[0] + t.anchor[0], xn[1], xn[2] + t.anchor[1], xn[3]]
    }

    #[inline]
    fn deviation(&self, k: usize, x: &State) -> State {
        let xn = self.nominal_at(k);
        [x[0] - xn[0], x[1] - xn[1], x[2] - xn[2], x[3] - xn[3]]
    }

    #[inline]
    fn torque(&self, step: usize, x: &State) -> f64 {
        let t = self.throw;
        let sch = &t.schedule;
        let sign = if self.mirrored { -1.0 } else { 1.0 };
        match t.mode {
            ThrowMode::Replay => sign * sch.torque.get(step).copied().unwrap_or(0.0),
            ThrowMode::LivePfl => {
                let reference = sch.from.state()[0] + t.anchor[0] + sign * sch.phi1_ref_offset;
                pfl_torque(&t.params, x, &sch.gains, reference)
            }
            ThrowMode::Tracking => {
                let k = step.min(sch.torque.len().saturating_sub(1));
                // An empty schedule (refused by the design's validation) commands nothing.
                let (Some(u), Some(g)) = (sch.torque.get(k), t.gains.get(k)) else {
                    return 0.0;
                };
                let d = self.deviation(k, x);
                sign * u - (g[0] * d[0] + g[1] * d[1] + g[2] * d[2] + g[3] * d[3])
            }
        }
    }
}

/// Open-loop replay of the schedule from the exact start equilibrium.
pub fn nominal_trajectory(params: &Params, schedule: &ThrowSchedule) -> Vec<State> {
    let mut x = schedule.from.state();
    let mut out = Vec::with_capacity(schedule.torque.len() + 1);
    out.push(x);
    for &u in &schedule.torque {
        x = rk4_step(params, &x, u, [0.0; 2], schedule.ts);
        out.push(x);
    }
    out
}

fn tracking_gains(
    params: &Params,
    schedule: &ThrowSchedule,
    nominal: &[State],
    weights: &LqrWeights,
    terminal_p: &[[f64; 4]; 4],
) -> Vec<[f64; 4]> {
    let n = schedule.torque.len();
    let q = Matrix4::from_diagonal(&Vector4::from(weights.q));
    let mut p = Matrix4::from_fn(|i, j| terminal_p[i][j]);
    let mut gains = vec![[0.0; 4]; n];
    for k in (0..n).rev() {
        let (a, b) = discrete_jacobians(params, &nominal[k], schedule.torque[k], schedule.ts);
        let kk = lqr_gain(&a, &b, &p, weights.r);
        let acl = a - b * kk;
        p = q + kk.transpose() * weights.r * kk + acl.transpose() * p * acl;
        p = (p + p.transpose()) * 0.5;
        gains[k] = [kk[0], kk[1], kk[2], kk[3]];
    }
    gains
}
