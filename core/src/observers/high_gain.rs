//! High-gain observer (seed 000 §4.2, SPEC §5).
//!
//! Per joint i, with `y_i` the measured angle, `x̂1_i` its estimate and `x̂2_i` the velocity
//! estimate:
//!
//! ```text
//! dx̂1_i/dt = x̂2_i + (h_p,i / ε)  (y_i − x̂1_i)
//! dx̂2_i/dt = φ̂_i   + (h_v,i / ε²) (y_i − x̂1_i)
//! ```
//!
//! `φ̂` is either 0 (the linear, decoupled form of the seed) or the model acceleration
//! `φ̂ = N(y)⁻¹([u, 0]ᵀ − O(y, x̂2) x̂2 − P(y) − F(x̂2))`, evaluated at the *measured* angles
//! (unwrapped, continuous) and the estimated velocities ("form with the model term").
//!
//! **Error dynamics.** With `e = x − x̂` the linear part is, per joint,
//! `ė1 = e2 − (h_p/ε) e1`, `ė2 = −(h_v/ε²) e1 + δ` (δ: acceleration not explained by φ̂), with
//! eigenvalues `λ/ε`, `λ² + h_p λ + h_v = 0`: stable iff `h_p, h_v > 0`. A constant δ leaves a
//! velocity error `ε h_p δ / h_v`, which the model term removes for the modelled part.
//!
//! **Peaking.** When `x̂1(0) ≠ y(0)` the scaled error `e1/ε` is large and `x̂2` peaks at
//! O(|e1(0)|/ε) before converging. Two remedies are offered: start at the measured angles
//! ([`HgoStart::Measured`], the default: `e1(0)` is then one count at most, no peaking), and a
//! velocity limit that saturates the velocity estimate the observer returns and feeds to its model
//! term (the observer's own state is left unclipped, so its error dynamics are unchanged — the
//! remedy of Esfandiari & Khalil). [`HgoStart::Zero`] reproduces seed 000's simulation
//! (estimate started at 0 with no measurement) to make the effect visible.
//!
//! **Discretisation.** Between samples the torque is held (ZOH, as the amplifier applies it) and
//! the measurement is interpolated linearly between `y(k−1)` and `y(k)` (first-order hold); the
//! observer ODE is integrated over `Ts` with `n` classical RK4 sub-steps. RK4 because the model
//! term is smooth and the linear part is stiff only for small ε: with the default ε = 0.01
//! (|λ|/ε = 100 rad/s, |λ| h = 0.05 at Ts = 0.5 ms) one step reproduces the exact transition
//! `exp(A Ts)` of the linear error to ≈ (λh)⁵/120 ≈ 3e-9. `build` raises `n` so that every sub-step has `(|λ|max/ε) h ≤ 1`, well
//! inside RK4's stability region (|λh| < 2.78 on the real axis), whatever ε is configured.
//! [`HighGain::error_transition`] returns the resulting discrete map of the linear error.

use super::Observer;
use crate::model::dynamics::accelerations;
use crate::model::integrate::axpy;
use crate::model::{Params, State};
use nalgebra::Matrix2;
use serde::{Deserialize, Serialize};

/// Where the high-gain observer starts on [`Observer::reset`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum HgoStart {
    /// x̂1(0) = y(0), x̂2(0) = 0: no peaking from the angles (default).
    #[default]
    Measured,
    /// x̂(0) = 0 whatever the measurement (seed 000's simulation): shows the peaking.
    Zero,
}

/// Parameters of the high-gain observer (see [`super::ObserverConfig::HighGain`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HighGainGains {
    pub epsilon: f64,
    pub h_p: [f64; 2],
    pub h_v: [f64; 2],
    pub model_term: bool,
    pub start: HgoStart,
    /// Saturation of the returned velocity estimate [rad/s]; `None`: no limit.
    pub velocity_limit: Option<f64>,
    /// Minimum number of RK4 sub-steps per sample.
    pub substeps: u32,
}

#[derive(Debug, Clone)]
pub struct HighGain {
    params: Params,
    ts: f64,
    /// h_p/ε per joint.
    kp: [f64; 2],
    /// h_v/ε² per joint.
    kv: [f64; 2],
    model_term: bool,
    start: HgoStart,
    vlim: f64,
    substeps: u32,
    /// [x̂1_1, x̂2_1, x̂1_2, x̂2_2] (state layout).
    z: State,
    y_prev: [f64; 2],
}

/// Largest |root| of λ² + h_p λ + h_v.
fn root_modulus(hp: f64, hv: f64) -> f64 {
    let disc = hp * hp - 4.0 * hv;
    if disc >= 0.0 {
        0.5 * (hp + disc.sqrt())
    } else {
        hv.sqrt()
    }
}

impl HighGain {
    /// `g` must have passed [`super::ObserverConfig::check`].
    pub fn new(params: &Params, g: &HighGainGains, ts: f64) -> Self {
        let eps = g.epsilon;
        let kp = [g.h_p[0] / eps, g.h_p[1] / eps];
        let kv = [g.h_v[0] / (eps * eps), g.h_v[1] / (eps * eps)];
        let fastest = root_modulus(g.h_p[0], g.h_v[0]).max(root_modulus(g.h_p[1], g.h_v[1])) / eps;
        let needed = (fastest * ts).ceil().clamp(1.0, 10_000.0) as u32;
        Self {
            params: *params,
            ts,
            kp,
            kv,
            model_term: g.model_term,
            start: g.start,
            // A non-positive or NaN limit (rejected by `check`) means no limit, never a panic.
            vlim: g
                .velocity_limit
                .filter(|l| *l > 0.0)
                .unwrap_or(f64::INFINITY),
            substeps: g.substeps.max(needed),
            z: [0.0; 4],
            y_prev: [0.0; 2],
        }
    }

    /// RK4 sub-steps per sample actually used.
    pub fn substeps(&self) -> u32 {
        self.substeps
    }

    /// Discrete one-sample transition of the linear error `(e1, e2)` of joint `j` under the
    /// integration scheme (RK4 amplification matrix of the sub-step, to the power `n`).
    pub fn error_transition(&self, j: usize) -> Matrix2<f64> {
        let h = self.ts / self.substeps as f64;
        let a = Matrix2::new(-self.kp[j], 1.0, -self.kv[j], 0.0) * h;
        let a2 = a * a;
        let a3 = a2 * a;
        let a4 = a3 * a;
        let step = Matrix2::identity() + a + a2 / 2.0 + a3 / 6.0 + a4 / 24.0;
        let mut m = Matrix2::identity();
        for _ in 0..self.substeps {
            m *= step;
        }
        m
    }

    #[inline]
    fn field(&self, z: &State, y: [f64; 2], u: f64) -> State {
        let v = [
            z[1].clamp(-self.vlim, self.vlim),
            z[3].clamp(-self.vlim, self.vlim),
        ];
        let acc = if self.model_term {
            accelerations(&self.params, &[y[0], v[0], y[1], v[1]], u, [0.0; 2])
        } else {
            [0.0; 2]
        };
        let r = [y[0] - z[0], y[1] - z[2]];
        [
            z[1] + self.kp[0] * r[0],
            acc[0] + self.kv[0] * r[0],
            z[3] + self.kp[1] * r[1],
            acc[1] + self.kv[1] * r[1],
        ]
    }
}

#[inline]
fn lerp(a: [f64; 2], b: [f64; 2], s: f64) -> [f64; 2] {
    [a[0] + s * (b[0] - a[0]), a[1] + s * (b[1] - a[1])]
}

impl Observer for HighGain {
    fn name(&self) -> &'static str {
        "high_gain"
    }
    fn reset(&mut self, y: [f64; 2]) {
        self.z = match self.start {
            HgoStart::Measured => [y[0], 0.0, y[1], 0.0],
            HgoStart::Zero => [0.0; 4],
        };
        self.y_prev = y;
    }
    fn initialize(&mut self, x: &State, _ts: f64) {
        self.z = *x;
        self.y_prev = [x[0], x[2]];
    }
    #[inline]
    fn update(&mut self, y: [f64; 2], u_prev: f64) -> State {
        let n = self.substeps;
        let h = self.ts / n as f64;
        let inv = 1.0 / n as f64;
        let mut z = self.z;
        for s in 0..n {
            let s0 = s as f64 * inv;
            let ya = lerp(self.y_prev, y, s0);
            let ym = lerp(self.y_prev, y, s0 + 0.5 * inv);
            let yb = lerp(self.y_prev, y, s0 + inv);
            let k1 = self.field(&z, ya, u_prev);
            let k2 = self.field(&axpy(&z, 0.5 * h, &k1), ym, u_prev);
            let k3 = self.field(&axpy(&z, 0.5 * h, &k2), ym, u_prev);
            let k4 = self.field(&axpy(&z, h, &k3), yb, u_prev);
            for i in 0..4 {
                z[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
            }
        }
        self.z = z;
        self.y_prev = y;
        [
            z[0],
            z[1].clamp(-self.vlim, self.vlim),
            z[2],
            z[3].clamp(-self.vlim, self.vlim),
        ]
    }
    fn shift_angles(&mut self, delta: [f64; 2]) {
        self.z[0] -= delta[0];
        self.z[2] -= delta[1];
        self.y_prev[0] -= delta[0];
        self.y_prev[1] -= delta[1];
    }
    /// New ε, h_p, h_v (and model term, sub-steps, a fixed velocity limit) from the next update
    /// on; the estimate z is kept. `velocity_limit: auto` keeps the limit in force (the design's).
    fn retune(&mut self, cfg: &super::ObserverConfig, ts: f64) -> bool {
        let super::ObserverConfig::HighGain {
            epsilon,
            h_p,
            h_v,
            model_term,
            start,
            velocity_limit,
            substeps,
        } = *cfg
        else {
            return false;
        };
        let g = HighGainGains {
            epsilon,
            h_p,
            h_v,
            model_term,
            start,
            velocity_limit: velocity_limit.resolve(None),
            substeps,
        };
        let fresh = HighGain::new(&self.params, &g, ts);
        self.kp = fresh.kp;
        self.kv = fresh.kv;
        self.model_term = fresh.model_term;
        self.substeps = fresh.substeps;
        if !matches!(velocity_limit, super::VelocityLimit::Auto) {
            self.vlim = fresh.vlim;
        }
        true
    }
}
