//! κ_0: zero torque while the arm settles, and the angle re-zeroing done when calibration ends.
//!
//! Friction on the P-1 is small (θ6 = 0.0034), so after T_calib the arm may still swing a
//! little; the rest position is therefore estimated from the swing over the second half of the
//! calibration window rather than from the last sample.

use crate::model::State;
use std::f64::consts::{PI, TAU};

/// Angle offsets subtracted from the encoder readings (the result of calibrations).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct AngleOffsets(pub [f64; 2]);

impl AngleOffsets {
    #[inline]
    pub fn apply(&self, raw: [f64; 2]) -> [f64; 2] {
        [raw[0] - self.0[0], raw[1] - self.0[1]]
    }
}

/// Estimates the rest position during calibration as a Hann-weighted mean of the angles.
///
/// The arm released by κ_0 still swings (the P-1's friction is small), and the seed's catch law
/// turns a rest-offset error of a few mrad into a tilt of a tenth of a radian when it later
/// balances (its slowest mode, link 1 tilted with link 2 vertical, is barely stiff). A plain
/// mean over a window that is not a whole number of periods is off by ~A/(nπ); the Hann window's
/// leakage falls off far faster, so the residual swing averages out to well under a count.
#[derive(Debug, Clone, Default)]
pub struct RestEstimator {
    sum: [f64; 2],
    weight: f64,
    count: u64,
    window: u64,
}

impl RestEstimator {
    /// Starts a new estimate over a window of `samples` samples.
    pub fn start(&mut self, samples: u64) {
        *self = Self {
            window: samples.max(1),
            ..Self::default()
        };
    }
    #[inline]
    pub fn add(&mut self, angles: [f64; 2]) {
        let phase = std::f64::consts::PI * (self.count as f64 + 0.5) / self.window as f64;
        let w = if self.count < self.window {
            phase.sin().powi(2)
        } else {
            0.0
        };
        self.sum[0] += w * angles[0];
        self.sum[1] += w * angles[1];
        self.weight += w;
        self.count += 1;
    }
    /// Offset correction that maps the estimated rest angles onto the nearest equivalent of A_r.
    pub fn correction(&self) -> Option<[f64; 2]> {
        if self.weight <= 0.0 {
            return None;
        }
        let m = [self.sum[0] / self.weight, self.sum[1] / self.weight];
        let r1 = PI + TAU * ((m[0] - PI) / TAU).round();
        let r2 = TAU * (m[1] / TAU).round();
        Some([m[0] - r1, m[1] - r2])
    }
}

/// κ_0 torque.
#[inline]
pub fn reset_torque(_x: &State) -> f64 {
    0.0
}
