//! The simulated plant: the core model integrated with RK4, encoders with quantization, noise
//! and offset faults, and scheduled disturbances. Torque saturation is applied here too because
//! it is what the motor amplifier does; the DDS driver adds its own safety layer on top.

use crate::error::ConfigError;
use crate::model::integrate::rk4_step;
use crate::model::{Params, State};
use crate::rng::Rng;
use serde::{Deserialize, Serialize};
use std::f64::consts::TAU;

pub mod effects;
pub use effects::{Actuator, GaussPulse, Mismatch, RandomPulses, Sensing};
use effects::{delay_samples, ExtraTerms, Ring};

/// Which joint a disturbance acts on (1 = shoulder, 2 = elbow).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(try_from = "u8", into = "u8")]
pub enum Joint {
    Shoulder,
    Elbow,
}

impl Joint {
    pub fn index(self) -> usize {
        match self {
            Self::Shoulder => 0,
            Self::Elbow => 1,
        }
    }
}

impl TryFrom<u8> for Joint {
    type Error = ConfigError;
    fn try_from(j: u8) -> Result<Self, ConfigError> {
        match j {
            1 => Ok(Self::Shoulder),
            2 => Ok(Self::Elbow),
            _ => Err(ConfigError::value(format!(
                "joint {j}: expected 1 (shoulder) or 2 (elbow)"
            ))),
        }
    }
}

impl From<Joint> for u8 {
    fn from(j: Joint) -> u8 {
        j.index() as u8 + 1
    }
}

/// A disturbance applied at a scheduled time.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Disturbance {
    /// External torque `torque` [N·m] on `joint` for `duration` [s] from `at` [s].
    TorquePulse {
        at: f64,
        joint: Joint,
        torque: f64,
        duration: f64,
    },
    /// Instantaneous change of the joint velocity by `delta` [rad/s].
    VelocityKick { at: f64, joint: Joint, delta: f64 },
    /// Encoder miscount: the reading of `joint` jumps by `counts` and stays wrong until a
    /// calibration re-zeroes the angles.
    EncoderOffset { at: f64, joint: Joint, counts: i64 },
    /// Sets the standard deviation of the additive Gaussian angle noise [rad] (0 = off).
    SensorNoise { at: f64, std: f64 },
}

impl Disturbance {
    pub fn at(&self) -> f64 {
        match *self {
            Self::TorquePulse { at, .. }
            | Self::VelocityKick { at, .. }
            | Self::EncoderOffset { at, .. }
            | Self::SensorNoise { at, .. } => at,
        }
    }
    pub fn check(&self) -> Result<(), ConfigError> {
        let at = self.at();
        if !(at.is_finite() && at >= 0.0) {
            return Err(ConfigError::new(
                "at",
                format!("{at}: expected a time >= 0 [s]"),
            ));
        }
        match *self {
            Self::TorquePulse {
                torque, duration, ..
            } => {
                if !torque.is_finite() || torque.abs() > 100.0 {
                    return Err(ConfigError::new(
                        "torque",
                        format!("{torque}: expected |torque| <= 100 N·m"),
                    ));
                }
                if !(duration.is_finite() && duration > 0.0 && duration <= 10.0) {
                    return Err(ConfigError::new(
                        "duration",
                        format!("{duration}: expected 0 < duration <= 10 s"),
                    ));
                }
            }
            Self::VelocityKick { delta, .. } => {
                if !delta.is_finite() || delta.abs() > 50.0 {
                    return Err(ConfigError::new(
                        "delta",
                        format!("{delta}: expected |delta| <= 50 rad/s"),
                    ));
                }
            }
            Self::EncoderOffset { counts, .. } => {
                if counts == 0 || counts.abs() > 1_000_000 {
                    return Err(ConfigError::new(
                        "counts",
                        format!("{counts}: expected a non-zero miscount, |counts| <= 1e6"),
                    ));
                }
            }
            Self::SensorNoise { std, .. } => {
                if !(std.is_finite() && (0.0..=0.5).contains(&std)) {
                    return Err(ConfigError::new(
                        "std",
                        format!("{std}: expected 0 <= std <= 0.5 rad"),
                    ));
                }
            }
        }
        Ok(())
    }
}

/// Sensor and actuator properties of the simulated rig.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RigConfig {
    /// Encoder counts per revolution (quadrature); 0 disables quantization.
    pub counts_per_rev: u32,
    /// Standard deviation of additive Gaussian angle noise at start [rad].
    pub noise_std: f64,
    /// Motor torque limit [N·m].
    pub torque_limit: f64,
}

impl Default for RigConfig {
    fn default() -> Self {
        Self {
            counts_per_rev: 5000,
            noise_std: 0.0,
            torque_limit: 10.0,
        }
    }
}

impl RigConfig {
    pub fn check(&self) -> Result<(), ConfigError> {
        if !(self.noise_std.is_finite() && (0.0..=0.5).contains(&self.noise_std)) {
            return Err(ConfigError::new(
                "noise_std",
                format!("{}: expected 0 <= noise_std <= 0.5 rad", self.noise_std),
            ));
        }
        if !(self.torque_limit.is_finite() && self.torque_limit > 0.0) {
            return Err(ConfigError::new(
                "torque_limit",
                format!("{}: expected a limit > 0 N·m", self.torque_limit),
            ));
        }
        Ok(())
    }
    /// Angle of one count [rad] (0 when quantization is off).
    pub fn resolution(&self) -> f64 {
        if self.counts_per_rev == 0 {
            0.0
        } else {
            TAU / self.counts_per_rev as f64
        }
    }
}

/// The simulated Pendubot.
#[derive(Debug, Clone)]
pub struct SimulatedPlant {
    pub params: Params,
    pub rig: RigConfig,
    ts: f64,
    x: State,
    step: u64,
    disturbances: Vec<Disturbance>,
    next_disturbance: usize,
    active_pulses: Vec<(f64, usize, f64)>,
    encoder_offset: [f64; 2],
    noise_std: f64,
    rng: Rng,
    /// Plant-only effects ([`effects`]); None: the nominal plant (the original code path).
    effects: Option<Box<Effects>>,
}

/// The state of the plant-only effects of a [`SimulatedPlant`].
#[derive(Debug, Clone)]
struct Effects {
    extra: Option<ExtraTerms>,
    actuator: Actuator,
    /// Commands waiting for the actuation delay (None without one).
    commands: Option<Ring<f64>>,
    actuation_delay: usize,
    tau_prev: f64,
    torque_rng: Rng,
    sensing: Sensing,
    /// True states of the last samples (None without a measurement delay).
    history: Option<Ring<State>>,
    measurement_delay: usize,
    velocity_rng: Rng,
    pulses: Vec<GaussPulse>,
}

impl SimulatedPlant {
    pub fn new(
        params: Params,
        rig: RigConfig,
        ts: f64,
        x0: State,
        mut disturbances: Vec<Disturbance>,
        seed: u64,
    ) -> Self {
        disturbances.sort_by(|a, b| a.at().total_cmp(&b.at()));
        Self {
            params,
            rig,
            ts,
            x: x0,
            step: 0,
            active_pulses: Vec::with_capacity(disturbances.len()),
            disturbances,
            next_disturbance: 0,
            encoder_offset: [0.0; 2],
            noise_std: rig.noise_std,
            rng: Rng::new(seed),
            effects: None,
        }
    }

    /// Adds the plant-only effects: `true_params` replaces the model the plant integrates (see
    /// [`Mismatch::apply`]), with the extra terms of `mismatch`, the actuator, the sensing and
    /// Gaussian pulses. Nothing changes when all are "none".
    pub fn with_effects(
        mut self,
        true_params: Params,
        mismatch: &Mismatch,
        actuator: Actuator,
        sensing: Sensing,
        pulses: Vec<GaussPulse>,
        seed: u64,
    ) -> Self {
        let nothing = true_params == self.params
            && mismatch.is_none()
            && actuator.is_none()
            && sensing.is_none()
            && pulses.is_empty();
        if nothing {
            return self;
        }
        self.params = true_params;
        let actuation_delay = delay_samples(actuator.delay, self.ts);
        let measurement_delay = delay_samples(sensing.delay, self.ts);
        self.effects = Some(Box::new(Effects {
            extra: ExtraTerms::of(mismatch),
            actuator,
            commands: (actuation_delay > 0).then(|| Ring::new(actuation_delay, 0.0)),
            actuation_delay,
            tau_prev: 0.0,
            torque_rng: Rng::new(seed ^ 0x7041_u64.rotate_left(40)),
            sensing,
            history: (measurement_delay > 0).then(|| Ring::new(measurement_delay, self.x)),
            measurement_delay,
            velocity_rng: Rng::new(seed ^ 0x7E10_u64.rotate_left(48)),
            pulses,
        }));
        self
    }

    /// The true state the sensors report at this sample (delayed by `plant.sensing.delay`).
    fn sensed_state(&self) -> State {
        match self.effects.as_deref() {
            Some(Effects {
                history: Some(h),
                measurement_delay,
                ..
            }) => h.back(*measurement_delay),
            _ => self.x,
        }
    }

    /// Measured joint velocities (`[φ̇1, φ̇2]`, delayed, with `plant.sensing.velocity_noise_std`
    /// when the rig measures velocities) for a pass-through velocity feed.
    pub fn measure_velocities(&mut self) -> [f64; 2] {
        let x = self.sensed_state();
        let mut v = [x[1], x[3]];
        if let Some(e) = self.effects.as_deref_mut() {
            let s = e.sensing.velocity_noise_std;
            if s > 0.0 && e.sensing.measured_velocity {
                for vj in v.iter_mut() {
                    *vj += s * e.velocity_rng.normal();
                }
            }
        }
        v
    }

    /// The Gaussian pulses acting on this plant.
    pub fn pulses(&self) -> &[GaussPulse] {
        self.effects.as_deref().map_or(&[], |e| e.pulses.as_slice())
    }
    /// True state.
    pub fn state(&self) -> State {
        self.x
    }
    /// Simulated time [s].
    pub fn time(&self) -> f64 {
        self.step as f64 * self.ts
    }
    pub fn steps(&self) -> u64 {
        self.step
    }
    pub fn sample_time(&self) -> f64 {
        self.ts
    }
    /// Encoder reading of both joints now: quantized, with offset faults and noise.
    pub fn measure(&mut self) -> [f64; 2] {
        // Disturbances due now act on this sample's reading too (encoder faults, noise level).
        self.apply_due_disturbances();
        let res = self.rig.resolution();
        let xs = self.sensed_state();
        let mut y = [xs[0], xs[2]];
        for (j, yj) in y.iter_mut().enumerate() {
            if res > 0.0 {
                *yj = (*yj / res).floor() * res;
            }
            *yj += self.encoder_offset[j];
            if self.noise_std > 0.0 {
                *yj += self.noise_std * self.rng.normal();
            }
        }
        y
    }
    /// Schedules a disturbance (e.g. requested at run time); one whose time has passed fires
    /// at the next sample.
    pub fn schedule(&mut self, d: Disturbance) {
        let pending = &self.disturbances[self.next_disturbance..];
        let pos = pending.partition_point(|p| p.at() <= d.at());
        self.disturbances.insert(self.next_disturbance + pos, d);
    }

    /// Saturates a torque command to the motor limit.
    #[inline]
    pub fn saturate(&self, u: f64) -> f64 {
        u.clamp(-self.rig.torque_limit, self.rig.torque_limit)
    }
    /// Disturbances due at the current sample that have not fired yet are applied (idempotent
    /// within a sample); returns how many fired.
    fn apply_due_disturbances(&mut self) -> usize {
        let t = self.time() + 0.5 * self.ts;
        let mut fired = 0;
        while let Some(d) = self.disturbances.get(self.next_disturbance).copied() {
            if d.at() > t {
                break;
            }
            self.next_disturbance += 1;
            fired += 1;
            match d {
                Disturbance::TorquePulse {
                    joint,
                    torque,
                    duration,
                    at,
                } => {
                    self.active_pulses
                        .push((at + duration, joint.index(), torque));
                }
                Disturbance::VelocityKick { joint, delta, .. } => {
                    self.x[2 * joint.index() + 1] += delta;
                }
                Disturbance::EncoderOffset { joint, counts, .. } => {
                    let res = if self.rig.resolution() > 0.0 {
                        self.rig.resolution()
                    } else {
                        TAU / 5000.0
                    };
                    self.encoder_offset[joint.index()] += counts as f64 * res;
                }
                Disturbance::SensorNoise { std, .. } => self.noise_std = std,
            }
        }
        fired
    }
    /// Advances one sample with shoulder torque `u` (saturated here) held constant.
    /// Returns the torque actually applied.
    pub fn advance(&mut self, u: f64) -> f64 {
        self.apply_due_disturbances();
        let t = self.time();
        let mut tau_d = [0.0; 2];
        self.active_pulses.retain(|&(end, _, _)| end > t + 1e-12);
        for &(_, j, torque) in &self.active_pulses {
            tau_d[j] += torque;
        }
        let mut applied = if u.is_finite() { self.saturate(u) } else { 0.0 };
        if let Some(e) = self.effects.as_deref_mut() {
            let cmd = match e.commands.as_mut() {
                Some(q) => {
                    q.push(applied);
                    q.back(e.actuation_delay)
                }
                None => applied,
            };
            let mut tau = e.tau_prev + e.actuator.response * (cmd - e.tau_prev);
            if e.actuator.torque_noise_std > 0.0 {
                tau += e.actuator.torque_noise_std * e.torque_rng.normal();
            }
            let limit = self.rig.torque_limit;
            applied = tau.clamp(-limit, limit);
            e.tau_prev = applied;
            for p in &e.pulses {
                tau_d[p.joint.index()] += p.at(t);
            }
            self.x = match &e.extra {
                Some(extra) => extra.rk4_step(&self.params, &self.x, applied, tau_d, self.ts),
                None => rk4_step(&self.params, &self.x, applied, tau_d, self.ts),
            };
            if let Some(h) = e.history.as_mut() {
                h.push(self.x);
            }
        } else {
            self.x = rk4_step(&self.params, &self.x, applied, tau_d, self.ts);
        }
        self.step += 1;
        applied
    }
}
