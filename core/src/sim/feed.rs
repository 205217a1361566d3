//! How the offline loop feeds the controller when the scenario's sensors differ from encoders
//! alone (`plant.sensing`): a pass-through of measured velocities, or noise on the velocities of
//! the configured observer's estimate. Both are [`Observer`]s put in place of the stack's
//! estimator, so the supervisor and the laws are untouched.

use crate::model::State;
use crate::observers::Observer;
use crate::rng::Rng;
use crate::stages::EstimatorStage;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

/// The measured velocities of the current sample, written by the loop before the controller
/// step (two f64 as bits: no lock, no allocation).
#[derive(Debug, Default)]
pub struct VelocityCell([AtomicU64; 2]);

impl VelocityCell {
    #[inline]
    pub fn set(&self, v: [f64; 2]) {
        self.0[0].store(v[0].to_bits(), Ordering::Relaxed);
        self.0[1].store(v[1].to_bits(), Ordering::Relaxed);
    }
    #[inline]
    pub fn get(&self) -> [f64; 2] {
        [
            f64::from_bits(self.0[0].load(Ordering::Relaxed)),
            f64::from_bits(self.0[1].load(Ordering::Relaxed)),
        ]
    }
}

/// Pass-through "observer": the angles as measured, the velocities as measured.
pub struct MeasuredVelocity {
    cell: Arc<VelocityCell>,
}

impl MeasuredVelocity {
    pub fn new(cell: Arc<VelocityCell>) -> Self {
        Self { cell }
    }
}

impl Observer for MeasuredVelocity {
    fn name(&self) -> &'static str {
        "measured_velocity"
    }
    fn reset(&mut self, _y: [f64; 2]) {}
    fn initialize(&mut self, _x: &State, _ts: f64) {}
    #[inline]
    fn update(&mut self, y: [f64; 2], _u_prev: f64) -> State {
        let v = self.cell.get();
        [y[0], v[0], y[1], v[1]]
    }
    fn shift_angles(&mut self, _delta: [f64; 2]) {}
}

/// The configured observer (the stack's own estimator stage, wrapped) with Gaussian noise of
/// `std` [rad/s] added to the velocities it hands on.
pub struct NoisyEstimate {
    inner: EstimatorStage,
    /// Offsets the outer stage applied (the inner stage re-applies its own).
    offsets: [f64; 2],
    std: f64,
    rng: Rng,
}

impl NoisyEstimate {
    pub fn new(inner: EstimatorStage, std: f64, seed: u64) -> Self {
        Self {
            inner,
            offsets: [0.0; 2],
            std,
            rng: Rng::new(seed),
        }
    }
}

impl Observer for NoisyEstimate {
    fn name(&self) -> &'static str {
        "noisy_estimate"
    }
    // The inner stage starts itself at its first update.
    fn reset(&mut self, _y: [f64; 2]) {}
    fn initialize(&mut self, x: &State, _ts: f64) {
        self.inner.start_at(x);
    }
    #[inline]
    fn update(&mut self, y: [f64; 2], u_prev: f64) -> State {
        // The outer stage subtracted the offsets already; the inner subtracts them again.
        let raw = [y[0] + self.offsets[0], y[1] + self.offsets[1]];
        let mut x = self.inner.step(raw, u_prev);
        x[1] += self.std * self.rng.normal();
        x[3] += self.std * self.rng.normal();
        x
    }
    fn shift_angles(&mut self, delta: [f64; 2]) {
        self.offsets[0] += delta[0];
        self.offsets[1] += delta[1];
        self.inner.apply_offsets(self.offsets);
    }
}
