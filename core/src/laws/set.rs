//! All laws of one plant, dispatched by the supervisor's active law.

use super::lqr::Lqr;
use super::mpc::MpcLaw;
use super::reswing::Reswing;
use super::throw::{Throw, ThrowKind};
use super::{energy_removal, reset::reset_torque, Law};
use crate::model::State;

#[derive(Debug, Clone)]
pub struct LawSet {
    pub catch_upright: Lqr,
    pub catch_rest: Lqr,
    pub energy_removal_gain: f64,
    /// The throws, indexed by [`ThrowKind::index`].
    pub throws: [Throw; 3],
    /// The NMPC catch ([`Law::Mpc`]); when absent that law falls back to κ_u.
    pub mpc: Option<MpcLaw>,
    /// The re-swing NMPC ([`Law::Reswing`], `controller.reswing`); when absent that law falls
    /// back to κ_e.
    pub reswing: Option<Reswing>,
}

impl LawSet {
    pub fn throw(&self, k: ThrowKind) -> &Throw {
        &self.throws[k.index()]
    }

    fn throw_mut(&mut self, k: ThrowKind) -> &mut Throw {
        &mut self.throws[k.index()]
    }

    /// Called when `law` becomes active with estimate `x` (throws anchor themselves here).
    pub fn enter(&mut self, law: Law, x: &State, limit: f64) {
        match law {
            Law::Throw(k) => self.throw_mut(k).enter(x, limit),
            Law::Mpc => {
                if let Some(m) = self.mpc.as_mut() {
                    m.enter(x, limit);
                }
            }
            Law::Reswing => {
                if let Some(r) = self.reswing.as_mut() {
                    r.enter(x, limit);
                }
            }
            _ => {}
        }
    }

    /// What [`Self::torque`] would answer at `step` on state `x`, changing no law's state (the
    /// horizon rollout of a controller). The NMPC is predicted by κ_u at the upright (its local
    /// feedback) or its target's feed-forward elsewhere.
    pub fn predict(&self, law: Law, step: usize, x: &State) -> f64 {
        match law {
            Law::KappaU => self.catch_upright.torque(x),
            Law::KappaR => self.catch_rest.torque(x),
            Law::KappaE => energy_removal(self.energy_removal_gain, x),
            Law::Throw(k) => self.throw(k).predict(step, x),
            Law::Kappa0 => reset_torque(x),
            Law::Mpc => match self.mpc.as_ref() {
                Some(m) if m.target() != crate::mpc::Target::upright() => m.target().u_ref,
                _ => self.catch_upright.torque(x),
            },
            Law::Reswing => match self.reswing.as_ref() {
                Some(r) => r.predict(),
                None => energy_removal(self.energy_removal_gain, x),
            },
        }
    }

    /// Unsaturated torque of `law` at `step` samples since it became active.
    #[inline]
    pub fn torque(&mut self, law: Law, step: usize, x: &State) -> f64 {
        match law {
            Law::KappaU => self.catch_upright.torque(x),
            Law::KappaR => self.catch_rest.torque(x),
            Law::KappaE => energy_removal(self.energy_removal_gain, x),
            Law::Throw(k) => self.throw_mut(k).torque(step, x),
            Law::Kappa0 => reset_torque(x),
            Law::Mpc => match self.mpc.as_mut() {
                // A detached MPC answers with κ_u at the upright (else the target's
                // feed-forward) until the first plan of its entry is back.
                Some(m) => {
                    let target = m.target();
                    let kappa_u = &self.catch_upright;
                    m.torque_or(x, |x| {
                        if target == crate::mpc::Target::upright() {
                            kappa_u.torque(x)
                        } else {
                            target.u_ref
                        }
                    })
                }
                None => self.catch_upright.torque(x),
            },
            // Before the first plan of a delayed planner: no torque (the arm moves freely
            // for the planning latency).
            Law::Reswing => match self.reswing.as_mut() {
                Some(r) => r.torque(x, |_| 0.0),
                None => energy_removal(self.energy_removal_gain, x),
            },
        }
    }
}
