//! Discrete extended Kalman filter on the nonlinear model (seeds 001, 003; SPEC §5).
//!
//! Model, at the loop sample time Ts with the torque held over the sample (ZOH):
//!
//! ```text
//! x(k) = F(x(k−1), u(k−1)) + w(k−1),   F = one RK4 step of ẋ = f(x, u) over Ts
//! y(k) = C x(k) + v(k),                C = [[1,0,0,0],[0,0,1,0]]
//! ```
//!
//! * **Process noise** w: white acceleration noise of spectral density `q_i` [(rad/s²)²·s] on
//!   each joint (unmodelled torques, friction, parameter error), discretised exactly for a
//!   double integrator: `Q_i = q_i [[Ts³/3, Ts²/2], [Ts²/2, Ts]]`.
//! * **Measurement noise** v: the encoder quantization, modelled as uniform over one count
//!   (variance `Δ²/12`, `Δ = 2π / counts_per_rev`), plus optional white noise `σ²`:
//!   `R = (Δ²/12 + σ²) I₂`.
//!
//! Each update: predict `x̄ = F(x̂, u)`, `P̄ = A P Aᵀ + Q` with `A = I + J Ts + (J Ts)²/2` from the
//! analytic Jacobian `J = ∂f/∂x` at x̂(k−1) ([`jacobian`]); correct with y(k):
//! `K = P̄ Cᵀ (C P̄ Cᵀ + R)⁻¹`, `x̂ = x̄ + K (y − C x̄)`, and the Joseph form
//! `P = (I − KC) P̄ (I − KC)ᵀ + K R Kᵀ`, symmetrised, which keeps P symmetric positive definite.
//! All on fixed-size nalgebra types: no allocation per update.
//!
//! The angles in the model are the filter's own (continuous) angle estimates; the model is
//! 2π-periodic in them, so unwrapped angles are fine.
//!
//! **Tuning.** Near a steady motion each joint behaves like a Kalman filter for a double
//! integrator, whose bandwidth is about `ω ≈ (q / (R Ts))^¼`; the default q = 0.01 gives
//! ω ≈ 110 rad/s with the 5000-count quantization, the bandwidth of the finite-difference
//! baseline, but without its lag because the model predicts the motion.
//!
//! **LQG.** LQR on the Kalman estimate (seed 003's LQG) is this observer with the catch law
//! κ_u: the laws act on whatever the configured observer estimates, so `controller.observer:
//! { kind: ekf }` *is* the LQG catch (with an extended rather than a linear steady-state filter,
//! which near the upright reduces to the linear Kalman filter of the linearization).

use super::Observer;
use crate::model::dynamics::{friction, inertia};
use crate::model::integrate::rk4_step;
use crate::model::{Params, ShoulderFriction, State};
use nalgebra::{Matrix2, Matrix4, SMatrix, Vector4};
use std::f64::consts::TAU;

/// Noise model of the EKF (see [`super::ObserverConfig::Ekf`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EkfNoise {
    /// Acceleration noise spectral density per joint [(rad/s²)²·s].
    pub process_noise: [f64; 2],
    /// Encoder counts per revolution (quantization noise); 0: no quantization.
    pub counts_per_rev: u32,
    /// Additional white angle noise [rad].
    pub measurement_noise_std: f64,
    /// Standard deviation of the velocity at [`Observer::reset`] [rad/s].
    pub initial_velocity_std: f64,
}

impl EkfNoise {
    /// Measurement noise variance per angle [rad²].
    pub fn measurement_variance(&self) -> f64 {
        let q = if self.counts_per_rev == 0 {
            0.0
        } else {
            TAU / self.counts_per_rev as f64
        };
        q * q / 12.0 + self.measurement_noise_std * self.measurement_noise_std
    }
}

/// Slope of the joint-1 friction torque at `v`.
fn friction1_slope(p: &Params, v: f64) -> f64 {
    match p.shoulder_friction {
        ShoulderFriction::Viscous => p.theta[5],
        ShoulderFriction::Seed004 { gamma: g } => {
            let sech2 = |a: f64| {
                let t = (a * v).tanh();
                a * (1.0 - t * t)
            };
            g[0] * (sech2(g[1]) - sech2(g[2])) + g[3] * sech2(g[4]) + g[5]
        }
    }
}

/// Analytic Jacobian `∂f/∂x` of the continuous dynamics `ẋ = f(x, u)` (no disturbance).
///
/// From `N a = [u,0]ᵀ − h(x)`: `∂a/∂ξ = N⁻¹ (−∂h/∂ξ − (∂N/∂ξ) a)`, where only φ2 enters N.
pub fn jacobian(p: &Params, x: &State, u: f64) -> Matrix4<f64> {
    let t = &p.theta;
    let g = p.g;
    let [phi1, v1, phi2, v2] = *x;
    let (s2, c2) = phi2.sin_cos();
    let (s1, c1) = phi1.sin_cos();
    let (s12, c12) = (phi1 + phi2).sin_cos();
    let (n11, n12, n22) = inertia(p, phi2);
    let det = n11 * n22 - n12 * n12;
    let ninv = [[n22 / det, -n12 / det], [-n12 / det, n11 / det]];
    // h = Coriolis + gravity + friction and the accelerations a = N⁻¹([u,0] − h).
    let t3s2 = t[2] * s2;
    let h = [
        -t3s2 * (2.0 * v1 * v2 + v2 * v2) - t[3] * g * s1 - t[4] * g * s12 + friction(p, v1, v2)[0],
        t3s2 * v1 * v1 - t[4] * g * s12 + t[6] * v2,
    ];
    let r = [u - h[0], -h[1]];
    let a = [
        ninv[0][0] * r[0] + ninv[0][1] * r[1],
        ninv[1][0] * r[0] + ninv[1][1] * r[1],
    ];
    // ∂h/∂ξ for ξ = φ1, v1, φ2, v2 (columns).
    let dh_dphi1 = [-t[3] * g * c1 - t[4] * g * c12, -t[4] * g * c12];
    let dh_dv1 = [-2.0 * t3s2 * v2 + friction1_slope(p, v1), 2.0 * t3s2 * v1];
    let t3c2 = t[2] * c2;
    let dh_dphi2 = [
        -t3c2 * (2.0 * v1 * v2 + v2 * v2) - t[4] * g * c12,
        t3c2 * v1 * v1 - t[4] * g * c12,
    ];
    let dh_dv2 = [-2.0 * t3s2 * (v1 + v2), t[6]];
    // (∂N/∂φ2) a with ∂N/∂φ2 = −θ3 sin φ2 [[2, 1], [1, 0]].
    let dn_a = [-t3s2 * (2.0 * a[0] + a[1]), -t3s2 * a[0]];
    let col = |rhs: [f64; 2]| {
        [
            ninv[0][0] * rhs[0] + ninv[0][1] * rhs[1],
            ninv[1][0] * rhs[0] + ninv[1][1] * rhs[1],
        ]
    };
    let d_phi1 = col([-dh_dphi1[0], -dh_dphi1[1]]);
    let d_v1 = col([-dh_dv1[0], -dh_dv1[1]]);
    let d_phi2 = col([-dh_dphi2[0] - dn_a[0], -dh_dphi2[1] - dn_a[1]]);
    let d_v2 = col([-dh_dv2[0], -dh_dv2[1]]);
    Matrix4::new(
        0.0, 1.0, 0.0, 0.0, //
        d_phi1[0], d_v1[0], d_phi2[0], d_v2[0], //
        0.0, 0.0, 0.0, 1.0, //
        d_phi1[1], d_v1[1], d_phi2[1], d_v2[1],
    )
}

/// Discrete process-noise covariance of white acceleration noise (double integrator per joint).
fn process_covariance(q: [f64; 2], ts: f64) -> Matrix4<f64> {
    let mut m = Matrix4::zeros();
    for (j, qj) in q.iter().enumerate() {
        let (ip, iv) = (2 * j, 2 * j + 1);
        m[(ip, ip)] = qj * ts.powi(3) / 3.0;
        m[(ip, iv)] = qj * ts.powi(2) / 2.0;
        m[(iv, ip)] = qj * ts.powi(2) / 2.0;
        m[(iv, iv)] = qj * ts;
    }
    m
}

/// Stationary a-posteriori covariance of the per-joint double-integrator filter with the same
/// noise model (used by [`Observer::initialize`], where the estimate is known to have converged).
fn stationary_covariance(q: [f64; 2], r: f64, ts: f64) -> Matrix4<f64> {
    let mut out = Matrix4::zeros();
    for (j, qj) in q.iter().enumerate() {
        let f = Matrix2::new(1.0, ts, 0.0, 1.0);
        let qd = Matrix2::new(
            qj * ts.powi(3) / 3.0,
            qj * ts.powi(2) / 2.0,
            qj * ts.powi(2) / 2.0,
            qj * ts,
        );
        let mut p = Matrix2::new(r, 0.0, 0.0, 1.0);
        for _ in 0..20_000 {
            let pb = f * p * f.transpose() + qd;
            let s = pb[(0, 0)] + r;
            let k = [pb[(0, 0)] / s, pb[(1, 0)] / s];
            let ikc = Matrix2::new(1.0 - k[0], 0.0, -k[1], 1.0);
            let kk = Matrix2::new(k[0] * k[0], k[0] * k[1], k[1] * k[0], k[1] * k[1]);
            let pn = ikc * pb * ikc.transpose() + kk * r;
            let change = (pn - p).norm() / pn.norm().max(1e-300);
            p = pn;
            if change < 1e-13 {
                break;
            }
        }
        let (ip, iv) = (2 * j, 2 * j + 1);
        out[(ip, ip)] = p[(0, 0)];
        out[(ip, iv)] = p[(0, 1)];
        out[(iv, ip)] = p[(1, 0)];
        out[(iv, iv)] = p[(1, 1)];
    }
    out
}

#[derive(Debug, Clone)]
pub struct Ekf {
    params: Params,
    ts: f64,
    qd: Matrix4<f64>,
    r: f64,
    p_reset: Matrix4<f64>,
    p_converged: Matrix4<f64>,
    x: State,
    p: Matrix4<f64>,
}

impl Ekf {
    /// `noise` must have passed [`super::ObserverConfig::check`].
    pub fn new(params: &Params, noise: &EkfNoise, ts: f64) -> Self {
        let r = noise.measurement_variance();
        let sv2 = noise.initial_velocity_std * noise.initial_velocity_std;
        let p_reset = Matrix4::from_diagonal(&Vector4::new(r, sv2, r, sv2));
        Self {
            params: *params,
            ts,
            qd: process_covariance(noise.process_noise, ts),
            r,
            p_reset,
            p_converged: stationary_covariance(noise.process_noise, r, ts),
            x: [0.0; 4],
            p: p_reset,
        }
    }
    /// Current a-posteriori covariance P(k).
    pub fn covariance(&self) -> Matrix4<f64> {
        self.p
    }
    /// Measurement noise variance R per angle [rad²].
    pub fn measurement_variance(&self) -> f64 {
        self.r
    }
}

impl Observer for Ekf {
    fn name(&self) -> &'static str {
        "ekf"
    }
    fn reset(&mut self, y: [f64; 2]) {
        self.x = [y[0], 0.0, y[1], 0.0];
        self.p = self.p_reset;
    }
    fn initialize(&mut self, x: &State, _ts: f64) {
        self.x = *x;
        self.p = self.p_converged;
    }
    #[inline]
    fn update(&mut self, y: [f64; 2], u_prev: f64) -> State {
        let ts = self.ts;
        let jt = jacobian(&self.params, &self.x, u_prev) * ts;
        let a = Matrix4::identity() + jt + jt * jt * 0.5;
        let xb = rk4_step(&self.params, &self.x, u_prev, [0.0; 2], ts);
        let pb = a * self.p * a.transpose() + self.qd;
        let s = Matrix2::new(
            pb[(0, 0)] + self.r,
            pb[(0, 2)],
            pb[(2, 0)],
            pb[(2, 2)] + self.r,
        );
        let Some(s_inv) = s.try_inverse() else {
            // Unreachable with R > 0 (S is positive definite); keep the prediction.
            self.x = xb;
            self.p = pb;
            return xb;
        };
        let mut pct = SMatrix::<f64, 4, 2>::zeros();
        for i in 0..4 {
            pct[(i, 0)] = pb[(i, 0)];
            pct[(i, 1)] = pb[(i, 2)];
        }
        let k = pct * s_inv;
        let nu = nalgebra::Vector2::new(y[0] - xb[0], y[1] - xb[2]);
        let dx = k * nu;
        let mut x = xb;
        for (xi, d) in x.iter_mut().zip(dx.iter()) {
            *xi += d;
        }
        let mut ikc = Matrix4::<f64>::identity();
        for i in 0..4 {
            ikc[(i, 0)] -= k[(i, 0)];
            ikc[(i, 2)] -= k[(i, 1)];
        }
        let p: Matrix4<f64> = ikc * pb * ikc.transpose() + k * k.transpose() * self.r;
        self.p = (p + p.transpose()) * 0.5;
        self.x = x;
        x
    }
    fn shift_angles(&mut self, delta: [f64; 2]) {
        self.x[0] -= delta[0];
        self.x[2] -= delta[1];
    }
}
