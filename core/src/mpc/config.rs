//! Configuration of the NMPC and the NMHE (serde, `deny_unknown_fields`, validated with the
//! key path of the first bad value).

use crate::error::ConfigError;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

fn err(path: String, message: String) -> ConfigError {
    ConfigError { path, message }
}

fn finite_nonneg(path: String, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(err(path, format!("{v}: expected a finite value >= 0")))
    }
}

fn finite_pos(path: String, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(err(path, format!("{v}: expected a finite value > 0")))
    }
}

/// Which QP solver the RTI uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum QpSolverKind {
    /// Structure-exploiting interior point with a Riccati recursion (fast, allocation-free).
    #[default]
    Riccati,
    /// clarabel on the sparse QP (reference).
    Clarabel,
}

/// Which angle of link 2 the (cos, sin) cost terms use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Link2Angle {
    /// The absolute angle φ1 + φ2 (from the upward vertical): a forced equilibrium is
    /// "link 2 vertical" directly (0 or π), whatever φ1.
    #[default]
    Absolute,
    /// The relative elbow angle φ2 (seed 004's x3).
    Relative,
}

/// One NMPC weight set: stage weights on the residual
/// `[cos φ1, sin φ1, φ̇1, cos θ2, sin θ2, φ̇2, u − u_ref]` (θ2 per [`Link2Angle`], each as a
/// deviation from the target's), the rate weight `r` on u̇ and the terminal weights
/// (default: equal to the stage weights, as seed 004).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WeightSet {
    pub q: [f64; 7],
    pub r: f64,
    #[serde(default)]
    pub terminal: Option<[f64; 7]>,
}

impl WeightSet {
    /// Seed 004's swing-up weights with the rate-augmented model (Q_C1, R_C1).
    pub fn seed004_swing() -> Self {
        Self {
            q: [200.0, 200.0, 1.0, 200.0, 200.0, 1.0, 1.5],
            r: 0.75,
            terminal: None,
        }
    }

    /// Balancing weights used near the target: seed 004's Q_C2 (given for ↓↑, used for every
    /// target) with the swing set's rate weight 0.75 instead of its R_C2 = 0. Both work on
    /// the P-1 sequence ↓↓ → ↓↑ → ↑↑ → ↓↓ at 6 N·m; R = 0 settles ↓↓ later (4.1 s against
    /// 3.8 s) and leaves the QP's rate direction with only the torque weight's curvature.
    pub fn seed004_balance() -> Self {
        Self {
            q: [2000.0, 2000.0, 1.0, 100.0, 100.0, 1.0, 800.0],
            r: 0.75,
            terminal: None,
        }
    }

    pub fn terminal_weights(&self) -> [f64; 7] {
        self.terminal.unwrap_or(self.q)
    }

    pub fn validate(&self, prefix: &str) -> Result<(), ConfigError> {
        for (i, v) in self.q.iter().enumerate() {
            finite_nonneg(format!("{prefix}.q[{i}]"), *v)?;
        }
        finite_nonneg(format!("{prefix}.r"), self.r)?;
        // The Gauss–Newton Hessian of an angle φ in the cost is q_cos·sin²φ + q_sin·cos²φ: with
        // either weight zero it vanishes at some angle (the cost is not positive definite there).
        for (i, j, what) in [(0, 1, "phi1"), (3, 4, "the link-2 angle")] {
            if !(self.q[i] > 0.0 && self.q[j] > 0.0) {
                return Err(err(
                    format!("{prefix}.q"),
                    format!(
                        "q[{i}] = {}, q[{j}] = {}: expected both > 0 (the cos and sin weights of {what}: with one of them zero the cost is not positive definite in {what} at every angle)",
                        self.q[i], self.q[j]
                    ),
                ));
            }
        }
        if let Some(t) = &self.terminal {
            for (i, v) in t.iter().enumerate() {
                finite_nonneg(format!("{prefix}.terminal[{i}]"), *v)?;
            }
        }
        Ok(())
    }
}

/// The NMPC (SPEC §6).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NmpcConfig {
    /// Shooting intervals N.
    pub horizon: usize,
    /// Interval length Ts_mpc [s].
    pub ts: f64,
    /// |u| ≤ torque_limit [N·m] on every predicted input.
    pub torque_limit: f64,
    /// Optional |u̇| bound [N·m/s].
    pub rate_limit: Option<f64>,
    /// Optional bounds on φ1 [rad] (seed 004: cable twist). Default ±4π: two turns either
    /// way, every equilibrium branch (0, ±π, ±2π, ±3π) strictly inside.
    pub phi1_bounds: Option<[f64; 2]>,
    /// Weights while swinging (far from the target).
    pub swing: WeightSet,
    /// Weights near the target.
    pub balance: WeightSet,
    /// Switch to `balance` when both angle errors (wrapped) are below this [rad] ...
    pub switch_radius: f64,
    /// ... and back to `swing` when one exceeds this [rad] (hysteresis; ≥ switch_radius).
    pub switch_exit_radius: f64,
    pub link2_angle: Link2Angle,
    pub qp_solver: QpSolverKind,
    /// First guess from rest: this torque [N·m] held for `initial_push_time` (the cos/sin
    /// cost has zero gradient at an exact rest, so the all-rest guess never moves).
    pub initial_push: f64,
    pub initial_push_time: f64,
}

impl Default for NmpcConfig {
    fn default() -> Self {
        Self {
            horizon: 100,
            ts: 0.01,
            torque_limit: 10.0,
            rate_limit: None,
            phi1_bounds: Some([-4.0 * PI, 4.0 * PI]),
            swing: WeightSet::seed004_swing(),
            balance: WeightSet::seed004_balance(),
            switch_radius: 0.3,
            switch_exit_radius: 0.8,
            link2_angle: Link2Angle::Absolute,
            qp_solver: QpSolverKind::Riccati,
            initial_push: 1.0,
            initial_push_time: 0.2,
        }
    }
}

impl NmpcConfig {
    /// The catch at the upright (`controller.nmpc`, the `nmpc` catch law): one weight set
    /// (no switching), heavy on the two angles, damping on both velocities (without it the
    /// catch from W_u = 0.55 succeeds half as often), light on torque and rate so that the torque
    /// can move as fast as the saturated κ_u's; horizon 0.5 s; no initial push (the catch
    /// starts moving, and the entry iterations shape the plan).
    pub fn catch_upright() -> Self {
        let w = WeightSet {
            q: [1000.0, 1000.0, 20.0, 300.0, 300.0, 10.0, 1.0],
            r: 1e-3,
            terminal: None,
        };
        Self {
            horizon: 50,
            swing: w,
            balance: w,
            initial_push: 0.0,
            ..Self::default()
        }
    }

    pub fn validate(&self, prefix: &str) -> Result<(), ConfigError> {
        if !(2..=2000).contains(&self.horizon) {
            return Err(err(
                format!("{prefix}.horizon"),
                format!("{}: expected 2..=2000 intervals", self.horizon),
            ));
        }
        if !(self.ts.is_finite() && (1e-4..=0.1).contains(&self.ts)) {
            return Err(err(
                format!("{prefix}.ts"),
                format!("{}: expected 1e-4 ..= 0.1 s", self.ts),
            ));
        }
        finite_pos(format!("{prefix}.torque_limit"), self.torque_limit)?;
        if let Some(r) = self.rate_limit {
            finite_pos(format!("{prefix}.rate_limit"), r)?;
        }
        if let Some([lo, hi]) = self.phi1_bounds {
            if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                return Err(err(
                    format!("{prefix}.phi1_bounds"),
                    format!("[{lo}, {hi}]: expected finite bounds with lower < upper"),
                ));
            }
        }
        self.swing.validate(&format!("{prefix}.swing"))?;
        self.balance.validate(&format!("{prefix}.balance"))?;
        finite_nonneg(format!("{prefix}.switch_radius"), self.switch_radius)?;
        if !(self.switch_exit_radius.is_finite() && self.switch_exit_radius >= self.switch_radius) {
            return Err(err(
                format!("{prefix}.switch_exit_radius"),
                format!(
                    "{}: expected a finite value >= switch_radius ({})",
                    self.switch_exit_radius, self.switch_radius
                ),
            ));
        }
        if !(self.initial_push.is_finite() && self.initial_push.abs() <= self.torque_limit) {
            return Err(err(
                format!("{prefix}.initial_push"),
                format!(
                    "{}: expected |initial_push| <= torque_limit ({})",
                    self.initial_push, self.torque_limit
                ),
            ));
        }
        finite_nonneg(
            format!("{prefix}.initial_push_time"),
            self.initial_push_time,
        )?;
        Ok(())
    }
}

/// A change of the NMPC's live parameters (issue 15): the fields given replace the
/// configuration in effect; the rest (`ts`, torque and rate limits, φ1 bounds, link-2 angle,
/// QP solver) is fixed for the run. Used by `controller.nmpc_changes` (scheduled in the
/// scenario, at sample round(at / Ts)) and by the MPC node's live parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct NmpcChange {
    /// Sim time [s] of the change (scenario schedule); the change takes effect at the sample
    /// round(at / Ts), before that sample's control.
    #[serde(default)]
    pub at: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub horizon: Option<usize>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub swing: Option<WeightSet>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub balance: Option<WeightSet>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub switch_radius: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub switch_exit_radius: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub initial_push: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub initial_push_time: Option<f64>,
}

impl NmpcChange {
    /// `cfg` with this change (not validated).
    pub fn apply(&self, cfg: &NmpcConfig) -> NmpcConfig {
        let mut c = *cfg;
        if let Some(v) = self.horizon {
            c.horizon = v;
        }
        if let Some(v) = self.swing {
            c.swing = v;
        }
        if let Some(v) = self.balance {
            c.balance = v;
        }
        if let Some(v) = self.switch_radius {
            c.switch_radius = v;
        }
        if let Some(v) = self.switch_exit_radius {
            c.switch_exit_radius = v;
        }
        if let Some(v) = self.initial_push {
            c.initial_push = v;
        }
        if let Some(v) = self.initial_push_time {
            c.initial_push_time = v;
        }
        c
    }
}

/// Whether `new` differs from `old` only in the parameters that change live ([`NmpcChange`]);
/// otherwise the name of the first fixed one that differs.
pub fn fixed_difference(old: &NmpcConfig, new: &NmpcConfig) -> Option<&'static str> {
    if old.ts != new.ts {
        Some("ts")
    } else if old.torque_limit != new.torque_limit {
        Some("torque_limit")
    } else if old.rate_limit != new.rate_limit {
        Some("rate_limit")
    } else if old.phi1_bounds != new.phi1_bounds {
        Some("phi1_bounds")
    } else if old.link2_angle != new.link2_angle {
        Some("link2_angle")
    } else if old.qp_solver != new.qp_solver {
        Some("qp_solver")
    } else {
        None
    }
}

/// Arrival cost of the NMHE.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum ArrivalCost {
    /// Seed 004: none (the first node of the window is free).
    None,
    /// Fixed diagonal weights on the deviation of the first node from the previous window's
    /// estimate of it.
    Fixed { weights: [f64; 4] },
    /// EKF-style: the weight is the inverse of a covariance propagated through the
    /// linearized dynamics and updated with the dropped measurement at every shift.
    #[default]
    Ekf,
}

/// The NMHE (SPEC §5).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NmheConfig {
    /// Intervals in the window (nodes = horizon + 1 measurements).
    pub horizon: usize,
    pub ts: f64,
    /// Weights of the angle residuals (seed 004: Q_E = diag(3, 3)).
    pub q_meas: [f64; 2],
    /// Weight of the input deviation (seed 004: R_E = 1e-3).
    pub r_input: f64,
    pub arrival: ArrivalCost,
    /// Box on the estimated input [N·m] and velocities [rad/s].
    pub torque_bound: f64,
    pub velocity_bound: f64,
    pub qp_solver: QpSolverKind,
}

impl Default for NmheConfig {
    fn default() -> Self {
        Self {
            horizon: 50,
            ts: 0.01,
            q_meas: [3.0, 3.0],
            r_input: 1e-3,
            arrival: ArrivalCost::Ekf,
            torque_bound: 20.0,
            velocity_bound: 60.0,
            qp_solver: QpSolverKind::Riccati,
        }
    }
}

impl NmheConfig {
    pub fn validate(&self, prefix: &str) -> Result<(), ConfigError> {
        if !(2..=1000).contains(&self.horizon) {
            return Err(err(
                format!("{prefix}.horizon"),
                format!("{}: expected 2..=1000 intervals", self.horizon),
            ));
        }
        if !(self.ts.is_finite() && (1e-4..=0.1).contains(&self.ts)) {
            return Err(err(
                format!("{prefix}.ts"),
                format!("{}: expected 1e-4 ..= 0.1 s", self.ts),
            ));
        }
        for (i, v) in self.q_meas.iter().enumerate() {
            finite_pos(format!("{prefix}.q_meas[{i}]"), *v)?;
        }
        finite_pos(format!("{prefix}.r_input"), self.r_input)?;
        if let ArrivalCost::Fixed { weights } = &self.arrival {
            for (i, v) in weights.iter().enumerate() {
                finite_pos(format!("{prefix}.arrival.weights[{i}]"), *v)?;
            }
        }
        finite_pos(format!("{prefix}.torque_bound"), self.torque_bound)?;
        finite_pos(format!("{prefix}.velocity_bound"), self.velocity_bound)?;
        Ok(())
    }
}
