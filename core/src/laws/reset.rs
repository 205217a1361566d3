//! κ_0: zero torque while the arm settles, and the angle re-zeroing done when calibration ends.
//!
//! Friction on the P-1 is small (θ6 = 0.0034), so after T_calib the arm may still swing a
//! little; the rest position is therefore estimated as the mean measured angle over the last
//! `averaging_window` seconds of the calibration rather than the last sample.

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

/// Accumulates the mean of the (corrected) angles during calibration.
#[derive(Debug, Clone, Default)]
pub struct RestEstimator {
    sum: [f64; 2],
    count: u64,
}

impl RestEstimator {
    pub fn clear(&mut self) {
        *self = Self::default();
    }
    #[inline]
    pub fn add(&mut self, angles: [f64; 2]) {
        self.sum[0] += angles[0];
        self.sum[1] += angles[1];
        self.count += 1;
    }
    /// Offset correction that maps the mean angles onto the nearest equivalent of A_r.
    pub fn correction(&self) -> Option<[f64; 2]> {
        if self.count == 0 {
            return None;
        }
        let m = [
            self.sum[0] / self.count as f64,
            self.sum[1] / self.count as f64,
        ];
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
