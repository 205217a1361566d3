//! Analytic linearization at (forced) equilibria and ZOH discretization.

use super::dynamics::{friction_slope_at_rest, inertia};
use super::params::Params;
use super::State;
use crate::linalg::expm;
use nalgebra::{Matrix4, SMatrix, Vector4};

/// A continuous- or discrete-time linear model `ẋ = A δx + B δu` around an operating point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Linear {
    pub a: Matrix4<f64>,
    pub b: Vector4<f64>,
    /// Operating point.
    pub x_eq: State,
    pub u_eq: f64,
}

/// Torque that holds `[φ1, 0, φ2, 0]` still, if such a forced equilibrium exists
/// (link 2 must be vertical: sin(φ1 + φ2) = 0 within `tol`).
pub fn holding_torque(p: &Params, phi1: f64, phi2: f64, tol: f64) -> Option<f64> {
    if (phi1 + phi2).sin().abs() > tol {
        return None;
    }
    Some(-p.theta[3] * p.g * phi1.sin())
}

/// Jacobians of the dynamics at `[φ1, 0, φ2, 0]` with the holding torque applied.
/// Valid because the Coriolis terms are quadratic in φ̇ and the residual `[u,0] − P` vanishes
/// at an equilibrium, so ∂N⁻¹/∂φ does not contribute.
pub fn linearize(p: &Params, phi1: f64, phi2: f64) -> Option<Linear> {
    let u_eq = holding_torque(p, phi1, phi2, 1e-9)?;
    Some(linearize_unchecked(p, phi1, phi2, u_eq))
}

/// Jacobians at a configuration treated as an equilibrium (caller guarantees it is one).
pub fn linearize_unchecked(p: &Params, phi1: f64, phi2: f64, u_eq: f64) -> Linear {
    let (n11, n12, n22) = inertia(p, phi2);
    let det = n11 * n22 - n12 * n12;
    let ninv = [[n22 / det, -n12 / det], [-n12 / det, n11 / det]];
    let g = p.g;
    let c1 = phi1.cos();
    let c12 = (phi1 + phi2).cos();
    // ∂P/∂φ
    let dp = [
        [
            -p.theta[3] * g * c1 - p.theta[4] * g * c12,
            -p.theta[4] * g * c12,
        ],
        [-p.theta[4] * g * c12, -p.theta[4] * g * c12],
    ];
    let df = friction_slope_at_rest(p);
    let mut a = Matrix4::zeros();
    a[(0, 1)] = 1.0;
    a[(2, 3)] = 1.0;
    for (row, i) in [(1usize, 0usize), (3, 1)] {
        // row of φ̈_i = −N⁻¹ (∂P/∂φ δφ + ∂F/∂φ̇ δφ̇)
        let dphi1 = -(ninv[i][0] * dp[0][0] + ninv[i][1] * dp[1][0]);
        let dphi2 = -(ninv[i][0] * dp[0][1] + ninv[i][1] * dp[1][1]);
        a[(row, 0)] = dphi1;
        a[(row, 2)] = dphi2;
        a[(row, 1)] = -ninv[i][0] * df[0];
        a[(row, 3)] = -ninv[i][1] * df[1];
    }
    let b = Vector4::new(0.0, ninv[0][0], 0.0, ninv[1][0]);
    Linear {
        a,
        b,
        x_eq: [phi1, 0.0, phi2, 0.0],
        u_eq,
    }
}

/// Zero-order-hold discretization at sample time `ts`: `[Ad Bd; 0 I] = exp([A B; 0 0] ts)`.
pub fn zoh(lin: &Linear, ts: f64) -> Linear {
    let mut m = SMatrix::<f64, 5, 5>::zeros();
    m.fixed_view_mut::<4, 4>(0, 0).copy_from(&(lin.a * ts));
    m.fixed_view_mut::<4, 1>(0, 4).copy_from(&(lin.b * ts));
    let e = expm(&m);
    Linear {
        a: e.fixed_view::<4, 4>(0, 0).into_owned(),
        b: e.fixed_view::<4, 1>(0, 4).into_owned(),
        x_eq: lin.x_eq,
        u_eq: lin.u_eq,
    }
}

/// Numerical Jacobians of the discrete one-step map (RK4 over `ts`) at any state/input,
/// used for linearizing along trajectories (time-varying LQR) and by observers.
pub fn discrete_jacobians(p: &Params, x: &State, u: f64, ts: f64) -> (Matrix4<f64>, Vector4<f64>) {
    use super::integrate::rk4_step;
    let mut a = Matrix4::zeros();
    for j in 0..4 {
        let h = 1e-6 * (1.0 + x[j].abs());
        let mut xp = *x;
        let mut xm = *x;
        xp[j] += h;
        xm[j] -= h;
        let fp = rk4_step(p, &xp, u, [0.0; 2], ts);
        let fm = rk4_step(p, &xm, u, [0.0; 2], ts);
        for i in 0..4 {
            a[(i, j)] = (fp[i] - fm[i]) / (2.0 * h);
        }
    }
    let h = 1e-5;
    let fp = rk4_step(p, x, u + h, [0.0; 2], ts);
    let fm = rk4_step(p, x, u - h, [0.0; 2], ts);
    let b = Vector4::from_fn(|i, _| (fp[i] - fm[i]) / (2.0 * h));
    (a, b)
}
