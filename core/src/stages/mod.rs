//! The three per-sample stages of the controller, as the ROS 2 graph distributes them across
//! nodes (observer node, supervisor node, controller nodes). The offline [`crate::sim`] chains
//! the same stages in one process, so a lockstep DDS run and an offline run agree bit for bit.
//!
//! Order within sample k:
//! 1. [`EstimatorStage::step`]: raw angles − calibration offsets → observer → x̂(k);
//! 2. [`SupervisorStage::step`]: energies → jumps → (rule 9) re-zero, x̂(k) corrected;
//! 3. [`ControllerStage::step`]: the active law's torque, clipped to the limit;
//!    then, if the supervisor re-zeroed, [`EstimatorStage::apply_offsets`] before sample k+1.

mod freshness;
mod stack;

pub use freshness::{Admit, Freshness};
pub use stack::{ControlSample, ControlStack};

use crate::laws::reset::{AngleOffsets, RestEstimator};
use crate::laws::set::LawSet;
use crate::laws::Law;
use crate::model::identify::EnergyIdentifier;
use crate::model::{Energies, Params, State};
use crate::observers::Observer;
use crate::supervisor::{Jump, Mode, Path, Supervisor};

/// Observer behind the calibration offsets (the observer node's core).
pub struct EstimatorStage {
    observer: Box<dyn Observer>,
    offsets: AngleOffsets,
    ts: f64,
    started: bool,
    /// The plant model, for predicting through a missing measurement (real time).
    model: Option<Params>,
    /// The last estimate (the start of such a prediction).
    last: Option<State>,
    /// Forward prediction over a known measurement delay (`controller.delay_compensation`).
    predictor: Option<DelayPredictor>,
    /// The longest stretch of missing measurements predicted through [s] (default
    /// [`PREDICT_MAX_S`], the launch's `realtime.predict_max_s`).
    predict_max_s: f64,
    /// Online identification of the model (`controller.reswing.adapt_model`) from the
    /// observer's estimates (before the delay prediction: the state the torque acted on).
    identifier: Option<EnergyIdentifier>,
}

/// Samples of torque commands a controller predicts beyond the one it answers (the horizon
/// of [`ControllerStage::horizon`], carried by `TorqueCommand.horizon`).
pub const HORIZON: usize = 32;

/// The longest stretch of missing measurements the observer predicts through with the model
/// [s]; after a longer one it restarts from the next measurement (velocities unknown).
pub const PREDICT_MAX_S: f64 = 0.05;

/// What [`EstimatorStage::bridge`] did over a stretch of missing measurements.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Bridge {
    /// Nothing was missing.
    None,
    /// Predicted through `n` samples with the model (pseudo-measurements of the predicted angles).
    Predicted(u64),
    /// Too long (or no model): the observer restarts from the next measurement.
    Restarted(u64),
}

/// Forward prediction of the estimate over a known measurement delay of `n` samples
/// (`controller.delay_compensation`): the estimate of the delayed measurement is integrated
/// with the nominal model (RK4 at Ts) over the torques applied since, oldest first, so the
/// laws and the supervisor see the present state. Allocation-free per sample (the torque
/// ring is allocated once).
#[derive(Debug, Clone)]
pub struct DelayPredictor {
    params: Params,
    ts: f64,
    /// The torques applied over the last n samples; `head` is the oldest.
    torques: Vec<f64>,
    head: usize,
}

impl DelayPredictor {
    /// `None` for `steps == 0` (nothing to predict).
    pub fn new(params: Params, ts: f64, steps: usize) -> Option<Self> {
        (steps > 0).then(|| Self {
            params,
            ts,
            torques: vec![0.0; steps],
            head: 0,
        })
    }
    /// The prediction horizon n [samples].
    pub fn steps(&self) -> usize {
        self.torques.len()
    }
    /// Records `u_prev` (the torque applied over the previous sample) and returns `x`
    /// integrated over the last n applied torques.
    #[inline]
    pub fn predict(&mut self, x: &State, u_prev: f64) -> State {
        let n = self.torques.len();
        self.torques[self.head] = if u_prev.is_finite() { u_prev } else { 0.0 };
        self.head = (self.head + 1) % n;
        let mut x = *x;
        for i in 0..n {
            let u = self.torques[(self.head + i) % n];
            x = crate::model::integrate::rk4_step(&self.params, &x, u, [0.0, 0.0], self.ts);
        }
        x
    }
}

impl EstimatorStage {
    pub fn new(observer: Box<dyn Observer>, ts: f64) -> Self {
        Self {
            observer,
            offsets: AngleOffsets::default(),
            ts,
            started: false,
            model: None,
            last: None,
            predictor: None,
            predict_max_s: PREDICT_MAX_S,
            identifier: None,
        }
    }
    /// Identifies the model online from the estimates ([`EnergyIdentifier`]).
    pub fn set_identifier(&mut self, identifier: Option<EnergyIdentifier>) {
        self.identifier = identifier;
    }
    /// Takes the identifier out (to move it onto another stage wrapping this one's observer).
    pub fn take_identifier(&mut self) -> Option<EnergyIdentifier> {
        self.identifier.take()
    }
    /// The online identification, if on.
    pub fn identifier(&self) -> Option<&EnergyIdentifier> {
        self.identifier.as_ref()
    }
    /// The identified model, when a window has refined it since the last call.
    pub fn take_model_update(&mut self) -> Option<Params> {
        self.identifier.as_mut().and_then(|id| id.take_update())
    }
    /// The longest stretch of missing measurements [`Self::bridge`] predicts through [s]
    /// (0: none, every gap restarts the observer).
    pub fn set_predict_max(&mut self, seconds: f64) {
        self.predict_max_s = seconds.max(0.0);
    }
    /// The model the observer predicts with through missing measurements ([`Self::bridge`]).
    pub fn set_model(&mut self, params: Params) {
        self.model = Some(params);
    }
    /// Real time: `missed` measurements before the next one never arrived (lost or late), the
    /// torque `u` applied meanwhile (the next sample's `u_prev`, the best known). Up to
    /// [`PREDICT_MAX_S`] the model predicts the state through them from the last estimate and
    /// the observer starts from that prediction (`Observer::initialize`: the state one sample
    /// before the next measurement), so its velocities carry through; a longer stretch
    /// restarts it at the next measurement. Loss-free runs never call this (the offline run is unchanged).
    pub fn bridge(&mut self, missed: u64, u: f64) -> Bridge {
        if missed == 0 {
            return Bridge::None;
        }
        if let Some(id) = self.identifier.as_mut() {
            id.restart_window();
        }
        let max = (self.predict_max_s / self.ts).round() as u64;
        match (self.model.as_ref(), self.last) {
            (Some(p), Some(mut x)) if self.started && missed <= max => {
                for _ in 0..missed {
                    x = crate::model::integrate::rk4_step(p, &x, u, [0.0; 2], self.ts);
                }
                if !x.iter().all(|v| v.is_finite()) {
                    self.started = false;
                    return Bridge::Restarted(missed);
                }
                // The predicted state of the last missing sample, as the state one sample
                // before the next measurement (no difference across the gap is taken).
                self.observer.initialize(&x, self.ts);
                self.last = Some(x);
                Bridge::Predicted(missed)
            }
            _ => {
                self.started = false;
                Bridge::Restarted(missed)
            }
        }
    }
    /// Predict the estimate forward over a known measurement delay ([`DelayPredictor`]).
    pub fn set_predictor(&mut self, predictor: Option<DelayPredictor>) {
        self.predictor = predictor;
    }
    /// Takes the predictor out (to move it onto another stage wrapping this one's observer).
    pub fn take_predictor(&mut self) -> Option<DelayPredictor> {
        self.predictor.take()
    }
    pub fn predictor(&self) -> Option<&DelayPredictor> {
        self.predictor.as_ref()
    }
    pub fn observer_name(&self) -> &'static str {
        self.observer.name()
    }
    /// Starts from a known state instead of the first measurement (checks that model a
    /// transition entered with a converged estimate).
    pub fn start_at(&mut self, x: &State) {
        self.observer.reset(self.offsets.apply([x[0], x[2]]));
        self.observer.initialize(x, self.ts);
        self.started = true;
    }
    /// Sample k: raw encoder angles and the torque applied over the previous sample.
    #[inline]
    pub fn step(&mut self, raw: [f64; 2], u_prev: f64) -> State {
        let y = self.offsets.apply(raw);
        let (x, u) = if !self.started {
            self.observer.reset(y);
            self.started = true;
            (self.observer.update(y, 0.0), 0.0)
        } else {
            (self.observer.update(y, u_prev), u_prev)
        };
        // The observer's own estimate starts a prediction through missing measurements.
        self.last = Some(x);
        if let Some(id) = self.identifier.as_mut() {
            id.push(&x, u);
        }
        match &mut self.predictor {
            Some(p) => p.predict(&x, u),
            None => x,
        }
    }
    /// New cumulative offsets from the supervisor (rule 9): the observer's stored angles move
    /// with them, so the velocity estimate does not jump.
    pub fn apply_offsets(&mut self, offsets: [f64; 2]) {
        let delta = [
            offsets[0] - self.offsets.0[0],
            offsets[1] - self.offsets.0[1],
        ];
        if delta != [0.0, 0.0] {
            if let Some(id) = self.identifier.as_mut() {
                id.restart_window();
            }
            self.observer.shift_angles(delta);
            self.offsets = AngleOffsets(offsets);
        }
    }
    pub fn offsets(&self) -> [f64; 2] {
        self.offsets.0
    }
    /// New observer gains at run time (see [`Observer::retune`]); false: not taken.
    pub fn retune(&mut self, cfg: &crate::observers::ObserverConfig) -> bool {
        self.observer.retune(cfg, self.ts)
    }
}

/// What the supervisor decided at one sample (the supervisor status message).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Decision {
    pub t: f64,
    /// Estimate the laws use (corrected when this sample re-zeroed).
    pub x_hat: State,
    pub energies: Energies,
    pub mode: Mode,
    pub path: Path,
    pub law: Law,
    /// The law (re)starts at this sample: first sample, or a jump of q or p.
    pub law_entered: bool,
    pub steps_in_mode: u64,
    pub path_jump: Option<Jump>,
    pub mode_jump: Option<Jump>,
    /// Cumulative calibration offsets after this sample.
    pub offsets: [f64; 2],
    pub rezeroed: bool,
}

/// The hybrid automaton plus the calibration it orders (the supervisor node's core).
pub struct SupervisorStage {
    params: Params,
    ts: f64,
    pub supervisor: Supervisor,
    rest: RestEstimator,
    offsets: [f64; 2],
    started: bool,
    /// The law of the upright catch (q = −3): κ_u or [`Law::Mpc`].
    catch_law: Law,
    /// Unified mode: the automaton does not run, [`Law::Mpc`] is always active.
    unified: bool,
}

impl SupervisorStage {
    pub fn new(params: Params, ts: f64, supervisor: Supervisor) -> Self {
        Self {
            params,
            ts,
            supervisor,
            rest: RestEstimator::default(),
            offsets: [0.0; 2],
            started: false,
            catch_law: Law::KappaU,
            unified: false,
        }
    }

    /// Unified mode (seed 004): no jumps, no calibration; the NMPC law at every sample.
    pub fn set_unified(&mut self, on: bool) {
        self.unified = on;
    }

    pub fn unified(&self) -> bool {
        self.unified
    }

    /// The law applied in q = −3 instead of κ_u (`controller.catch_law`).
    pub fn set_catch_law(&mut self, law: Law) {
        self.catch_law = law;
    }

    /// The law applied in q = −3.
    pub fn catch_law(&self) -> Law {
        self.catch_law
    }

    /// Length of the end of the calibration over which the rest position is estimated [s]
    /// (the first half lets the release transient pass).
    fn rest_window(&self) -> f64 {
        0.5 * self.supervisor.cfg.timers.t_calib
    }

    /// Real time: sample at time `t` after `missed` samples without an estimate. τ counts the
    /// missed samples (timers and throw schedules stay on the sample clock); `missed` ≥
    /// `starved_after` samples is the starved-loop fault (rule 12: a catch or throw falls back
    /// to recovery, κ_e; the ordinary rules catch again from there). `missed == 0` is
    /// [`Self::step`] exactly.
    pub fn step_after_gap(
        &mut self,
        t: f64,
        x_hat: State,
        missed: u64,
        starved_after: u64,
    ) -> Decision {
        if missed == 0 || self.unified {
            return self.step(t, x_hat);
        }
        self.supervisor.skip(missed);
        if missed >= starved_after.max(1) {
            if let Some(j) = self.supervisor.starve(t) {
                self.started = true;
                let sup = &self.supervisor;
                return Decision {
                    t,
                    x_hat,
                    energies: Energies::of(&self.params, &x_hat),
                    mode: sup.mode(),
                    path: sup.path(),
                    law: sup.law(),
                    law_entered: true,
                    steps_in_mode: sup.steps_in_mode(),
                    path_jump: None,
                    mode_jump: Some(j),
                    offsets: self.offsets,
                    rezeroed: false,
                };
            }
        }
        self.step(t, x_hat)
    }

    /// The starved-loop threshold of rule 12 in samples at this stage's period.
    pub fn starved_samples(&self) -> u64 {
        self.starved_samples_after(crate::supervisor::STARVED_S)
    }

    /// The starved-loop threshold of rule 12 in samples for a gap of `starved_s` seconds (the
    /// launch's `realtime.starved_s`), at least one sample.
    pub fn starved_samples_after(&self, starved_s: f64) -> u64 {
        ((starved_s / self.ts).ceil() as u64).max(1)
    }

    /// Sample at time `t` with the observer's estimate.
    #[inline]
    pub fn step(&mut self, t: f64, x_hat: State) -> Decision {
        if self.unified {
            let law_entered = !self.started;
            self.started = true;
            let sup = &self.supervisor;
            return Decision {
                t,
                x_hat,
                energies: Energies::of(&self.params, &x_hat),
                mode: sup.mode(),
                path: sup.path(),
                law: Law::Mpc,
                law_entered,
                steps_in_mode: sup.steps_in_mode(),
                path_jump: None,
                mode_jump: None,
                offsets: self.offsets,
                rezeroed: false,
            };
        }
        let mut x_hat = x_hat;
        let mut energies = Energies::of(&self.params, &x_hat);
        let outcome = self.supervisor.step(t, &energies);
        if let Some(j) = outcome.mode_jump {
            if j.to == Mode::Reset {
                self.rest
                    .start((self.rest_window() / self.ts).round() as u64);
            }
        }
        let mut rezeroed = false;
        if outcome.rezero {
            if let Some(delta) = self.rest.correction() {
                self.offsets[0] += delta[0];
                self.offsets[1] += delta[1];
                x_hat[0] -= delta[0];
                x_hat[2] -= delta[1];
                energies = Energies::of(&self.params, &x_hat);
                rezeroed = true;
            }
        }
        let sup = &self.supervisor;
        if sup.mode() == Mode::Reset && sup.timer() >= sup.cfg.timers.t_calib - self.rest_window() {
            self.rest.add([x_hat[0], x_hat[2]]);
        }
        let law_entered =
            !self.started || outcome.mode_jump.is_some() || outcome.path_jump.is_some();
        self.started = true;
        Decision {
            t,
            x_hat,
            energies,
            mode: sup.mode(),
            path: sup.path(),
            law: match sup.law() {
                Law::KappaU => self.catch_law,
                l => l,
            },
            law_entered,
            steps_in_mode: sup.steps_in_mode(),
            path_jump: outcome.path_jump,
            mode_jump: outcome.mode_jump,
            offsets: self.offsets,
            rezeroed,
        }
    }
}

/// The control laws (a controller node's core; a node may serve only some laws).
pub struct ControllerStage {
    pub laws: LawSet,
    torque_limit: f64,
    /// Law and steps in mode of the last decision stepped (none after [`Self::skip`]).
    last: Option<(Law, u64)>,
    /// Model and period of the horizon prediction ([`Self::horizon`]).
    model: Option<(Params, f64)>,
}

impl ControllerStage {
    pub fn new(laws: LawSet, torque_limit: f64) -> Self {
        Self {
            laws,
            torque_limit,
            last: None,
            model: None,
        }
    }
    /// The re-swing plans with `params` from now on (an identified model,
    /// [`EstimatorStage::take_model_update`]); false if there is no re-swing or it refused.
    pub fn set_reswing_model(&mut self, params: &Params) -> bool {
        self.laws
            .reswing
            .as_mut()
            .is_some_and(|r| r.set_params(params))
    }
    /// The model and period the horizon is predicted with.
    pub fn set_model(&mut self, params: Params, ts: f64) {
        self.model = Some((params, ts));
    }
    /// The next torques after `u0` (the command just computed for decision `d`), predicted
    /// with the model: x̂ is stepped with `u0`, the active law evaluated on the predicted state
    /// ([`LawSet::predict`], without changing any law's state), and so on: `out[i]` is the
    /// torque for sample `k + 1 + i`, clipped to the limit. A non-finite prediction ends the
    /// horizon (NaN from there on: the driver does not use it). Returns the samples predicted
    /// (0 without a model). Pure: the stage is not changed, so the loss-free run is unchanged.
    pub fn horizon(&self, d: &Decision, u0: f64, out: &mut [f64]) -> usize {
        out.fill(f64::NAN);
        let Some((p, ts)) = self.model.as_ref() else {
            return 0;
        };
        let mut x = d.x_hat;
        let mut u = u0;
        for (i, slot) in out.iter_mut().enumerate() {
            x = crate::model::integrate::rk4_step(p, &x, u, [0.0; 2], *ts);
            if !x.iter().all(|v| v.is_finite()) {
                return i;
            }
            let raw = self
                .laws
                .predict(d.law, d.steps_in_mode as usize + 1 + i, &x);
            if !raw.is_finite() {
                return i;
            }
            u = raw.clamp(-self.torque_limit, self.torque_limit);
            *slot = u;
        }
        out.len()
    }
    /// A decision for a law this stage does not serve (a controller node computing only some
    /// laws): its stretch of samples ends, the next one it serves starts its law.
    /// The torque limit the laws are clipped to [N·m].
    pub fn torque_limit(&self) -> f64 {
        self.torque_limit
    }
    /// A new torque limit at run time (a live parameter change; the caller checks it).
    pub fn set_torque_limit(&mut self, limit: f64) {
        self.torque_limit = limit;
    }
    pub fn skip(&mut self) {
        self.last = None;
    }
    /// Torque command for a decision, clipped to the limit (non-finite → 0). The law is
    /// (re)started when the decision says so, and also when this stage missed that start (lost
    /// samples in real time: another law or a smaller `steps_in_mode` than last time); in a
    /// lossless sequence both agree, so the offline run is unchanged.
    #[inline]
    pub fn step(&mut self, d: &Decision) -> f64 {
        let missed_start = self
            .last
            .is_none_or(|(law, steps)| law != d.law || d.steps_in_mode < steps);
        self.last = Some((d.law, d.steps_in_mode));
        if d.law_entered || missed_start {
            self.laws.enter(d.law, &d.x_hat, self.torque_limit);
        }
        let raw = self.laws.torque(d.law, d.steps_in_mode as usize, &d.x_hat);
        crate::laws::finite_within(raw, self.torque_limit)
    }
}

#[cfg(test)]
mod predictor_tests {
    use super::DelayPredictor;
    use crate::model::integrate::rk4_step;
    use crate::model::Params;

    #[test]
    fn no_steps_no_predictor() {
        assert!(DelayPredictor::new(Params::p1(), 0.002, 0).is_none());
        assert_eq!(DelayPredictor::new(Params::p1(), 0.002, 10).map(|p| p.steps()), Some(10));
    }

    #[test]
    fn integrates_the_last_n_applied_torques_oldest_first() {
        let (p, ts) = (Params::p1(), 0.002);
        let mut pred = DelayPredictor::new(p, ts, 3).unwrap();
        let x = [3.0, 0.5, 0.2, -1.0];
        // The ring starts with zero torques.
        let first = pred.predict(&x, 1.0);
        let want = rk4_step(&p, &rk4_step(&p, &rk4_step(&p, &x, 0.0, [0.0; 2], ts), 0.0, [0.0; 2], ts), 1.0, [0.0; 2], ts);
        assert_eq!(first, want);
        pred.predict(&x, 2.0);
        pred.predict(&x, 3.0);
        let got = pred.predict(&x, 4.0);
        let want = rk4_step(&p, &rk4_step(&p, &rk4_step(&p, &x, 2.0, [0.0; 2], ts), 3.0, [0.0; 2], ts), 4.0, [0.0; 2], ts);
        assert_eq!(got, want);
        // A non-finite torque is recorded as no torque.
        let got = pred.predict(&x, f64::NAN);
        let want = rk4_step(&p, &rk4_step(&p, &rk4_step(&p, &x, 3.0, [0.0; 2], ts), 4.0, [0.0; 2], ts), 0.0, [0.0; 2], ts);
        assert_eq!(got, want);
    }

    #[test]
    fn predicting_a_delayed_state_recovers_the_present_one() {
        // The state measured n samples late, predicted over the torques applied since, is the
        // present state of the (nominal) plant.
        let (p, ts, n) = (Params::p1(), 0.002, 10);
        let mut pred = DelayPredictor::new(p, ts, n).unwrap();
        let mut traj = vec![[2.5, 0.0, 0.3, 0.0]];
        let mut u_prev = 0.0;
        for k in 0..200 {
            let late = traj[traj.len().saturating_sub(n + 1)];
            let x_hat = pred.predict(&late, u_prev);
            if k > n {
                let now = *traj.last().unwrap();
                for i in 0..4 {
                    assert!((x_hat[i] - now[i]).abs() < 1e-12, "k {k}: {x_hat:?} vs {now:?}");
                }
            }
            let u = (k as f64 * 0.05).sin();
            traj.push(rk4_step(&p, traj.last().unwrap(), u, [0.0; 2], ts));
            u_prev = u;
        }
    }

    #[test]
    fn delay_compensation_key_is_validated() {
        use crate::config::ControllerConfig;
        for bad in [-0.001, 0.6, f64::NAN, f64::INFINITY] {
            let c = ControllerConfig { delay_compensation: bad, ..ControllerConfig::default() };
            let e = c.validate("controller").unwrap_err();
            assert_eq!(e.path, "controller.delay_compensation", "{bad}");
        }
        let c = ControllerConfig { delay_compensation: 0.02, ..ControllerConfig::default() };
        assert!(c.validate("controller").is_ok());
        assert_eq!(ControllerConfig::default().delay_compensation, 0.0);
    }
}
