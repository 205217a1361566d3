//! The hardware layer: a [`Driver`] trait for real rigs, the simulated plant as its first
//! implementation, and the [`Safety`] layer that sits between every controller and the motor —
//! torque saturation, command watchdog, rejection of non-finite values — whatever a controller
//! sends (as in ros2_control's hardware interface).

use pendubot_core::model::State;
use pendubot_core::plant::{Disturbance, SimulatedPlant};

/// A failed read or write of the rig (a real driver's bus error, a timeout, ...).
#[derive(Debug, Clone, PartialEq)]
pub struct DriverError(pub String);

impl std::fmt::Display for DriverError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for DriverError {}

/// A Pendubot rig: read the encoders, command the shoulder motor (as ros2_control's hardware
/// interface: both may fail; the plant loop counts and reports failures, a failed read skips
/// the sample, the safety layer holds the safe torque when commands go stale).
pub trait Driver: Send {
    /// Encoder angles now [φ1, φ2] (rad, raw: no calibration offsets).
    fn read(&mut self) -> Result<[f64; 2], DriverError>;
    /// Applies `torque` (already checked by [`Safety`]) for one sample; returns what the
    /// actuator actually applied.
    fn write(&mut self, torque: f64) -> Result<f64, DriverError>;
    /// The true state, where the driver knows it (simulation).
    fn true_state(&self) -> Option<State> {
        None
    }
    /// Injects a disturbance now (simulation); `Err` says why it cannot.
    fn inject(&mut self, _d: Disturbance) -> Result<(), String> {
        Err("this driver cannot inject disturbances (not a simulated plant)".into())
    }
    /// Driver time [s].
    fn time(&self) -> f64;
}

/// The simulated plant of the core as a driver.
pub struct SimDriver {
    pub plant: SimulatedPlant,
}

impl Driver for SimDriver {
    fn read(&mut self) -> Result<[f64; 2], DriverError> {
        Ok(self.plant.measure())
    }
    fn write(&mut self, torque: f64) -> Result<f64, DriverError> {
        Ok(self.plant.advance(torque))
    }
    fn true_state(&self) -> Option<State> {
        Some(self.plant.state())
    }
    fn inject(&mut self, d: Disturbance) -> Result<(), String> {
        d.check().map_err(|e| e.to_string())?;
        self.plant.schedule(d);
        Ok(())
    }
    fn time(&self) -> f64 {
        self.plant.time()
    }
}

/// Why the safety layer did not pass a command through.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Override {
    /// No command for this sample or the `watchdog` periods before it.
    Stale,
    /// The command was NaN/∞ (NaN from a controller means "no command").
    NonFinite,
}

/// Counters the driver reports on diagnostics and at exit.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SafetyCounters {
    pub commands: u64,
    pub saturated: u64,
    pub non_finite: u64,
    pub stale: u64,
}

/// The driver's safety layer (pure: no clock, the sample index is the time base).
#[derive(Debug, Clone)]
pub struct Safety {
    limit: f64,
    watchdog_periods: u64,
    safe_torque: f64,
    latest: Option<(u64, f64)>,
    pub counters: SafetyCounters,
}

impl Safety {
    pub fn new(limit: f64, watchdog_periods: u32, safe_torque: f64) -> Self {
        Self {
            limit,
            watchdog_periods: watchdog_periods as u64,
            safe_torque: safe_torque.clamp(-limit, limit),
            latest: None,
            counters: SafetyCounters::default(),
        }
    }

    /// A command arrived for `sample`. Non-finite values are rejected (counted) and never
    /// become the held command.
    pub fn on_command(&mut self, sample: u64, torque: f64) -> Result<(), Override> {
        if !torque.is_finite() {
            self.counters.non_finite += 1;
            return Err(Override::NonFinite);
        }
        self.counters.commands += 1;
        if self.latest.is_none_or(|(s, _)| sample >= s) {
            self.latest = Some((sample, torque));
        }
        Ok(())
    }

    /// The newest accepted command's sample.
    pub fn latest_sample(&self) -> Option<u64> {
        self.latest.map(|(s, _)| s)
    }

    /// Torque to apply over sample `k`: the newest command if it answers a sample no older than
    /// `watchdog_periods` before `k`, saturated; otherwise the safe torque.
    pub fn torque_for(&mut self, k: u64) -> (f64, Option<Override>) {
        match self.latest {
            Some((s, u)) if s + self.watchdog_periods >= k => {
                if u.abs() > self.limit {
                    self.counters.saturated += 1;
                }
                (u.clamp(-self.limit, self.limit), None)
            }
            _ => {
                self.counters.stale += 1;
                (self.safe_torque, Some(Override::Stale))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn saturates_whatever_the_controller_sends() {
        let mut s = Safety::new(10.0, 2, 0.0);
        s.on_command(0, 55.0).unwrap();
        assert_eq!(s.torque_for(0), (10.0, None));
        s.on_command(1, -1e9).unwrap();
        assert_eq!(s.torque_for(1), (-10.0, None));
        assert_eq!(s.counters.saturated, 2);
    }

    #[test]
    fn non_finite_is_rejected_and_the_previous_command_held() {
        let mut s = Safety::new(10.0, 2, 0.0);
        s.on_command(3, 1.5).unwrap();
        assert_eq!(s.on_command(4, f64::NAN), Err(Override::NonFinite));
        assert_eq!(s.on_command(4, f64::INFINITY), Err(Override::NonFinite));
        assert_eq!(s.torque_for(4), (1.5, None));
        assert_eq!(s.counters.non_finite, 2);
    }

    #[test]
    fn watchdog_applies_the_safe_torque_after_the_configured_periods() {
        let mut s = Safety::new(10.0, 2, 0.25);
        assert_eq!(
            s.torque_for(0),
            (0.25, Some(Override::Stale)),
            "no command yet"
        );
        s.on_command(10, 3.0).unwrap();
        assert_eq!(s.torque_for(10).0, 3.0);
        assert_eq!(s.torque_for(11).0, 3.0, "ZOH one period late");
        assert_eq!(s.torque_for(12).0, 3.0, "two periods late: still held");
        assert_eq!(
            s.torque_for(13),
            (0.25, Some(Override::Stale)),
            "third period: safe torque"
        );
    }

    #[test]
    fn an_old_command_never_replaces_a_newer_one() {
        let mut s = Safety::new(10.0, 2, 0.0);
        s.on_command(5, 1.0).unwrap();
        s.on_command(4, 2.0).unwrap();
        assert_eq!(s.latest_sample(), Some(5));
        assert_eq!(s.torque_for(5).0, 1.0);
    }

    #[test]
    fn safe_torque_itself_is_within_the_limit() {
        let mut s = Safety::new(2.0, 1, 5.0);
        assert_eq!(s.torque_for(0).0, 2.0);
    }
}
