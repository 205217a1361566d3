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
mod search;

pub use basin::{BasinEstimate, BasinLevel};
pub use search::{ThrowCandidate, ThrowSearch};

use crate::config::{ControllerConfig, Initial, PlantConfig, Scenario};
use crate::error::ConfigError;
use crate::laws::lqr::{Lqr, LqrError, LqrWeights};
use crate::laws::set::LawSet;
use crate::laws::throw::{Throw, ThrowKind, ThrowSchedule};
use crate::model::{Energies, Equilibrium, Params, ShoulderFriction, State};
use crate::rng::Rng;
use crate::sim;
use crate::stages::ControlStack;
use crate::supervisor::{Mode, Path, Supervisor, SupervisorConfig, Thresholds, Timers};
use serde::{Deserialize, Serialize};

/// Version of the design file format this build reads and writes (the `format` key).
/// 1 (no key): throws and supervisor only, catch laws re-solved at start-up.
/// 2: the catch laws (gains, Riccati matrices, weights) are stored.
pub const DESIGN_FORMAT: u32 = 2;

/// What to do about a design that does not fit.
const REGENERATE: &str =
    "regenerate the design with `pendubot design <plant or scenario file> -o <design file>`";

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-12 * (1.0 + a.abs().max(b.abs()))
}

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

/// The three designed throws (one field per [`ThrowKind`]; the keys of the design file).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DesignedThrows {
    /// [`ThrowKind::Up`], α_{r→u}
    pub up: ThrowSchedule,
    /// [`ThrowKind::DownFromUr`], α_{ur→r}
    pub down_from_ur: ThrowSchedule,
    /// [`ThrowKind::DownFromRu`], α_{ru→r}
    pub down_from_ru: ThrowSchedule,
}

impl DesignedThrows {
    pub fn get(&self, k: ThrowKind) -> &ThrowSchedule {
        match k {
            ThrowKind::Up => &self.up,
            ThrowKind::DownFromUr => &self.down_from_ur,
            ThrowKind::DownFromRu => &self.down_from_ru,
        }
    }
    /// The design file key of a throw.
    pub fn key(k: ThrowKind) -> &'static str {
        match k {
            ThrowKind::Up => "up",
            ThrowKind::DownFromUr => "down_from_ur",
            ThrowKind::DownFromRu => "down_from_ru",
        }
    }
}

/// The catch laws κ_u and κ_r as designed: what the runtime uses, never re-solved.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CatchLaws {
    /// The LQR weights the gains were solved with; a scenario must ask for the same
    /// (`controller.catch_weights`).
    pub weights: LqrWeights,
    /// κ_u; its Riccati matrix is the terminal cost of the throw up.
    pub upright: Lqr,
    /// κ_r; its Riccati matrix is the terminal cost of the throws down.
    pub rest: Lqr,
}

impl CatchLaws {
    /// The catch law at a throw's target (whose cost-to-go ends the throw's tracking).
    pub fn at(&self, target: Equilibrium) -> &Lqr {
        if target == Equilibrium::Upright {
            &self.upright
        } else {
            &self.rest
        }
    }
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

/// The design file (format [`DESIGN_FORMAT`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "DesignFile")]
pub struct Design {
    /// Always [`DESIGN_FORMAT`]; files of other formats are refused on loading.
    pub format: u32,
    pub plant: PlantFingerprint,
    pub catch: CatchLaws,
    /// Proposed supervisor constants (thresholds and timers) with the evidence below.
    pub supervisor: SupervisorConfig,
    pub throws: DesignedThrows,
    pub evidence: Option<Evidence>,
}

/// A design file as read, before its format is known.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct DesignFile {
    format: Option<u32>,
    plant: Option<PlantFingerprint>,
    catch: Option<CatchLaws>,
    supervisor: Option<SupervisorConfig>,
    throws: Option<DesignedThrows>,
    #[serde(default)]
    evidence: Option<Evidence>,
}

impl TryFrom<DesignFile> for Design {
    type Error = DesignError;
    fn try_from(f: DesignFile) -> Result<Self, DesignError> {
        if f.format != Some(DESIGN_FORMAT) {
            return Err(DesignError::Format(f.format));
        }
        let missing = |key: &str| DesignError::Invalid(ConfigError::new(key, "missing"));
        let d = Design {
            format: DESIGN_FORMAT,
            plant: f.plant.ok_or_else(|| missing("plant"))?,
            catch: f.catch.ok_or_else(|| missing("catch"))?,
            supervisor: f.supervisor.ok_or_else(|| missing("supervisor"))?,
            throws: f.throws.ok_or_else(|| missing("throws"))?,
            evidence: f.evidence,
        };
        d.validate()?;
        Ok(d)
    }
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

/// Why a design could not be made, read or used: the error of the design layer (it wraps the
/// lower layers' errors it passes on).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DesignError {
    /// The scenario to assemble a stack for is invalid.
    #[error("{0}")]
    Scenario(#[from] ConfigError),
    #[error("LQR design of {0} failed: {1}")]
    Lqr(&'static str, LqrError),
    #[error("no feasible throw {name}: {reason}")]
    NoThrow { name: &'static str, reason: String },
    #[error("catch basin estimate failed: {0}")]
    NoBasin(String),
    /// The file is of another format version (`None`: no `format` key, format 1).
    #[error("{}", format_message(*.0))]
    Format(Option<u32>),
    /// A stored value is unusable (key path in the design file).
    #[error("{0}")]
    Invalid(ConfigError),
    /// The plant fingerprint differs from the scenario's plant.
    #[error("made for a different plant ({0}); {REGENERATE}")]
    OtherPlant(String),
    /// The scenario asks for other catch weights than the stored gains were solved with.
    #[error("{key} is {scenario} in the scenario but the design's catch laws were solved with {design}; {REGENERATE} (or set the design's weights in the scenario)")]
    CatchWeights {
        key: String,
        scenario: f64,
        design: f64,
    },
}

fn format_message(found: Option<u32>) -> String {
    let what = match found {
        None => "has no `format` key: it was written by an older pendubot (format 1)".to_string(),
        Some(n) => format!("is design format {n}"),
    };
    format!("{what}; this pendubot reads format {DESIGN_FORMAT}, which stores the catch laws (gains, Riccati matrices and their weights); {REGENERATE}")
}

/// Fails at `path` unless every value is finite.
fn finite(path: &str, v: &[f64]) -> Result<(), DesignError> {
    match v.iter().position(|x| !x.is_finite()) {
        None => Ok(()),
        Some(i) => Err(DesignError::Invalid(ConfigError::new(
            format!("{path}[{i}]"),
            format!("{}: expected a finite number", v[i]),
        ))),
    }
}

impl Design {
    /// Checks that the stored values are usable by the runtime: finite catch laws, each throw
    /// between its equilibria at the design's sample time with a non-empty finite schedule,
    /// valid supervisor constants. Errors name the key path in the design file.
    pub fn validate(&self) -> Result<(), DesignError> {
        let invalid = |path: String, m: String| DesignError::Invalid(ConfigError::new(path, m));
        if self.format != DESIGN_FORMAT {
            return Err(DesignError::Format(Some(self.format)));
        }
        let w = &self.catch.weights;
        finite("catch.weights.q", &w.q)?;
        if !(w.r.is_finite() && w.r > 0.0) {
            return Err(invalid(
                "catch.weights.r".into(),
                format!("{}: expected > 0", w.r),
            ));
        }
        for (name, l) in [("upright", &self.catch.upright), ("rest", &self.catch.rest)] {
            finite(&format!("catch.{name}.x_eq"), &l.x_eq)?;
            finite(&format!("catch.{name}.u_eq"), &[l.u_eq])?;
            finite(&format!("catch.{name}.k"), &l.k)?;
            for (i, row) in l.p.iter().enumerate() {
                finite(&format!("catch.{name}.p[{i}]"), row)?;
            }
        }
        for k in ThrowKind::ALL {
            let s = self.throws.get(k);
            let at = format!("throws.{}", DesignedThrows::key(k));
            if (s.from, s.to) != (k.from(), k.to()) {
                return Err(invalid(
                    at,
                    format!(
                        "goes from {:?} to {:?}: expected {} from {:?} to {:?}",
                        s.from,
                        s.to,
                        k.name(),
                        k.from(),
                        k.to()
                    ),
                ));
            }
            if !close(s.ts, self.plant.ts) {
                return Err(invalid(
                    format!("{at}.ts"),
                    format!("{}: expected the design's ts {}", s.ts, self.plant.ts),
                ));
            }
            if s.torque.is_empty() {
                return Err(invalid(format!("{at}.torque"), "empty schedule".into()));
            }
            finite(&format!("{at}.torque"), &s.torque)?;
            finite(
                &format!("{at}.gains"),
                &[s.gains.jp, s.gains.jd, s.phi1_ref_offset],
            )?;
            if s.landing_step > s.torque.len() {
                return Err(invalid(
                    format!("{at}.landing_step"),
                    format!(
                        "{}: beyond the schedule's {} samples",
                        s.landing_step,
                        s.torque.len()
                    ),
                ));
            }
        }
        self.supervisor
            .check()
            .map_err(|e| DesignError::Invalid(e.under("supervisor")))
    }

    /// Checks that this design was made for `plant` at sample time `ts` and for the catch
    /// weights of `c`.
    pub fn fits(
        &self,
        plant: &PlantConfig,
        c: &ControllerConfig,
        ts: f64,
    ) -> Result<(), DesignError> {
        let want = PlantFingerprint::of(&plant.params(), plant.hardware.torque_limit, ts);
        if let Some(m) = self.plant.mismatch(&want) {
            return Err(DesignError::OtherPlant(m));
        }
        let (have, asked) = (&self.catch.weights, &c.catch_weights);
        let pairs = (0..4)
            .map(|i| (format!("q[{i}]"), have.q[i], asked.q[i]))
            .chain([("r".to_string(), have.r, asked.r)]);
        for (key, design, scenario) in pairs {
            if !close(design, scenario) {
                return Err(DesignError::CatchWeights {
                    key: format!("controller.catch_weights.{key}"),
                    scenario,
                    design,
                });
            }
        }
        Ok(())
    }

    /// The runtime law set from what this design stored (catch gains as stored; the throws'
    /// tracking gains from the stored schedules with the stored catch cost-to-go as terminal
    /// cost) and the scenario's runtime choices (throw mode, tracking weights, κ_e's λ).
    fn law_set(&self, params: &Params, c: &ControllerConfig) -> LawSet {
        let throw = |k: ThrowKind| {
            Throw::new(
                params,
                self.throws.get(k).clone(),
                c.throw_mode,
                &c.tracking_weights,
                &self.catch.at(k.to()).p,
            )
        };
        LawSet {
            throws: ThrowKind::ALL.map(throw),
            catch_upright: self.catch.upright,
            catch_rest: self.catch.rest,
            energy_removal_gain: c.energy_removal_gain,
        }
    }

    /// The controller stack of `scenario` — estimator, supervisor and controller stages — from
    /// this design: the one place the offline simulation and the nodes get their stages from.
    /// Fails if the scenario is invalid, the design unusable, or the design not made for the
    /// scenario's plant, sample time and catch weights.
    pub fn assemble(&self, scenario: &Scenario) -> Result<ControlStack, DesignError> {
        scenario.validate()?;
        self.validate()?;
        let c = &scenario.controller;
        self.fits(&scenario.plant, c, scenario.ts)?;
        let params = scenario.plant.params();
        let laws = self.law_set(&params, c);
        let sup_cfg = c.supervisor.unwrap_or(self.supervisor);
        let supervisor =
            Supervisor::new(sup_cfg, scenario.ts, scenario.initial.q, scenario.initial.p);
        let observer = c.observer.build(&params, scenario.ts);
        let limit = scenario.plant.hardware.torque_limit;
        Ok(ControlStack::new(
            params,
            scenario.ts,
            limit,
            observer,
            supervisor,
            laws,
        ))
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
            name: ThrowKind::Up.name(),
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
        name: ThrowKind::DownFromUr.name(),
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
        name: ThrowKind::DownFromRu.name(),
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
        format: DESIGN_FORMAT,
        plant: PlantFingerprint::of(&params, limit, ts),
        catch: CatchLaws {
            weights: c.catch_weights,
            upright: up,
            rest,
        },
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
    let up_check = check(ThrowKind::Up)?;
    let ur_check = check(ThrowKind::DownFromUr)?;
    let ru_check = check(ThrowKind::DownFromRu)?;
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
            ev(ThrowKind::DownFromUr, &down_ur, th.c_r, ur_check),
            ev(ThrowKind::DownFromRu, &down_ru, th.c_r, ru_check),
        ],
    });
    Ok(design)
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
fn closed_loop_check(
    design: &Design,
    plant: &PlantConfig,
    c: &ControllerConfig,
    ts: f64,
    trials: usize,
    which: ThrowKind,
    rng: &mut Rng,
) -> Result<ClosedLoopCheck, DesignError> {
    let params = plant.params();
    let th = design.supervisor.thresholds;
    let timers = design.supervisor.timers;
    let mut landed = 0;
    let mut worst: f64 = 0.0;
    for i in 0..trials {
        let (eq, level, q0, p0, limit) = match which {
            // From anywhere in the rest catch set below c_r: κ_r settles it, then the throw.
            ThrowKind::Up => (
                Equilibrium::Rest,
                rng.range(th.c_r_to_u, th.c_r),
                Mode::CatchRest,
                Path::FromUprightRest,
                timers.t_r_to_u,
            ),
            ThrowKind::DownFromUr => (
                Equilibrium::UprightRest,
                rng.range(0.0, th.c_ur_to_r),
                Mode::Recovery,
                Path::FromUprightRest,
                timers.t_ur_to_r,
            ),
            ThrowKind::DownFromRu => (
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
        let target = if which == ThrowKind::Up {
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
