//! State observers: estimate the velocities from the two encoder angles (SPEC §5).
//!
//! Every observer implements [`Observer`]; the offline simulator and the observer node build the
//! same implementation from [`ObserverConfig`] and run it once per sample at the loop rate:
//!
//! | kind | file | estimates from |
//! | --- | --- | --- |
//! | `finite_difference` (default) | [`finite_difference`] | seed 002's filtered difference |
//! | `high_gain` | [`high_gain`] | HGO, linear or with the model term (seed 000 §4.2) |
//! | `sliding_mode` | [`sliding_mode`] | SMO with the model term, optional boundary layer (seed 000 §4.3) |
//! | `luenberger` | [`luenberger`] | full-order observer on the linearization, poles placed (seed 001 §3.3) |
//! | `luenberger_reduced` (alias `reduced_luenberger`) | [`luenberger`] | reduced-order (velocity) observer on the linearization |
//! | `ekf` (alias `lqg`) | [`ekf`] | extended Kalman filter on the nonlinear model (seeds 001, 003) |
//! | `mhe` (alias `moving_horizon`) | [`mhe`] | the NMHE of seed 004 at Ts_mhe, model prediction between its steps |
//!
//! Model-based observers take the torque applied over the previous sample (`u_prev`) and the
//! plant parameters ([`ObserverConfig::build`]); none allocates in `update`.
//!
//! **LQG.** The catch laws act on whatever the configured observer estimates, so LQR on the
//! Kalman estimate (seed 003) is selected by `controller.observer: { kind: ekf }` (or its alias
//! `lqg`; [`ObserverConfig::lqg`] is the same preset in code).

pub mod ekf;
pub mod finite_difference;
pub mod high_gain;
pub mod luenberger;
pub mod mhe;
pub mod sliding_mode;

pub use ekf::{Ekf, EkfNoise};
pub use finite_difference::FiniteDifference;
pub use high_gain::{HgoStart, HighGain, HighGainGains};
pub use luenberger::{Luenberger, LuenbergerReduced};
pub use mhe::MovingHorizon;
pub use sliding_mode::{SlidingMode, SlidingModeGains};

use crate::error::ConfigError;
use crate::model::{Equilibrium, Params, State};
use crate::mpc::{ArrivalCost, NmheConfig, QpSolverKind};
use serde::{Deserialize, Serialize};

/// An observer of the Pendubot state from angle measurements.
pub trait Observer: Send {
    /// Short name for reports.
    fn name(&self) -> &'static str;
    /// Starts from the first measurement (velocities unknown).
    fn reset(&mut self, y: [f64; 2]);
    /// Starts from a known state (used where the estimate is known to have converged, e.g. the
    /// basin estimate that models a catch following a throw). `x` is taken as the state one
    /// sample before the measurement of the next `update` (the finite difference's reading).
    fn initialize(&mut self, x: &State, ts: f64);
    /// Sample k: angle measurement `y(k)` and the torque applied over the previous sample
    /// `u_prev = u(k−1)` (for model-based observers). Returns x̂(k).
    fn update(&mut self, y: [f64; 2], u_prev: f64) -> State;
    /// The angle reference changed by `delta` (calibration re-zero): shift the internal angles so
    /// the velocity estimate is not disturbed.
    fn shift_angles(&mut self, delta: [f64; 2]);
    /// New gains of the same kind at run time (a live parameter change), keeping the estimate:
    /// `cfg` has passed [`ObserverConfig::check`]. Returns false when this observer cannot
    /// change them live (the default; then the change is refused before it reaches the loop —
    /// see [`ObserverConfig::retunable`]). Must not allocate (it runs on the loop path).
    fn retune(&mut self, _cfg: &ObserverConfig, _ts: f64) -> bool {
        false
    }
}

/// Observer selection in configuration (`controller.observer`, selected by `kind`).
///
/// Defaults are tuned for the P-1 at Ts = 0.5 ms with 5000-count encoders (see each field).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum ObserverConfig {
    /// Seed 002's filtered finite difference with pole ω [rad/s].
    FiniteDifference {
        #[serde(default = "default_fd_pole")]
        pole: f64,
    },
    /// High-gain observer ([`high_gain`]).
    HighGain {
        /// ε (default 0.01: error poles at λ/ε with λ² + h_p λ + h_v = 0, a double pole at
        /// 100 rad/s with the default h).
        #[serde(default = "default_hgo_epsilon")]
        epsilon: f64,
        /// h_p per joint, > 0 (default 2).
        #[serde(default = "default_hgo_hp")]
        h_p: [f64; 2],
        /// h_v per joint, > 0 (default 1).
        #[serde(default = "default_hgo_hv")]
        h_v: [f64; 2],
        /// Use the model acceleration φ̂ (default true); false: the linear, decoupled form.
        #[serde(default = "default_true")]
        model_term: bool,
        /// Start at the measured angles (`measured`, default) or at 0 (`zero`, shows peaking).
        #[serde(default)]
        start: HgoStart,
        /// Saturation of the velocity estimate [rad/s] against peaking: `auto` (default) — the
        /// design's limit, its `observer_velocity_margin` times the fastest joint speed of its
        /// throws' nominals (no limit where no design gives one); a number [rad/s]; `null` for
        /// none.
        #[serde(default)]
        velocity_limit: VelocityLimit,
        /// Minimum RK4 sub-steps per sample (default 1; raised automatically for small ε).
        #[serde(default = "default_one")]
        substeps: u32,
    },
    /// Sliding-mode observer ([`sliding_mode`]).
    SlidingMode {
        /// Γ1 per joint [1/s] (default 20).
        #[serde(default = "default_smo_gamma1")]
        gamma1: [f64; 2],
        /// Γ2 per joint [1/s²] (default 100).
        #[serde(default = "default_smo_gamma2")]
        gamma2: [f64; 2],
        /// Λ1 per joint [rad/s], must exceed the velocity error (default 10).
        #[serde(default = "default_smo_lambda1")]
        lambda1: [f64; 2],
        /// Λ2 per joint [rad/s²]; Λ2/Λ1 is the sliding convergence rate (default 500: 50 /s).
        #[serde(default = "default_smo_lambda2")]
        lambda2: [f64; 2],
        /// Boundary-layer width φ [rad] (default 0.02); 0: discontinuous sign function.
        #[serde(default = "default_smo_layer")]
        boundary_layer: f64,
        /// Minimum Euler sub-steps per sample (default 4).
        #[serde(default = "default_smo_substeps")]
        substeps: u32,
    },
    /// Full-order Luenberger observer on the linearization at `equilibrium` ([`luenberger`]).
    Luenberger {
        /// Linearization point (default `upright`).
        #[serde(default = "default_equilibrium")]
        equilibrium: Equilibrium,
        /// Natural frequency ω of each joint's error poles [rad/s] (default 100).
        #[serde(default = "default_luenberger_omega")]
        omega: [f64; 2],
        /// Damping ζ of each joint's error poles (default 1: a double real pole).
        #[serde(default = "default_luenberger_zeta")]
        zeta: [f64; 2],
    },
    /// Reduced-order Luenberger observer of the velocities ([`luenberger`]).
    #[serde(alias = "reduced_luenberger")]
    LuenbergerReduced {
        /// Linearization point (default `upright`).
        #[serde(default = "default_equilibrium")]
        equilibrium: Equilibrium,
        /// Pole of each joint's velocity error [rad/s] (default 100).
        #[serde(default = "default_luenberger_omega")]
        omega: [f64; 2],
    },
    /// Extended Kalman filter ([`ekf`]); with the catch law κ_u this is the LQG catch.
    #[serde(alias = "lqg")]
    Ekf {
        /// Acceleration noise spectral density per joint [(rad/s²)²·s] (default 0.01: a
        /// bandwidth of ≈ 110 rad/s with the default quantization).
        #[serde(default = "default_ekf_q")]
        process_noise: [f64; 2],
        /// Encoder counts per revolution for the quantization noise Δ²/12 (default 5000).
        #[serde(default = "default_ekf_counts")]
        counts_per_rev: u32,
        /// Additional white angle noise σ [rad] (default 0).
        #[serde(default)]
        measurement_noise_std: f64,
        /// Velocity standard deviation at the first measurement [rad/s] (default 5).
        #[serde(default = "default_ekf_v0")]
        initial_velocity_std: f64,
    },
    /// Nonlinear moving-horizon estimation ([`mhe`], seed 004's NMHE by real-time iteration);
    /// the keys are those of [`NmheConfig`] with its defaults (window 50 × 10 ms).
    #[serde(alias = "moving_horizon")]
    Mhe {
        /// Intervals in the window (default 50).
        #[serde(default = "default_mhe_horizon")]
        horizon: usize,
        /// Window step Ts_mhe [s] (default 0.01); rounded to a whole number of loop samples.
        #[serde(default = "default_mhe_ts")]
        ts: f64,
        /// Weights of the angle residuals (default [3, 3], seed 004's Q_E).
        #[serde(default = "default_mhe_q_meas")]
        q_meas: [f64; 2],
        /// Weight of the input deviation (default 1e-3, seed 004's R_E).
        #[serde(default = "default_mhe_r_input")]
        r_input: f64,
        /// Arrival cost (default `{kind: ekf}`; `{kind: none}` is seed 004's).
        #[serde(default)]
        arrival: ArrivalCost,
        /// Box on the estimated input [N·m] (default 20).
        #[serde(default = "default_mhe_torque_bound")]
        torque_bound: f64,
        /// Box on the estimated velocities [rad/s] (default 60).
        #[serde(default = "default_mhe_velocity_bound")]
        velocity_bound: f64,
        /// QP solver (default `riccati`; `clarabel` is the reference).
        #[serde(default)]
        qp_solver: QpSolverKind,
    },
}

/// `name: Type = value;` → `fn name() -> Type { value }` (serde's `default = "name"`).
macro_rules! serde_defaults {
    ($($name:ident: $ty:ty = $value:expr;)*) => {
        $(fn $name() -> $ty { $value })*
    };
}

// serde defaults of the observer keys (documented on each field above).
serde_defaults! {
    default_mhe_horizon: usize = NmheConfig::default().horizon;
    default_mhe_ts: f64 = NmheConfig::default().ts;
    default_mhe_q_meas: [f64; 2] = NmheConfig::default().q_meas;
    default_mhe_r_input: f64 = NmheConfig::default().r_input;
    default_mhe_torque_bound: f64 = NmheConfig::default().torque_bound;
    default_mhe_velocity_bound: f64 = NmheConfig::default().velocity_bound;
    default_fd_pole: f64 = 100.0;
    default_true: bool = true;
    default_one: u32 = 1;
    default_hgo_epsilon: f64 = 0.01;
    default_hgo_hp: [f64; 2] = [2.0, 2.0];
    default_hgo_hv: [f64; 2] = [1.0, 1.0];
    default_smo_gamma1: [f64; 2] = [20.0, 20.0];
    default_smo_gamma2: [f64; 2] = [100.0, 100.0];
    default_smo_lambda1: [f64; 2] = [10.0, 10.0];
    default_smo_lambda2: [f64; 2] = [500.0, 500.0];
    default_smo_layer: f64 = 0.02;
    default_smo_substeps: u32 = 4;
    default_equilibrium: Equilibrium = Equilibrium::Upright;
    default_luenberger_omega: [f64; 2] = [100.0, 100.0];
    default_luenberger_zeta: [f64; 2] = [1.0, 1.0];
    default_ekf_q: [f64; 2] = [0.01, 0.01];
    default_ekf_counts: u32 = 5000;
    default_ekf_v0: f64 = 5.0;
}

/// The high-gain observer's saturation of its velocity estimate (`velocity_limit`): `auto`, a
/// number [rad/s] or `null`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum VelocityLimit {
    /// The limit the design derives from its throws (see [`ObserverConfig::HighGain`]); no limit
    /// where none is given ([`VelocityLimit::resolve`]).
    #[default]
    Auto,
    /// This limit [rad/s].
    Fixed(f64),
    /// No saturation.
    Off,
}

impl VelocityLimit {
    /// The limit in force, given the design's derived limit `auto` for [`VelocityLimit::Auto`].
    pub fn resolve(self, auto: Option<f64>) -> Option<f64> {
        match self {
            Self::Auto => auto,
            Self::Fixed(v) => Some(v),
            Self::Off => None,
        }
    }
}

impl From<Option<f64>> for VelocityLimit {
    fn from(v: Option<f64>) -> Self {
        v.map_or(Self::Off, Self::Fixed)
    }
}

impl Serialize for VelocityLimit {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            Self::Auto => s.serialize_str("auto"),
            Self::Fixed(v) => s.serialize_f64(*v),
            Self::Off => s.serialize_none(),
        }
    }
}

impl<'de> Deserialize<'de> for VelocityLimit {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        #[derive(Deserialize)]
        #[serde(untagged)]
        enum Raw {
            Number(f64),
            Word(String),
        }
        match Option::<Raw>::deserialize(d)? {
            None => Ok(Self::Off),
            Some(Raw::Number(v)) => Ok(Self::Fixed(v)),
            Some(Raw::Word(w)) if w == "auto" => Ok(Self::Auto),
            Some(Raw::Word(w)) => Err(serde::de::Error::custom(format!(
                "`{w}`: expected a velocity limit [rad/s], `auto` or null"
            ))),
        }
    }
}

/// The default is the model-based high-gain observer: on a recorded swing-up
/// (`pendubot bench observers`) its velocity error is 0.03–0.05× the finite difference's with no
/// lag, and the upright hold of experiment 3 needs 0.15 N·m RMS of torque instead of 0.63. The
/// seed's finite difference stays available (`{kind: finite_difference}`, the seed-002 scenarios).
impl Default for ObserverConfig {
    fn default() -> Self {
        Self::high_gain()
    }
}

type CheckResult = Result<(), ConfigError>;

fn positive(key: &str, v: f64, what: &str) -> CheckResult {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(ConfigError::new(key, format!("{v}: expected {what} > 0")))
    }
}

fn positive_pair(key: &str, v: [f64; 2], what: &str) -> CheckResult {
    for (i, x) in v.iter().enumerate() {
        positive(&format!("{key}[{i}]"), *x, what)?;
    }
    Ok(())
}

fn in_range(key: &str, v: f64, lo: f64, hi: f64, what: &str) -> CheckResult {
    if v.is_finite() && v >= lo && v <= hi {
        Ok(())
    } else {
        Err(ConfigError::new(
            key,
            format!("{v}: expected {what} in [{lo}, {hi}]"),
        ))
    }
}

fn substeps_ok(n: u32) -> CheckResult {
    if (1..=1000).contains(&n) {
        Ok(())
    } else {
        Err(ConfigError::new(
            "substeps",
            format!("{n}: expected 1..=1000 sub-steps per sample"),
        ))
    }
}

impl ObserverConfig {
    /// The saturation of the velocity estimate fixed by the configuration, if the observer has
    /// one [rad/s] (`auto` is the design's: not fixed here).
    pub fn velocity_limit(&self) -> Option<f64> {
        match self {
            Self::HighGain { velocity_limit, .. } => velocity_limit.resolve(None),
            _ => None,
        }
    }

    /// Whether this observer takes the design's derived velocity limit (`velocity_limit: auto`).
    pub fn takes_design_velocity_limit(&self) -> bool {
        matches!(
            self,
            Self::HighGain {
                velocity_limit: VelocityLimit::Auto,
                ..
            }
        )
    }

    /// The EKF preset used for the LQG catch (LQR on the Kalman estimate): the `ekf` defaults.
    pub fn lqg() -> Self {
        Self::Ekf {
            process_noise: default_ekf_q(),
            counts_per_rev: default_ekf_counts(),
            measurement_noise_std: 0.0,
            initial_velocity_std: default_ekf_v0(),
        }
    }

    /// The moving-horizon estimator with the NMHE defaults.
    pub fn mhe() -> Self {
        Self::from_nmhe(NmheConfig::default())
    }

    /// The moving-horizon observer with the NMHE configuration `c`.
    pub fn from_nmhe(c: NmheConfig) -> Self {
        Self::Mhe {
            horizon: c.horizon,
            ts: c.ts,
            q_meas: c.q_meas,
            r_input: c.r_input,
            arrival: c.arrival,
            torque_bound: c.torque_bound,
            velocity_bound: c.velocity_bound,
            qp_solver: c.qp_solver,
        }
    }

    /// The NMHE configuration of a `mhe` observer.
    pub fn nmhe_config(&self) -> Option<NmheConfig> {
        match *self {
            Self::Mhe {
                horizon,
                ts,
                q_meas,
                r_input,
                arrival,
                torque_bound,
                velocity_bound,
                qp_solver,
            } => Some(NmheConfig {
                horizon,
                ts,
                q_meas,
                r_input,
                arrival,
                torque_bound,
                velocity_bound,
                qp_solver,
            }),
            _ => None,
        }
    }

    /// The high-gain observer with its defaults.
    pub fn high_gain() -> Self {
        Self::HighGain {
            epsilon: default_hgo_epsilon(),
            h_p: default_hgo_hp(),
            h_v: default_hgo_hv(),
            model_term: true,
            start: HgoStart::Measured,
            velocity_limit: VelocityLimit::Auto,
            substeps: 1,
        }
    }

    /// The sliding-mode observer with its defaults.
    pub fn sliding_mode() -> Self {
        Self::SlidingMode {
            gamma1: default_smo_gamma1(),
            gamma2: default_smo_gamma2(),
            lambda1: default_smo_lambda1(),
            lambda2: default_smo_lambda2(),
            boundary_layer: default_smo_layer(),
            substeps: default_smo_substeps(),
        }
    }

    /// Whether an observer of this kind takes new gains at run time ([`Observer::retune`]).
    pub fn retunable(&self) -> bool {
        matches!(self, Self::FiniteDifference { .. } | Self::HighGain { .. })
    }

    /// Value checks; the error is `(key, message)` relative to the observer's table.
    pub fn check(&self) -> Result<(), ConfigError> {
        match *self {
            Self::FiniteDifference { pole } => {
                if !(pole.is_finite() && pole > 0.0) {
                    return Err(ConfigError::new(
                        "pole",
                        format!("{pole}: expected a pole > 0 [rad/s]"),
                    ));
                }
            }
            Self::HighGain {
                epsilon,
                h_p,
                h_v,
                velocity_limit,
                substeps,
                ..
            } => {
                if !(epsilon.is_finite() && epsilon > 0.0 && epsilon <= 1.0) {
                    return Err(ConfigError::new(
                        "epsilon",
                        format!("{epsilon}: expected 0 < epsilon <= 1"),
                    ));
                }
                // Error polynomial s² + h_p s + h_v is Hurwitz iff both are positive.
                positive_pair("h_p", h_p, "h_p")?;
                positive_pair("h_v", h_v, "h_v")?;
                if let VelocityLimit::Fixed(l) = velocity_limit {
                    positive("velocity_limit", l, "a limit [rad/s]")?;
                }
                substeps_ok(substeps)?;
            }
            Self::SlidingMode {
                gamma1,
                gamma2,
                lambda1,
                lambda2,
                boundary_layer,
                substeps,
            } => {
                for (key, v) in [("gamma1", gamma1), ("gamma2", gamma2)] {
                    for (i, x) in v.iter().enumerate() {
                        in_range(&format!("{key}[{i}]"), *x, 0.0, 1e6, "a gain")?;
                    }
                }
                positive_pair("lambda1", lambda1, "Lambda1 [rad/s]")?;
                positive_pair("lambda2", lambda2, "Lambda2 [rad/s^2]")?;
                in_range("boundary_layer", boundary_layer, 0.0, 1.0, "a width [rad]")?;
                substeps_ok(substeps)?;
            }
            Self::Luenberger { omega, zeta, .. } => {
                for (i, w) in omega.iter().enumerate() {
                    in_range(&format!("omega[{i}]"), *w, 1e-3, 1e4, "a frequency [rad/s]")?;
                }
                for (i, z) in zeta.iter().enumerate() {
                    in_range(&format!("zeta[{i}]"), *z, 1e-3, 100.0, "a damping")?;
                }
            }
            Self::LuenbergerReduced { omega, .. } => {
                for (i, w) in omega.iter().enumerate() {
                    in_range(&format!("omega[{i}]"), *w, 1e-3, 1e4, "a pole [rad/s]")?;
                }
            }
            Self::Ekf {
                process_noise,
                counts_per_rev,
                measurement_noise_std,
                initial_velocity_std,
            } => {
                positive_pair(
                    "process_noise",
                    process_noise,
                    "a spectral density [(rad/s^2)^2 s]",
                )?;
                in_range(
                    "measurement_noise_std",
                    measurement_noise_std,
                    0.0,
                    0.5,
                    "a standard deviation [rad]",
                )?;
                if counts_per_rev == 0 && measurement_noise_std == 0.0 {
                    return Err(ConfigError::new("measurement_noise_std",
                        "0: with counts_per_rev = 0 (no quantization) the measurement noise must be > 0",
                    ));
                }
                positive(
                    "initial_velocity_std",
                    initial_velocity_std,
                    "a standard deviation [rad/s]",
                )?;
            }
            Self::Mhe { .. } => {
                if let Some(c) = self.nmhe_config() {
                    // NmheConfig::validate names keys under its prefix; report them relative.
                    c.validate("mhe").map_err(|e| ConfigError {
                        path: e
                            .path
                            .strip_prefix("mhe.")
                            .map(str::to_string)
                            .unwrap_or(e.path),
                        message: e.message,
                    })?;
                }
            }
        }
        Ok(())
    }

    /// The `kind` key of this configuration.
    pub fn kind(&self) -> &'static str {
        match self {
            Self::FiniteDifference { .. } => "finite_difference",
            Self::HighGain { .. } => "high_gain",
            Self::SlidingMode { .. } => "sliding_mode",
            Self::Luenberger { .. } => "luenberger",
            Self::LuenbergerReduced { .. } => "luenberger_reduced",
            Self::Ekf { .. } => "ekf",
            Self::Mhe { .. } => "mhe",
        }
    }

    /// For messages: the kind, and every parameter.
    pub fn describe(&self) -> String {
        format!("`{}` ({self:?})", self.kind())
    }

    /// Builds the observer for the plant `params` at sample time `ts` (the configuration must
    /// have passed [`Self::check`]); a `velocity_limit: auto` has no limit here (see
    /// [`Self::build_with`]).
    pub fn build(&self, params: &Params, ts: f64) -> Box<dyn Observer> {
        self.build_with(params, ts, None)
    }

    /// [`Self::build`] with the design's derived velocity limit `auto_velocity_limit` [rad/s]
    /// for a high-gain observer configured with `velocity_limit: auto`.
    pub fn build_with(
        &self,
        params: &Params,
        ts: f64,
        auto_velocity_limit: Option<f64>,
    ) -> Box<dyn Observer> {
        match *self {
            Self::FiniteDifference { pole } => Box::new(FiniteDifference::new(pole, ts)),
            Self::HighGain {
                epsilon,
                h_p,
                h_v,
                model_term,
                start,
                velocity_limit,
                substeps,
            } => Box::new(HighGain::new(
                params,
                &HighGainGains {
                    epsilon,
                    h_p,
                    h_v,
                    model_term,
                    start,
                    velocity_limit: velocity_limit.resolve(auto_velocity_limit),
                    substeps,
                },
                ts,
            )),
            Self::SlidingMode {
                gamma1,
                gamma2,
                lambda1,
                lambda2,
                boundary_layer,
                substeps,
            } => Box::new(SlidingMode::new(
                params,
                &SlidingModeGains {
                    gamma1,
                    gamma2,
                    lambda1,
                    lambda2,
                    boundary_layer,
                    substeps,
                },
                ts,
            )),
            Self::Luenberger {
                equilibrium,
                omega,
                zeta,
            } => Box::new(Luenberger::new(params, equilibrium, omega, zeta, ts)),
            Self::LuenbergerReduced { equilibrium, omega } => {
                Box::new(LuenbergerReduced::new(params, equilibrium, omega, ts))
            }
            Self::Ekf {
                process_noise,
                counts_per_rev,
                measurement_noise_std,
                initial_velocity_std,
            } => Box::new(Ekf::new(
                params,
                &EkfNoise {
                    process_noise,
                    counts_per_rev,
                    measurement_noise_std,
                    initial_velocity_std,
                },
                ts,
            )),
            Self::Mhe { .. } => Box::new(MovingHorizon::new(
                params,
                self.nmhe_config().unwrap_or_default(),
                ts,
            )),
        }
    }
}
