//! Sliding-mode observer (seed 000 §4.3, SPEC §5).
//!
//! ```text
//! dx̂1/dt = x̂2 − Γ1 x̃1 − Λ1 s(x̃1)
//! dx̂2/dt = N(y)⁻¹([u, 0]ᵀ − O(y, x̂2) x̂2 − P(y) − F(x̂2)) − Γ2 x̃1 − Λ2 s(x̃1)
//! x̃1 = x̂1 − y,   x̂1(0) = y(0),   x̂2(0) = 0
//! ```
//!
//! Γ1, Γ2, Λ1, Λ2 are positive diagonal matrices (one entry per joint); `s` is the sign function,
//! or with a boundary layer of width φ the saturation `sat(x̃1/φ)`. The model term uses the
//! measured angles `y` (unwrapped, continuous) and the estimated velocities.
//!
//! **Why it works.** On the sliding surface x̃1 = 0 (reached at once because x̂1(0) = y(0)) the
//! sign term takes its equivalent value `s_eq = x̃2/Λ1`, so the velocity error obeys
//! `dx̃2/dt = Δ − (Λ2/Λ1) x̃2`: it decays at the rate Λ2/Λ1 up to the model error Δ. The surface
//! is kept as long as `|x̃2| < Λ1` per joint: **Λ1 must dominate the velocity error**, in
//! particular the initial one (the velocity at the first measurement, which the observer does not
//! know). Inside a boundary layer the observer is linear, `x̃1'' + k1 x̃1' + k2 x̃1 = …` with
//! `k1 = Γ1 + Λ1/φ`, `k2 = Γ2 + Λ2/φ`: the layer trades the discontinuity (and its chattering)
//! for a high-gain observer with the model term near the surface, and keeps the bounded,
//! Λ-dominated injection far from it.
//!
//! **Discretisation (the sign function at 2 kHz).** An explicit integration of `sgn` cannot
//! slide: each step moves x̂1 by ±Λ1 h across the surface and x̂2 by ±Λ2 h, so the estimate
//! chatters with amplitude Λ2 h at the sample rate (with the defaults and no layer, 0.06 rad/s
//! per sub-step at h = Ts/4: a total variation of ≈ 23 rad/s per second at rest, against
//! ≈ 1e-10 with the default layer). The sample interval is therefore split into `n` sub-steps of
//! h = Ts/n (torque held, measurement interpolated linearly between y(k−1) and y(k)), each a
//! prediction–correction step: the model part is advanced by explicit Euler (the right-hand side
//! is discontinuous, higher-order Runge–Kutta stages would straddle the switchings and gain
//! nothing), then the injection is evaluated on the *predicted* error against the measurement at
//! the end of the sub-step (as in a discrete current observer):
//!
//! ```text
//! x̂1⁻ = x̂1 + h x̂2,   x̃ = x̂1⁻ − y(t + h),   s = s(x̃)
//! x̂1⁺ = x̂1⁻ − h (Γ1 x̃ + Λ1 s)
//! x̂2⁺ = x̂2 + h (φ̂(y(t), x̂2, u) − Γ2 x̃ − Λ2 s)
//! ```
//!
//! With a layer, `build` never lets it be thinner than `φ_min = hΛ1 / (1 − hΓ1)`: at that width
//! the correction is dead-beat (`x̂1⁺ = y`), which is the implicit (backward-Euler) discretisation
//! of the sign function, and a thinner layer only reintroduces discrete chattering. `build` also
//! raises `n` so that `hΓ1 ≤ ½`, `hΛ2/Λ1 ≤ ½` and `h²Γ2 ≤ ½`, which keeps the linear error map
//! inside the layer ([`SlidingMode::layer_error_transition`]) inside the unit circle.

use super::Observer;
use crate::model::dynamics::accelerations;
use crate::model::{Params, State};
use nalgebra::Matrix2;

/// Parameters of the sliding-mode observer (see [`super::ObserverConfig::SlidingMode`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SlidingModeGains {
    pub gamma1: [f64; 2],
    pub gamma2: [f64; 2],
    pub lambda1: [f64; 2],
    pub lambda2: [f64; 2],
    /// Boundary-layer width φ [rad]; 0: the discontinuous sign function.
    pub boundary_layer: f64,
    /// Minimum number of sub-steps per sample.
    pub substeps: u32,
}

#[derive(Debug, Clone)]
pub struct SlidingMode {
    params: Params,
    ts: f64,
    g: SlidingModeGains,
    /// Effective layer width per joint (0: sign function).
    layer: [f64; 2],
    substeps: u32,
    /// [x̂1_1, x̂2_1, x̂1_2, x̂2_2].
    z: State,
    y_prev: [f64; 2],
}

impl SlidingMode {
    /// `g` must have passed [`super::ObserverConfig::check`].
    pub fn new(params: &Params, g: &SlidingModeGains, ts: f64) -> Self {
        let mut rate: f64 = 0.0;
        for j in 0..2 {
            rate = rate
                .max(2.0 * g.gamma1[j])
                .max(2.0 * g.lambda2[j] / g.lambda1[j])
                .max((2.0 * g.gamma2[j]).sqrt());
        }
        let needed = (rate * ts).ceil().clamp(1.0, 10_000.0) as u32;
        let substeps = g.substeps.max(needed);
        let h = ts / substeps as f64;
        let mut layer = [0.0; 2];
        if g.boundary_layer > 0.0 {
            for (j, w) in layer.iter_mut().enumerate() {
                let min = h * g.lambda1[j] / (1.0 - h * g.gamma1[j]);
                *w = g.boundary_layer.max(min);
            }
        }
        Self {
            params: *params,
            ts,
            g: *g,
            layer,
            substeps,
            z: [0.0; 4],
            y_prev: [0.0; 2],
        }
    }

    /// Sub-steps per sample actually used.
    pub fn substeps(&self) -> u32 {
        self.substeps
    }

    /// Boundary-layer width actually used per joint [rad] (0: sign function).
    pub fn layer(&self) -> [f64; 2] {
        self.layer
    }

    /// One-sample map of the linear error `(x̃1, x̃2)` of joint `j` inside the boundary layer
    /// (`None` without a layer): the sub-step map
    /// `[[1 − hk1, h(1 − hk1)], [−hk2, 1 − h²k2]]` to the power `n`.
    pub fn layer_error_transition(&self, j: usize) -> Option<Matrix2<f64>> {
        if self.layer[j] <= 0.0 {
            return None;
        }
        let h = self.ts / self.substeps as f64;
        let k1 = self.g.gamma1[j] + self.g.lambda1[j] / self.layer[j];
        let k2 = self.g.gamma2[j] + self.g.lambda2[j] / self.layer[j];
        let step = Matrix2::new(1.0 - h * k1, h * (1.0 - h * k1), -h * k2, 1.0 - h * h * k2);
        let mut m = Matrix2::identity();
        for _ in 0..self.substeps {
            m *= step;
        }
        Some(m)
    }

    #[inline]
    fn switch(&self, j: usize, e: f64) -> f64 {
        let w = self.layer[j];
        if w > 0.0 {
            (e / w).clamp(-1.0, 1.0)
        } else if e > 0.0 {
            1.0
        } else if e < 0.0 {
            -1.0
        } else {
            0.0
        }
    }
}

impl Observer for SlidingMode {
    fn name(&self) -> &'static str {
        "sliding_mode"
    }
    fn reset(&mut self, y: [f64; 2]) {
        self.z = [y[0], 0.0, y[1], 0.0];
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
        let g = &self.g;
        let mut z = self.z;
        for s in 0..n {
            let a = s as f64 * inv;
            let b = a + inv;
            let ys = [
                self.y_prev[0] + a * (y[0] - self.y_prev[0]),
                self.y_prev[1] + a * (y[1] - self.y_prev[1]),
            ];
            let ye = [
                self.y_prev[0] + b * (y[0] - self.y_prev[0]),
                self.y_prev[1] + b * (y[1] - self.y_prev[1]),
            ];
            let acc = accelerations(&self.params, &[ys[0], z[1], ys[1], z[3]], u_prev, [0.0; 2]);
            for j in 0..2 {
                let (ip, iv) = (2 * j, 2 * j + 1);
                let pred = z[ip] + h * z[iv];
                let e = pred - ye[j];
                let sw = self.switch(j, e);
                z[ip] = pred - h * (g.gamma1[j] * e + g.lambda1[j] * sw);
                z[iv] += h * (acc[j] - g.gamma2[j] * e - g.lambda2[j] * sw);
            }
        }
        self.z = z;
        self.y_prev = y;
        z
    }
    fn shift_angles(&mut self, delta: [f64; 2]) {
        self.z[0] -= delta[0];
        self.z[2] -= delta[1];
        self.y_prev[0] -= delta[0];
        self.y_prev[1] -= delta[1];
    }
}
