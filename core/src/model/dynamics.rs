//! Equations of motion `N(φ) φ̈ + O(φ, φ̇) φ̇ + P(φ) + F(φ̇) = [u, 0]ᵀ + τ_d` (SPEC §1).

use super::params::{Params, ShoulderFriction};
use super::State;

/// Inertia matrix entries `(n11, n12, n22)` (symmetric).
#[inline]
pub fn inertia(p: &Params, phi2: f64) -> (f64, f64, f64) {
    let t = &p.theta;
    let c2 = phi2.cos();
    (t[0] + t[1] + 2.0 * t[2] * c2, t[1] + t[2] * c2, t[1])
}

/// Gravity vector P(φ) = ∂U/∂φ.
#[inline]
pub fn gravity(p: &Params, phi1: f64, phi2: f64) -> [f64; 2] {
    let s12 = (phi1 + phi2).sin();
    let g = p.g;
    [
        -p.theta[3] * g * phi1.sin() - p.theta[4] * g * s12,
        -p.theta[4] * g * s12,
    ]
}

/// Friction torques F(φ̇).
#[inline]
pub fn friction(p: &Params, dphi1: f64, dphi2: f64) -> [f64; 2] {
    let f1 = match p.shoulder_friction {
        ShoulderFriction::Viscous => p.theta[5] * dphi1,
        ShoulderFriction::Seed004 { gamma: g } => {
            g[0] * ((g[1] * dphi1).tanh() - (g[2] * dphi1).tanh())
                + g[3] * (g[4] * dphi1).tanh()
                + g[5] * dphi1
        }
    };
    [f1, p.theta[6] * dphi2]
}

/// Slope of the friction torques at zero velocity (for linearization).
pub fn friction_slope_at_rest(p: &Params) -> [f64; 2] {
    let f1 = match p.shoulder_friction {
        ShoulderFriction::Viscous => p.theta[5],
        ShoulderFriction::Seed004 { gamma: g } => g[0] * (g[1] - g[2]) + g[3] * g[4] + g[5],
    };
    [f1, p.theta[6]]
}

/// Non-inertial terms `h = O(φ, φ̇) φ̇ + P(φ) + F(φ̇)`.
#[inline]
pub fn bias(p: &Params, x: &State) -> [f64; 2] {
    let [phi1, dphi1, phi2, dphi2] = *x;
    let t3s2 = p.theta[2] * phi2.sin();
    let coriolis = [
        -t3s2 * dphi2 * dphi1 - t3s2 * (dphi1 + dphi2) * dphi2,
        t3s2 * dphi1 * dphi1,
    ];
    let grav = gravity(p, phi1, phi2);
    let fric = friction(p, dphi1, dphi2);
    [
        coriolis[0] + grav[0] + fric[0],
        coriolis[1] + grav[1] + fric[1],
    ]
}

/// Joint accelerations for shoulder torque `u` and disturbance torques `tau_d`.
#[inline]
pub fn accelerations(p: &Params, x: &State, u: f64, tau_d: [f64; 2]) -> [f64; 2] {
    let (n11, n12, n22) = inertia(p, x[2]);
    let h = bias(p, x);
    let r1 = u + tau_d[0] - h[0];
    let r2 = tau_d[1] - h[1];
    let det = n11 * n22 - n12 * n12;
    [(n22 * r1 - n12 * r2) / det, (n11 * r2 - n12 * r1) / det]
}

/// State derivative ẋ = f(x, u, τ_d).
#[inline]
pub fn derivative(p: &Params, x: &State, u: f64, tau_d: [f64; 2]) -> State {
    let a = accelerations(p, x, u, tau_d);
    [x[1], a[0], x[3], a[1]]
}
