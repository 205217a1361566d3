//! Re-swing-up to the upright from any state (`controller.reswing`, issue 10's perturbation
//! criterion): when a pulse knocks the arm out of the upright catch (or the throw up misses),
//! the supervisor does not drain the energy to rest and throw again (5–8 s on a frictionless
//! arm); it enters q = 3 (re-swing, rules 13 and 14), where this law — the project's NMPC
//! ([`crate::mpc::Nmpc`], real-time iteration, direct multiple shooting over a 1 s horizon on
//! the full model, target ↑↑) — plans from the state the arm is in and swings it straight back;
//! rule 4 hands over to the catch κ_u as soon as W_u < c_u, rule 15 gives up after `timeout`
//! (back to recovery, κ_e, and the ordinary cycle).
//!
//! The law is an [`MpcLaw`] with its own instance and configuration, so it runs like the NMPC
//! catch: inline (offline, lockstep) or detached on a worker off the loop thread (real time,
//! as `nodes/src/mpc_worker.rs` hosts the catch NMPC). **Causality / latency:** every solve
//! starts from the estimate of its own sample and the plan is applied from the next solve
//! sample on in the inline way; detached, a plan that comes back `k` samples late is advanced
//! over those samples with the nominal model and the torques applied meanwhile
//! ([`MpcLaw::offer_plan`]). `latency_samples` makes the offline run model such a planner: the
//! plan of each request is handed back that many loop samples after it was asked for (0: the
//! plan is back within its own sample).

use super::mpc::{MpcLaw, MpcSolver};
use crate::error::ConfigError;
use crate::model::identify::ModelAdaptation;
use crate::model::integrate::rk4_step;
use crate::model::{Params, State};
use crate::mpc::{NmpcConfig, Target};
use serde::{Deserialize, Serialize};

/// `controller.reswing`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ReswingConfig {
    /// Longest re-swing before rule 15 gives up (back to recovery) [s].
    pub timeout: f64,
    /// Rule 4 from q = 3 catches at W_u below this (or c_u if larger) [J].
    pub catch_threshold: f64,
    /// Loop samples a plan takes to come back (the planning latency modelled offline).
    pub latency_samples: u32,
    /// The NMPC of the re-swing (default [`ReswingConfig::default_nmpc`]); its torque limit is
    /// capped by the hardware's.
    pub nmpc: Option<NmpcConfig>,
    /// Identify θ1…θ5 online from the arm's motion ([`crate::model::identify`]) and plan the
    /// re-swing with the identified model (absent: the nominal model).
    pub adapt_model: Option<ModelAdaptation>,
}

impl Default for ReswingConfig {
    fn default() -> Self {
        Self {
            timeout: 8.0,
            catch_threshold: 0.2,
            latency_samples: 0,
            nmpc: None,
            adapt_model: None,
        }
    }
}

impl ReswingConfig {
    /// Seed 004's swing-up NMPC (swing and balance weight sets, 100 intervals of 10 ms) with no
    /// φ1 bounds (a pulse may wind link 1 any number of turns) and no initial push (the arm is
    /// moving when the re-swing starts).
    pub fn default_nmpc() -> NmpcConfig {
        NmpcConfig {
            phi1_bounds: None,
            initial_push: 0.0,
            ..NmpcConfig::default()
        }
    }

    pub fn nmpc_config(&self, hardware_limit: f64) -> NmpcConfig {
        let mut cfg = self.nmpc.unwrap_or_else(Self::default_nmpc);
        if hardware_limit.is_finite() && hardware_limit > 0.0 {
            cfg.torque_limit = cfg.torque_limit.min(hardware_limit);
            cfg.initial_push = cfg.initial_push.clamp(-cfg.torque_limit, cfg.torque_limit);
        }
        cfg
    }

    /// What the supervisor needs of it.
    pub fn rules(&self) -> crate::supervisor::ReswingRules {
        crate::supervisor::ReswingRules {
            timeout: self.timeout,
            c_catch: self.catch_threshold,
        }
    }

    pub fn validate(&self, prefix: &str) -> Result<(), ConfigError> {
        let c = self.catch_threshold;
        if !(c.is_finite() && c > 0.0 && c <= 100.0) {
            return Err(ConfigError {
                path: format!("{prefix}.catch_threshold"),
                message: format!("{c}: expected an energy > 0 and <= 100 J"),
            });
        }
        let t = self.timeout;
        if !(t.is_finite() && t > 0.0 && t <= 3600.0) {
            return Err(ConfigError {
                path: format!("{prefix}.timeout"),
                message: format!("{t}: expected a duration > 0 and <= 3600 s"),
            });
        }
        if self.latency_samples > 1000 {
            return Err(ConfigError {
                path: format!("{prefix}.latency_samples"),
                message: format!("{}: expected 0 ..= 1000 samples", self.latency_samples),
            });
        }
        if let Some(n) = &self.nmpc {
            n.validate(&format!("{prefix}.nmpc"))?;
        }
        if let Some(a) = &self.adapt_model {
            a.validate(&format!("{prefix}.adapt_model"))?;
        }
        Ok(())
    }
}

/// The re-swing law: an NMPC towards ↑↑, inline, or with its solves handed back
/// `latency_samples` loop samples late.
pub struct Reswing {
    pub law: MpcLaw,
    /// Detached solver and the plan in flight (latency > 0).
    delayed: Option<Delayed>,
}

struct Delayed {
    solver: MpcSolver,
    latency: u32,
    params: Params,
    ts: f64,
    /// The torque this law answered last (held over the latency by the prediction).
    last_u: f64,
    /// A plan in flight and the samples left until it is handed back.
    in_flight: Option<(super::mpc::MpcPlan, u32)>,
}

impl std::fmt::Debug for Reswing {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Reswing")
            .field("latency", &self.delayed.as_ref().map(|d| d.latency))
            .finish_non_exhaustive()
    }
}

impl Clone for Reswing {
    fn clone(&self) -> Self {
        let mut law = self.law.clone();
        let delayed = self.delayed.as_ref().and_then(|d| {
            law.detach().map(|solver| Delayed {
                solver,
                latency: d.latency,
                params: d.params,
                ts: d.ts,
                last_u: 0.0,
                in_flight: None,
            })
        });
        Self { law, delayed }
    }
}

impl Reswing {
    pub fn new(params: &Params, cfg: &ReswingConfig, ts: f64, hardware_limit: f64) -> Self {
        let mut law = MpcLaw::upright(params, cfg.nmpc_config(hardware_limit), ts);
        let delayed = if cfg.latency_samples > 0 {
            law.detach().map(|solver| Delayed {
                solver,
                latency: cfg.latency_samples,
                params: *params,
                ts,
                last_u: 0.0,
                in_flight: None,
            })
        } else {
            None
        };
        Self { law, delayed }
    }

    pub fn enter(&mut self, x: &State, limit: f64) {
        if let Some(d) = self.delayed.as_mut() {
            d.in_flight = None;
            d.last_u = 0.0;
        }
        self.law.enter(x, limit);
        // The entry's request was asked at this sample, before its torque: back `latency`
        // samples later.
        self.pump(0);
    }

    /// Delayed planner: a plan whose latency has run out is handed back; a new request is
    /// solved at once and held for `latency` samples.
    fn pump(&mut self, early: u32) {
        let Some(d) = self.delayed.as_mut() else {
            return;
        };
        if let Some(mut req) = self.law.take_request() {
            // Causal: the plan is for the state `latency` samples ahead (when it will be back),
            // predicted with the nominal model and the last torque held; the law answers from
            // that sample on with the plan plus its feedback on the deviation.
            let ahead = d.latency;
            for _ in 0..ahead {
                req.x = rk4_step(&d.params, &req.x, d.last_u, [0.0; 2], d.ts);
            }
            req.sample += ahead as u64;
            let plan = d.solver.solve(&req);
            d.solver.prepare();
            d.in_flight = Some((plan, d.latency - early));
        }
    }

    /// Plans with `params` from the next solve on (the identified model,
    /// [`ReswingConfig::adapt_model`]); false if it is refused (invalid), nothing changed.
    pub fn set_params(&mut self, params: &Params) -> bool {
        if !self.law.set_params(params) {
            return false;
        }
        if let Some(d) = self.delayed.as_mut() {
            d.solver.set_params(params);
            d.params = *params;
        }
        true
    }

    /// Torque at estimate `x`; before the first plan of an entry (latency > 0), `fallback`.
    pub fn torque(&mut self, x: &State, fallback: impl FnOnce(&State) -> f64) -> f64 {
        if let Some(d) = self.delayed.as_mut() {
            if let Some((plan, left)) = d.in_flight.as_mut() {
                if *left == 0 {
                    let plan = *plan;
                    d.in_flight = None;
                    self.law.offer_plan(plan);
                } else {
                    *left -= 1;
                }
            }
        }
        let u = self.law.torque_or(x, fallback);
        if let Some(d) = self.delayed.as_mut() {
            d.last_u = u;
        }
        // A request of this sample (asked before its torque was answered) is checked from
        // the next sample on: one sample of its latency has passed by then.
        self.pump(1);
        u
    }

    /// The target's feed-forward (0 at ↑↑): the horizon prediction of a controller.
    pub fn predict(&self) -> f64 {
        Target::upright().u_ref
    }
}
