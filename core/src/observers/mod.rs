//! State observers: estimate the velocities from the two encoder angles (SPEC §5).
//!
//! Every observer implements [`Observer`]; the offline simulator and the observer node call the
//! same implementation. Only the seed's baseline exists so far: [`FiniteDifference`].

pub mod finite_difference;

pub use finite_difference::FiniteDifference;

use crate::model::State;
use serde::{Deserialize, Serialize};

/// An observer of the Pendubot state from angle measurements.
pub trait Observer: Send {
    /// Short name for reports.
    fn name(&self) -> &'static str;
    /// Starts from the first measurement (velocities unknown).
    fn reset(&mut self, y: [f64; 2]);
    /// Starts from a known state (used where the estimate is known to have converged, e.g. the
    /// basin estimate that models a catch following a throw).
    fn initialize(&mut self, x: &State, ts: f64);
    /// Sample k: angle measurement `y(k)` and the torque applied over the previous sample
    /// `u_prev = u(k−1)` (for model-based observers). Returns x̂(k).
    fn update(&mut self, y: [f64; 2], u_prev: f64) -> State;
    /// The angle reference changed by `delta` (calibration re-zero): shift the internal angles so
    /// the velocity estimate is not disturbed.
    fn shift_angles(&mut self, delta: [f64; 2]);
}

/// Observer selection in configuration.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum ObserverConfig {
    /// Seed 002's filtered finite difference with pole ω [rad/s].
    FiniteDifference {
        #[serde(default = "default_fd_pole")]
        pole: f64,
    },
}

fn default_fd_pole() -> f64 {
    100.0
}

impl Default for ObserverConfig {
    fn default() -> Self {
        Self::FiniteDifference {
            pole: default_fd_pole(),
        }
    }
}

impl ObserverConfig {
    pub fn check(&self) -> Result<(), (String, String)> {
        match self {
            Self::FiniteDifference { pole } => {
                if !(pole.is_finite() && *pole > 0.0) {
                    return Err((
                        "pole".into(),
                        format!("{pole}: expected a pole > 0 [rad/s]"),
                    ));
                }
            }
        }
        Ok(())
    }

    /// Builds the observer for sample time `ts`.
    pub fn build(&self, ts: f64) -> Box<dyn Observer> {
        match *self {
            Self::FiniteDifference { pole } => Box::new(FiniteDifference::new(pole, ts)),
        }
    }
}
