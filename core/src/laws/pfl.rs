//! Collocated partial feedback linearization of link 1 (SPEC §3): row 2 of the dynamics is
//! solved for φ̈2, so `u = N̄11 v + h̄1` makes φ̈1 = v.

use crate::model::dynamics::{bias, inertia};
use crate::model::{Params, State};
use serde::{Deserialize, Serialize};

/// Outer-loop gains `v = J_D (φ̇1_ref − φ̇1) + J_P (φ1_ref − φ1)` (φ̇1_ref = 0).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PflGains {
    pub jp: f64,
    pub jd: f64,
}

/// Torque that imposes φ̈1 = v.
#[inline]
pub fn collocated_torque(p: &Params, x: &State, v: f64) -> f64 {
    let (n11, n12, n22) = inertia(p, x[2]);
    let h = bias(p, x);
    let n11_bar = n11 - n12 * n12 / n22;
    let h1_bar = h[0] - n12 / n22 * h[1];
    n11_bar * v + h1_bar
}

/// PFL towards the link-1 reference `phi1_ref` (absolute, unwrapped).
#[inline]
pub fn pfl_torque(p: &Params, x: &State, gains: &PflGains, phi1_ref: f64) -> f64 {
    let v = gains.jd * (0.0 - x[1]) + gains.jp * (phi1_ref - x[0]);
    collocated_torque(p, x, v)
}
