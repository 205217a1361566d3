//! Throw design: computes, for a given plant, what the supervisor needs — LQR catch laws, throw
//! schedules found by search, catch thresholds from the basin of the *saturated* catch law, and
//! the timers — together with the evidence (margins, basin estimate, closed-loop checks).
//!
//! Deterministic: the same plant and options give the same design, bit for bit.
//!
//! The design file is the single source of the runtime stack: it stores the catch laws (gains,
//! Riccati matrices and the weights they were solved with) and the throws, and
//! [`Design::assemble`] builds the estimator, supervisor and controller stages of a scenario
//! from what it stored, refusing a scenario the design was not made for.

mod basin;
pub use basin::estimate as estimate_basin;
mod file;
mod search;
mod trajopt;

pub use file::{
    BasinEstimate, BasinLevel, CatchLaws, ClosedLoopCheck, Design, DesignError, DesignedThrows,
    Evidence, PlantFingerprint, ThrowEvidence, DESIGN_FORMAT,
};
pub use search::{ThrowCandidate, ThrowSearch};
pub use trajopt::ThrowOpt;

use crate::config::{ControllerConfig, Initial, PlantConfig, Scenario};
use crate::laws::lqr::Lqr;
use crate::laws::throw::ThrowKind;
use crate::model::{Energies, Equilibrium, Params, State};
use crate::mpc::QpSolverKind;
use crate::rng::Rng;
use crate::sim;
use crate::supervisor::{Mode, Path, SupervisorConfig, Thresholds, Timers};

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
    /// How the throws are made (the PFL search is the first guess of the optimization).
    pub throws: ThrowMethod,
    /// Optional bound on the nominal's torque rate |u̇| [N·m/s] (optimized throws).
    pub throw_rate_limit: Option<f64>,
    /// QP solver of the throw optimization's SQP.
    pub qp_solver: QpSolverKind,
    /// Optional bound on the joint speeds of an optimized nominal [rad/s] (default none: as
    /// fast as the torque bound allows); lowered to 90 % of the observer's velocity saturation
    /// where the configuration fixes one.
    pub throw_velocity_limit: Option<f64>,
    /// The velocity limit of a high-gain observer with `velocity_limit: auto` is this factor
    /// times the fastest joint speed along the candidate throws' nominals (the closed loop
    /// deviates from the nominal; the saturation is only there against peaking).
    pub observer_velocity_margin: f64,
}

/// How `design` makes the throws.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ThrowMethod {
    /// Minimum-time trajectory optimization from the PFL search's throw ([`ThrowOpt`]); the PFL
    /// throw is kept where the optimization finds nothing faster that passes its checks.
    #[default]
    Optimized,
    /// The PFL gain search only ([`ThrowSearch`]).
    Pfl,
}

impl Default for DesignOptions {
    fn default() -> Self {
        Self {
            throw_torque_fraction: 0.7,
            basin_samples: 48,
            closed_loop_trials: 40,
            seed: 2,
            throws: ThrowMethod::Optimized,
            throw_rate_limit: None,
            qp_solver: QpSolverKind::Riccati,
            throw_velocity_limit: None,
            observer_velocity_margin: 1.5,
        }
    }
}

/// Speed bounds of the optimized candidates: the first unbounded (or the configured bound), the
/// others as fractions of the first's peak speed.
const VELOCITY_SCALES: [f64; 5] = [1.0, 0.75, 0.55, 0.4, 0.3];
/// Shooting interval of the throw optimization [s].
const THROW_INTERVAL_S: f64 = 0.01;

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

    progress(match c.catch_law {
        crate::laws::mpc::CatchLaw::KappaU => "basin of the saturated upright catch kappa_u",
        crate::laws::mpc::CatchLaw::Nmpc => "basin of the NMPC upright catch",
    });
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
        from: ThrowKind::Up.from(),
        to: ThrowKind::Up.to(),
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
            name: ThrowKind::Up.name(),
            reason: format!("no PFL gains reach the upright within {cap:.2} N·m"),
        })?;
    progress("throws down (PFL search)");
    let down_from_ur = ThrowSearch {
        from: ThrowKind::DownFromUr.from(),
        to: ThrowKind::DownFromUr.to(),
        ref_offsets: vec![-PI, PI],
        horizon_s: 1.8,
        torque_cap: cap,
        avoid: vec![(Equilibrium::RestUpright, thresholds.c_ru_to_r)],
    }
    .run(&params, ts, &rest)
    .ok_or(DesignError::NoThrow {
        name: ThrowKind::DownFromUr.name(),
        reason: format!("no PFL gains within {cap:.2} N·m"),
    })?;
    let down_from_ru = ThrowSearch {
        from: ThrowKind::DownFromRu.from(),
        to: ThrowKind::DownFromRu.to(),
        ref_offsets: (-4..=4).map(|i| i as f64 * PI / 4.0).collect(),
        horizon_s: 1.8,
        torque_cap: cap,
        avoid: vec![(Equilibrium::UprightRest, thresholds.c_ur_to_r)],
    }
    .run(&params, ts, &rest)
    .ok_or(DesignError::NoThrow {
        name: ThrowKind::DownFromRu.name(),
        reason: format!("no PFL gains within {cap:.2} N·m"),
    })?;

    // Candidates per throw, fastest first, the PFL throw last: the minimum-time throw (bounded in
    // speed only if asked, or below a velocity saturation the observer's configuration fixes),
    // then slower ones under decreasing speed bounds relative to its peak speed (a slower
    // nominal is easier to track with a lagging estimate).
    let velocity_limit = opts.throw_velocity_limit.unwrap_or(f64::INFINITY).min(
        c.observer
            .velocity_limit()
            .map_or(f64::INFINITY, |v| 0.9 * v),
    );
    // One optimized throw under the speed bound `bound`; kept only if faster than the PFL
    // throw it started from (never worse than today's) — or if that one does not reach the
    // target set at all.
    let optimize = |k: ThrowKind, pfl: &ThrowCandidate, bound: f64| -> Option<ThrowCandidate> {
        if opts.throws != ThrowMethod::Optimized {
            return None;
        }
        let (c_target, catch) = match k.to() {
            Equilibrium::Upright => (thresholds.c_u, &up),
            _ => (thresholds.c_r, &rest),
        };
        let o = ThrowOpt {
            from: k.from(),
            to: k.to(),
            torque_cap: cap,
            rate_limit: opts.throw_rate_limit,
            velocity_limit: bound,
            interval_s: THROW_INTERVAL_S,
            target_threshold: c_target,
            terminal_fraction: 0.5,
            avoid: avoided(k, &thresholds),
            solver: opts.qp_solver,
        };
        o.run(&params, ts, catch, pfl)
            .filter(|t| pfl.min_w > c_target || t.landing_time_s < pfl.landing_time_s)
    };
    if opts.throws == ThrowMethod::Optimized {
        progress("throws (minimum-time trajectory optimization)");
    }
    let pfls = [up_best, down_from_ur, down_from_ru];
    let fastest: Vec<Option<ThrowCandidate>> = ThrowKind::ALL
        .iter()
        .zip(&pfls)
        .map(|(&k, pfl)| optimize(k, pfl, velocity_limit))
        .collect();
    let first = |i: usize| fastest[i].as_ref().unwrap_or(&pfls[i]);

    // The observer's velocity saturation (`velocity_limit: auto`) from the throws: the fastest
    // candidate of each throw and the PFL throws (the slower candidates tried below are bounded
    // below the fastest's peak speed), so every closed-loop check runs with the final limit.
    let peak = fastest
        .iter()
        .flatten()
        .chain(&pfls)
        .map(|cand| peak_speed(&params, &cand.schedule))
        .fold(0.0f64, f64::max);
    let observer_velocity_limit = Some(opts.observer_velocity_margin * peak);

    let seed_timers = Timers::default();
    let up_timer = |cand: &ThrowCandidate| seed_timers.t_r_to_u.max(cand.landing_time_s + 0.5);
    let supervisor = SupervisorConfig {
        thresholds,
        timers: Timers {
            t_r_to_u: up_timer(first(0)),
            ..seed_timers
        },
    };
    let mut design = Design {
        format: DESIGN_FORMAT,
        plant: PlantFingerprint::of(&params, limit, ts),
        catch: CatchLaws {
            weights: c.catch_weights,
            upright: up,
            rest,
        },
        supervisor,
        throws: DesignedThrows {
            up: first(0).schedule.clone(),
            down_from_ur: first(1).schedule.clone(),
            down_from_ru: first(2).schedule.clone(),
        },
        observer_velocity_limit,
        evidence: None,
    };

    progress("closed-loop checks of the throws");
    // Trials run with doubled throw timers so slow-but-successful throws are seen; the proposed
    // timers then cover the slowest verified throw with 0.3 s to spare. Each throw keeps the
    // first candidate, fastest first, that lands in every trial: the minimum-time throw, then
    // (made only when needed) slower ones under decreasing speed bounds relative to its peak
    // speed — a slower nominal is easier to track with a lagging estimate — and the PFL throw
    // last. A candidate is dropped at its first failed trial; the PFL throw runs every trial.
    let mut rng = Rng::new(opts.seed ^ 0xC0FFEE);
    let trials = opts.closed_loop_trials;
    let mut chosen: Vec<(ThrowCandidate, ClosedLoopCheck)> = Vec::new();
    for (i, &k) in ThrowKind::ALL.iter().enumerate() {
        let pfl = &pfls[i];
        let mut tried: Option<ThrowCandidate> = None;
        let mut picked: Option<(ThrowCandidate, ClosedLoopCheck)> = None;
        // The speed scales of the optimized candidates, then `None`: the PFL throw.
        let stages = VELOCITY_SCALES.into_iter().map(Some).chain([None]);
        for (stage, scale) in stages.enumerate() {
            let last = scale.is_none();
            let cand = match (scale, &fastest[i]) {
                (None, _) => pfl.clone(),
                (Some(_), None) => continue,
                (Some(_), Some(f)) if stage == 0 => f.clone(),
                (Some(scale), Some(f)) => {
                    let bound = scale * velocity_limit.min(peak_speed(&params, &f.schedule));
                    match optimize(k, pfl, bound) {
                        // Only a slower throw than the last one tried is another candidate.
                        Some(t)
                            if tried
                                .as_ref()
                                .is_none_or(|l| t.landing_time_s > l.landing_time_s) =>
                        {
                            t
                        }
                        _ => continue,
                    }
                }
            };
            let mut probe = design.clone();
            match k {
                ThrowKind::Up => {
                    probe.throws.up = cand.schedule.clone();
                    probe.supervisor.timers.t_r_to_u = up_timer(&cand);
                }
                ThrowKind::DownFromUr => probe.throws.down_from_ur = cand.schedule.clone(),
                ThrowKind::DownFromRu => probe.throws.down_from_ru = cand.schedule.clone(),
            }
            probe.supervisor.timers.t_r_to_u *= 2.0;
            probe.supervisor.timers.t_ur_to_r *= 2.0;
            probe.supervisor.timers.t_ru_to_r *= 2.0;
            let chk = closed_loop_check(&probe, plant, c, ts, trials, k, !last, &mut rng)?;
            if chk.landed == trials || last {
                picked = Some((cand, chk));
                break;
            }
            tried = Some(cand);
        }
        // The PFL throw is always a candidate, so one was picked.
        if let Some(p) = picked {
            chosen.push(p);
        }
    }
    let [(up_best, up_check), (down_from_ur, ur_check), (down_from_ru, ru_check)]: [(
        ThrowCandidate,
        ClosedLoopCheck,
    ); 3] = chosen.try_into().map_err(|_| DesignError::NoThrow {
        name: ThrowKind::Up.name(),
        reason: "no candidate".into(),
    })?;
    design.throws = DesignedThrows {
        up: up_best.schedule.clone(),
        down_from_ur: down_from_ur.schedule.clone(),
        down_from_ru: down_from_ru.schedule.clone(),
    };
    design.supervisor.timers.t_r_to_u = up_timer(&up_best);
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
    let ev = |k: ThrowKind, cand: &ThrowCandidate, threshold: f64, check: ClosedLoopCheck| {
        ThrowEvidence {
            name: k.name().into(),
            jp: cand.schedule.gains.jp,
            jd: cand.schedule.gains.jd,
            phi1_ref_offset: cand.schedule.phi1_ref_offset,
            min_w_target: cand.min_w,
            threshold,
            margin: threshold - cand.min_w,
            peak_torque: cand.peak_torque,
            landing_time_s: cand.landing_time_s,
            closed_loop: check,
        }
    };
    design.evidence = Some(Evidence {
        catch_upright_gain: up.k,
        catch_upright_moduli: up.closed_loop_moduli,
        catch_rest_gain: rest.k,
        catch_rest_moduli: rest.closed_loop_moduli,
        basin,
        throws: vec![
            ev(ThrowKind::Up, &up_best, th.c_u, up_check),
            ev(ThrowKind::DownFromUr, &down_from_ur, th.c_r, ur_check),
            ev(ThrowKind::DownFromRu, &down_from_ru, th.c_r, ru_check),
        ],
        observer: Some(c.observer),
        catch_law: c.catch_law,
    });
    // A throw that does not land in every closed-loop trial is an error naming it, not a
    // weaker design (the closed loop is the evidence; a nominal margin ≤ 0 is warned about by
    // the CLI).
    if let Some(ev) = &design.evidence {
        for (k, t) in ThrowKind::ALL.iter().zip(&ev.throws) {
            let cl = &t.closed_loop;
            if cl.landed < cl.trials {
                return Err(DesignError::NoThrow {
                    name: k.name(),
                    reason: format!(
                        "the best throw found (landing {:.3} s, min W {:.5} against the threshold {:.3}, peak {:.2} N·m of the {:.2} N·m cap) lands in {}/{} closed-loop trials",
                        t.landing_time_s, t.min_w_target, t.threshold, t.peak_torque, cap, cl.landed, cl.trials
                    ),
                });
            }
        }
    }
    Ok(design)
}

/// The fastest joint speed max |φ̇1|, |φ̇2| along a throw's nominal (replayed from its exact
/// start, catch tail included) [rad/s].
fn peak_speed(params: &Params, schedule: &crate::laws::throw::ThrowSchedule) -> f64 {
    crate::laws::throw::nominal_trajectory(params, schedule)
        .iter()
        .fold(0.0f64, |a, x| a.max(x[1].abs()).max(x[3].abs()))
}

/// The sets a throw's nominal must never enter (it would make the supervisor abandon or
/// re-route it).
fn avoided(k: ThrowKind, th: &Thresholds) -> Vec<(Equilibrium, f64)> {
    match k {
        ThrowKind::Up => vec![
            (Equilibrium::UprightRest, th.c_ur_to_r),
            (Equilibrium::RestUpright, th.c_ru_to_r),
        ],
        ThrowKind::DownFromUr => vec![(Equilibrium::RestUpright, th.c_ru_to_r)],
        ThrowKind::DownFromRu => vec![(Equilibrium::UprightRest, th.c_ur_to_r)],
    }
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

/// Runs the full closed loop from random states in the start set of a throw and counts the
/// trials that complete it (throw up: reach q = −3 and hold 1 s; throws down: reach q = −2).
#[allow(clippy::too_many_arguments)]
fn closed_loop_check(
    design: &Design,
    plant: &PlantConfig,
    c: &ControllerConfig,
    ts: f64,
    trials: usize,
    which: ThrowKind,
    stop_at_failure: bool,
    rng: &mut Rng,
) -> Result<ClosedLoopCheck, DesignError> {
    let params = plant.params();
    let th = design.supervisor.thresholds;
    let timers = design.supervisor.timers;
    let mut landed = 0;
    let mut worst: f64 = 0.0;
    for i in 0..trials {
        // Start states around the throw's start equilibrium.
        let (level, q0, p0, limit) = match which {
            // From anywhere in the rest catch set below c_r: κ_r settles it, then the throw.
            ThrowKind::Up => (
                rng.range(th.c_r_to_u, th.c_r),
                Mode::CatchRest,
                Path::FromUprightRest,
                timers.t_r_to_u,
            ),
            ThrowKind::DownFromUr => (
                rng.range(0.0, th.c_ur_to_r),
                Mode::Recovery,
                Path::FromUprightRest,
                timers.t_ur_to_r,
            ),
            ThrowKind::DownFromRu => (
                rng.range(0.0, th.c_ru_to_r),
                Mode::Recovery,
                Path::FromRestUpright,
                timers.t_ru_to_r,
            ),
        };
        let x0 = state_on_level(&params, which.from(), level, rng);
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
            setpoints: vec![],
            random_pulses: None,
        };
        let mut throw_start = None;
        let mut done_at = None;
        let target = if which.to() == Equilibrium::Upright {
            Mode::CatchUpright
        } else {
            Mode::CatchRest
        };
        let start_mode = if which == ThrowKind::Up {
            Mode::ThrowUp
        } else {
            Mode::ThrowDown
        };
        let mut r = sim::build(&scenario, design.assemble(&scenario)?);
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
                if which != ThrowKind::Up || r.catch_since().is_some_and(|since| s.t - since > 1.0)
                {
                    if d <= limit {
                        landed += 1;
                        worst = worst.max(d);
                    }
                    break;
                }
            }
        }
        if stop_at_failure && landed <= i {
            break;
        }
    }
    Ok(ClosedLoopCheck {
        trials,
        landed,
        worst_throw_time_s: worst,
    })
}

/// Energies of a state (re-export for the CLI's tables).
pub fn energies(params: &Params, x: &State) -> Energies {
    Energies::of(params, x)
}
