//! Configuration types of a scenario (plant, controller, supervisor, disturbances) with value
//! validation. Parsing text into these types (and reporting the key path of a parse error)
//! happens in the CLI; [`Scenario::validate`] reports the key path of bad values.

use crate::error::ConfigError;
use crate::laws::lqr::LqrWeights;
use crate::laws::mpc::CatchLaw;
use crate::laws::throw::ThrowMode;
use crate::model::{Link, Params, ShoulderFriction, State};
use crate::mpc::{NmpcChange, NmpcConfig, Setpoint, Target};
use crate::observers::ObserverConfig;
use crate::plant::effects::LinkSplit;
use crate::plant::{Actuator, Disturbance, Mismatch, RandomPulses, RigConfig, Sensing};
use crate::supervisor::{Mode, Path, SupervisorConfig};
use serde::{Deserialize, Serialize};

fn err(path: impl Into<String>, message: impl Into<String>) -> ConfigError {
    ConfigError::new(path, message)
}

/// Bounds of the control sample time [s].
pub const TS_RANGE: (f64, f64) = (1e-5, 0.05);
/// Longest run [s].
pub const MAX_DURATION_S: f64 = 3600.0;
/// Highest ROS 2 domain id.
pub const MAX_DOMAIN_ID: u16 = 232;

/// The sample time `ts` is in [`TS_RANGE`] (error at key `ts`).
pub fn check_ts(ts: f64) -> Result<(), ConfigError> {
    let (lo, hi) = TS_RANGE;
    if ts.is_finite() && (lo..=hi).contains(&ts) {
        Ok(())
    } else {
        Err(err(
            "ts",
            format!("{ts}: expected a sample time in [{lo:e}, {hi}] s"),
        ))
    }
}

/// The run duration is in (0, [`MAX_DURATION_S`]] (error at key `duration`).
pub fn check_duration(d: f64) -> Result<(), ConfigError> {
    if d.is_finite() && d > 0.0 && d <= MAX_DURATION_S {
        Ok(())
    } else {
        Err(err(
            "duration",
            format!("{d}: expected 0 < duration <= {MAX_DURATION_S} s"),
        ))
    }
}

/// A ROS 2 domain id is in 0..=[`MAX_DOMAIN_ID`] (error at key `domain_id`).
pub fn check_domain_id(d: i64) -> Result<(), ConfigError> {
    if (0..=MAX_DOMAIN_ID as i64).contains(&d) {
        Ok(())
    } else {
        Err(err(
            "domain_id",
            format!("{d}: expected 0..={MAX_DOMAIN_ID} (the ROS 2 domain range)"),
        ))
    }
}

/// How the plant's parameters are given.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum ModelSpec {
    /// Mechatronic Systems P-1, seed 002's identified θ.
    P1,
    /// Lumped parameters θ1..θ7 and gravity.
    Theta {
        theta: [f64; 7],
        #[serde(default = "default_g")]
        g: f64,
    },
    /// Physical link data (θ derived).
    Physical {
        link1: Link,
        link2: Link,
        #[serde(default = "default_g")]
        g: f64,
    },
}

fn default_g() -> f64 {
    crate::model::params::GRAVITY
}

impl Default for ModelSpec {
    fn default() -> Self {
        Self::P1
    }
}

/// The plant: model, friction model, sensors and actuator.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct PlantConfig {
    pub model: ModelSpec,
    pub shoulder_friction: ShoulderFriction,
    pub hardware: RigConfig,
    /// Plant-only deviations from the model (the design and the observer keep `model`).
    #[serde(skip_serializing_if = "Mismatch::is_none")]
    pub mismatch: Mismatch,
    /// Actuation delay, torque noise and torque response of the simulated motor.
    #[serde(skip_serializing_if = "Actuator::is_none")]
    pub actuator: Actuator,
    /// Measurement delay, measured velocities and velocity noise of the simulated sensors.
    #[serde(skip_serializing_if = "Sensing::is_none")]
    pub sensing: Sensing,
}

impl PlantConfig {
    pub fn params(&self) -> Params {
        let mut p = match self.model {
            ModelSpec::P1 => Params::p1(),
            ModelSpec::Theta { theta, g } => Params {
                theta,
                g,
                shoulder_friction: ShoulderFriction::Viscous,
            },
            ModelSpec::Physical { link1, link2, g } => Params::from_links(&link1, &link2, g),
        };
        p.shoulder_friction = self.shoulder_friction;
        p
    }

    /// What the physical factors of `plant.mismatch` need (None for a θ plant).
    pub fn link_split(&self) -> Option<LinkSplit> {
        match self.model {
            ModelSpec::Physical { link1, link2, .. } => Some(LinkSplit {
                m1r1: link1.mass * link1.com,
                i1_joint: link1.inertia + link1.mass * link1.com * link1.com,
                m2: link2.mass,
                l1: link1.length,
            }),
            _ => None,
        }
    }

    /// The parameters the simulated plant integrates: [`PlantConfig::params`] with
    /// `plant.mismatch` applied (the same value when there is none).
    pub fn true_params(&self) -> Params {
        let p = self.params();
        if self.mismatch.is_none() {
            p
        } else {
            self.mismatch.apply(&p, self.link_split().as_ref())
        }
    }

    pub fn validate(&self, prefix: &str) -> Result<(), ConfigError> {
        if let ModelSpec::Physical { link1, link2, .. } = &self.model {
            for (name, l) in [("link1", link1), ("link2", link2)] {
                let fields = [
                    ("mass", l.mass, false),
                    ("length", l.length, false),
                    ("com", l.com, true),
                    ("inertia", l.inertia, true),
                    ("friction", l.friction, true),
                ];
                for (f, v, zero_ok) in fields {
                    let ok = v.is_finite() && if zero_ok { v >= 0.0 } else { v > 0.0 };
                    if !ok {
                        let want = if zero_ok { ">= 0" } else { "> 0" };
                        return Err(err(
                            format!("{prefix}.model.physical.{name}.{f}"),
                            format!("{v}: expected a finite value {want}"),
                        ));
                    }
                }
                if l.com > l.length {
                    return Err(err(
                        format!("{prefix}.model.physical.{name}.com"),
                        format!(
                            "{}: the centre of mass must lie on the link (<= length {})",
                            l.com, l.length
                        ),
                    ));
                }
            }
        }
        if let ShoulderFriction::Seed004 { gamma } = self.shoulder_friction {
            if let Some(i) = gamma.iter().position(|g| !g.is_finite()) {
                return Err(err(
                    format!("{prefix}.shoulder_friction.gamma[{i}]"),
                    "expected a finite number",
                ));
            }
        }
        let model_path = match self.model {
            ModelSpec::P1 => "p1",
            ModelSpec::Theta { .. } => "theta",
            ModelSpec::Physical { .. } => "physical",
        };
        self.params()
            .check()
            .map_err(|e| e.under(&format!("{prefix}.model.{model_path}")))?;
        self.hardware
            .check()
            .map_err(|e| e.under(&format!("{prefix}.hardware")))?;
        self.mismatch
            .check(self.link_split().as_ref())
            .map_err(|e| e.under(&format!("{prefix}.mismatch")))?;
        if !self.mismatch.is_none() {
            self.true_params().check().map_err(|e| {
                err(
                    format!("{prefix}.mismatch"),
                    format!("the perturbed plant is not physical: {e}"),
                )
            })?;
        }
        self.actuator
            .check()
            .map_err(|e| e.under(&format!("{prefix}.actuator")))?;
        self.sensing
            .check()
            .map_err(|e| e.under(&format!("{prefix}.sensing")))
    }
}

/// Controller stack: observer, laws, supervisor constants, throw design.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControllerConfig {
    pub observer: ObserverConfig,
    /// LQR weights of κ_u and κ_r.
    pub catch_weights: LqrWeights,
    /// λ of κ_e.
    pub energy_removal_gain: f64,
    pub throw_mode: ThrowMode,
    /// Weights of the time-varying LQR of tracking throws.
    pub tracking_weights: LqrWeights,
    /// Supervisor constants; when absent, the design file's proposal is used.
    pub supervisor: Option<SupervisorConfig>,
    /// Design file made by `pendubot design` (relative to the scenario file). When absent the
    /// design is computed at start-up.
    pub design: Option<String>,
    /// The law of the upright catch (q = −3): `kappa_u` (default) or `nmpc`.
    pub catch_law: CatchLaw,
    /// The NMPC (its torque limit is capped by the hardware's). Absent: for the `nmpc` catch
    /// law [`NmpcConfig::catch_upright`], in the unified mode (`setpoints`) seed 004's
    /// [`NmpcConfig::default`].
    pub nmpc: Option<NmpcConfig>,
    /// Changes of the NMPC's live parameters (horizon, weights, switch radii, first guess) at
    /// given sim times, in increasing order: each takes effect at the sample round(at / Ts),
    /// exactly as `pendubot param set mpc_controller nmpc.… --at T` does on the running graph
    /// (the offline twin of a live change; docs/parameters.md).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub nmpc_changes: Vec<NmpcChange>,
    /// Known measurement delay [s] the estimate is predicted over with the nominal model and
    /// the applied torques (rounded to whole samples); 0 (default): no prediction.
    pub delay_compensation: f64,
    /// Energy feedback gain k_E of tracking throws [1/(rad/s)]: `k_E (W_u,nom − W_u(x̂)) φ̇1`
    /// is added to the time-varying LQR (W_u: the nominal model's energy relative to the
    /// upright, [J]). 0 (default): none. 0 ..= 100.
    pub tracking_energy_gain: f64,
    /// Re-swing to the upright from any state (q = 3, rules 13–15); absent (default): off, a
    /// lost catch goes to recovery (rule 8).
    pub reswing: Option<crate::laws::reswing::ReswingConfig>,
}

impl Default for ControllerConfig {
    fn default() -> Self {
        Self {
            observer: ObserverConfig::default(),
            catch_weights: LqrWeights::default(),
            energy_removal_gain: 0.2,
            throw_mode: ThrowMode::default(),
            tracking_weights: LqrWeights {
                q: [1000.0, 10.0, 1000.0, 10.0],
                r: 1.0,
            },
            supervisor: None,
            design: None,
            catch_law: CatchLaw::default(),
            nmpc: None,
            nmpc_changes: Vec::new(),
            delay_compensation: 0.0,
            tracking_energy_gain: 0.0,
            reswing: None,
        }
    }
}

fn check_weights(prefix: &str, w: &LqrWeights) -> Result<(), ConfigError> {
    for (i, q) in w.q.iter().enumerate() {
        if !(q.is_finite() && *q >= 0.0) {
            return Err(err(
                format!("{prefix}.q[{i}]"),
                format!("{q}: expected a weight >= 0"),
            ));
        }
    }
    if !(w.r.is_finite() && w.r > 0.0) {
        return Err(err(
            format!("{prefix}.r"),
            format!("{}: expected a weight > 0", w.r),
        ));
    }
    Ok(())
}

impl ControllerConfig {
    pub fn validate(&self, prefix: &str) -> Result<(), ConfigError> {
        self.observer
            .check()
            .map_err(|e| e.under(&format!("{prefix}.observer")))?;
        check_weights(&format!("{prefix}.catch_weights"), &self.catch_weights)?;
        check_weights(
            &format!("{prefix}.tracking_weights"),
            &self.tracking_weights,
        )?;
        let l = self.energy_removal_gain;
        if !(l.is_finite() && l >= 0.0) {
            return Err(err(
                format!("{prefix}.energy_removal_gain"),
                format!("{l}: expected lambda >= 0"),
            ));
        }
        if let Some(s) = &self.supervisor {
            s.check()
                .map_err(|e| e.under(&format!("{prefix}.supervisor")))?;
        }
        if let Some(n) = &self.nmpc {
            n.validate(&format!("{prefix}.nmpc"))?;
        }
        let d = self.delay_compensation;
        if !(d.is_finite() && (0.0..=0.5).contains(&d)) {
            return Err(err(
                format!("{prefix}.delay_compensation"),
                format!("{d}: expected a delay of 0 ..= 0.5 s"),
            ));
        }
        let k = self.tracking_energy_gain;
        if !(k.is_finite() && (0.0..=100.0).contains(&k)) {
            return Err(err(
                format!("{prefix}.tracking_energy_gain"),
                format!("{k}: expected a gain of 0 ..= 100"),
            ));
        }
        if let Some(r) = &self.reswing {
            r.validate(&format!("{prefix}.reswing"))?;
        }
        Ok(())
    }
}

/// Initial condition of a run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Initial {
    /// `[φ1, φ̇1, φ2, φ̇2]`.
    pub state: State,
    #[serde(default = "default_q")]
    pub q: Mode,
    #[serde(default = "default_p")]
    pub p: Path,
}

fn default_q() -> Mode {
    Mode::Recovery
}
fn default_p() -> Path {
    Path::FromUprightRest
}

/// A simulation scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    pub name: String,
    #[serde(default)]
    pub description: String,
    /// Simulated duration [s].
    pub duration: f64,
    /// Control sample time [s] (seed: 0.5 ms).
    #[serde(default = "default_ts")]
    pub ts: f64,
    /// Seed of the sensor-noise generator.
    #[serde(default)]
    pub seed: u64,
    pub initial: Initial,
    #[serde(default)]
    pub plant: PlantConfig,
    #[serde(default)]
    pub controller: ControllerConfig,
    #[serde(default)]
    pub disturbances: Vec<Disturbance>,
    /// Unified mode (seed 004): when given, the NMPC alone controls the plant (no hybrid
    /// supervisor) and tracks these equilibria in turn (times increasing from 0).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub setpoints: Vec<Setpoint>,
    /// Random Gaussian torque pulses on both joints, drawn from `seed` (simulated plant only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub random_pulses: Option<RandomPulses>,
}

pub fn default_ts() -> f64 {
    0.0005
}

impl Scenario {
    pub fn validate(&self) -> Result<(), ConfigError> {
        check_duration(self.duration)?;
        check_ts(self.ts)?;
        if let Some(i) = self.initial.state.iter().position(|v| !v.is_finite()) {
            return Err(err(
                format!("initial.state[{i}]"),
                "expected a finite number",
            ));
        }
        self.plant.validate("plant")?;
        self.controller.validate("controller")?;
        if self.initial.q == crate::supervisor::Mode::Reswing && self.controller.reswing.is_none() {
            return Err(err(
                "initial.q".to_string(),
                "3: the re-swing mode needs controller.reswing (expected one of -3, -2, 0, 1, 2, 4 without it)",
            ));
        }
        for (i, d) in self.disturbances.iter().enumerate() {
            d.check()
                .map_err(|e| e.under(&format!("disturbances[{i}]")))?;
        }
        self.setpoint_schedule()?;
        self.nmpc_schedule()?;
        if let Some(r) = &self.random_pulses {
            r.check(self.duration)
                .map_err(|e| e.under("random_pulses"))?;
        }
        Ok(())
    }

    /// Unified mode: the NMPC alone, tracking [`Scenario::setpoints`].
    pub fn unified(&self) -> bool {
        !self.setpoints.is_empty()
    }

    /// The NMPC configuration of the run before any `controller.nmpc_changes` (the unified
    /// mode's default is seed 004's, the catch's [`NmpcConfig::catch_upright`]), its torque
    /// limit capped by the hardware's; None if the scenario does not use the NMPC.
    pub fn nmpc_config(&self) -> Option<NmpcConfig> {
        let c = &self.controller;
        let mut cfg = if self.unified() {
            c.nmpc.unwrap_or_default()
        } else if c.catch_law == CatchLaw::Nmpc {
            c.nmpc.unwrap_or_else(NmpcConfig::catch_upright)
        } else {
            return None;
        };
        let limit = self.plant.hardware.torque_limit;
        if limit.is_finite() && limit > 0.0 {
            cfg.torque_limit = cfg.torque_limit.min(limit);
            cfg.initial_push = cfg.initial_push.clamp(-cfg.torque_limit, cfg.torque_limit);
        }
        Some(cfg)
    }

    /// `controller.nmpc_changes` resolved: (sample, configuration from that sample on), each
    /// configuration checked as `controller.nmpc` is.
    pub fn nmpc_schedule(&self) -> Result<Vec<(u64, NmpcConfig)>, ConfigError> {
        let changes = &self.controller.nmpc_changes;
        if changes.is_empty() {
            return Ok(Vec::new());
        }
        let Some(mut cfg) = self.nmpc_config() else {
            return Err(err(
                "controller.nmpc_changes".to_string(),
                "the scenario does not use the NMPC (no setpoints, catch_law is not nmpc)",
            ));
        };
        let mut out = Vec::with_capacity(changes.len());
        let mut last: Option<u64> = None;
        for (i, ch) in changes.iter().enumerate() {
            let prefix = format!("controller.nmpc_changes[{i}]");
            if !(ch.at.is_finite() && ch.at >= 0.0) {
                return Err(err(format!("{prefix}.at"), format!("{}: expected a time >= 0 [s]", ch.at)));
            }
            let k = (ch.at / self.ts).round() as u64;
            if last.is_some_and(|l| k <= l) {
                return Err(err(
                    format!("{prefix}.at"),
                    format!("{}: expected a sample after the previous change's", ch.at),
                ));
            }
            last = Some(k);
            cfg = ch.apply(&cfg);
            cfg.validate(&prefix)?;
            out.push((k, cfg));
        }
        Ok(out)
    }

    /// The resolved setpoint schedule (checked: finite, non-negative, increasing times;
    /// equilibria).
    pub fn setpoint_schedule(&self) -> Result<Vec<(f64, Target)>, ConfigError> {
        let params = self.plant.params();
        let mut out = Vec::with_capacity(self.setpoints.len());
        let mut last = f64::NEG_INFINITY;
        for (i, sp) in self.setpoints.iter().enumerate() {
            if !(sp.at.is_finite() && sp.at >= 0.0 && sp.at > last) {
                return Err(err(
                    format!("setpoints[{i}].at"),
                    format!(
                        "{}: expected a time >= 0 after the previous setpoint's",
                        sp.at
                    ),
                ));
            }
            last = sp.at;
            let t = sp
                .target
                .resolve(&params)
                .map_err(|m| err(format!("setpoints[{i}].target"), m))?;
            out.push((sp.at, t));
        }
        Ok(out)
    }
}
