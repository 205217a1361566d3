//! The hybrid throw-and-catch supervisor of seed 002 §II-B/§III-E (SPEC §4).
//!
//! Controller logic state (q, p, τ): logic mode q, throw-down path p, timer τ. Every sample the
//! supervisor evaluates the jump rules on the energies of the *estimated* state and reports each
//! jump with its time, from→to and the rule that fired.
//!
//! Evaluation order within one sample (documented priority):
//! 1. rule 11 (path p) is applied first, so a throw down started in the same sample uses it;
//! 2. at most one jump of q, the first applicable in the order
//!    **4, 2, 1, 3, 8, 6, 5, 7, 10, 9** — catches (→ −3, → −2) outrank throws, throws outrank
//!    hysteresis exits and timeouts, and the stuck detector / calibration end come last.
//!    With the re-swing on (`controller.reswing`) rule 13 stands just before 8 (and so
//!    replaces it), 14 and 15 just before 7 (14 replaces it): **4, 2, 1, 3, 13, 8, 6, 5, 14, 15,
//!    7, 10, 9**; rule 1 does not fire in q = 3 (the re-swing passes near A_ur / A_ru).
//!
//! The timer τ is reset at every jump, p-only jumps included: τ = 0 at the sample of the jump,
//! n·Ts n samples later, so a timer rule `τ > T` fires at the first sample with n·Ts > T.
//! After a jump the new mode's rules are evaluated from the next sample on (no chains of jumps
//! within one sample). The sets of rule 11 are disjoint for any sane thresholds (c < 2·θ5·g);
//! were both to hold, p = 1 wins.

use crate::error::ConfigError;
use crate::laws::throw::ThrowKind;
use crate::laws::Law;
use crate::model::Energies;
use serde::{Deserialize, Serialize};

/// Logic mode q.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(try_from = "i8", into = "i8")]
pub enum Mode {
    /// q = −3: catch at upright (κ_u).
    CatchUpright,
    /// q = −2: catch at rest (κ_r).
    CatchRest,
    /// q = 0: recovery, energy removal (κ_e).
    Recovery,
    /// q = 1: throw down (α_{ur→r} for p = 1, α_{ru→r} for p = 2).
    ThrowDown,
    /// q = 2: throw up (α_{r→u}).
    ThrowUp,
    /// q = 4: reset / calibration (κ_0).
    Reset,
    /// q = 3: re-swing to the upright from any state (the re-swing NMPC); only with
    /// `controller.reswing` (rules 13–15).
    Reswing,
}

impl Mode {
    pub const ALL: [Mode; 7] = [
        Mode::CatchUpright,
        Mode::CatchRest,
        Mode::Recovery,
        Mode::ThrowDown,
        Mode::ThrowUp,
        Mode::Reset,
        Mode::Reswing,
    ];
    /// The seed's integer code.
    pub fn q(self) -> i8 {
        match self {
            Self::CatchUpright => -3,
            Self::CatchRest => -2,
            Self::Recovery => 0,
            Self::ThrowDown => 1,
            Self::ThrowUp => 2,
            Self::Reset => 4,
            Self::Reswing => 3,
        }
    }
    pub fn name(self) -> &'static str {
        match self {
            Self::CatchUpright => "catch_upright",
            Self::CatchRest => "catch_rest",
            Self::Recovery => "recovery",
            Self::ThrowDown => "throw_down",
            Self::ThrowUp => "throw_up",
            Self::Reset => "reset",
            Self::Reswing => "reswing",
        }
    }
    /// The law this mode applies on path `p`.
    pub fn law(self, path: Path) -> Law {
        match (self, path) {
            (Self::CatchUpright, _) => Law::KappaU,
            (Self::CatchRest, _) => Law::KappaR,
            (Self::Recovery, _) => Law::KappaE,
            (Self::ThrowDown, path) => Law::Throw(path.throw_down()),
            (Self::ThrowUp, _) => Law::Throw(ThrowKind::Up),
            (Self::Reset, _) => Law::Kappa0,
            (Self::Reswing, _) => Law::Reswing,
        }
    }
}

impl TryFrom<i8> for Mode {
    type Error = ConfigError;
    fn try_from(q: i8) -> Result<Self, ConfigError> {
        Mode::ALL.into_iter().find(|m| m.q() == q).ok_or_else(|| {
            ConfigError::value(format!(
                "q = {q} is not a logic mode (expected one of -3, -2, 0, 1, 2, 3, 4)"
            ))
        })
    }
}

impl From<Mode> for i8 {
    fn from(m: Mode) -> i8 {
        m.q()
    }
}

/// Throw-down path p.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(try_from = "u8", into = "u8")]
pub enum Path {
    /// p = 1: from A_ur.
    FromUprightRest,
    /// p = 2: from A_ru.
    FromRestUpright,
}

impl Path {
    pub fn p(self) -> u8 {
        match self {
            Self::FromUprightRest => 1,
            Self::FromRestUpright => 2,
        }
    }
    /// The throw down this path takes.
    pub fn throw_down(self) -> ThrowKind {
        match self {
            Self::FromUprightRest => ThrowKind::DownFromUr,
            Self::FromRestUpright => ThrowKind::DownFromRu,
        }
    }
}

impl TryFrom<u8> for Path {
    type Error = ConfigError;
    fn try_from(p: u8) -> Result<Self, ConfigError> {
        match p {
            1 => Ok(Self::FromUprightRest),
            2 => Ok(Self::FromRestUpright),
            _ => Err(ConfigError::value(format!(
                "p = {p} is not a path (expected 1 or 2)"
            ))),
        }
    }
}

impl From<Path> for u8 {
    fn from(p: Path) -> u8 {
        p.p()
    }
}

/// Energy thresholds (SPEC §4; names follow the seed: `c_u` enter, `c_u_exit` = c̄_u leave).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Thresholds {
    pub c_u: f64,
    pub c_u_exit: f64,
    pub c_r: f64,
    pub c_r_exit: f64,
    pub c_r_to_u: f64,
    pub c_ur_to_r: f64,
    pub c_ru_to_r: f64,
}

impl Default for Thresholds {
    /// Seed 002 values for the P-1.
    fn default() -> Self {
        Self {
            c_u: 0.08,
            c_u_exit: 0.55,
            c_r: 0.2,
            c_r_exit: 2.0,
            c_r_to_u: 0.01,
            c_ur_to_r: 0.1,
            c_ru_to_r: 0.1,
        }
    }
}

/// Timer limits [s].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Timers {
    pub t_r_to_u: f64,
    pub t_ur_to_r: f64,
    pub t_ru_to_r: f64,
    pub t_reset: f64,
    pub t_calib: f64,
}

impl Default for Timers {
    fn default() -> Self {
        Self {
            t_r_to_u: 1.5,
            t_ur_to_r: 2.0,
            t_ru_to_r: 2.0,
            t_reset: 8.0,
            t_calib: 7.0,
        }
    }
}

impl Thresholds {
    /// Checks that every threshold is positive and each exit lies above its entry (the error
    /// is about the table as a whole).
    pub fn check(&self) -> Result<(), ConfigError> {
        let all = [
            ("c_u", self.c_u),
            ("c_u_exit", self.c_u_exit),
            ("c_r", self.c_r),
            ("c_r_exit", self.c_r_exit),
            ("c_r_to_u", self.c_r_to_u),
            ("c_ur_to_r", self.c_ur_to_r),
            ("c_ru_to_r", self.c_ru_to_r),
        ];
        for (name, v) in all {
            if !(v.is_finite() && v > 0.0) {
                return Err(ConfigError::value(format!(
                    "{name} = {v}: expected a finite energy > 0 [J]"
                )));
            }
        }
        if self.c_u_exit <= self.c_u {
            return Err(ConfigError::value(format!(
                "c_u_exit = {} must exceed c_u = {} (hysteresis)",
                self.c_u_exit, self.c_u
            )));
        }
        if self.c_r_exit <= self.c_r {
            return Err(ConfigError::value(format!(
                "c_r_exit = {} must exceed c_r = {} (hysteresis)",
                self.c_r_exit, self.c_r
            )));
        }
        Ok(())
    }
}

impl Timers {
    /// Checks that every timer is a positive duration (the error is about the table).
    pub fn check(&self) -> Result<(), ConfigError> {
        let all = [
            ("t_r_to_u", self.t_r_to_u),
            ("t_ur_to_r", self.t_ur_to_r),
            ("t_ru_to_r", self.t_ru_to_r),
            ("t_reset", self.t_reset),
            ("t_calib", self.t_calib),
        ];
        for (name, v) in all {
            if !(v.is_finite() && v > 0.0) {
                return Err(ConfigError::value(format!(
                    "{name} = {v}: expected a finite duration > 0 [s]"
                )));
            }
        }
        Ok(())
    }
}

/// The jump rule that fired. The variants are the rules of SPEC §4; [`Rule::number`] is the
/// SPEC's numbering, which reports and the `Jump` message carry.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(try_from = "u8", into = "u8")]
pub enum Rule {
    /// 1: near A_ur or A_ru, throw down.
    NearUnstableThrowDown,
    /// 2: W_r < c_r, catch at rest.
    CatchAtRest,
    /// 3: W_r < c_r_to_u at rest, throw up.
    SettledThrowUp,
    /// 4: W_u < c_u, catch at the upright.
    CatchAtUpright,
    /// 5: the throw-down timer expired.
    ThrowDownTimeout,
    /// 6: W_r > c_r_exit, left the rest basin.
    LostRestCatch,
    /// 7: the throw-up timer expired.
    ThrowUpTimeout,
    /// 8: W_u > c_u_exit, lost the upright catch.
    LostUprightCatch,
    /// 9: calibration finished, angles re-zeroed.
    CalibrationDone,
    /// 10: no progress for T_reset, recalibrate.
    Stuck,
    /// 11: path p updated near A_ur / A_ru.
    PathUpdate,
    /// 12: the loop starved (real time: no estimate for [`STARVED_S`] or more, lost or late
    /// samples): the active catch or throw is abandoned for the recovery mode (κ_e), from
    /// which the ordinary rules catch again (rule 4 at once if the arm is still upright).
    Starved,
    /// 13: an operator asked for a calibration (the `calibrate` service): any mode but
    /// q = 4 enters q = 4 (κ_0: the arm goes to rest, rule 9 re-zeroes after T_calib and the
    /// normal cycle resumes from q = 0).
    OperatorCalibrate,
    /// 13: W_u > c_u_exit with the re-swing on (`controller.reswing`): the upright catch is
    /// lost, re-swing to the upright from where the arm is (q = 3) instead of rule 8.
    LostUprightReswing,
    /// 14: the throw-up timer expired with the re-swing on: re-swing (q = 3) instead of rule 7.
    ThrowUpReswing,
    /// 15: the re-swing timer (`controller.reswing.timeout`) expired: recovery (κ_e).
    ReswingTimeout,
}

/// A gap of at least this long without an estimate is a starved loop (rule 12) [s].
pub const STARVED_S: f64 = 0.1;

impl Rule {
    pub const ALL: [Rule; 16] = [
        Rule::NearUnstableThrowDown,
        Rule::CatchAtRest,
        Rule::SettledThrowUp,
        Rule::CatchAtUpright,
        Rule::ThrowDownTimeout,
        Rule::LostRestCatch,
        Rule::ThrowUpTimeout,
        Rule::LostUprightCatch,
        Rule::CalibrationDone,
        Rule::Stuck,
        Rule::PathUpdate,
        Rule::Starved,
        Rule::LostUprightReswing,
        Rule::ThrowUpReswing,
        Rule::ReswingTimeout,
        Rule::OperatorCalibrate,
    ];
    /// The SPEC's rule number (1..=11; 12 is the starved-loop fault of real time, 13-15 the
    /// re-swing's, 16 the operator's calibrate request), as reports and messages carry it.
    pub fn number(self) -> u8 {
        match self {
            Self::NearUnstableThrowDown => 1,
            Self::CatchAtRest => 2,
            Self::SettledThrowUp => 3,
            Self::CatchAtUpright => 4,
            Self::ThrowDownTimeout => 5,
            Self::LostRestCatch => 6,
            Self::ThrowUpTimeout => 7,
            Self::LostUprightCatch => 8,
            Self::CalibrationDone => 9,
            Self::Stuck => 10,
            Self::PathUpdate => 11,
            Self::Starved => 12,
            Self::OperatorCalibrate => 16,
            Self::LostUprightReswing => 13,
            Self::ThrowUpReswing => 14,
            Self::ReswingTimeout => 15,
        }
    }
    /// The rule of a SPEC number, if there is one.
    pub fn from_number(n: u8) -> Option<Rule> {
        Rule::ALL.into_iter().find(|r| r.number() == n)
    }
    pub fn description(self) -> &'static str {
        match self {
            Self::NearUnstableThrowDown => "near A_ur or A_ru: throw down",
            Self::CatchAtRest => "W_r < c_r: catch at rest",
            Self::SettledThrowUp => "W_r < c_r_to_u at rest: throw up",
            Self::CatchAtUpright => "W_u < c_u: catch at upright",
            Self::ThrowDownTimeout => "throw-down timer expired",
            Self::LostRestCatch => "W_r > c_r_exit: left the rest basin",
            Self::ThrowUpTimeout => "throw-up timer expired",
            Self::LostUprightCatch => "W_u > c_u_exit: lost the upright catch",
            Self::CalibrationDone => "calibration finished: angles re-zeroed",
            Self::Stuck => "stuck: no progress for T_reset, recalibrate",
            Self::PathUpdate => "path update near A_ur / A_ru",
            Self::Starved => "starved: no estimate for the loop, recover",
            Self::OperatorCalibrate => "operator calibrate: reset and re-zero",
            Self::LostUprightReswing => "W_u > c_u_exit: lost the upright catch, re-swing",
            Self::ThrowUpReswing => "throw-up timer expired: re-swing",
            Self::ReswingTimeout => "re-swing timer expired: recover",
        }
    }
    /// Description of a rule number from a report or message ("unknown rule" for others).
    pub fn describe_number(n: u8) -> &'static str {
        Rule::from_number(n).map_or("unknown rule", Rule::description)
    }
}

impl TryFrom<u8> for Rule {
    type Error = ConfigError;
    fn try_from(n: u8) -> Result<Self, ConfigError> {
        Rule::from_number(n).ok_or_else(|| ConfigError::value(format!("rule {n}: expected 1..=16")))
    }
}

impl From<Rule> for u8 {
    fn from(r: Rule) -> u8 {
        r.number()
    }
}

/// A reported jump.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Jump {
    /// Time of the sample at which the jump happened [s].
    pub t: f64,
    pub from: Mode,
    pub to: Mode,
    pub from_path: Path,
    pub to_path: Path,
    pub rule: Rule,
}

/// What one supervisor sample produced.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StepOutcome {
    /// Rule 11 changed p.
    pub path_jump: Option<Jump>,
    /// A rule changed q.
    pub mode_jump: Option<Jump>,
    /// Rule 9 fired: the angle offsets must be re-zeroed now.
    pub rezero: bool,
}

/// Configuration of the automaton.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct SupervisorConfig {
    pub thresholds: Thresholds,
    pub timers: Timers,
}

impl SupervisorConfig {
    /// Checks thresholds and timers (error at `thresholds` or `timers`).
    pub fn check(&self) -> Result<(), ConfigError> {
        self.thresholds.check().map_err(|e| e.under("thresholds"))?;
        self.timers.check().map_err(|e| e.under("timers"))
    }
}

/// The hybrid automaton (x̂ is supplied each sample; this holds q, p, τ).
#[derive(Debug, Clone)]
pub struct Supervisor {
    pub cfg: SupervisorConfig,
    ts: f64,
    q: Mode,
    p: Path,
    /// Samples since the last jump (τ = steps · Ts, exact and drift-free): 0 at the sample
    /// of the jump, 1 at the next.
    steps_in_mode: u64,
    /// Whether `step` has run once (the first sample is τ = 0 of the initial mode).
    started: bool,
    /// An operator's calibrate request, taken by the next `step` (rule 16).
    calibrate_requested: bool,
    /// In q = 4 entered by rule 16: the calibration runs to its end (only rule 9 applies).
    operator_reset: bool,
    /// Re-swing on (`controller.reswing`, rules 13–15); None: off.
    reswing: Option<ReswingRules>,
}

/// The supervisor's part of `controller.reswing`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReswingRules {
    /// Rule 15: the re-swing gives up after this long [s].
    pub timeout: f64,
    /// Rule 4 in q = 3 catches at W_u < max(c_u, this) [J]: the re-swing NMPC brings the arm
    /// near the upright, where the catch κ_u takes over sooner than from a throw.
    pub c_catch: f64,
}

impl Supervisor {
    pub fn new(cfg: SupervisorConfig, ts: f64, q0: Mode, p0: Path) -> Self {
        Self {
            cfg,
            ts,
            q: q0,
            p: p0,
            steps_in_mode: 0,
            started: false,
            calibrate_requested: false,
            operator_reset: false,
            reswing: None,
        }
    }
    /// Turns the re-swing (q = 3, rules 13–15) on, or off (None).
    pub fn set_reswing(&mut self, rules: Option<ReswingRules>) {
        self.reswing = rules;
    }
    /// The re-swing rules, when the re-swing is on.
    pub fn reswing(&self) -> Option<ReswingRules> {
        self.reswing
    }

    /// The operator's calibrate request (an input of the automaton, like the estimate): the
    /// next `step` enters q = 4 by rule 16 (after rule 11, before every other mode rule) unless
    /// q = 4 already, where the request is dropped (a calibration is under way). Several
    /// requests before a step are one. A calibration entered so runs to its end: until rule 9
    /// (τ > T_calib) no other rule applies, rule 11 included (SPEC's rule 4 would re-catch an
    /// arm still upright at once, and a path update would restart τ while the arm settles).
    pub fn request_calibration(&mut self) {
        self.calibrate_requested = true;
    }

    /// Whether a calibrate request waits for the next step.
    pub fn calibration_requested(&self) -> bool {
        self.calibrate_requested
    }
    pub fn mode(&self) -> Mode {
        self.q
    }
    pub fn path(&self) -> Path {
        self.p
    }
    pub fn law(&self) -> Law {
        self.q.law(self.p)
    }
    /// τ [s].
    pub fn timer(&self) -> f64 {
        self.steps_in_mode as f64 * self.ts
    }
    /// Samples since the last jump.
    pub fn steps_in_mode(&self) -> u64 {
        self.steps_in_mode
    }

    /// The mode rule that applies in mode `q` with energies `e` and timer `tau`, in priority order.
    pub fn applicable_rule(
        &self,
        q: Mode,
        p: Path,
        tau: f64,
        e: &Energies,
    ) -> Option<(Rule, Mode)> {
        use Mode::*;
        let c = &self.cfg.thresholds;
        let t = &self.cfg.timers;
        let near_ur = e.w_ur < c.c_ur_to_r;
        let near_ru = e.w_ru < c.c_ru_to_r;
        let reswing = self.reswing.is_some();
        let t_reswing = self.reswing.map_or(f64::INFINITY, |r| r.timeout);
        let c_catch = match (q, self.reswing) {
            (Reswing, Some(r)) => c.c_u.max(r.c_catch),
            _ => c.c_u,
        };
        let throw_down_limit = match p {
            Path::FromUprightRest => t.t_ur_to_r,
            Path::FromRestUpright => t.t_ru_to_r,
        };
        let candidates = [
            (
                Rule::CatchAtUpright,
                q != CatchUpright && e.w_u < c_catch,
                CatchUpright,
            ),
            (
                Rule::CatchAtRest,
                matches!(q, Recovery | ThrowDown) && e.w_r < c.c_r,
                CatchRest,
            ),
            (
                Rule::NearUnstableThrowDown,
                !matches!(q, ThrowDown | Reswing) && (near_ur || near_ru),
                ThrowDown,
            ),
            (
                Rule::SettledThrowUp,
                q == CatchRest && e.w_r < c.c_r_to_u,
                ThrowUp,
            ),
            (
                Rule::LostUprightReswing,
                reswing && q == CatchUpright && e.w_u > c.c_u_exit,
                Reswing,
            ),
            (
                Rule::LostUprightCatch,
                q == CatchUpright && e.w_u > c.c_u_exit,
                Recovery,
            ),
            (
                Rule::LostRestCatch,
                q == CatchRest && e.w_r > c.c_r_exit,
                Recovery,
            ),
            (
                Rule::ThrowDownTimeout,
                q == ThrowDown && tau > throw_down_limit,
                Recovery,
            ),
            (
                Rule::ThrowUpReswing,
                reswing && q == ThrowUp && tau > t.t_r_to_u,
                Reswing,
            ),
            (
                Rule::ReswingTimeout,
                q == Reswing && tau > t_reswing,
                Recovery,
            ),
            (
                Rule::ThrowUpTimeout,
                q == ThrowUp && tau > t.t_r_to_u,
                Recovery,
            ),
            (
                Rule::Stuck,
                matches!(q, Recovery | CatchRest) && tau > t.t_reset,
                Reset,
            ),
            (
                Rule::CalibrationDone,
                q == Reset && tau > t.t_calib,
                Recovery,
            ),
        ];
        candidates
            .into_iter()
            .find(|(_, applies, _)| *applies)
            .map(|(rule, _, to)| (rule, to))
    }

    /// Real time: `n` samples passed without an estimate (lost or late); τ counts them, so
    /// the timers and the throws' schedules stay on the sample clock. Loss-free runs never call
    /// this.
    pub fn skip(&mut self, n: u64) {
        if self.started {
            self.steps_in_mode += n;
        }
    }

    /// The starved-loop fault (rule 12) at time `t`: a catch or a throw is abandoned for the
    /// recovery mode (τ = 0); recovery and reset are left alone (None).
    pub fn starve(&mut self, t: f64) -> Option<Jump> {
        if matches!(self.q, Mode::Recovery | Mode::Reset) {
            return None;
        }
        let j = Jump {
            t,
            from: self.q,
            to: Mode::Recovery,
            from_path: self.p,
            to_path: self.p,
            rule: Rule::Starved,
        };
        self.q = Mode::Recovery;
        self.steps_in_mode = 0;
        self.started = true;
        Some(j)
    }

    /// One sample at time `t` with the energies of the estimated state. Advances τ.
    pub fn step(&mut self, t: f64, e: &Energies) -> StepOutcome {
        if self.started {
            self.steps_in_mode += 1;
        }
        self.started = true;
        let mut out = StepOutcome::default();
        let c = &self.cfg.thresholds;
        let operator_reset = self.operator_reset && self.q == Mode::Reset;
        // Rule 11 first.
        let new_p = if operator_reset {
            self.p
        } else if e.w_ur < c.c_ur_to_r {
            Path::FromUprightRest
        } else if e.w_ru < c.c_ru_to_r {
            Path::FromRestUpright
        } else {
            self.p
        };
        if new_p != self.p {
            out.path_jump = Some(Jump {
                t,
                from: self.q,
                to: self.q,
                from_path: self.p,
                to_path: new_p,
                rule: Rule::PathUpdate,
            });
            self.p = new_p;
            self.steps_in_mode = 0;
        }
        let tau = self.timer();
        let operator = std::mem::take(&mut self.calibrate_requested) && self.q != Mode::Reset;
        let rule = if operator {
            Some((Rule::OperatorCalibrate, Mode::Reset))
        } else if operator_reset {
            (tau > self.cfg.timers.t_calib).then_some((Rule::CalibrationDone, Mode::Recovery))
        } else {
            self.applicable_rule(self.q, self.p, tau, e)
        };
        if let Some((rule, to)) = rule {
            out.mode_jump = Some(Jump {
                t,
                from: self.q,
                to,
                from_path: self.p,
                to_path: self.p,
                rule,
            });
            out.rezero = rule == Rule::CalibrationDone;
            self.operator_reset = rule == Rule::OperatorCalibrate;
            self.q = to;
            self.steps_in_mode = 0;
        }
        out
    }
}

#[cfg(test)]
mod tests;
