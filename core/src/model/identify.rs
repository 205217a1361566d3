//! Online identification of the lumped θ1…θ5 (and the joints' friction) from the arm's own
//! motion: the power balance of the model, integrated over short windows.
//!
//! Over a window [a, b] the model's energy E(x) = ½ φ̇ᵀ N(φ) φ̇ + θ4 g cos φ1 + θ5 g cos(φ1+φ2)
//! changes by the work of the motor less what friction dissipates:
//!
//! ```text
//! Σᵢ θᵢ (Φᵢ(x_b) − Φᵢ(x_a))  +  Σⱼ fⱼ ∫ ψⱼ dt  =  ∫ u φ̇1 dt
//! Φ = [½φ̇1², ½(φ̇1+φ̇2)², cos φ2 (φ̇1² + φ̇1φ̇2), g cos φ1, g cos(φ1+φ2)]
//! ψ = [φ̇1², φ̇2², atan(100 φ̇1) φ̇1, atan(100 φ̇2) φ̇2]   (viscous b1, b2; Coulomb c1, c2)
//! ```
//!
//! — linear in the nine unknowns and free of accelerations (no differentiated velocity: white
//! velocity noise enters ΔE with zero mean). Each window is one equation; the fit is a robust,
//! regularised least-squares over the last `memory` seconds of windows: the nominal model is
//! the prior (each θ with a relative standard deviation `prior`, friction with `friction_prior`
//! N·m·s/rad / N·m), and the windows are reweighted (Tukey's biweight on the residuals, scaled
//! by their median absolute deviation, at least `equation_std`): a torque pulse on a joint does
//! work the model does not know, and its windows get no weight once the fit explains the
//! others. The estimate is kept within `bound`× the nominal θ and physically valid (N(φ)
//! positive definite). Pure, allocation-free per sample.

use super::params::Params;
use super::State;
use crate::error::ConfigError;
use nalgebra::{SMatrix, SVector};
use serde::{Deserialize, Serialize};

/// Unknowns: θ1…θ5, b1, b2, c1, c2.
const N: usize = 9;
/// The most windows a fit holds (`memory / window` is capped here).
pub const MAX_WINDOWS: usize = 64;
/// Reweighting passes per fit.
const PASSES: usize = 3;
/// Tukey's biweight constant (95 % efficiency for Gaussian residuals).
const TUKEY_C: f64 = 4.685;
type Mat = SMatrix<f64, N, N>;
type Vec9 = SVector<f64, N>;

/// `controller.reswing.adapt_model`: identify the model online and plan with it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ModelAdaptation {
    /// Length of one equation's window [s].
    pub window: f64,
    /// Memory of the fit: the windows of the last this many seconds are fitted (3 to
    /// [`MAX_WINDOWS`] windows) [s].
    pub memory: f64,
    /// Prior relative standard deviation of each θ1…θ5 about the nominal value.
    pub prior: f64,
    /// Prior standard deviation of the friction coefficients about the nominal (viscous
    /// N·m·s/rad, Coulomb N·m).
    pub friction_prior: f64,
    /// Standard deviation of one window's energy balance [J]: its weight against the prior,
    /// and the smallest scale of the outlier reweighting.
    pub equation_std: f64,
    /// The estimate stays within [1/bound, bound] × the nominal θ.
    pub bound: f64,
}

impl Default for ModelAdaptation {
    fn default() -> Self {
        Self {
            window: 0.1,
            memory: 4.0,
            prior: 0.3,
            friction_prior: 0.1,
            equation_std: 0.01,
            bound: 2.0,
        }
    }
}

impl ModelAdaptation {
    pub fn validate(&self, prefix: &str) -> Result<(), ConfigError> {
        let positive = |key: &str, v: f64, hi: f64, what: &str| {
            if v.is_finite() && v > 0.0 && v <= hi {
                Ok(())
            } else {
                Err(ConfigError {
                    path: format!("{prefix}.{key}"),
                    message: format!("{v}: expected {what} > 0 and <= {hi}"),
                })
            }
        };
        positive("window", self.window, 10.0, "a duration [s]")?;
        positive("memory", self.memory, 3600.0, "a duration [s]")?;
        positive("prior", self.prior, 10.0, "a relative standard deviation")?;
        positive(
            "friction_prior",
            self.friction_prior,
            100.0,
            "a standard deviation",
        )?;
        positive("equation_std", self.equation_std, 100.0, "an energy [J]")?;
        if !(self.bound.is_finite() && self.bound > 1.0 && self.bound <= 100.0) {
            return Err(ConfigError {
                path: format!("{prefix}.bound"),
                message: format!("{}: expected a factor > 1 and <= 100", self.bound),
            });
        }
        if self.memory > MAX_WINDOWS as f64 * self.window {
            return Err(ConfigError {
                path: format!("{prefix}.memory"),
                message: format!(
                    "{}: expected at most {MAX_WINDOWS} windows ({MAX_WINDOWS} × {} s)",
                    self.memory, self.window
                ),
            });
        }
        if self.memory < 3.0 * self.window {
            return Err(ConfigError {
                path: format!("{prefix}.memory"),
                message: format!(
                    "{}: expected at least three windows (3 × {} s)",
                    self.memory, self.window
                ),
            });
        }
        Ok(())
    }
}

fn energy_features(x: &State, g: f64) -> [f64; 5] {
    let [p1, v1, p2, v2] = *x;
    [
        0.5 * v1 * v1,
        0.5 * (v1 + v2) * (v1 + v2),
        p2.cos() * (v1 * v1 + v1 * v2),
        g * p1.cos(),
        g * (p1 + p2).cos(),
    ]
}

fn dissipation_features(x: &State) -> [f64; 4] {
    let (v1, v2) = (x[1], x[3]);
    [
        v1 * v1,
        v2 * v2,
        (100.0 * v1).atan() * v1,
        (100.0 * v2).atan() * v2,
    ]
}

/// The identifier: feed it every sample's state and the torque applied since the previous one.
#[derive(Debug, Clone)]
pub struct EnergyIdentifier {
    nominal: Params,
    cfg: ModelAdaptation,
    ts: f64,
    /// Samples per window.
    per_window: usize,
    /// Windows fitted (the memory).
    capacity: usize,
    prior_mean: Vec9,
    prior_info: Vec9,
    /// The last `capacity` windows' regressors and works (a ring; `len` of them filled).
    rows: [Vec9; MAX_WINDOWS],
    works: [f64; MAX_WINDOWS],
    next: usize,
    len: usize,
    estimate: Vec9,
    // The window in progress.
    start: Option<[f64; 5]>,
    prev: Option<State>,
    dissipated: [f64; 4],
    work: f64,
    steps: usize,
    windows: u64,
    outliers: u64,
    changed: bool,
}

impl EnergyIdentifier {
    pub fn new(nominal: &Params, cfg: ModelAdaptation, ts: f64) -> Self {
        let per_window = ((cfg.window / ts).round() as usize).max(1);
        let capacity =
            ((cfg.memory / (per_window as f64 * ts)).round() as usize).clamp(1, MAX_WINDOWS);
        let t = &nominal.theta;
        let mut prior_mean = Vec9::zeros();
        let mut prior_info = Vec9::zeros();
        for i in 0..5 {
            prior_mean[i] = t[i];
            let sd = (cfg.prior * t[i].abs()).max(1e-9);
            prior_info[i] = 1.0 / (sd * sd);
        }
        prior_mean[5] = t[5];
        prior_mean[6] = t[6];
        for i in 5..N {
            prior_info[i] = 1.0 / (cfg.friction_prior * cfg.friction_prior);
        }
        Self {
            nominal: *nominal,
            cfg,
            ts,
            per_window,
            capacity,
            prior_mean,
            prior_info,
            rows: [Vec9::zeros(); MAX_WINDOWS],
            works: [0.0; MAX_WINDOWS],
            next: 0,
            len: 0,
            estimate: prior_mean,
            start: None,
            prev: None,
            dissipated: [0.0; 4],
            work: 0.0,
            steps: 0,
            windows: 0,
            outliers: 0,
            changed: false,
        }
    }

    /// The window in progress is dropped (a gap in the samples, re-zeroed angles): the next
    /// sample starts a new one. The fit so far is kept.
    pub fn restart_window(&mut self) {
        self.start = None;
        self.prev = None;
    }

    /// Sample `x` (angles may be unwrapped), reached with torque `u` applied over the sample
    /// before it. Non-finite input restarts the window.
    #[inline]
    pub fn push(&mut self, x: &State, u: f64) {
        if !(x.iter().all(|v| v.is_finite()) && u.is_finite()) {
            self.restart_window();
            return;
        }
        let g = self.nominal.g;
        let Some(prev) = self.prev else {
            self.start = Some(energy_features(x, g));
            self.prev = Some(*x);
            self.dissipated = [0.0; 4];
            self.work = 0.0;
            self.steps = 0;
            return;
        };
        let h = 0.5 * self.ts;
        self.work += u * (prev[1] + x[1]) * h;
        let (d0, d1) = (dissipation_features(&prev), dissipation_features(x));
        for j in 0..4 {
            self.dissipated[j] += (d0[j] + d1[j]) * h;
        }
        self.prev = Some(*x);
        self.steps += 1;
        if self.steps < self.per_window {
            return;
        }
        let end = energy_features(x, g);
        let start = self.start.unwrap_or(end);
        let mut a = Vec9::zeros();
        for i in 0..5 {
            a[i] = end[i] - start[i];
        }
        for j in 0..4 {
            a[5 + j] = self.dissipated[j];
        }
        self.update(&a, self.work);
        self.start = Some(end);
        self.dissipated = [0.0; 4];
        self.work = 0.0;
        self.steps = 0;
    }

    fn update(&mut self, a: &Vec9, y: f64) {
        self.rows[self.next] = *a;
        self.works[self.next] = y;
        self.next = (self.next + 1) % self.capacity;
        self.len = (self.len + 1).min(self.capacity);
        self.windows += 1;
        let n = self.len;
        let sd = self.cfg.equation_std;
        let data_weight = 1.0 / (sd * sd);
        let mut est = self.estimate;
        let mut residuals = [0.0; MAX_WINDOWS];
        let newest = (self.next + self.capacity - 1) % self.capacity;
        let mut newest_rejected = false;
        for _ in 0..PASSES {
            for i in 0..n {
                residuals[i] = self.works[i] - self.rows[i].dot(&est);
            }
            // Robust scale: 1.4826 × the median absolute residual, at least equation_std.
            let mut abs = [0.0; MAX_WINDOWS];
            for i in 0..n {
                abs[i] = residuals[i].abs();
            }
            let (_, median, _) = abs[..n].select_nth_unstable_by(n / 2, f64::total_cmp);
            let scale = (1.4826 * *median).max(sd) * TUKEY_C;
            let mut m = Mat::zeros();
            let mut b = Vec9::zeros();
            newest_rejected = false;
            for i in 0..n {
                let z = residuals[i] / scale;
                if z.abs() >= 1.0 {
                    newest_rejected |= i == newest;
                    continue;
                }
                let w = (1.0 - z * z).powi(2) * data_weight;
                m += self.rows[i] * self.rows[i].transpose() * w;
                b += self.rows[i] * (self.works[i] * w);
            }
            for k in 0..N {
                m[(k, k)] += self.prior_info[k];
                b[k] += self.prior_info[k] * self.prior_mean[k];
            }
            let Some(ch) = m.cholesky() else {
                return;
            };
            let next = ch.solve(&b);
            if !next.iter().all(|v| v.is_finite()) {
                return;
            }
            est = self.project(next);
        }
        // The newest window given no weight in the last pass: counted as an outlier.
        if newest_rejected {
            self.outliers += 1;
        }
        self.estimate = est;
        self.changed = true;
    }

    /// Within the bounds around the nominal θ, and N(φ) positive definite for every φ2.
    fn project(&self, mut e: Vec9) -> Vec9 {
        let k = self.cfg.bound;
        for i in 0..5 {
            let t = self.nominal.theta[i];
            e[i] = e[i].clamp(t / k, t * k);
        }
        // θ1 θ2 > θ3² (with a margin): shrink θ3 if needed.
        let lim = 0.95 * (e[0] * e[1]).sqrt();
        e[2] = e[2].min(lim);
        e
    }

    /// The identified model (θ1…θ5; the nominal friction model), if it changed since the last
    /// call.
    pub fn take_update(&mut self) -> Option<Params> {
        if !self.changed {
            return None;
        }
        self.changed = false;
        Some(self.params())
    }

    /// The identified model: θ1…θ5 identified, the nominal θ6, θ7 and shoulder friction.
    pub fn params(&self) -> Params {
        let mut p = self.nominal;
        for i in 0..5 {
            p.theta[i] = self.estimate[i];
        }
        p
    }

    /// Identified friction: viscous b1, b2 [N·m·s/rad] and Coulomb c1, c2 [N·m].
    pub fn friction(&self) -> [f64; 4] {
        [
            self.estimate[5],
            self.estimate[6],
            self.estimate[7],
            self.estimate[8],
        ]
    }

    /// Windows fitted, and how many of them were down-weighted as outliers.
    pub fn windows(&self) -> (u64, u64) {
        (self.windows, self.outliers)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::integrate::rk4_step;
    use crate::model::params::GRAVITY;
    use crate::plant::Mismatch;

    fn realaigym() -> Params {
        let l1 = crate::model::Link {
            mass: 0.5234602302310271,
            length: 0.2,
            com: 0.2,
            inertia: 0.01094879038227203,
            friction: 0.0,
        };
        let l2 = crate::model::Link {
            mass: 0.6255677234174437,
            length: 0.3,
            com: 0.25569305436052964,
            inertia: 0.009970894693799519,
            friction: 0.0,
        };
        Params::from_links(&l1, &l2, GRAVITY)
    }

    /// Drives the true plant with a rich torque and feeds the identifier.
    fn identify(truth: &Params, nominal: &Params, seconds: f64) -> EnergyIdentifier {
        let ts = 0.002;
        let mut id = EnergyIdentifier::new(nominal, ModelAdaptation::default(), ts);
        let mut x = [std::f64::consts::PI, 0.0, 0.0, 0.0];
        let mut u_prev = 0.0;
        let n = (seconds / ts) as usize;
        for k in 0..n {
            id.push(&x, u_prev);
            let t = k as f64 * ts;
            let u = 2.0 * (3.1 * t).sin() + 1.5 * (7.3 * t).sin() - 0.5 * x[1];
            x = rk4_step(truth, &x, u, [0.0; 2], ts);
            u_prev = u;
        }
        id
    }

    #[test]
    fn the_nominal_plant_is_identified_as_itself() {
        let p = realaigym();
        let id = identify(&p, &p, 3.0);
        let e = id.params();
        for i in 0..5 {
            let rel = (e.theta[i] - p.theta[i]).abs() / p.theta[i];
            assert!(rel < 0.01, "θ{} off by {rel}", i + 1);
        }
        assert!(id.windows().0 >= 25);
    }

    #[test]
    fn a_light_link_2_is_found_from_three_seconds_of_motion() {
        let nominal = realaigym();
        let mismatch = Mismatch {
            m2: 0.75,
            ..Mismatch::default()
        };
        let split = crate::plant::effects::LinkSplit {
            m1r1: 0.5234602302310271 * 0.2,
            i1_joint: 0.01094879038227203 + 0.5234602302310271 * 0.04,
            m2: 0.6255677234174437,
            l1: 0.2,
        };
        let truth = mismatch.apply(&nominal, Some(&split));
        let id = identify(&truth, &nominal, 3.0);
        let e = id.params();
        for i in 0..5 {
            let rel = (e.theta[i] - truth.theta[i]).abs() / truth.theta[i];
            let was = (nominal.theta[i] - truth.theta[i]).abs() / truth.theta[i];
            assert!(
                rel < 0.05 && (rel < 0.5 * was || was < 0.05),
                "θ{}: identified {} true {} nominal {}",
                i + 1,
                e.theta[i],
                truth.theta[i],
                nominal.theta[i]
            );
        }
    }

    #[test]
    fn a_gap_drops_only_the_window_in_progress() {
        let p = realaigym();
        let mut id = EnergyIdentifier::new(&p, ModelAdaptation::default(), 0.002);
        let x = [0.3, 1.0, 0.2, -1.0];
        id.push(&x, 0.0);
        id.push(&[f64::NAN, 0.0, 0.0, 0.0], 0.0);
        assert_eq!(id.windows().0, 0);
        assert!(id.take_update().is_none());
    }

    #[test]
    fn bad_settings_are_refused_with_the_key() {
        let mut c = ModelAdaptation::default();
        c.memory = 0.01;
        let e = c.validate("controller.reswing.adapt_model").unwrap_err();
        assert_eq!(e.path, "controller.reswing.adapt_model.memory");
        c.memory = 100.0;
        assert!(c
            .validate("x")
            .unwrap_err()
            .message
            .contains("at most 64 windows"));
        let mut c = ModelAdaptation::default();
        c.bound = 1.0;
        assert!(c.validate("x").unwrap_err().path.ends_with("bound"));
        assert!(ModelAdaptation::default().validate("x").is_ok());
        // Unknown keys are refused; omitted ones take the defaults.
        let e = serde_yaml::from_str::<ModelAdaptation>("{ windw: 0.1 }").unwrap_err();
        assert!(e.to_string().contains("unknown field `windw`"), "{e}");
        let c: ModelAdaptation = serde_yaml::from_str("{ memory: 3.0 }").unwrap();
        assert_eq!(c.memory, 3.0);
        assert_eq!(c.window, ModelAdaptation::default().window);
    }
}
