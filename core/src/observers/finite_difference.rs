//! Seed 002's velocity estimate: first-order filtered finite difference,
//! `φ̇(k) = (1 − a)/Ts · (φ(k−1) − φ(k−2)) + a φ̇(k−1)`, `a = exp(−ω Ts)`.
//! (The difference is one sample old, as in the seed.)

use super::{Observer, ObserverConfig};
use crate::model::State;

#[derive(Debug, Clone)]
pub struct FiniteDifference {
    a: f64,
    gain: f64,
    /// φ(k−1), φ(k−2)
    prev: [[f64; 2]; 2],
    velocity: [f64; 2],
}

impl FiniteDifference {
    pub fn new(pole: f64, ts: f64) -> Self {
        let a = (-pole * ts).exp();
        Self {
            a,
            gain: (1.0 - a) / ts,
            prev: [[0.0; 2]; 2],
            velocity: [0.0; 2],
        }
    }
    /// Filter coefficients `((1 − a)/Ts, a)`.
    pub fn coefficients(&self) -> (f64, f64) {
        (self.gain, self.a)
    }
}

impl Observer for FiniteDifference {
    fn name(&self) -> &'static str {
        "finite_difference"
    }
    fn reset(&mut self, y: [f64; 2]) {
        self.prev = [y, y];
        self.velocity = [0.0; 2];
    }
    fn initialize(&mut self, x: &State, ts: f64) {
        let y = [x[0], x[2]];
        self.prev = [y, [y[0] - x[1] * ts, y[1] - x[3] * ts]];
        self.velocity = [x[1], x[3]];
    }
    #[inline]
    fn update(&mut self, y: [f64; 2], _u_prev: f64) -> State {
        for j in 0..2 {
            self.velocity[j] =
                self.gain * (self.prev[0][j] - self.prev[1][j]) + self.a * self.velocity[j];
        }
        self.prev[1] = self.prev[0];
        self.prev[0] = y;
        [y[0], self.velocity[0], y[1], self.velocity[1]]
    }
    fn shift_angles(&mut self, delta: [f64; 2]) {
        for s in &mut self.prev {
            s[0] -= delta[0];
            s[1] -= delta[1];
        }
    }
    /// A new pole: new coefficients from the next update on, the stored angles and the
    /// velocity estimate kept.
    fn retune(&mut self, cfg: &ObserverConfig, ts: f64) -> bool {
        let ObserverConfig::FiniteDifference { pole } = *cfg else {
            return false;
        };
        let fresh = Self::new(pole, ts);
        self.a = fresh.a;
        self.gain = fresh.gain;
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn retune_changes_the_coefficients_and_keeps_the_estimate() {
        let ts = 0.001;
        let mut fd = FiniteDifference::new(100.0, ts);
        fd.reset([0.0, 0.0]);
        fd.update([0.001, 0.0], 0.0);
        let x1 = fd.update([0.002, 0.0], 0.0);
        let mut other = fd.clone();
        assert!(fd.retune(&ObserverConfig::FiniteDifference { pole: 50.0 }, ts));
        assert_eq!(fd.coefficients(), FiniteDifference::new(50.0, ts).coefficients());
        assert_eq!(fd.velocity, other.velocity);
        assert_eq!(fd.velocity[0], x1[1]);
        // The next update uses the new coefficients on the kept history.
        let a = (-50.0_f64 * ts).exp();
        let expect = (1.0 - a) / ts * (0.002 - 0.001) + a * x1[1];
        assert_eq!(fd.update([0.003, 0.0], 0.0)[1], expect);
        assert_ne!(other.update([0.003, 0.0], 0.0)[1], expect);
        assert!(!fd.retune(&ObserverConfig::lqg(), ts));
    }
}
