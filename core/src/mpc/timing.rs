//! A timed NMHE + NMPC closed loop (the core of `pendubot bench mpc`). Core has no clocks:
//! the caller passes `now()` (nanoseconds, any origin) and, optionally, an allocation
//! counter; both are read around each phase.
//!
//! Per sample, in the order of a real-time loop: measurement (quantized encoders) → NMHE
//! estimation phase → NMPC feedback phase → torque applied (plant RK4 over Ts, ZOH) → NMHE
//! preparation → NMPC preparation.

use super::config::{NmheConfig, NmpcConfig};
use super::nmhe::{Nmhe, NmheStats};
use super::nmpc::{Nmpc, NmpcStats, Target};
use crate::error::ConfigError;
use crate::model::integrate::rk4_step;
use crate::model::{wrap_pi, Params, State};
use std::f64::consts::{PI, TAU};

/// Phase durations of one sample [ns].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PhaseTimes {
    pub mhe_estimate: u64,
    pub mpc_feedback: u64,
    pub mhe_prepare: u64,
    pub mpc_prepare: u64,
}

impl PhaseTimes {
    pub fn total(&self) -> u64 {
        self.mhe_estimate + self.mpc_feedback + self.mhe_prepare + self.mpc_prepare
    }
}

/// One sample of the run.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SampleRecord {
    pub t: f64,
    pub times: PhaseTimes,
    pub mhe_iterations: usize,
    pub mpc_iterations: usize,
    pub mpc_failed: bool,
    /// Heap allocations counted during the four phases.
    pub allocations: u64,
    pub u: f64,
    /// True plant state at the measurement and the estimate of it.
    pub x: State,
    pub x_hat: State,
}

/// Outcome of one setpoint of a schedule.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SetpointOutcome {
    pub target: Target,
    pub commanded_at_s: f64,
    /// First time after which the state stayed within |angle errors| < 0.05 rad,
    /// |velocities| < 0.5 rad/s until the next change (None: never reached, or not held).
    pub reached_at_s: Option<f64>,
    /// Reached and still there at the next change (or the end).
    pub held: bool,
}

/// The whole timed run.
#[derive(Debug, Clone, PartialEq)]
pub struct TimedRun {
    pub samples: Vec<SampleRecord>,
    pub setpoints: Vec<SetpointOutcome>,
    pub mpc: NmpcStats,
    pub mhe: NmheStats,
    pub max_abs_u: f64,
    /// RMS velocity estimation error [rad/s] over the run.
    pub velocity_rms_error: f64,
}

/// Seed 004's unforced sequence from rest: ↓↑ at 0 s, ↑↑ at 5 s, ↓↓ at 10 s.
pub fn seed004_unforced_schedule() -> Vec<(f64, Target)> {
    let t = |phi1: f64, phi2: f64| Target {
        phi1,
        phi2,
        u_ref: 0.0,
    };
    vec![(0.0, t(PI, PI)), (5.0, t(0.0, 0.0)), (10.0, t(PI, 0.0))]
}

/// Seed 004's forced sequence, rest to rest: link 1 at ±π/4 from the downward and the upward
/// vertical with link 2 up, 5 s apart (3π/4, π/4, −π/4, −3π/4), then rest at 20 s.
pub fn seed004_forced_schedule(p: &Params) -> Vec<(f64, Target)> {
    use std::f64::consts::FRAC_PI_4;
    let up = |phi1: f64| Target {
        phi1,
        phi2: -phi1,
        u_ref: -p.theta[3] * p.g * phi1.sin(),
    };
    vec![
        (0.0, up(PI - FRAC_PI_4)),
        (5.0, up(FRAC_PI_4)),
        (10.0, up(-FRAC_PI_4)),
        (15.0, up(-PI + FRAC_PI_4)),
        (
            20.0,
            Target {
                phi1: PI,
                phi2: 0.0,
                u_ref: 0.0,
            },
        ),
    ]
}

/// Within the "reached" tolerances of a target.
pub fn at_target(x: &State, t: &Target) -> bool {
    wrap_pi(x[0] - t.phi1).abs() < 0.05
        && wrap_pi(x[0] + x[2] - t.phi1 - t.phi2).abs() < 0.05
        && x[1].abs() < 0.5
        && x[3].abs() < 0.5
}

fn quantize(a: f64, counts: u32) -> f64 {
    if counts == 0 {
        return a;
    }
    let q = TAU / counts as f64;
    (a / q).round() * q
}

/// Runs the closed loop from rest (`[π, 0, 0, 0]`) for `duration` s through `schedule`.
#[allow(clippy::too_many_arguments)]
pub fn run_timed(
    params: Params,
    mpc_cfg: NmpcConfig,
    mhe_cfg: NmheConfig,
    schedule: &[(f64, Target)],
    duration: f64,
    counts_per_rev: u32,
    now: &mut dyn FnMut() -> u64,
    allocations: &mut dyn FnMut() -> u64,
) -> Result<TimedRun, ConfigError> {
    if (mpc_cfg.ts - mhe_cfg.ts).abs() > 1e-12 {
        return Err(ConfigError {
            path: "nmhe.ts".into(),
            message: format!("{}: must equal the NMPC's ts ({})", mhe_cfg.ts, mpc_cfg.ts),
        });
    }
    let ts = mpc_cfg.ts;
    let x0: State = [PI, 0.0, 0.0, 0.0];
    let mut mpc = Nmpc::new(params, mpc_cfg)?;
    let mut mhe = Nmhe::new(params, mhe_cfg, &x0)?;
    let steps = (duration / ts).round() as usize;
    let mut samples = Vec::with_capacity(steps);
    let mut xs = Vec::with_capacity(steps);
    let mut x = x0;
    let mut max_u: f64 = 0.0;
    let mut se = 0.0;
    for k in 0..steps {
        let t = k as f64 * ts;
        if let Some((_, tgt)) = schedule.iter().rev().find(|(at, _)| t + 1e-9 >= *at) {
            mpc.set_target(*tgt);
        }
        let y = [
            quantize(x[0], counts_per_rev),
            quantize(x[2], counts_per_rev),
        ];
        let a0 = allocations();
        let t0 = now();
        let xh = mhe.estimate(y);
        let t1 = now();
        let plan = mpc.feedback(&xh);
        let t2 = now();
        let u = plan.u;
        let mhe_it = mhe.stats().last_qp_iterations;
        x = rk4_step(&params, &x, u, [0.0; 2], ts);
        let t3 = now();
        mhe.prepare(u);
        let t4 = now();
        mpc.prepare();
        let t5 = now();
        let a1 = allocations();
        se += (xh[1] - xs_last(&xs, &x0)[1]).powi(2) + (xh[3] - xs_last(&xs, &x0)[3]).powi(2);
        let x_meas = *xs_last(&xs, &x0);
        xs.push(x);
        max_u = max_u.max(u.abs());
        samples.push(SampleRecord {
            t,
            times: PhaseTimes {
                mhe_estimate: t1.saturating_sub(t0),
                mpc_feedback: t2.saturating_sub(t1),
                mhe_prepare: t4.saturating_sub(t3),
                mpc_prepare: t5.saturating_sub(t4),
            },
            mhe_iterations: mhe_it,
            mpc_iterations: plan.qp_iterations,
            mpc_failed: plan.error.is_some(),
            allocations: a1.saturating_sub(a0),
            u,
            x: x_meas,
            x_hat: xh,
        });
    }
    // xs[k] is the state at (k+1)·ts.
    let mut tracker = super::setpoint::SetpointTracker::new(schedule.to_vec());
    for (k, xk) in xs.iter().enumerate() {
        let t = (k + 1) as f64 * ts;
        // A change at t takes effect for the states from t on (the sample at t is commanded
        // with the new target).
        while tracker.change_at(t - 0.5 * ts).is_some() {}
        tracker.observe(t, xk);
    }
    let setpoints = tracker.finish();
    Ok(TimedRun {
        samples,
        setpoints,
        mpc: mpc.stats(),
        mhe: mhe.stats(),
        max_abs_u: max_u,
        velocity_rms_error: (se / (2.0 * steps.max(1) as f64)).sqrt(),
    })
}

/// The true state at the time of the current measurement.
fn xs_last<'a>(xs: &'a [State], x0: &'a State) -> &'a State {
    xs.last().unwrap_or(x0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn timed_unforced_run_reaches_every_setpoint_and_reads_the_clock_per_phase() {
        let mut clock = 0u64;
        // A fake clock: each read advances by 1 µs, so every phase measures 1000 ns.
        let mut now = || {
            clock += 1000;
            clock
        };
        let mut no_alloc = || 0u64;
        let run = run_timed(
            Params::p1(),
            NmpcConfig {
                torque_limit: 6.0,
                ..NmpcConfig::default()
            },
            NmheConfig::default(),
            &seed004_unforced_schedule(),
            15.0,
            5000,
            &mut now,
            &mut no_alloc,
        )
        .unwrap();
        assert_eq!(run.samples.len(), 1500);
        assert!(run.samples.iter().all(|s| s.times.total() == 4000));
        for sp in &run.setpoints {
            assert!(sp.held, "setpoint {:?} not reached and held", sp);
        }
        assert!(run.max_abs_u <= 6.0);
        assert_eq!(run.mpc.failures + run.mhe.failures, 0);
        assert!(
            run.velocity_rms_error < 0.05,
            "velocity RMS {}",
            run.velocity_rms_error
        );
    }
}
