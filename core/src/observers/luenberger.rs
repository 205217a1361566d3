//! Luenberger observers on the linearization at a chosen equilibrium (seed 001 §3.3): full order
//! (all four states) and reduced order (only the velocities; the angles are measured).
//!
//! Both are designed in discrete time on the zero-order-hold model of the linearization,
//! `δx(k+1) = Φ δx(k) + Γ δu(k)` at the loop sample time, with δ the deviation from the
//! equilibrium (angles wrapped to the nearest equivalent of it, so the observer works at any
//! multiple of 2π) and `C = [I 0]` in the partition `x = (p, v)`, p = angles, v = velocities:
//!
//! ```text
//! Φ = [Φpp Φpv]   Γ = [Γp]
//!     [Φvp Φvv]       [Γv]
//! ```
//!
//! **Full order (current / filter form).** Prediction `x̄(k) = x̂(k−1) + (Φ − I) δx̂(k−1) + Γ δu`,
//! correction with the newest measurement `x̂(k) = x̄(k) + Lc (y(k) − p̄(k))`. The error evolves
//! as `e(k) = (I − Lc C) Φ e(k−1)`, similar to `Φ − L C` with `L = Φ Lc`. The gain is computed, not
//! pasted, by exact pole placement: with `M = Φpv Φvv Φpv⁻¹`,
//!
//! ```text
//! L_p = Φpp + M + D1
//! L_v = Φvp + Φpv⁻¹ (D0 + M (M + D1))
//! ```
//!
//! the angle error obeys `e_p(k+2) + D1 e_p(k+1) + D0 e_p(k) = 0` with diagonal D1, D0, so the
//! error dynamics decouple into one polynomial `z² + d1 z + d0` per joint, whose roots are the
//! images `z = exp(s Ts)` of the continuous poles `s² + 2ζω s + ω² = 0` configured per joint.
//!
//! **Reduced order.** The velocities are the only unknowns; `p(k) − Φpp p(k−1) − Γp δu =
//! Φpv v(k−1)` is a measurement of them, so
//!
//! ```text
//! v̂(k) = Φvv v̂(k−1) + Φvp δp(k−1) + Γv δu
//!        + Lr [ (y(k) − y(k−1)) + (I − Φpp) δp(k−1) − Γp δu − Φpv v̂(k−1) ]
//! ```
//!
//! with error `e_v(k) = (Φvv − Lr Φpv) e_v(k−1)`; `Lr = (Φvv − F) Φpv⁻¹` places it exactly at
//! `F = diag(exp(−ω Ts))`. The returned angles are the measured ones.
//!
//! Both are exact only near the equilibrium: far from it the linear model's acceleration error
//! δ leaves a velocity bias of about `2ζ δ / ω` (full) or `δ/ω` (reduced), e.g. several rad/s
//! hanging at rest with the upright linearization. Use them for the catch, not the swing.

use super::Observer;
use crate::model::linearize::{linearize_unchecked, zoh};
use crate::model::{deviation, Equilibrium, Params, State};
use nalgebra::{Complex, Matrix2, Matrix4, SMatrix, Vector4};

/// Discrete poles per joint `(z1, z2)` of `s² + 2ζω s + ω²` mapped by `exp(s Ts)`, as the
/// polynomial coefficients `(d1, d0)` of `z² + d1 z + d0` and the two roots.
pub fn discrete_pair(omega: f64, zeta: f64, ts: f64) -> (f64, f64, [Complex<f64>; 2]) {
    if zeta >= 1.0 {
        let r = omega * (zeta * zeta - 1.0).sqrt();
        let z1 = ((-zeta * omega + r) * ts).exp();
        let z2 = ((-zeta * omega - r) * ts).exp();
        (
            -(z1 + z2),
            z1 * z2,
            [Complex::new(z1, 0.0), Complex::new(z2, 0.0)],
        )
    } else {
        let rho = (-zeta * omega * ts).exp();
        let th = omega * (1.0 - zeta * zeta).sqrt() * ts;
        (
            -2.0 * rho * th.cos(),
            rho * rho,
            [
                Complex::new(rho * th.cos(), rho * th.sin()),
                Complex::new(rho * th.cos(), -rho * th.sin()),
            ],
        )
    }
}

/// The four 2×2 blocks of a 4×4 matrix in the (p, v) partition of `[φ1, φ̇1, φ2, φ̇2]`.
fn blocks(a: &Matrix4<f64>) -> [Matrix2<f64>; 4] {
    let b = |r: [usize; 2], c: [usize; 2]| {
        Matrix2::new(
            a[(r[0], c[0])],
            a[(r[0], c[1])],
            a[(r[1], c[0])],
            a[(r[1], c[1])],
        )
    };
    let (p, v) = ([0, 2], [1, 3]);
    [b(p, p), b(p, v), b(v, p), b(v, v)]
}

/// Inverse of a 2×2 matrix, or zero if singular (never for Φpv ≈ Ts·I).
fn inv2(m: &Matrix2<f64>) -> Matrix2<f64> {
    m.try_inverse().unwrap_or_else(Matrix2::zeros)
}

/// The ZOH model at an equilibrium.
fn model(params: &Params, eq: Equilibrium, ts: f64) -> (State, Matrix4<f64>, Vector4<f64>) {
    let x_eq = eq.state();
    // The four named equilibria hold with zero torque: no existence check needed.
    let lin = linearize_unchecked(params, x_eq[0], x_eq[2], 0.0);
    let d = zoh(&lin, ts);
    (x_eq, d.a, d.b)
}

/// Full-order Luenberger observer (current form) with placed poles.
#[derive(Debug, Clone)]
pub struct Luenberger {
    x_eq: State,
    /// Φ − I.
    phi_m_i: Matrix4<f64>,
    gamma: Vector4<f64>,
    /// Current-form gain Lc (4×2).
    lc: SMatrix<f64, 4, 2>,
    /// (I − Lc C) Φ.
    error: Matrix4<f64>,
    poles: [Complex<f64>; 4],
    x: State,
}

impl Luenberger {
    /// `omega`, `zeta` must have passed [`super::ObserverConfig::check`].
    pub fn new(params: &Params, eq: Equilibrium, omega: [f64; 2], zeta: [f64; 2], ts: f64) -> Self {
        let (x_eq, phi, gamma) = model(params, eq, ts);
        let [ppp, ppv, pvp, pvv] = blocks(&phi);
        let (d1a, d0a, ra) = discrete_pair(omega[0], zeta[0], ts);
        let (d1b, d0b, rb) = discrete_pair(omega[1], zeta[1], ts);
        let d1 = Matrix2::new(d1a, 0.0, 0.0, d1b);
        let d0 = Matrix2::new(d0a, 0.0, 0.0, d0b);
        let ppv_inv = inv2(&ppv);
        let m = ppv * pvv * ppv_inv;
        let lp = ppp + m + d1;
        let lv = pvp + ppv_inv * (d0 + m * (m + d1));
        // Predictor gain L (rows φ1, φ̇1, φ2, φ̇2), then Lc = Φ⁻¹ L.
        let mut l = SMatrix::<f64, 4, 2>::zeros();
        for c in 0..2 {
            l[(0, c)] = lp[(0, c)];
            l[(2, c)] = lp[(1, c)];
            l[(1, c)] = lv[(0, c)];
            l[(3, c)] = lv[(1, c)];
        }
        let phi_inv = phi.try_inverse().unwrap_or_else(Matrix4::identity);
        let lc = phi_inv * l;
        let mut cm = SMatrix::<f64, 2, 4>::zeros();
        cm[(0, 0)] = 1.0;
        cm[(1, 2)] = 1.0;
        let error = (Matrix4::identity() - lc * cm) * phi;
        Self {
            x_eq,
            phi_m_i: phi - Matrix4::identity(),
            gamma,
            lc,
            error,
            poles: [ra[0], ra[1], rb[0], rb[1]],
            x: x_eq,
        }
    }

    /// Error transition `(I − Lc C) Φ` of the estimate from sample to sample.
    pub fn error_transition(&self) -> Matrix4<f64> {
        self.error
    }
    /// Current-form gain `Lc` (4×2, rows φ1, φ̇1, φ2, φ̇2).
    pub fn gain(&self) -> SMatrix<f64, 4, 2> {
        self.lc
    }
    /// The placed discrete poles (joint 1's pair, then joint 2's).
    pub fn placed_poles(&self) -> [Complex<f64>; 4] {
        self.poles
    }
}

impl Observer for Luenberger {
    fn name(&self) -> &'static str {
        "luenberger"
    }
    fn reset(&mut self, y: [f64; 2]) {
        self.x = [y[0], 0.0, y[1], 0.0];
    }
    fn initialize(&mut self, x: &State, _ts: f64) {
        self.x = *x;
    }
    #[inline]
    fn update(&mut self, y: [f64; 2], u_prev: f64) -> State {
        let d = Vector4::from(deviation(&self.x, &self.x_eq));
        // u_eq = 0 at the four unforced equilibria.
        let step = self.phi_m_i * d + self.gamma * u_prev;
        let mut xb = self.x;
        for (xi, s) in xb.iter_mut().zip(step.iter()) {
            *xi += s;
        }
        let r = [y[0] - xb[0], y[1] - xb[2]];
        for (i, xi) in xb.iter_mut().enumerate() {
            *xi += self.lc[(i, 0)] * r[0] + self.lc[(i, 1)] * r[1];
        }
        self.x = xb;
        xb
    }
    fn shift_angles(&mut self, delta: [f64; 2]) {
        self.x[0] -= delta[0];
        self.x[2] -= delta[1];
    }
}

/// Reduced-order Luenberger observer: velocities only.
#[derive(Debug, Clone)]
pub struct LuenbergerReduced {
    eq_angles: [f64; 2],
    ppp_m_i: Matrix2<f64>,
    ppv: Matrix2<f64>,
    pvp: Matrix2<f64>,
    pvv: Matrix2<f64>,
    gp: [f64; 2],
    gv: [f64; 2],
    lr: Matrix2<f64>,
    error: Matrix2<f64>,
    v: [f64; 2],
    y_prev: [f64; 2],
}

impl LuenbergerReduced {
    /// `omega` must have passed [`super::ObserverConfig::check`].
    pub fn new(params: &Params, eq: Equilibrium, omega: [f64; 2], ts: f64) -> Self {
        let (x_eq, phi, gamma) = model(params, eq, ts);
        let [ppp, ppv, pvp, pvv] = blocks(&phi);
        let f = Matrix2::new((-omega[0] * ts).exp(), 0.0, 0.0, (-omega[1] * ts).exp());
        let lr = (pvv - f) * inv2(&ppv);
        Self {
            eq_angles: [x_eq[0], x_eq[2]],
            ppp_m_i: ppp - Matrix2::identity(),
            ppv,
            pvp,
            pvv,
            gp: [gamma[0], gamma[2]],
            gv: [gamma[1], gamma[3]],
            lr,
            error: pvv - lr * ppv,
            v: [0.0; 2],
            y_prev: [0.0; 2],
        }
    }
    /// Error transition `Φvv − Lr Φpv` of the velocity estimate.
    pub fn error_transition(&self) -> Matrix2<f64> {
        self.error
    }
    pub fn gain(&self) -> Matrix2<f64> {
        self.lr
    }
}

impl Observer for LuenbergerReduced {
    fn name(&self) -> &'static str {
        "luenberger_reduced"
    }
    fn reset(&mut self, y: [f64; 2]) {
        self.v = [0.0; 2];
        self.y_prev = y;
    }
    fn initialize(&mut self, x: &State, _ts: f64) {
        self.v = [x[1], x[3]];
        self.y_prev = [x[0], x[2]];
    }
    #[inline]
    fn update(&mut self, y: [f64; 2], u_prev: f64) -> State {
        use crate::model::wrap_pi;
        let dp = nalgebra::Vector2::new(
            wrap_pi(self.y_prev[0] - self.eq_angles[0]),
            wrap_pi(self.y_prev[1] - self.eq_angles[1]),
        );
        let v = nalgebra::Vector2::from(self.v);
        let gp = nalgebra::Vector2::from(self.gp);
        let gv = nalgebra::Vector2::from(self.gv);
        let dy = nalgebra::Vector2::new(y[0] - self.y_prev[0], y[1] - self.y_prev[1]);
        // Innovation: measured p(k) − Φpp p(k−1) − Γp u against its prediction Φpv v̂(k−1).
        let meas = dy - self.ppp_m_i * dp - gp * u_prev;
        let vn = self.pvv * v + self.pvp * dp + gv * u_prev + self.lr * (meas - self.ppv * v);
        self.v = [vn[0], vn[1]];
        self.y_prev = y;
        [y[0], vn[0], y[1], vn[1]]
    }
    fn shift_angles(&mut self, delta: [f64; 2]) {
        self.y_prev[0] -= delta[0];
        self.y_prev[1] -= delta[1];
    }
}
