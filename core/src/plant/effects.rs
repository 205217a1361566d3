//! Plant-only effects: what makes the simulated plant differ from the model the design and the
//! observer use (`plant.mismatch`), the actuator between the command and the joint
//! (`plant.actuator`), what the sensors deliver and when (`plant.sensing`), and random Gaussian
//! torque pulses (`random_pulses` of a scenario). All default to "none": a scenario without these
//! keys runs the plant exactly as before (the same code path, bit for bit).
//!
//! The conventions follow the RealAIGym double-pendulum benchmark (its `DoublePendulumPlant` and
//! `Simulator`), so `pendubot bench robustness` can run its protocol level for level:
//!
//! * link inertias `I1`, `I2` are about the joints; `m1r1` varies r1 at fixed m1 and I1, `m2r2`
//!   varies r2 at fixed m2 and I2, `m2` varies m2 at fixed r2 and I2 (θ derived as in
//!   [`crate::model::Params::from_links`]);
//! * friction added on each joint: `b·φ̇ + cf·atan(100 φ̇)` (either sign);
//! * motor inertia `Ir` with gear ratio `gr` adds `[[(gr²+1) Ir, −gr Ir], [−gr Ir, gr² Ir]]` to
//!   the inertia matrix;
//! * torque response: `τ = τ_prev + k (τ_des − τ_prev)`, then Gaussian torque noise, then the
//!   motor limit (`τ_prev` is the torque applied over the previous sample);
//! * measurement delay: the reading of sample k is the state of sample `k − ⌊delay/Ts⌋` (the
//!   initial state before that);
//! * Gaussian pulses `A exp(−(t − μ)²/(2σ²))` evaluated at the sample time and held over it.

use crate::error::ConfigError;
use crate::model::dynamics::{bias, inertia};
use crate::model::integrate::axpy;
use crate::model::{Params, State};
use crate::rng::Rng;
use serde::{Deserialize, Serialize};

use super::Joint;

fn err(path: impl Into<String>, message: impl Into<String>) -> ConfigError {
    ConfigError::new(path, message)
}

fn finite_in(key: &str, v: f64, lo: f64, hi: f64, what: &str) -> Result<(), ConfigError> {
    if v.is_finite() && v >= lo && v <= hi {
        Ok(())
    } else {
        Err(err(key, format!("{v}: expected {what} in [{lo}, {hi}]")))
    }
}

/// Plant-only deviations from the model (`plant.mismatch`): the controller, its design and the
/// observer keep the nominal model.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Mismatch {
    /// Factor on m1·r1 (r1 varied, m1 and I1 about the joint kept). Physical plants only.
    pub m1r1: f64,
    /// Factor on I1 about the joint (m1 r1² + inertia about the centre of mass). Physical only.
    pub i1: f64,
    /// Factor on m2·r2 (r2 varied, m2 and I2 about the joint kept): θ3 and θ5 scale with it.
    pub m2r2: f64,
    /// Factor on m2 (r2, l1 and I2 about the joint kept). Physical plants only.
    pub m2: f64,
    /// Factor on I2 about the joint (θ2).
    pub i2: f64,
    /// Factors on the lumped θ1..θ7 (applied after the physical factors).
    pub theta_scale: [f64; 7],
    /// Offsets added to θ1..θ7 (after the factors).
    pub theta_offset: [f64; 7],
    /// Viscous friction added on each joint [N·m·s/rad] (either sign).
    pub viscous: [f64; 2],
    /// Coulomb friction added on each joint, `cf·atan(100 φ̇)` [N·m] (either sign).
    pub coulomb: [f64; 2],
    /// Motor inertia Ir [kg·m²].
    pub motor_inertia: f64,
    /// Gear ratio of the motor inertia term.
    pub gear_ratio: f64,
}

impl Default for Mismatch {
    fn default() -> Self {
        Self {
            m1r1: 1.0,
            i1: 1.0,
            m2r2: 1.0,
            m2: 1.0,
            i2: 1.0,
            theta_scale: [1.0; 7],
            theta_offset: [0.0; 7],
            viscous: [0.0; 2],
            coulomb: [0.0; 2],
            motor_inertia: 0.0,
            gear_ratio: 6.0,
        }
    }
}

/// What the physical factors need from a plant given by links: `(m1 r1, I1 about the joint, m2,
/// l1)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkSplit {
    pub m1r1: f64,
    pub i1_joint: f64,
    pub m2: f64,
    pub l1: f64,
}

impl Mismatch {
    pub fn is_none(&self) -> bool {
        *self == Self::default()
    }

    /// Whether the inertia matrix or friction of the true plant has extra terms.
    fn has_extra_terms(&self) -> bool {
        self.viscous != [0.0; 2] || self.coulomb != [0.0; 2] || self.motor_inertia != 0.0
    }

    /// Checks the values (keys relative to `plant.mismatch`); `split` is None for a θ plant,
    /// which cannot take the factors that need the link masses.
    pub fn check(&self, split: Option<&LinkSplit>) -> Result<(), ConfigError> {
        for (key, v) in [
            ("m1r1", self.m1r1),
            ("i1", self.i1),
            ("m2r2", self.m2r2),
            ("m2", self.m2),
            ("i2", self.i2),
        ] {
            finite_in(key, v, 0.1, 10.0, "a factor")?;
            if split.is_none() && v != 1.0 && matches!(key, "m1r1" | "i1" | "m2") {
                return Err(err(
                    key,
                    format!("{v}: needs a plant given by physical links (a theta plant does not separate m1 r1, I1 and m2 from l1); use theta_scale"),
                ));
            }
        }
        for i in 0..7 {
            finite_in(
                &format!("theta_scale[{i}]"),
                self.theta_scale[i],
                0.0,
                10.0,
                "a factor",
            )?;
            finite_in(
                &format!("theta_offset[{i}]"),
                self.theta_offset[i],
                -10.0,
                10.0,
                "an offset",
            )?;
        }
        for j in 0..2 {
            finite_in(
                &format!("viscous[{j}]"),
                self.viscous[j],
                -10.0,
                10.0,
                "a coefficient [N·m·s/rad]",
            )?;
            finite_in(
                &format!("coulomb[{j}]"),
                self.coulomb[j],
                -10.0,
                10.0,
                "a torque [N·m]",
            )?;
        }
        finite_in(
            "motor_inertia",
            self.motor_inertia,
            0.0,
            1.0,
            "an inertia [kg·m²]",
        )?;
        finite_in("gear_ratio", self.gear_ratio, 0.0, 1000.0, "a ratio")?;
        Ok(())
    }

    /// The θ of the true plant from the nominal `p` (and the link data of a physical plant).
    pub fn apply(&self, p: &Params, split: Option<&LinkSplit>) -> Params {
        let mut q = *p;
        let t = &mut q.theta;
        if let Some(s) = split {
            // r1 scaled at fixed m1 and I1 about the joint: only the gravity moment changes.
            t[3] += (self.m1r1 - 1.0) * s.m1r1;
            t[0] += (self.i1 - 1.0) * s.i1_joint;
            // m2 scaled at fixed r2, l1 and I2 about the joint.
            let k = self.m2 - 1.0;
            t[0] += k * s.m2 * s.l1 * s.l1;
            t[3] += k * s.m2 * s.l1;
            t[2] *= self.m2;
            t[4] *= self.m2;
        }
        t[2] *= self.m2r2;
        t[4] *= self.m2r2;
        t[1] *= self.i2;
        for i in 0..7 {
            t[i] = t[i] * self.theta_scale[i] + self.theta_offset[i];
        }
        q
    }
}

/// The actuator between the command and the joint (`plant.actuator`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Actuator {
    /// Actuation delay [s]: the command of sample k is applied at sample `k + round(delay/Ts)`
    /// (0 before the first arrives).
    pub delay: f64,
    /// Standard deviation of Gaussian noise on the applied torque [N·m].
    pub torque_noise_std: f64,
    /// Torque response k: `τ = τ_prev + k (τ_des − τ_prev)` (1 = perfect).
    pub response: f64,
}

impl Default for Actuator {
    fn default() -> Self {
        Self {
            delay: 0.0,
            torque_noise_std: 0.0,
            response: 1.0,
        }
    }
}

impl Actuator {
    pub fn is_none(&self) -> bool {
        *self == Self::default()
    }
    pub fn check(&self) -> Result<(), ConfigError> {
        finite_in("delay", self.delay, 0.0, 1.0, "a delay [s]")?;
        finite_in(
            "torque_noise_std",
            self.torque_noise_std,
            0.0,
            100.0,
            "a standard deviation [N·m]",
        )?;
        finite_in("response", self.response, 0.01, 2.0, "a response factor")
    }
}

/// What the sensors deliver (`plant.sensing`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct Sensing {
    /// Measurement delay of positions and velocities [s]: the reading of sample k is the state
    /// of sample `k − ⌊delay/Ts⌋`.
    pub delay: f64,
    /// The rig measures the joint velocities and the controller uses them directly (a
    /// pass-through observer replaces `controller.observer`; offline simulator and benches).
    pub measured_velocity: bool,
    /// Standard deviation of Gaussian noise on the velocities the controller uses [rad/s]: on
    /// the measured velocities with `measured_velocity`, else on the observer's estimate.
    pub velocity_noise_std: f64,
}

impl Sensing {
    pub fn is_none(&self) -> bool {
        *self == Self::default()
    }
    pub fn check(&self) -> Result<(), ConfigError> {
        finite_in("delay", self.delay, 0.0, 1.0, "a delay [s]")?;
        finite_in(
            "velocity_noise_std",
            self.velocity_noise_std,
            0.0,
            100.0,
            "a standard deviation [rad/s]",
        )
    }
}

/// Random Gaussian torque pulses (a scenario's `random_pulses`), drawn from the scenario seed
/// the way the benchmark draws them: `2·per_joint` centres, the first at `min_spacing +
/// U·w`, each next `min_spacing + U·w` later with `w = (duration − (n+1)·min_spacing)/n`,
/// shuffled between the joints; σ uniform in `sigma`; |A| uniform in `amplitude`, random sign.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RandomPulses {
    pub per_joint: u32,
    /// Shortest distance between two centres [s].
    pub min_spacing: f64,
    /// Range of σ [s].
    pub sigma: [f64; 2],
    /// Range of |A| [N·m].
    pub amplitude: [f64; 2],
}

impl Default for RandomPulses {
    fn default() -> Self {
        Self {
            per_joint: 3,
            min_spacing: 1.0,
            sigma: [0.05, 0.1],
            amplitude: [0.5, 5.0],
        }
    }
}

/// One Gaussian torque pulse `amplitude·exp(−(t − centre)²/(2σ²))` on a joint.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GaussPulse {
    pub centre: f64,
    pub joint: Joint,
    pub amplitude: f64,
    pub sigma: f64,
}

impl GaussPulse {
    #[inline]
    pub fn at(&self, t: f64) -> f64 {
        let d = t - self.centre;
        if d.abs() > 8.0 * self.sigma {
            0.0
        } else {
            self.amplitude * (-d * d / (2.0 * self.sigma * self.sigma)).exp()
        }
    }
}

impl RandomPulses {
    pub fn check(&self, duration: f64) -> Result<(), ConfigError> {
        if !(1..=100).contains(&self.per_joint) {
            return Err(err(
                "per_joint",
                format!("{}: expected 1..=100 pulses per joint", self.per_joint),
            ));
        }
        finite_in("min_spacing", self.min_spacing, 0.0, 3600.0, "a time [s]")?;
        let n = 2.0 * self.per_joint as f64;
        if (n + 1.0) * self.min_spacing > duration {
            return Err(err(
                "min_spacing",
                format!(
                    "{}: {} pulses {} s apart do not fit in the {duration} s run",
                    self.min_spacing, n, self.min_spacing
                ),
            ));
        }
        for (key, r, what) in [
            ("sigma", self.sigma, "a width [s]"),
            ("amplitude", self.amplitude, "an amplitude [N·m]"),
        ] {
            if !(r[0].is_finite() && r[1].is_finite() && r[0] > 0.0 && r[0] <= r[1] && r[1] <= 100.0)
            {
                return Err(err(
                    key,
                    format!("{r:?}: expected [lo, hi] with 0 < lo <= hi <= 100 ({what})"),
                ));
            }
        }
        Ok(())
    }

    /// The pulses of a run of `duration` s with `seed`.
    pub fn draw(&self, duration: f64, seed: u64) -> Vec<GaussPulse> {
        let mut rng = Rng::new(seed ^ 0x5EED_0F_9A55_CAFE);
        let n = 2 * self.per_joint as usize;
        let wiggle = (duration - (n as f64 + 1.0) * self.min_spacing) / n as f64;
        let mut mu = Vec::with_capacity(n);
        let mut last = 0.0;
        for _ in 0..n {
            last += self.min_spacing + rng.uniform() * wiggle;
            mu.push(last);
        }
        // Fisher–Yates shuffle: which joint each centre goes to.
        for i in (1..n).rev() {
            let j = (rng.next_u64() % (i as u64 + 1)) as usize;
            mu.swap(i, j);
        }
        mu.into_iter()
            .enumerate()
            .map(|(i, centre)| {
                let sigma = rng.range(self.sigma[0], self.sigma[1]);
                let a = rng.range(self.amplitude[0], self.amplitude[1]);
                let sign = if rng.uniform() < 0.5 { -1.0 } else { 1.0 };
                GaussPulse {
                    centre,
                    joint: if i < self.per_joint as usize {
                        Joint::Shoulder
                    } else {
                        Joint::Elbow
                    },
                    amplitude: sign * a,
                    sigma,
                }
            })
            .collect()
    }
}

/// The true plant's extra dynamics terms (motor inertia, added friction) beyond θ.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExtraTerms {
    pub n_add: (f64, f64, f64),
    pub viscous: [f64; 2],
    pub coulomb: [f64; 2],
}

impl ExtraTerms {
    pub fn of(m: &Mismatch) -> Option<Self> {
        if !m.has_extra_terms() {
            return None;
        }
        let (ir, gr) = (m.motor_inertia, m.gear_ratio);
        Some(Self {
            n_add: ((gr * gr + 1.0) * ir, -gr * ir, gr * gr * ir),
            viscous: m.viscous,
            coulomb: m.coulomb,
        })
    }

    #[inline]
    fn derivative(&self, p: &Params, x: &State, u: f64, tau_d: [f64; 2]) -> State {
        let (mut n11, mut n12, mut n22) = inertia(p, x[2]);
        n11 += self.n_add.0;
        n12 += self.n_add.1;
        n22 += self.n_add.2;
        let h = bias(p, x);
        let f1 = self.viscous[0] * x[1] + self.coulomb[0] * (100.0 * x[1]).atan();
        let f2 = self.viscous[1] * x[3] + self.coulomb[1] * (100.0 * x[3]).atan();
        let r1 = u + tau_d[0] - h[0] - f1;
        let r2 = tau_d[1] - h[1] - f2;
        let det = n11 * n22 - n12 * n12;
        [
            x[1],
            (n22 * r1 - n12 * r2) / det,
            x[3],
            (n11 * r2 - n12 * r1) / det,
        ]
    }

    /// One RK4 step of the true plant (input held over `h`).
    #[inline]
    pub fn rk4_step(&self, p: &Params, x: &State, u: f64, tau_d: [f64; 2], h: f64) -> State {
        let k1 = self.derivative(p, x, u, tau_d);
        let k2 = self.derivative(p, &axpy(x, 0.5 * h, &k1), u, tau_d);
        let k3 = self.derivative(p, &axpy(x, 0.5 * h, &k2), u, tau_d);
        let k4 = self.derivative(p, &axpy(x, h, &k3), u, tau_d);
        let mut out = *x;
        for i in 0..4 {
            out[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        }
        out
    }
}

/// Whole samples of a delay (`⌊delay/Ts⌋`, robust to the rounding of levels like 0.006/0.002).
pub fn delay_samples(delay: f64, ts: f64) -> usize {
    if delay <= 0.0 {
        0
    } else {
        (delay / ts + 1e-9).floor() as usize
    }
}

/// A fixed-capacity history (allocation only at construction).
#[derive(Debug, Clone)]
pub struct Ring<T: Copy> {
    buf: Vec<T>,
    head: usize,
}

impl<T: Copy> Ring<T> {
    /// A ring holding the last `n + 1` values, all `fill` at start.
    pub fn new(n: usize, fill: T) -> Self {
        Self {
            buf: vec![fill; n + 1],
            head: 0,
        }
    }
    #[inline]
    pub fn push(&mut self, v: T) {
        self.head = (self.head + 1) % self.buf.len();
        self.buf[self.head] = v;
    }
    /// The value pushed `n` pushes ago (the ring's length − 1 at most).
    #[inline]
    pub fn back(&self, n: usize) -> T {
        let len = self.buf.len();
        self.buf[(self.head + len - n.min(len - 1)) % len]
    }
}
