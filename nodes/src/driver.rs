//! The hardware layer: a [`Driver`] trait for real rigs, the simulated plant as its first
//! implementation, and the [`Safety`] layer that sits between every controller and the motor —
//! torque saturation, command watchdog, rejection of non-finite values — whatever a controller
//! sends (as in ros2_control's hardware interface).

use pendubot_core::model::State;
use pendubot_core::plant::{Disturbance, SimulatedPlant};
use pendubot_core::stages::HORIZON;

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
    /// An operator holds the safe torque (the driver's `hold` service).
    Held,
    /// The driver is not active (lifecycle: unconfigured or inactive): safe torque, whatever
    /// the controllers send.
    Inactive,
}

/// Counters the driver reports on diagnostics and at exit.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SafetyCounters {
    pub commands: u64,
    pub saturated: u64,
    pub non_finite: u64,
    pub stale: u64,
    /// Samples whose own command was missing and a controller's predicted horizon was applied.
    pub horizon: u64,
    /// Samples the operator's hold applied the safe torque.
    pub held: u64,
    /// Samples the driver was not active (lifecycle) and applied the safe torque.
    pub inactive: u64,
}

/// The driver's safety layer (pure: no clock, the sample index is the time base).
#[derive(Debug, Clone)]
pub struct Safety {
    limit: f64,
    /// The configured safe torque (before clipping to the current limit).
    safe_config: f64,
    watchdog_periods: u64,
    safe_torque: f64,
    latest: Option<(u64, f64)>,
    /// The newest command's horizon: `horizon[i]` is the torque predicted for sample
    /// `latest + 1 + i` (NaN: none).
    horizon: [f64; HORIZON],
    /// How many horizon samples may be used (0: none, ZOH within the watchdog only).
    horizon_periods: usize,
    /// The operator's hold (the driver's `hold` service): the safe torque whatever the
    /// controllers send, until released. Separate from the other reasons for the safe torque.
    held: bool,
    pub counters: SafetyCounters,
}

impl Safety {
    pub fn new(limit: f64, watchdog_periods: u32, safe_torque: f64) -> Self {
        Self {
            limit,
            safe_config: safe_torque,
            watchdog_periods: watchdog_periods as u64,
            safe_torque: safe_torque.clamp(-limit, limit),
            latest: None,
            horizon: [f64::NAN; HORIZON],
            horizon_periods: 0,
            held: false,
            counters: SafetyCounters::default(),
        }
    }

    /// Use up to `periods` samples of a command's horizon (at most [`HORIZON`]).
    pub fn with_horizon(mut self, periods: u32) -> Self {
        self.horizon_periods = (periods as usize).min(HORIZON);
        self
    }

    /// The saturation limit now [N·m].
    pub fn limit(&self) -> f64 {
        self.limit
    }

    /// A new saturation limit (a live `torque_limit`, checked by the parameter layer: finite,
    /// > 0); the safe torque is clipped to it as at start.
    pub fn set_limit(&mut self, limit: f64) {
        if limit.is_finite() && limit > 0.0 {
            self.limit = limit;
            self.safe_torque = self.safe_config.clamp(-limit, limit);
        }
    }

    /// The safe torque (within the current limit).
    pub fn safe_torque(&self) -> f64 {
        self.safe_torque
    }

    /// The lifecycle gate, after [`Self::torque_for`]: an inactive driver applies the safe
    /// torque (counted in `counters.inactive`), an active one passes `(u, why)` through. Kept
    /// apart from the other overrides (hold, watchdog): any of them gives the safe torque.
    pub fn gate(&mut self, active: bool, u: (f64, Option<Override>)) -> (f64, Option<Override>) {
        if active {
            u
        } else {
            self.counters.inactive += 1;
            (self.safe_torque, Some(Override::Inactive))
        }
    }

    /// A command arrived for `sample`. Non-finite values are rejected (counted) and never
    /// become the held command.
    pub fn on_command(&mut self, sample: u64, torque: f64) -> Result<(), Override> {
        self.on_command_with(sample, torque, &[])
    }

    /// A command for `sample` with its predicted `horizon` (torques of the samples after it).
    /// The horizon's leading finite values are kept (a non-finite one ends it); it replaces
    /// the held one only with its command (never a newer command's).
    pub fn on_command_with(
        &mut self,
        sample: u64,
        torque: f64,
        horizon: &[f64],
    ) -> Result<(), Override> {
        if !torque.is_finite() {
            self.counters.non_finite += 1;
            return Err(Override::NonFinite);
        }
        self.counters.commands += 1;
        if self.latest.is_none_or(|(s, _)| sample >= s) {
            self.latest = Some((sample, torque));
            let mut ended = false;
            for (i, slot) in self.horizon.iter_mut().enumerate() {
                let v = horizon.get(i).copied().unwrap_or(f64::NAN);
                ended |= !v.is_finite() || i >= self.horizon_periods;
                *slot = if ended { f64::NAN } else { v };
            }
        }
        Ok(())
    }

    /// Holds (true) or releases (false) the safe torque; applied from the next `torque_for`.
    pub fn set_hold(&mut self, on: bool) {
        self.held = on;
    }

    /// Whether the operator holds the safe torque.
    pub fn held(&self) -> bool {
        self.held
    }

    /// The newest accepted command's sample.
    pub fn latest_sample(&self) -> Option<u64> {
        self.latest.map(|(s, _)| s)
    }

    /// Torque to apply over sample `k`: the command of `k` (the newest, if newer); else the
    /// newest command's horizon value for `k` (its command answers `k − d`, horizon entry
    /// `d − 1`, counted in `counters.horizon`); else the newest command if it answers a sample
    /// no older than `watchdog_periods` before `k` (ZOH); all saturated; otherwise the safe
    /// torque.
    pub fn torque_for(&mut self, k: u64) -> (f64, Option<Override>) {
        if self.held {
            self.counters.held += 1;
            return (self.safe_torque, Some(Override::Held));
        }
        if let Some((s, _)) = self.latest.filter(|(s, _)| *s < k) {
            let d = (k - s) as usize;
            if let Some(&h) = self.horizon.get(d - 1).filter(|h| h.is_finite()) {
                self.counters.horizon += 1;
                if h.abs() > self.limit {
                    self.counters.saturated += 1;
                }
                return (h.clamp(-self.limit, self.limit), None);
            }
        }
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
    fn the_horizon_covers_missing_commands_in_order_then_the_safe_torque() {
        let mut s = Safety::new(2.0, 2, 0.25).with_horizon(4);
        s.on_command_with(10, 1.0, &[1.1, -5.0, 1.3, 1.4, 1.5, 1.6])
            .unwrap();
        assert_eq!(s.torque_for(10), (1.0, None), "its own command");
        assert_eq!(s.torque_for(11), (1.1, None), "horizon entry 0");
        assert_eq!(s.torque_for(12), (-2.0, None), "entry 1, saturated");
        assert_eq!(s.torque_for(13), (1.3, None));
        assert_eq!(s.torque_for(14), (1.4, None), "the 4th and last allowed");
        assert_eq!(
            s.torque_for(15),
            (0.25, Some(Override::Stale)),
            "beyond horizon_periods and the watchdog: safe torque"
        );
        assert_eq!(s.counters.horizon, 4);
        assert_eq!(s.counters.saturated, 1);
        assert_eq!(s.counters.stale, 1);
        // A new command replaces the horizon; a non-finite value ends it (ZOH within the
        // watchdog after it).
        s.on_command_with(20, 0.5, &[0.6, f64::NAN, 0.8]).unwrap();
        assert_eq!(s.torque_for(21).0, 0.6);
        assert_eq!(s.torque_for(22).0, 0.5, "NaN ended it: ZOH (2 periods)");
        assert_eq!(s.torque_for(23).0, 0.25, "no 0.8 after the NaN");
        // An older command's horizon never replaces a newer one's.
        s.on_command_with(30, 0.1, &[0.2, 0.3]).unwrap();
        s.on_command_with(29, 9.0, &[9.0, 9.0]).unwrap();
        assert_eq!(s.torque_for(31).0, 0.2);
        // Non-finite commands never bring their horizon in.
        assert!(s.on_command_with(31, f64::INFINITY, &[1.9]).is_err());
        assert_eq!(s.torque_for(32).0, 0.3);
    }

    #[test]
    fn without_horizon_periods_a_horizon_is_ignored() {
        let mut s = Safety::new(2.0, 1, 0.0);
        s.on_command_with(0, 1.0, &[1.5, 1.5]).unwrap();
        assert_eq!(s.torque_for(1).0, 1.0, "ZOH");
        assert_eq!(s.torque_for(2), (0.0, Some(Override::Stale)));
        assert_eq!(s.counters.horizon, 0);
    }

    #[test]
    fn hold_applies_the_safe_torque_whatever_is_sent_until_released() {
        let mut s = Safety::new(10.0, 2, 0.25);
        s.on_command(0, 3.0).unwrap();
        assert_eq!(s.torque_for(0), (3.0, None));
        s.set_hold(true);
        for k in 1..=4 {
            s.on_command(k, 5.0).unwrap();
            assert_eq!(s.torque_for(k), (0.25, Some(Override::Held)), "sample {k}");
        }
        s.set_hold(false);
        s.on_command(5, -2.0).unwrap();
        assert_eq!(s.torque_for(5), (-2.0, None), "released: the command again");
        assert_eq!((s.counters.held, s.counters.stale, s.counters.commands), (4, 0, 6));
    }

    #[test]
    fn an_inactive_driver_applies_the_safe_torque_and_a_new_limit_applies_at_once() {
        let mut s = Safety::new(2.0, 2, 0.5);
        s.on_command(0, 1.5).unwrap();
        let u = s.torque_for(0);
        assert_eq!(s.gate(true, u), (1.5, None));
        let u = s.torque_for(0);
        assert_eq!(s.gate(false, u), (0.5, Some(Override::Inactive)));
        assert_eq!(s.counters.inactive, 1);
        s.set_limit(0.25);
        assert_eq!(s.limit(), 0.25);
        assert_eq!(s.torque_for(0), (0.25, None), "saturated to the new limit");
        let u = s.torque_for(0);
        assert_eq!(s.gate(false, u).0, 0.25, "safe torque clipped to the new limit");
        s.set_limit(f64::NAN);
        assert_eq!(s.limit(), 0.25, "a non-finite limit is ignored");
        s.set_limit(3.0);
        assert_eq!(s.safe_torque(), 0.5, "the configured safe torque again");
    }

    #[test]
    fn safe_torque_itself_is_within_the_limit() {
        let mut s = Safety::new(2.0, 1, 5.0);
        assert_eq!(s.torque_for(0).0, 2.0);
    }
}
