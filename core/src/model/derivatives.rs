//! Exact first derivatives of the dynamics `ẋ = f(x, u)` (SPEC §1, both friction models) and
//! of one RK4 step with the input held constant (zero-order hold): `∂x⁺/∂x`, `∂x⁺/∂u`.
//!
//! Analytic: with `N(φ2) a = r(x, u)`, `r = [u − h1, −h2]`, the accelerations' Jacobian is
//! `∂a/∂z = N⁻¹ (∂r/∂z − ∂N/∂z · a)`, and only φ2 enters N. The RK4 sensitivities are the
//! chain rule through the four stages (what forward-mode differentiation of the integrator
//! computes), so they are exact derivatives of the discrete map, not an approximation.

use super::dynamics::{accelerations, inertia};
use super::params::{Params, ShoulderFriction};
use super::State;

/// Jacobian of the continuous dynamics: `a = ∂f/∂x` (row i = ∂fᵢ/∂x), `b = ∂f/∂u`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Jacobian {
    pub f: State,
    pub a: [[f64; 4]; 4],
    pub b: State,
}

/// Derivative of the shoulder friction torque with respect to φ̇1.
#[inline]
pub fn shoulder_friction_slope(p: &Params, dphi1: f64) -> f64 {
    match p.shoulder_friction {
        ShoulderFriction::Viscous => p.theta[5],
        ShoulderFriction::Seed004 { gamma: g } => {
            let sech2 = |k: f64| {
                let t = (k * dphi1).tanh();
                k * (1.0 - t * t)
            };
            g[0] * (sech2(g[1]) - sech2(g[2])) + g[3] * sech2(g[4]) + g[5]
        }
    }
}

/// `f(x, u)` and its Jacobians (no disturbance torque).
#[inline]
pub fn jacobian(p: &Params, x: &State, u: f64) -> Jacobian {
    let t = &p.theta;
    let g = p.g;
    let [phi1, dphi1, phi2, dphi2] = *x;
    let (s2, c2) = phi2.sin_cos();
    let c1 = phi1.cos();
    let c12 = (phi1 + phi2).cos();
    let acc = accelerations(p, x, u, [0.0, 0.0]);
    let (n11, n12, n22) = inertia(p, phi2);
    let det = n11 * n22 - n12 * n12;
    // ∂h/∂z for z = (φ1, φ̇1, φ2, φ̇2).
    let dh1 = [
        -t[3] * g * c1 - t[4] * g * c12,
        -2.0 * t[2] * s2 * dphi2 + shoulder_friction_slope(p, dphi1),
        -t[2] * c2 * (2.0 * dphi1 * dphi2 + dphi2 * dphi2) - t[4] * g * c12,
        -2.0 * t[2] * s2 * (dphi1 + dphi2),
    ];
    let dh2 = [
        -t[4] * g * c12,
        2.0 * t[2] * s2 * dphi1,
        t[2] * c2 * dphi1 * dphi1 - t[4] * g * c12,
        t[6],
    ];
    // ∂N/∂φ2 · a.
    let dn_a = [
        -2.0 * t[2] * s2 * acc[0] - t[2] * s2 * acc[1],
        -t[2] * s2 * acc[0],
    ];
    let mut a = [[0.0; 4]; 4];
    a[0][1] = 1.0;
    a[2][3] = 1.0;
    for j in 0..4 {
        let mut r1 = -dh1[j];
        let mut r2 = -dh2[j];
        if j == 2 {
            r1 -= dn_a[0];
            r2 -= dn_a[1];
        }
        a[1][j] = (n22 * r1 - n12 * r2) / det;
        a[3][j] = (n11 * r2 - n12 * r1) / det;
    }
    let b = [0.0, n22 / det, 0.0, -n12 / det];
    Jacobian {
        f: [dphi1, acc[0], dphi2, acc[1]],
        a,
        b,
    }
}

/// One RK4 step over `h` with constant `u` and its exact sensitivities.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepSensitivity {
    /// x⁺.
    pub x: State,
    /// ∂x⁺/∂x (row i = ∂x⁺ᵢ/∂x).
    pub a: [[f64; 4]; 4],
    /// ∂x⁺/∂u.
    pub b: State,
}

/// RK4 step (the same arithmetic as [`super::integrate::rk4_step`] with τ_d = 0) with the
/// sensitivities propagated through every stage.
#[allow(clippy::needless_range_loop)]
pub fn rk4_step_sens(p: &Params, x: &State, u: f64, h: f64) -> StepSensitivity {
    // Stage sensitivities: dk/d(x,u) as 4×5 (last column: u).
    let mut xs = *x;
    let mut dxs = [[0.0; 5]; 4];
    for (i, row) in dxs.iter_mut().enumerate() {
        row[i] = 1.0;
    }
    let mut acc_x = *x;
    let mut acc_d = dxs;
    let weights = [h / 6.0, h / 3.0, h / 3.0, h / 6.0];
    let steps = [0.5 * h, 0.5 * h, h];
    for s in 0..4 {
        let jac = jacobian(p, &xs, u);
        // dk = A · dxs + B · e_u.
        let mut dk = [[0.0; 5]; 4];
        for i in 0..4 {
            for c in 0..5 {
                let mut v = 0.0;
                for (m, am) in jac.a[i].iter().enumerate() {
                    v += am * dxs[m][c];
                }
                if c == 4 {
                    v += jac.b[i];
                }
                dk[i][c] = v;
            }
        }
        for i in 0..4 {
            acc_x[i] += weights[s] * jac.f[i];
            for c in 0..5 {
                acc_d[i][c] += weights[s] * dk[i][c];
            }
        }
        if s < 3 {
            let hs = steps[s];
            for i in 0..4 {
                xs[i] = x[i] + hs * jac.f[i];
                for c in 0..5 {
                    let base = if c == i { 1.0 } else { 0.0 };
                    dxs[i][c] = base + hs * dk[i][c];
                }
            }
        }
    }
    let mut a = [[0.0; 4]; 4];
    let mut b = [0.0; 4];
    for i in 0..4 {
        a[i].copy_from_slice(&acc_d[i][..4]);
        b[i] = acc_d[i][4];
    }
    StepSensitivity { x: acc_x, a, b }
}

#[cfg(test)]
#[allow(clippy::needless_range_loop)]
mod tests {
    use super::*;
    use crate::model::dynamics::derivative;
    use crate::model::integrate::rk4_step;
    use crate::model::params::SEED004_FRICTION_GAMMA;

    fn models() -> Vec<Params> {
        let mut s = Params::p1();
        s.shoulder_friction = ShoulderFriction::Seed004 {
            gamma: SEED004_FRICTION_GAMMA,
        };
        vec![Params::p1(), s]
    }

    fn points() -> Vec<(State, f64)> {
        vec![
            ([0.3, -1.2, 2.1, 4.0], 1.7),
            ([-2.9, 6.0, -0.7, -9.0], -4.0),
            ([1.0, 0.05, 3.0, -0.02], 0.3),
            ([std::f64::consts::PI, 0.0, 0.0, 0.0], 0.0),
        ]
    }

    fn rel_err(a: f64, b: f64) -> f64 {
        (a - b).abs() / (1.0 + a.abs().max(b.abs()))
    }

    #[test]
    fn continuous_jacobian_matches_central_differences() {
        for p in models() {
            for (x, u) in points() {
                let j = jacobian(&p, &x, u);
                let f = derivative(&p, &x, u, [0.0; 2]);
                for i in 0..4 {
                    assert!(rel_err(j.f[i], f[i]) < 1e-14);
                }
                let h = 1e-6;
                for c in 0..5 {
                    let (mut xp, mut xm, mut up, mut um) = (x, x, u, u);
                    if c < 4 {
                        xp[c] += h;
                        xm[c] -= h;
                    } else {
                        up += h;
                        um -= h;
                    }
                    let fp = derivative(&p, &xp, up, [0.0; 2]);
                    let fm = derivative(&p, &xm, um, [0.0; 2]);
                    for i in 0..4 {
                        let fd = (fp[i] - fm[i]) / (2.0 * h);
                        let an = if c < 4 { j.a[i][c] } else { j.b[i] };
                        assert!(
                            rel_err(an, fd) < 1e-6,
                            "df{i}/dz{c}: analytic {an} vs FD {fd} at {x:?}, {p:?}"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn rk4_sensitivities_match_central_differences() {
        let h = 0.01;
        for p in models() {
            for (x, u) in points() {
                let s = rk4_step_sens(&p, &x, u, h);
                let plain = rk4_step(&p, &x, u, [0.0; 2], h);
                for i in 0..4 {
                    assert!(
                        rel_err(s.x[i], plain[i]) < 1e-14,
                        "x⁺ differs from rk4_step"
                    );
                }
                let d = 1e-6;
                for c in 0..5 {
                    let (mut xp, mut xm, mut up, mut um) = (x, x, u, u);
                    if c < 4 {
                        xp[c] += d;
                        xm[c] -= d;
                    } else {
                        up += d;
                        um -= d;
                    }
                    let fp = rk4_step(&p, &xp, up, [0.0; 2], h);
                    let fm = rk4_step(&p, &xm, um, [0.0; 2], h);
                    for i in 0..4 {
                        let fd = (fp[i] - fm[i]) / (2.0 * d);
                        let an = if c < 4 { s.a[i][c] } else { s.b[i] };
                        assert!(
                            rel_err(an, fd) < 1e-6,
                            "dx⁺{i}/dz{c}: exact {an} vs FD {fd} at {x:?}"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn friction_slope_matches_difference_quotient() {
        let p = &models()[1];
        for v in [-3.0, -0.2, 0.0, 0.01, 1.5] {
            let d = 1e-6;
            let f = |w: f64| crate::model::dynamics::friction(p, w, 0.0)[0];
            let fd = (f(v + d) - f(v - d)) / (2.0 * d);
            assert!(rel_err(shoulder_friction_slope(p, v), fd) < 1e-7);
        }
    }
}
