//! Plant parameters: the seven lumped θ of seed 002, or the physical link data they come from.

use crate::error::ConfigError;
use serde::{Deserialize, Serialize};

/// Standard gravity used by seed 002's identification.
pub const GRAVITY: f64 = 9.81;

/// Seed-004 nonlinear friction on joint 1 (replaces θ6·φ̇1):
/// `f(φ̇1) = γ1 (tanh γ2 φ̇1 − tanh γ3 φ̇1) + γ4 tanh γ5 φ̇1 + γ6 φ̇1`.
pub const SEED004_FRICTION_GAMMA: [f64; 6] = [0.476, 2.098, 0.649, 0.006, 0.727, 0.076];

/// Friction model of joint 1; joint 2 is always viscous (θ7).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum ShoulderFriction {
    /// θ6 · φ̇1 (seed 002).
    #[default]
    Viscous,
    /// Seed-004 Stribeck-like model with coefficients γ1..γ6.
    Seed004 { gamma: [f64; 6] },
}

/// Lumped parameters of the Euler–Lagrange model (SPEC §1).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Params {
    /// θ1..θ7 in SI units.
    pub theta: [f64; 7],
    pub g: f64,
    pub shoulder_friction: ShoulderFriction,
}

/// Physical description of one link.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Link {
    /// Mass [kg].
    pub mass: f64,
    /// Length joint-to-joint [m] (only link 1's enters the model).
    pub length: f64,
    /// Distance from the joint to the centre of mass [m].
    pub com: f64,
    /// Moment of inertia about the centre of mass [kg·m²].
    pub inertia: f64,
    /// Viscous friction at the link's joint [N·m·s/rad].
    pub friction: f64,
}

impl Params {
    /// Mechatronic Systems P-1 as identified in seed 002.
    pub fn p1() -> Self {
        Self {
            theta: [0.0271, 0.0091, 0.0072, 0.1817, 0.0640, 0.0034, 0.0014],
            g: GRAVITY,
            shoulder_friction: ShoulderFriction::Viscous,
        }
    }

    /// θ from physical link data (seed 002 eq. 2).
    pub fn from_links(link1: &Link, link2: &Link, g: f64) -> Self {
        let (m1, l1, lc1, i1) = (link1.mass, link1.length, link1.com, link1.inertia);
        let (m2, lc2, i2) = (link2.mass, link2.com, link2.inertia);
        Self {
            theta: [
                m1 * lc1 * lc1 + m2 * l1 * l1 + i1,
                m2 * lc2 * lc2 + i2,
                m2 * l1 * lc2,
                m1 * lc1 + m2 * l1,
                m2 * lc2,
                link1.friction,
                link2.friction,
            ],
            g,
            shoulder_friction: ShoulderFriction::Viscous,
        }
    }

    /// Checks the physical consistency the dynamics rely on.
    /// Returns a description of the first violated condition.
    pub fn check(&self) -> Result<(), ConfigError> {
        let t = &self.theta;
        if let Some(i) = t.iter().position(|v| !v.is_finite()) {
            return Err(ConfigError::value(format!("theta{} is not finite", i + 1)));
        }
        for (i, v) in t.iter().enumerate() {
            if *v < 0.0 {
                return Err(ConfigError::value(format!(
                    "theta{} = {v} must be >= 0",
                    i + 1
                )));
            }
        }
        if t[0] <= 0.0 || t[1] <= 0.0 {
            return Err(ConfigError::value(
                "theta1 and theta2 must be > 0 (link inertias)",
            ));
        }
        // N(φ) must be positive definite for every φ2: worst case cos φ2 = ±1.
        let det_min = t[0] * t[1] - t[2] * t[2];
        if det_min <= 0.0 {
            return Err(ConfigError::value(format!(
                "theta1*theta2 - theta3^2 = {det_min:.3e} must be > 0 (inertia matrix positive definite)"
            )));
        }
        if !(self.g.is_finite() && self.g > 0.0) {
            return Err(ConfigError::value(format!("g = {} must be > 0", self.g)));
        }
        Ok(())
    }
}
