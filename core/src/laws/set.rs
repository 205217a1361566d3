//! All laws of one plant, dispatched by the supervisor's active law.

use super::lqr::Lqr;
use super::throw::Throw;
use super::{energy_removal, reset::reset_torque, Law};
use crate::model::State;

#[derive(Debug, Clone)]
pub struct LawSet {
    pub catch_upright: Lqr,
    pub catch_rest: Lqr,
    pub energy_removal_gain: f64,
    pub throw_up: Throw,
    pub throw_down_ur: Throw,
    pub throw_down_ru: Throw,
}

impl LawSet {
    /// Called when `law` becomes active with estimate `x` (throws anchor themselves here).
    pub fn enter(&mut self, law: Law, x: &State, limit: f64) {
        match law {
            Law::AlphaRU => self.throw_up.enter(x, limit),
            Law::AlphaUrR => self.throw_down_ur.enter(x, limit),
            Law::AlphaRuR => self.throw_down_ru.enter(x, limit),
            _ => {}
        }
    }

    /// Unsaturated torque of `law` at `step` samples since it became active.
    #[inline]
    pub fn torque(&mut self, law: Law, step: usize, x: &State) -> f64 {
        match law {
            Law::KappaU => self.catch_upright.torque(x),
            Law::KappaR => self.catch_rest.torque(x),
            Law::KappaE => energy_removal(self.energy_removal_gain, x),
            Law::AlphaRU => self.throw_up.torque(step, x),
            Law::AlphaUrR => self.throw_down_ur.torque(step, x),
            Law::AlphaRuR => self.throw_down_ru.torque(step, x),
            Law::Kappa0 => reset_torque(x),
        }
    }
}
