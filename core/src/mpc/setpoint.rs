//! Setpoints of the unified mode (seed 004): named equilibria, schedules, and the tracker that
//! decides whether each setpoint was reached and held ([`SetpointOutcome`]).
//!
//! Names (φ1 from the upward vertical, φ2 relative; ↓/↑ = link 1 then link 2 down/up):
//! `down_down` (↓↓, rest), `down_up` (↓↑), `up_up` (↑↑), `up_down` (↑↓), and the forced
//! equilibria with link 2 up and link 1 at ±π/4 from the vertical: `forced_up_plus` (φ1 = π/4),
//! `forced_up_minus` (−π/4), `forced_down_plus` (φ1 = π − π/4, seed 004's first), and
//! `forced_down_minus` (−π + π/4), each with its holding torque.

use super::nmpc::Target;
use super::timing::{at_target, SetpointOutcome};
use crate::model::{Params, State};
use serde::{Deserialize, Serialize};
use std::f64::consts::{FRAC_PI_4, PI};

/// The named equilibria and their angles `(φ1, φ2)`.
pub const NAMED: [(&str, f64, f64); 8] = [
    ("down_down", PI, 0.0),
    ("down_up", PI, PI),
    ("up_up", 0.0, 0.0),
    ("up_down", 0.0, PI),
    ("forced_up_plus", FRAC_PI_4, -FRAC_PI_4),
    ("forced_up_minus", -FRAC_PI_4, FRAC_PI_4),
    ("forced_down_plus", PI - FRAC_PI_4, -(PI - FRAC_PI_4)),
    ("forced_down_minus", -PI + FRAC_PI_4, PI - FRAC_PI_4),
];

/// The angles of a named equilibrium.
pub fn named(name: &str) -> Option<(f64, f64)> {
    NAMED
        .iter()
        .find(|(n, ..)| *n == name)
        .map(|(_, a, b)| (*a, *b))
}

/// A setpoint target in configuration: a name ([`NAMED`]) or explicit angles.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum SetpointTarget {
    Name(String),
    Angles { phi1: f64, phi2: f64 },
}

impl SetpointTarget {
    /// The equilibrium to track (error message: what is wrong with it).
    pub fn resolve(&self, p: &Params) -> Result<Target, String> {
        let (phi1, phi2) = match self {
            Self::Name(n) => named(n).ok_or_else(|| {
                let names: Vec<&str> = NAMED.iter().map(|(n, ..)| *n).collect();
                format!(
                    "unknown setpoint {n:?}: expected one of {}",
                    names.join(", ")
                )
            })?,
            Self::Angles { phi1, phi2 } => {
                if !(phi1.is_finite() && phi2.is_finite()) {
                    return Err(format!("[{phi1}, {phi2}]: expected finite angles"));
                }
                (*phi1, *phi2)
            }
        };
        Target::equilibrium(p, phi1, phi2)
    }

    /// For reports: the name, or `[φ1, φ2]`.
    pub fn label(&self) -> String {
        match self {
            Self::Name(n) => n.clone(),
            Self::Angles { phi1, phi2 } => format!("[{phi1}, {phi2}]"),
        }
    }
}

/// One entry of a schedule (`setpoints: [{at: 0.0, target: down_up}, ...]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Setpoint {
    /// Time of the change [s].
    pub at: f64,
    pub target: SetpointTarget,
}

/// Follows a schedule over a run: which target is commanded at time t, and whether each was
/// reached (|angle errors| < 0.05 rad, |velocities| < 0.5 rad/s, [`at_target`]) and held until
/// the next change. Allocation-free per observation.
#[derive(Debug, Clone)]
pub struct SetpointTracker {
    schedule: Vec<(f64, Target)>,
    /// Index of the active entry (None: before the first).
    active: Option<usize>,
    first: Option<f64>,
    outcomes: Vec<SetpointOutcome>,
}

impl SetpointTracker {
    /// `schedule` sorted by time.
    pub fn new(schedule: Vec<(f64, Target)>) -> Self {
        let outcomes = schedule
            .iter()
            .map(|(at, t)| SetpointOutcome {
                target: *t,
                commanded_at_s: *at,
                reached_at_s: None,
                held: false,
            })
            .collect();
        Self {
            schedule,
            active: None,
            first: None,
            outcomes,
        }
    }

    /// The target that becomes active at time `t` (Some only at a change).
    pub fn change_at(&mut self, t: f64) -> Option<Target> {
        let next = self.active.map_or(0, |i| i + 1);
        match self.schedule.get(next).copied() {
            Some((at, tgt)) if t + 1e-9 >= at => {
                self.close();
                self.active = Some(next);
                self.first = None;
                Some(tgt)
            }
            _ => None,
        }
    }

    fn close(&mut self) {
        if let Some(i) = self.active {
            self.outcomes[i].reached_at_s = self.first;
            self.outcomes[i].held = self.first.is_some();
        }
    }

    /// The state `x` at time `t` (after [`change_at`](Self::change_at) for that time).
    pub fn observe(&mut self, t: f64, x: &State) {
        let Some(i) = self.active else { return };
        if at_target(x, &self.schedule[i].1) {
            self.first.get_or_insert(t);
        } else {
            self.first = None;
        }
    }

    /// The outcomes (the active entry is judged at the end of the run).
    pub fn finish(mut self) -> Vec<SetpointOutcome> {
        self.close();
        self.outcomes
    }
}
