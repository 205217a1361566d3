//! The design file: what a design stores (plant fingerprint, catch laws, supervisor constants,
//! throws, evidence), its format version, the checks of what was read, and the assembly of a
//! scenario's controller stack from it.

use crate::config::{ControllerConfig, PlantConfig, Scenario};
use crate::error::ConfigError;
use crate::laws::lqr::{Lqr, LqrError, LqrWeights};
use crate::laws::mpc::{CatchLaw, MpcLaw};
use crate::laws::set::LawSet;
use crate::laws::throw::{Throw, ThrowKind, ThrowSchedule};
use crate::laws::Law;
use crate::model::{Equilibrium, Params, ShoulderFriction};
use crate::observers::ObserverConfig;
use crate::stages::ControlStack;
use crate::supervisor::{Supervisor, SupervisorConfig};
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
    /// The observer every closed-loop figure above (basin, throw trials, the timers proposed from
    /// them) was measured with; a scenario running another observer is refused by
    /// [`Design::observer_caveat`]: a throw timed with one estimate can outlast its timer with
    /// another.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub observer: Option<ObserverConfig>,
    /// The upright catch the basin above was estimated for, and c_u / c̄_u proposed from
    /// (`controller.catch_law` of the design's input, or `pendubot design --catch-law`). Written
    /// only for the NMPC catch: a design file without the key is one for κ_u.
    #[serde(default, skip_serializing_if = "CatchLaw::is_kappa_u")]
    pub catch_law: CatchLaw,
}

/// The basin estimate in the evidence, in W_u levels (see `basin.rs`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BasinLevel {
    pub w_u: f64,
    pub caught_fraction: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BasinEstimate {
    pub samples_per_level: usize,
    pub levels: Vec<BasinLevel>,
    /// Largest tested level with every sample (at it and below) caught.
    pub c_basin: f64,
    /// Largest tested level up to which at least half of the samples at each level were
    /// caught: beyond it continuing the catch is more likely to fail than not.
    pub c_even_odds: f64,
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
    /// The velocity limit [rad/s] a high-gain observer configured with `velocity_limit: auto`
    /// runs with: `observer_velocity_margin` times the fastest joint speed of the throws'
    /// nominals (see [`super::DesignOptions::observer_velocity_margin`]). Absent in files written
    /// before it existed (then `auto` means no limit).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub observer_velocity_limit: Option<f64>,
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
    observer_velocity_limit: Option<f64>,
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
            observer_velocity_limit: f.observer_velocity_limit,
            evidence: f.evidence,
        };
        d.validate()?;
        Ok(d)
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

/// Fails at `path` unless `v` is finite.
fn finite_scalar(path: &str, v: f64) -> Result<(), DesignError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(DesignError::Invalid(ConfigError::new(
            path,
            format!("{v}: expected a finite number"),
        )))
    }
}

/// Fails at `path[i]` unless every value is finite.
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
            finite_scalar(&format!("catch.{name}.u_eq"), l.u_eq)?;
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
            finite_scalar(&format!("{at}.gains.jp"), s.gains.jp)?;
            finite_scalar(&format!("{at}.gains.jd"), s.gains.jd)?;
            finite_scalar(&format!("{at}.phi1_ref_offset"), s.phi1_ref_offset)?;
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
        if let Some(v) = self.observer_velocity_limit {
            if !(v.is_finite() && v > 0.0) {
                return Err(invalid(
                    "observer_velocity_limit".into(),
                    format!("{v}: expected a limit > 0 [rad/s]"),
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

    /// A warning when the scenario runs another observer than the one this design's basin,
    /// throw trials and proposed timers were measured with. Not an error: comparing observers
    /// under one design is a legitimate experiment (`bench observers`), but a throw timed with
    /// one estimate can outlast its timer with another.
    pub fn observer_caveat(&self, c: &ControllerConfig) -> Option<String> {
        let made_with = self.evidence.as_ref()?.observer.as_ref()?;
        (made_with != &c.observer).then(|| {
            format!(
                "the scenario runs observer {} but the design's basin, throw trials and timers were measured with {}; its timers may not fit ({REGENERATE} with that observer for figures that do)",
                c.observer.describe(),
                made_with.describe()
            )
        })
    }

    /// A warning when the scenario catches at the upright with another law than the one this
    /// design's basin and c_u / c̄_u were made for, and does not set its own thresholds.
    pub fn catch_law_caveat(&self, c: &ControllerConfig) -> Option<String> {
        let made_for = self.evidence.as_ref()?.catch_law;
        (made_for != c.catch_law && c.supervisor.is_none()).then(|| {
            format!(
                "the scenario catches at the upright with {} but the design's basin and catch thresholds c_u, c_u_exit were made for {}; {REGENERATE} --catch-law {} (or set controller.supervisor.thresholds)",
                c.catch_law.describe(),
                made_for.describe(),
                c.catch_law.flag()
            )
        })
    }

    /// The runtime law set from what this design stored (catch gains as stored; the throws'
    /// tracking gains from the stored schedules with the stored catch cost-to-go as terminal
    /// cost) and the scenario's runtime choices (throw mode, tracking weights, κ_e's λ).
    fn law_set(&self, params: &Params, c: &ControllerConfig, ts: f64, limit: f64) -> LawSet {
        let throw = |k: ThrowKind| {
            let mut t = Throw::new(
                params,
                self.throws.get(k).clone(),
                c.throw_mode,
                &c.tracking_weights,
                &self.catch.at(k.to()).p,
            );
            t.energy_gain = c.tracking_energy_gain;
            t
        };
        LawSet {
            throws: ThrowKind::ALL.map(throw),
            catch_upright: self.catch.upright,
            catch_rest: self.catch.rest,
            energy_removal_gain: c.energy_removal_gain,
            mpc: match c.catch_law {
                CatchLaw::KappaU => None,
                CatchLaw::Nmpc => Some(MpcLaw::upright(params, nmpc_config(c, limit), ts)),
            },
            reswing: c
                .reswing
                .as_ref()
                .map(|r| crate::laws::reswing::Reswing::new(params, r, ts, limit)),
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
        if !scenario.unified() {
            // (Unified mode runs the NMPC alone; the design's laws are built but never used.)
            self.fits(&scenario.plant, c, scenario.ts)?;
        }
        let params = scenario.plant.params();
        let limit = scenario.plant.hardware.torque_limit;
        let laws = self.law_set(&params, c, scenario.ts, limit);
        let sup_cfg = c.supervisor.unwrap_or(self.supervisor);
        let mut supervisor =
            Supervisor::new(sup_cfg, scenario.ts, scenario.initial.q, scenario.initial.p);
        supervisor.set_reswing(c.reswing.map(|r| r.rules()));
        let observer = c
            .observer
            .build_with(&params, scenario.ts, self.observer_velocity_limit);
        let mut stack = ControlStack::new(params, scenario.ts, limit, observer, supervisor, laws);
        let steps = (c.delay_compensation / scenario.ts).round() as usize;
        stack
            .estimator
            .set_predictor(crate::stages::DelayPredictor::new(params, scenario.ts, steps));
        if let Some(a) = c.reswing.and_then(|r| r.adapt_model) {
            let identifier = crate::model::identify::EnergyIdentifier::new(&params, a, scenario.ts);
            stack.estimator.set_identifier(Some(identifier));
        }
        if scenario.unified() {
            let schedule = scenario.setpoint_schedule()?;
            let first = schedule
                .first()
                .map_or(crate::mpc::Target::upright(), |(_, t)| *t);
            let mut cfg = c.nmpc.unwrap_or_default();
            cap_limit(&mut cfg, limit);
            stack.controller.laws.mpc = Some(MpcLaw::unified(&params, cfg, first, scenario.ts));
            stack.supervision.set_unified(true);
        } else if c.catch_law == CatchLaw::Nmpc {
            stack.supervision.set_catch_law(Law::Mpc);
        }
        Ok(stack)
    }
}

/// The catch NMPC's configuration: the scenario's (default
/// [`crate::mpc::NmpcConfig::catch_upright`]), its torque limit capped by the hardware's.
pub fn nmpc_config(c: &ControllerConfig, hardware_limit: f64) -> crate::mpc::NmpcConfig {
    let mut cfg = c.nmpc.unwrap_or_else(crate::mpc::NmpcConfig::catch_upright);
    cap_limit(&mut cfg, hardware_limit);
    cfg
}

fn cap_limit(cfg: &mut crate::mpc::NmpcConfig, hardware_limit: f64) {
    if hardware_limit.is_finite() && hardware_limit > 0.0 {
        cfg.torque_limit = cfg.torque_limit.min(hardware_limit);
        cfg.initial_push = cfg.initial_push.clamp(-cfg.torque_limit, cfg.torque_limit);
    }
}
