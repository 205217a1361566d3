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
use crate::model::energy::w;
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
    /// Energy feedback of a tracking throw (`controller.tracking_energy_gain`, 1/(J·rad/s)…):
    /// `k_E (W_u,nom[k] − W_u(x̂)) φ̇1` is added to the time-varying LQR's torque, W_u the
    /// nominal model's energy relative to the upright. A shoulder torque changes the energy at
    /// the rate u·φ̇1, so this term pumps a deficit in (friction, a heavier link 2) and drains a
    /// surplus, which the local LQR cannot do far from the nominal. 0: none.
    pub energy_gain: f64,
    /// W_u of the nominal trajectory, one per nominal state (for the energy feedback).
    nominal_w: Vec<f64>,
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
        let nominal_w = nominal
            .iter()
            .map(|x| w(params, Equilibrium::Upright, x))
            .collect();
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
            energy_gain: 0.0,
            nominal_w,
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
                let lqr = sign * u - (g[0] * d[0] + g[1] * d[1] + g[2] * d[2] + g[3] * d[3]);
                if t.energy_gain == 0.0 {
                    return lqr;
                }
                // The energy is the same on the throw and its mirror image.
                let w_nom = t.nominal_w.get(k).copied().unwrap_or(0.0);
                lqr + t.energy_gain * (w_nom - w(&t.params, Equilibrium::Upright, x)) * x[1]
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

#[cfg(test)]
mod tests {
    use super::*;

    fn throw(energy_gain: f64) -> Throw {
        let p = Params::p1();
        let schedule = ThrowSchedule {
            from: Equilibrium::Rest,
            to: Equilibrium::Upright,
            ts: 0.002,
            gains: PflGains { jp: 1.0, jd: 1.0 },
            phi1_ref_offset: 0.0,
            landing_step: 100,
            torque: (0..200).map(|k| 0.5 * (k as f64 * 0.05).sin()).collect(),
        };
        let mut terminal = [[0.0; 4]; 4];
        for (i, row) in terminal.iter_mut().enumerate() {
            row[i] = 1.0;
        }
        let weights = LqrWeights { q: [10.0, 1.0, 10.0, 1.0], r: 1.0 };
        let mut t = Throw::new(&p, schedule, ThrowMode::Tracking, &weights, &terminal);
        t.energy_gain = energy_gain;
        t.enter(&Equilibrium::Rest.state(), 10.0);
        t
    }

    #[test]
    fn energy_feedback_adds_k_times_the_energy_deficit_times_the_shoulder_speed() {
        let p = Params::p1();
        let (mut plain, mut fed) = (throw(0.0), throw(2.0));
        assert!(!plain.is_mirrored() && !fed.is_mirrored());
        let k = 60;
        let xn = plain.nominal()[k];
        for dx in [[0.0, 0.4, 0.0, 0.0], [0.05, -0.3, -0.1, 0.2], [0.0, 0.0, 0.3, -0.5]] {
            let x = [xn[0] + dx[0], xn[1] + dx[1], xn[2] + dx[2], xn[3] + dx[3]];
            let deficit = w(&p, Equilibrium::Upright, &xn) - w(&p, Equilibrium::Upright, &x);
            let extra = fed.torque(k, &x) - plain.torque(k, &x);
            assert!((extra - 2.0 * deficit * x[1]).abs() < 1e-12, "{extra} vs {deficit}");
            // The power the extra torque puts in has the sign of the deficit.
            assert!(extra * x[1] * deficit >= 0.0);
        }
        // On the nominal itself there is no deficit: the same torque as without.
        assert_eq!(fed.torque(k, &xn), plain.torque(k, &xn));
    }
}
