//! Kinetic energy and the per-equilibrium "energies" W_* the supervisor thresholds (SPEC §2).

use super::dynamics::inertia;
use super::params::Params;
use super::State;
use serde::{Deserialize, Serialize};

/// The four unforced equilibria of the Pendubot.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Equilibrium {
    /// Both links up (the goal).
    Upright,
    /// Both links hanging down.
    Rest,
    /// Link 1 up, link 2 hanging.
    UprightRest,
    /// Link 1 down, link 2 up.
    RestUpright,
}

impl Equilibrium {
    /// Representative state `[φ1, 0, φ2, 0]` (φ1 = −π for the "down" link, as the seed writes A_ru).
    pub fn state(self) -> State {
        use std::f64::consts::PI;
        match self {
            Self::Upright => [0.0, 0.0, 0.0, 0.0],
            Self::Rest => [PI, 0.0, 0.0, 0.0],
            Self::UprightRest => [0.0, 0.0, PI, 0.0],
            Self::RestUpright => [-PI, 0.0, PI, 0.0],
        }
    }
    /// `(link-1 up?, link-2 absolute up?)`.
    fn links_up(self) -> (bool, bool) {
        match self {
            Self::Upright => (true, true),
            Self::Rest => (false, false),
            Self::UprightRest => (true, false),
            Self::RestUpright => (false, true),
        }
    }
}

/// K(x) = ½ φ̇ᵀ N(φ) φ̇.
#[inline]
pub fn kinetic(p: &Params, x: &State) -> f64 {
    let (n11, n12, n22) = inertia(p, x[2]);
    0.5 * (n11 * x[1] * x[1] + 2.0 * n12 * x[1] * x[3] + n22 * x[3] * x[3])
}

/// U_A: positive-definite potential that is zero at equilibrium `eq`.
#[inline]
pub fn potential(p: &Params, eq: Equilibrium, x: &State) -> f64 {
    let (up1, up2) = eq.links_up();
    let c1 = x[0].cos();
    let c12 = (x[0] + x[2]).cos();
    let a = p.theta[3] * p.g;
    let b = p.theta[4] * p.g;
    let s1 = if up1 { 1.0 - c1 } else { 1.0 + c1 };
    let s2 = if up2 { 1.0 - c12 } else { 1.0 + c12 };
    a * s1 + b * s2
}

/// W_A(x) = K(x) + U_A(x).
#[inline]
pub fn w(p: &Params, eq: Equilibrium, x: &State) -> f64 {
    kinetic(p, x) + potential(p, eq, x)
}

/// The four W values computed together (they share K and the cosines).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Energies {
    pub w_u: f64,
    pub w_r: f64,
    pub w_ur: f64,
    pub w_ru: f64,
}

impl Energies {
    #[inline]
    pub fn of(p: &Params, x: &State) -> Self {
        let k = kinetic(p, x);
        let c1 = x[0].cos();
        let c12 = (x[0] + x[2]).cos();
        let a = p.theta[3] * p.g;
        let b = p.theta[4] * p.g;
        Self {
            w_u: k + a * (1.0 - c1) + b * (1.0 - c12),
            w_r: k + a * (1.0 + c1) + b * (1.0 + c12),
            w_ur: k + a * (1.0 - c1) + b * (1.0 + c12),
            w_ru: k + a * (1.0 + c1) + b * (1.0 - c12),
        }
    }
}

/// Physical mechanical energy with the rest position as zero (equals W_r up to the sign convention
/// of the potential): conserved by the frictionless unforced model.
pub fn mechanical(p: &Params, x: &State) -> f64 {
    kinetic(p, x) + potential(p, Equilibrium::Rest, x)
}
