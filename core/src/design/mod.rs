//! Throw design: computes, for a given plant, what the supervisor needs — LQR catch laws, throw
//! schedules found by search, catch thresholds from the basin of the *saturated* catch law, and
//! the timers — together with the evidence (margins, basin estimate, closed-loop checks).
//!
//! Deterministic: the same plant and options give the same design, bit for bit.

mod basin;
mod search;

pub use basin::{BasinEstimate, BasinLevel};
pub use search::{ThrowCandidate, ThrowSearch};

use crate::config::{ControllerConfig, Initial, PlantConfig, Scenario};
use crate::laws::lqr::{Lqr, LqrError};
use crate::laws::set::LawSet;
use crate::laws::throw::{Throw, ThrowSchedule};
use crate::model::{Energies, Equilibrium, Params, ShoulderFriction, State};
use crate::rng::Rng;
use crate::sim;
use crate::supervisor::{Mode, Path, SupervisorConfig, Thresholds, Timers};
use serde::{Deserialize, Serialize};

/// What a design was made for; loading a design for another plant is refused.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantFingerprint {
    pub theta: [f64; 7],
    pub g: f64,
    pub shoulder_friction: ShoulderFriction,
    pub torque_limit: f64,
    pub ts: f64,
}

impl PlantFingerprint {
    pub fn of(params: &Params, torque_limit: f64, ts: f64) -> Self {
        Self {
            theta: params.theta,
            g: params.g,
            shoulder_friction: params.shoulder_friction,
            torque_limit,
            ts,
        }
    }
    /// Describes the first difference from `other`, if any.
    pub fn mismatch(&self, other: &Self) -> Option<String> {
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-12 * (1.0 + a.abs().max(b.abs()));
        for i in 0..7 {
            if !close(self.theta[i], other.theta[i]) {
                return Some(format!(
                    "theta{} is {} in the design but {} in the scenario",
                    i + 1,
                    self.theta[i],
                    other.theta[i]
                ));
            }
        }
        if !close(self.g, other.g) {
            return Some(format!(
                "g is {} in the design but {} in the scenario",
                self.g, other.g
            ));
        }
        if self.shoulder_friction != other.shoulder_friction {
            return Some("the shoulder friction model differs".into());
        }
        if !close(self.torque_limit, other.torque_limit) {
            return Some(format!(
                "torque_limit is {} in the design but {} in the scenario",
                self.torque_limit, other.torque_limit
            ));
        }
        if !close(self.ts, other.ts) {
            return Some(format!(
                "ts is {} in the design but {} in the scenario",
                self.ts, other.ts
            ));
        }
        None
    }
}

/// The three designed throws.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DesignedThrows {
    /// α_{r→u}
    pub up: ThrowSchedule,
    /// α_{ur→r}
    pub down_from_ur: ThrowSchedule,
    /// α_{ru→r}
    pub down_from_ru: ThrowSchedule,
}

/// Figures of merit of one throw.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ThrowEvidence {
    pub name: String,
    pub jp: f64,
    pub jd: f64,
    pub phi1_ref_offset: f64,
    /// Minimum W of the target equilibrium reached by the nominal throw from the exact start.
    pub min_w_target: f64,
    /// Catch threshold it must get under.
    pub threshold: f64,
    /// threshold − min W (positive = lands).
    pub margin: f64,
    pub peak_torque: f64,
    /// Time from throw start to the deepest point [s].
    pub landing_time_s: f64,
    /// Closed-loop check from random starts in the throw's start set (full stack, quantized
    /// encoders, FD observer).
    pub closed_loop: ClosedLoopCheck,
}

/// Result of closed-loop trials of one transition.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClosedLoopCheck {
    pub trials: usize,
    pub landed: usize,
    /// Longest time from the throw's start to the catch among landed trials [s].
    pub worst_throw_time_s: f64,
}

/// Everything `pendubot design` proves about its output.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Evidence {
    pub catch_upright_gain: [f64; 4],
    pub catch_upright_moduli: [f64; 4],
    pub catch_rest_gain: [f64; 4],
    pub catch_rest_moduli: [f64; 4],
    pub basin: BasinEstimate,
    pub throws: Vec<ThrowEvidence>,
}

/// The design file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Design {
    pub plant: PlantFingerprint,
    /// Proposed supervisor constants (thresholds and timers) with the evidence below.
    pub supervisor: SupervisorConfig,
    pub throws: DesignedThrows,
    pub evidence: Option<Evidence>,
}

/// Knobs of the design search.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DesignOptions {
    /// Largest fraction of the torque limit a nominal throw may use (the rest is left to feedback).
    pub throw_torque_fraction: f64,
    /// States sampled per energy level in the basin estimate.
    pub basin_samples: usize,
    /// Closed-loop trials per throw.
    pub closed_loop_trials: usize,
    pub seed: u64,
}

impl Default for DesignOptions {
    fn default() -> Self {
        Self {
            throw_torque_fraction: 0.7,
            basin_samples: 48,
            closed_loop_trials: 40,
            seed: 2,
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub enum DesignError {
    Lqr(&'static str, LqrError),
    NoThrow { name: &'static str, reason: String },
    NoBasin(String),
}

impl std::fmt::Display for DesignError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Lqr(which, e) => write!(f, "LQR design of {which} failed: {e}"),
            Self::NoThrow { name, reason } => write!(f, "no feasible throw {name}: {reason}"),
            Self::NoBasin(m) => write!(f, "catch basin estimate failed: {m}"),
        }
    }
}

impl Design {
    /// Builds the runtime law set of this design for a controller configuration.
    pub fn law_set(&self, params: &Params, c: &ControllerConfig) -> LawSet {
        // The catch laws were already designed once when this design was made, so failure here
        // would mean a corrupted design; the fingerprint check guards the plant.
        let ts = self.plant.ts;
        let up = Lqr::design(params, 0.0, 0.0, ts, &c.catch_weights)
            .unwrap_or_else(|e| panic!("kappa_u: {e}"));
        let rest = Lqr::design(params, std::f64::consts::PI, 0.0, ts, &c.catch_weights)
            .unwrap_or_else(|e| panic!("kappa_r: {e}"));
        let throw = |s: &ThrowSchedule, terminal: &Lqr| {
            Throw::new(
                params,
                s.clone(),
                c.throw_mode,
                &c.tracking_weights,
                &terminal.p,
            )
        };
        LawSet {
            throw_up: throw(&self.throws.up, &up),
            throw_down_ur: throw(&self.throws.down_from_ur, &rest),
            throw_down_ru: throw(&self.throws.down_from_ru, &rest),
            catch_upright: up,
            catch_rest: rest,
            energy_removal_gain: c.energy_removal_gain,
        }
    }
}

/// Designs everything for `plant` at sample time `ts` with the controller settings `c`.
/// `progress` is told what stage runs (for the CLI's progress display).
pub fn design(
    plant: &PlantConfig,
    c: &ControllerConfig,
    ts: f64,
    opts: &DesignOptions,
    mut progress: impl FnMut(&str),
) -> Result<Design, DesignError> {
    use std::f64::consts::PI;
    let params = plant.params();
    let limit = plant.hardware.torque_limit;
    progress("catch laws (DARE)");
    let up = Lqr::design(&params, 0.0, 0.0, ts, &c.catch_weights)
        .map_err(|e| DesignError::Lqr("kappa_u", e))?;
    let rest = Lqr::design(&params, PI, 0.0, ts, &c.catch_weights)
        .map_err(|e| DesignError::Lqr("kappa_r", e))?;

    progress("basin of the saturated upright catch");
    let basin = basin::estimate(&params, &up, &plant.hardware, ts, c, opts)?;
    let seed = Thresholds::default();
    // Enter the catch well inside the verified basin; give up on it only where a catch has
    // become less likely than not (leaving at the verified edge would abandon catches that
    // small pushes leave perfectly recoverable).
    let c_u = (0.5 * basin.c_basin).min(seed.c_u);
    let c_u_exit = basin.c_even_odds.max(2.0 * c_u);
    let thresholds = Thresholds {
        c_u,
        c_u_exit,
        ..seed
    };

    let cap = opts.throw_torque_fraction * limit;
    progress("throw up (PFL search)");
    let up_search = ThrowSearch {
        from: Equilibrium::Rest,
        to: Equilibrium::Upright,
        ref_offsets: vec![-PI],
        horizon_s: 3.0,
        torque_cap: cap,
        avoid: vec![
            (Equilibrium::UprightRest, thresholds.c_ur_to_r),
            (Equilibrium::RestUpright, thresholds.c_ru_to_r),
        ],
    };
    let up_best = up_search
        .run(&params, ts, &up)
        .ok_or(DesignError::NoThrow {
            name: "alpha_r_u",
            reason: format!("no PFL gains reach the upright within {cap:.2} N·m"),
        })?;
    progress("throws down (PFL search)");
    let down_ur = ThrowSearch {
        from: Equilibrium::UprightRest,
        to: Equilibrium::Rest,
        ref_offsets: vec![-PI, PI],
        horizon_s: 1.8,
        torque_cap: cap,
        avoid: vec![(Equilibrium::RestUpright, thresholds.c_ru_to_r)],
    }
    .run(&params, ts, &rest)
    .ok_or(DesignError::NoThrow {
        name: "alpha_ur_r",
        reason: format!("no PFL gains within {cap:.2} N·m"),
    })?;
    let down_ru = ThrowSearch {
        from: Equilibrium::RestUpright,
        to: Equilibrium::Rest,
        ref_offsets: (-4..=4).map(|i| i as f64 * PI / 4.0).collect(),
        horizon_s: 1.8,
        torque_cap: cap,
        avoid: vec![(Equilibrium::UprightRest, thresholds.c_ur_to_r)],
    }
    .run(&params, ts, &rest)
    .ok_or(DesignError::NoThrow {
        name: "alpha_ru_r",
        reason: format!("no PFL gains within {cap:.2} N·m"),
    })?;

    let seed_timers = Timers::default();
    let t_r_to_u = seed_timers.t_r_to_u.max(up_best.landing_time_s + 0.5);
    let supervisor = SupervisorConfig {
        thresholds,
        timers: Timers {
            t_r_to_u,
            ..seed_timers
        },
    };
    let mut design = Design {
        plant: PlantFingerprint::of(&params, limit, ts),
        supervisor,
        throws: DesignedThrows {
            up: up_best.schedule.clone(),
            down_from_ur: down_ur.schedule.clone(),
            down_from_ru: down_ru.schedule.clone(),
        },
        evidence: None,
    };

    progress("closed-loop checks of the throws");
    // Trials run with doubled throw timers so slow-but-successful throws are seen; the proposed
    // timers then cover the slowest verified throw with 0.3 s to spare.
    let mut probe = design.clone();
    probe.supervisor.timers.t_r_to_u *= 2.0;
    probe.supervisor.timers.t_ur_to_r *= 2.0;
    probe.supervisor.timers.t_ru_to_r *= 2.0;
    let mut rng = Rng::new(opts.seed ^ 0xC0FFEE);
    let trials = opts.closed_loop_trials;
    let mut check = |which| closed_loop_check(&probe, plant, c, ts, trials, which, &mut rng);
    let up_check = check(Transition::Up);
    let ur_check = check(Transition::DownUr);
    let ru_check = check(Transition::DownRu);
    let timers = &mut design.supervisor.timers;
    for (timer, chk) in [
        (&mut timers.t_r_to_u, &up_check),
        (&mut timers.t_ur_to_r, &ur_check),
        (&mut timers.t_ru_to_r, &ru_check),
    ] {
        if chk.landed > 0 {
            *timer = timer.max(chk.worst_throw_time_s + 0.3);
        }
    }
    let th = &design.supervisor.thresholds;
    let ev =
        |name: &str, cand: &ThrowCandidate, threshold: f64, check: ClosedLoopCheck| ThrowEvidence {
            name: name.into(),
            jp: cand.schedule.gains.jp,
            jd: cand.schedule.gains.jd,
            phi1_ref_offset: cand.schedule.phi1_ref_offset,
            min_w_target: cand.min_w,
            threshold,
            margin: threshold - cand.min_w,
            peak_torque: cand.peak_torque,
            landing_time_s: cand.landing_time_s,
            closed_loop: check,
        };
    design.evidence = Some(Evidence {
        catch_upright_gain: up.k,
        catch_upright_moduli: up.closed_loop_moduli,
        catch_rest_gain: rest.k,
        catch_rest_moduli: rest.closed_loop_moduli,
        basin,
        throws: vec![
            ev("alpha_r_u", &up_best, th.c_u, up_check),
            ev("alpha_ur_r", &down_ur, th.c_r, ur_check),
            ev("alpha_ru_r", &down_ru, th.c_r, ru_check),
        ],
    });
    Ok(design)
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Transition {
    Up,
    DownUr,
    DownRu,
}

/// A random state near `eq` with W_eq ≈ `level` (random direction, scaled onto the level set).
pub(crate) fn state_on_level(params: &Params, eq: Equilibrium, level: f64, rng: &mut Rng) -> State {
    let e = eq.state();
    let d = [
        rng.normal(),
        rng.normal() * 3.0,
        rng.normal(),
        rng.normal() * 3.0,
    ];
    let at = |s: f64| {
        [
            e[0] + s * d[0],
            e[1] + s * d[1],
            e[2] + s * d[2],
            e[3] + s * d[3],
        ]
    };
    let (mut lo, mut hi) = (0.0, 1e-3);
    while crate::model::energy::w(params, eq, &at(hi)) < level && hi < 100.0 {
        lo = hi;
        hi *= 2.0;
    }
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if crate::model::energy::w(params, eq, &at(mid)) < level {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    at(lo)
}

/// Runs the full closed loop from random states in the start set of a transition and counts the
/// trials that complete it (throw up: reach q = −3 and hold 1 s; throws down: reach q = −2).
fn closed_loop_check(
    design: &Design,
    plant: &PlantConfig,
    c: &ControllerConfig,
    ts: f64,
    trials: usize,
    which: Transition,
    rng: &mut Rng,
) -> ClosedLoopCheck {
    let params = plant.params();
    let th = design.supervisor.thresholds;
    let timers = design.supervisor.timers;
    let mut landed = 0;
    let mut worst: f64 = 0.0;
    for i in 0..trials {
        let (eq, level, q0, p0, limit) = match which {
            // From anywhere in the rest catch set below c_r: κ_r settles it, then the throw.
            Transition::Up => (
                Equilibrium::Rest,
                rng.range(th.c_r_to_u, th.c_r),
                Mode::CatchRest,
                Path::FromUprightRest,
                timers.t_r_to_u,
            ),
            Transition::DownUr => (
                Equilibrium::UprightRest,
                rng.range(0.0, th.c_ur_to_r),
                Mode::Recovery,
                Path::FromUprightRest,
                timers.t_ur_to_r,
            ),
            Transition::DownRu => (
                Equilibrium::RestUpright,
                rng.range(0.0, th.c_ru_to_r),
                Mode::Recovery,
                Path::FromRestUpright,
                timers.t_ru_to_r,
            ),
        };
        let x0 = state_on_level(&params, eq, level, rng);
        let scenario = Scenario {
            name: "design-check".into(),
            description: String::new(),
            duration: 12.0,
            ts,
            seed: rng.next_u64() ^ i as u64,
            initial: Initial {
                state: x0,
                q: q0,
                p: p0,
            },
            plant: *plant,
            controller: ControllerConfig {
                supervisor: Some(design.supervisor),
                design: None,
                ..c.clone()
            },
            disturbances: vec![],
        };
        let mut throw_start = None;
        let mut done_at = None;
        let target = if which == Transition::Up {
            Mode::CatchUpright
        } else {
            Mode::CatchRest
        };
        let start_mode = if which == Transition::Up {
            Mode::ThrowUp
        } else {
            Mode::ThrowDown
        };
        let mut r = sim::build(&scenario, design);
        // The transition is entered from a running loop whose estimate has converged.
        r.stack.start_estimate_at(&x0);
        let n = (scenario.duration / ts) as usize;
        for _ in 0..n {
            let s = r.step();
            let q = r.stack.supervisor().mode();
            if q == start_mode && throw_start.is_none() {
                throw_start = Some(s.t);
            }
            if let Some(t0) = throw_start {
                if q == target && done_at.is_none() {
                    done_at = Some(s.t - t0);
                }
                if q != start_mode && q != target {
                    break;
                }
            }
            if let Some(d) = done_at {
                if which != Transition::Up || r.catch_since().is_some_and(|since| s.t - since > 1.0)
                {
                    if d <= limit {
                        landed += 1;
                        worst = worst.max(d);
                    }
                    break;
                }
            }
        }
    }
    ClosedLoopCheck {
        trials,
        landed,
        worst_throw_time_s: worst,
    }
}

/// Energies of a state (re-export for the CLI's tables).
pub fn energies(params: &Params, x: &State) -> Energies {
    Energies::of(params, x)
}
