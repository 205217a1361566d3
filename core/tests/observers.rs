//! Integration tests of the model-based observers (SPEC §5): high-gain, sliding-mode, Luenberger
//! (full and reduced order) and the extended Kalman filter.
//!
//! Every convergence test runs the simulated P-1 (RK4 plant, 5000-count encoders, Ts = 0.5 ms)
//! under a known torque from a state the observer does not know: it is reset at the first
//! measurement (velocities assumed 0) while the true velocities are 3 and −3 rad/s.

use pendubot_core::config::Scenario;
use pendubot_core::design::Design;
use pendubot_core::model::dynamics::derivative;
use pendubot_core::model::params::SEED004_FRICTION_GAMMA;
use pendubot_core::model::{Equilibrium, Params, ShoulderFriction, State};
use pendubot_core::observers::ekf::jacobian;
use pendubot_core::observers::{
    Ekf, EkfNoise, HgoStart, HighGain, HighGainGains, Luenberger, LuenbergerReduced, Observer,
    ObserverConfig, SlidingMode, SlidingModeGains, VelocityLimit,
};
use pendubot_core::plant::{RigConfig, SimulatedPlant};
use pendubot_core::sim::{run, StopRule};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::f64::consts::{PI, TAU};

const TS: f64 = 0.0005;

// ---------------------------------------------------------------------------------------------
// Allocation counter (per thread): proves `update` does not allocate.
// ---------------------------------------------------------------------------------------------

struct Counting;

thread_local! {
    static ALLOCS: Cell<u64> = const { Cell::new(0) };
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCS.with(|c| c.set(c.get() + 1));
        System.alloc(layout)
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        System.dealloc(ptr, layout)
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCS.with(|c| c.set(c.get() + 1));
        System.realloc(ptr, layout, new_size)
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocations() -> u64 {
    ALLOCS.with(|c| c.get())
}

// ---------------------------------------------------------------------------------------------
// Helpers
// ---------------------------------------------------------------------------------------------

fn p1() -> Params {
    Params::p1()
}

/// Start of every convergence run: near the hanging rest A_r, 3 rad/s on link 1 and −3 rad/s
/// relative on the elbow (link 2 initially still in space).
const X0: State = [3.0, 3.0, 0.2, -3.0];

/// A swing about A_r driven by a 0.5 N·m, 1 Hz sinusoid: amplitude ≈ 1.1 rad, velocities up
/// to 9 rad/s — nonlinear, for the observers on the nonlinear model.
fn sinusoid(t: f64) -> f64 {
    0.5 * (TAU * t).sin()
}

/// A gentler swing (0.3 N·m, 0.7 Hz): amplitude ≈ 0.46 rad, velocities up to 3.9 rad/s — for
/// the observers on the linearization at A_r.
fn gentle(t: f64) -> f64 {
    0.3 * (TAU * 0.7 * t).sin()
}

/// One record per sample: (t, true state, estimate).
type Trace = Vec<(f64, State, State)>;

/// Runs the plant from `x0` under `torque(t)`, the observer fed as the estimator stage feeds it
/// (reset at the first measurement, then `update(y(k), u(k−1))`).
fn track(obs: &mut dyn Observer, x0: State, torque: impl Fn(f64) -> f64, duration: f64) -> Trace {
    let mut plant = SimulatedPlant::new(p1(), RigConfig::default(), TS, x0, vec![], 7);
    let n = (duration / TS).round() as usize;
    let mut out = Vec::with_capacity(n);
    let mut u_prev = 0.0;
    for k in 0..n {
        let t = plant.time();
        let y = plant.measure();
        let xh = if k == 0 {
            obs.reset(y);
            obs.update(y, 0.0)
        } else {
            obs.update(y, u_prev)
        };
        out.push((t, plant.state(), xh));
        u_prev = plant.advance(torque(t));
    }
    out
}

/// Largest velocity error (both joints) for t in [t0, t1].
fn max_velocity_error(tr: &Trace, t0: f64, t1: f64) -> f64 {
    tr.iter()
        .filter(|(t, ..)| *t >= t0 - 1e-12 && *t <= t1 + 1e-12)
        .map(|(_, x, xh)| (xh[1] - x[1]).abs().max((xh[3] - x[3]).abs()))
        .fold(0.0, f64::max)
}

/// RMS velocity error (both joints pooled) for t in [t0, t1].
fn rms_velocity_error(tr: &Trace, t0: f64, t1: f64) -> f64 {
    let (mut s, mut n) = (0.0, 0usize);
    for (t, x, xh) in tr {
        if *t >= t0 - 1e-12 && *t <= t1 + 1e-12 {
            s += (xh[1] - x[1]).powi(2) + (xh[3] - x[3]).powi(2);
            n += 2;
        }
    }
    (s / n as f64).sqrt()
}

/// Spectral radius of a 2×2 or 4×4 real matrix.
trait SpectralRadius {
    fn rho(&self) -> f64;
}

impl SpectralRadius for nalgebra::Matrix2<f64> {
    fn rho(&self) -> f64 {
        self.complex_eigenvalues()
            .iter()
            .map(|e| e.norm())
            .fold(0.0, f64::max)
    }
}

impl SpectralRadius for nalgebra::Matrix4<f64> {
    fn rho(&self) -> f64 {
        self.complex_eigenvalues()
            .iter()
            .map(|e| e.norm())
            .fold(0.0, f64::max)
    }
}

fn spectral_radius(m: &impl SpectralRadius) -> f64 {
    m.rho()
}

/// The convergence requirement shared by all observers: the velocity error is below 0.3 rad/s
/// at every sample from `t_conv` to `t_conv` + 2 s, and its RMS over that window is below `rms`.
fn assert_converges(label: &str, tr: &Trace, t_conv: f64, max_bound: f64, rms_bound: f64) {
    let e0 = max_velocity_error(tr, 0.0, 0.0);
    assert!(
        e0 >= 2.9,
        "{label}: the observer should start wrong (e0 = {e0})"
    );
    let emax = max_velocity_error(tr, t_conv, t_conv + 2.0);
    let erms = rms_velocity_error(tr, t_conv, t_conv + 2.0);
    eprintln!("{label}: |e_v| max {emax:.4} rms {erms:.4} rad/s after {t_conv} s");
    assert!(
        emax < max_bound,
        "{label}: velocity error {emax} rad/s after {t_conv} s (bound {max_bound})"
    );
    assert!(
        erms < rms_bound,
        "{label}: RMS velocity error {erms} rad/s over 2 s (bound {rms_bound})"
    );
}

fn hgo_gains() -> HighGainGains {
    match ObserverConfig::high_gain() {
        ObserverConfig::HighGain {
            epsilon,
            h_p,
            h_v,
            model_term,
            start,
            velocity_limit,
            substeps,
        } => HighGainGains {
            epsilon,
            h_p,
            h_v,
            model_term,
            start,
            // `auto` is the design's limit; these observer-level tests use 40 rad/s (above any
            // velocity of their swings).
            velocity_limit: velocity_limit.resolve(Some(40.0)),
            substeps,
        },
        _ => unreachable!(),
    }
}

fn smo_gains() -> SlidingModeGains {
    match ObserverConfig::sliding_mode() {
        ObserverConfig::SlidingMode {
            gamma1,
            gamma2,
            lambda1,
            lambda2,
            boundary_layer,
            substeps,
        } => SlidingModeGains {
            gamma1,
            gamma2,
            lambda1,
            lambda2,
            boundary_layer,
            substeps,
        },
        _ => unreachable!(),
    }
}

fn ekf_noise() -> EkfNoise {
    match ObserverConfig::lqg() {
        ObserverConfig::Ekf {
            process_noise,
            counts_per_rev,
            measurement_noise_std,
            initial_velocity_std,
        } => EkfNoise {
            process_noise,
            counts_per_rev,
            measurement_noise_std,
            initial_velocity_std,
        },
        _ => unreachable!(),
    }
}

// ---------------------------------------------------------------------------------------------
// Convergence from a wrong initial velocity on a known trajectory
// ---------------------------------------------------------------------------------------------

#[test]
fn hgo_with_model_term_converges() {
    let mut o = HighGain::new(&p1(), &hgo_gains(), TS);
    let tr = track(&mut o, X0, sinusoid, 2.2);
    assert_converges("hgo", &tr, 0.1, 0.3, 0.02);
}

#[test]
fn hgo_linear_form_converges_up_to_its_lag() {
    // Without the model term a constant acceleration a leaves the velocity error ε h_p/h_v · a
    // (error dynamics driven by the unmodelled φ̈). Bound: that lag at the largest acceleration
    // of the run, plus 0.1 rad/s for the quantization noise.
    let g = HighGainGains {
        model_term: false,
        ..hgo_gains()
    };
    let mut o = HighGain::new(&p1(), &g, TS);
    let tr = track(&mut o, X0, gentle, 2.2);
    let acc_max = tr
        .iter()
        .filter(|(t, ..)| *t >= 0.1)
        .map(|(t, x, _)| {
            let d = derivative(&p1(), x, gentle(*t), [0.0; 2]);
            d[1].abs().max(d[3].abs())
        })
        .fold(0.0, f64::max);
    let lag = g.epsilon * g.h_p[0] / g.h_v[0] * acc_max;
    let emax = max_velocity_error(&tr, 0.1, 2.1);
    let erms = rms_velocity_error(&tr, 0.1, 2.1);
    eprintln!(
        "hgo linear: |e_v| max {emax:.4} rms {erms:.4} rad/s after 0.1 s; lag bound {lag:.3} \
         (max |acc| {acc_max:.1} rad/s^2)"
    );
    assert!(max_velocity_error(&tr, 0.0, 0.0) >= 2.9);
    assert!(emax < lag + 0.1, "{emax} vs lag {lag}");
    assert!(erms < 0.5 * lag + 0.05, "RMS {erms} vs lag {lag}");
}

#[test]
fn smo_converges() {
    let mut o = SlidingMode::new(&p1(), &smo_gains(), TS);
    let tr = track(&mut o, X0, sinusoid, 2.2);
    assert_converges("smo", &tr, 0.1, 0.3, 0.02);
}

#[test]
fn smo_without_boundary_layer_converges() {
    // The sign function chatters (Λ2 h per sub-step), hence the looser RMS bound.
    let g = SlidingModeGains {
        boundary_layer: 0.0,
        ..smo_gains()
    };
    let mut o = SlidingMode::new(&p1(), &g, TS);
    let tr = track(&mut o, X0, sinusoid, 2.2);
    assert_converges("smo sgn", &tr, 0.1, 0.3, 0.1);
}

#[test]
fn luenberger_full_order_converges_near_its_equilibrium() {
    // Linearized at the hanging rest, about which the gentle swing moves (≈ 0.46 rad): the
    // linearization error leaves a small bias, hence the looser RMS bound.
    let mut o = Luenberger::new(&p1(), Equilibrium::Rest, [100.0; 2], [1.0; 2], TS);
    let tr = track(&mut o, X0, gentle, 2.2);
    assert_converges("luenberger", &tr, 0.1, 0.3, 0.08);
}

#[test]
fn luenberger_reduced_order_converges_near_its_equilibrium() {
    let mut o = LuenbergerReduced::new(&p1(), Equilibrium::Rest, [100.0; 2], TS);
    let tr = track(&mut o, X0, gentle, 2.2);
    assert_converges("luenberger reduced", &tr, 0.1, 0.3, 0.08);
}

#[test]
fn ekf_converges_and_its_covariance_stays_symmetric_positive_definite() {
    let mut o = Ekf::new(&p1(), &ekf_noise(), TS);
    let mut plant = SimulatedPlant::new(p1(), RigConfig::default(), TS, X0, vec![], 7);
    let mut tr = Vec::new();
    let mut u_prev = 0.0;
    for k in 0..4400 {
        let t = plant.time();
        let y = plant.measure();
        let xh = if k == 0 {
            o.reset(y);
            o.update(y, 0.0)
        } else {
            o.update(y, u_prev)
        };
        let p = o.covariance();
        let asym = (p - p.transpose()).norm();
        assert!(
            asym <= 1e-12 * p.norm(),
            "k = {k}: P not symmetric ({asym})"
        );
        assert!(
            p.cholesky().is_some(),
            "k = {k}: P not positive definite: {p}"
        );
        tr.push((t, plant.state(), xh));
        u_prev = plant.advance(sinusoid(t));
    }
    assert_converges("ekf", &tr, 0.1, 0.3, 0.02);
    // The filter's own velocity standard deviation is consistent with the error it makes.
    let p = o.covariance();
    let sd = p[(1, 1)].sqrt().max(p[(3, 3)].sqrt());
    assert!(sd < 0.1, "stationary velocity std {sd} rad/s");
}

#[test]
fn observers_built_from_config_run_the_same_code() {
    // `build` is what the sim and the observer node call: same estimates as the direct types.
    let cfgs = [
        ObserverConfig::high_gain(),
        ObserverConfig::sliding_mode(),
        ObserverConfig::lqg(),
        ObserverConfig::Luenberger {
            equilibrium: Equilibrium::Rest,
            omega: [100.0; 2],
            zeta: [1.0; 2],
        },
        ObserverConfig::LuenbergerReduced {
            equilibrium: Equilibrium::Rest,
            omega: [100.0; 2],
        },
    ];
    let mut direct: Vec<Box<dyn Observer>> = vec![
        Box::new(HighGain::new(&p1(), &hgo_gains(), TS)),
        Box::new(SlidingMode::new(&p1(), &smo_gains(), TS)),
        Box::new(Ekf::new(&p1(), &ekf_noise(), TS)),
        Box::new(Luenberger::new(
            &p1(),
            Equilibrium::Rest,
            [100.0; 2],
            [1.0; 2],
            TS,
        )),
        Box::new(LuenbergerReduced::new(
            &p1(),
            Equilibrium::Rest,
            [100.0; 2],
            TS,
        )),
    ];
    for (c, d) in cfgs.iter().zip(direct.iter_mut()) {
        c.check().expect("defaults are valid");
        let mut b = c.build(&p1(), TS);
        assert_eq!(b.name(), d.name());
        let a = track(b.as_mut(), X0, sinusoid, 0.3);
        let e = track(d.as_mut(), X0, sinusoid, 0.3);
        assert_eq!(a, e, "{}", b.name());
    }
}

// ---------------------------------------------------------------------------------------------
// Stability conditions of the gains
// ---------------------------------------------------------------------------------------------

#[test]
fn hgo_error_dynamics_are_stable_and_discretised_accurately() {
    let g = hgo_gains();
    assert!(g.h_p.iter().chain(g.h_v.iter()).all(|h| *h > 0.0));
    let o = HighGain::new(&p1(), &g, TS);
    for j in 0..2 {
        // Continuous error matrix [[−h_p/ε, 1], [−h_v/ε², 0]]: eigenvalues λ/ε, Re < 0.
        let eps = g.epsilon;
        let a = nalgebra::Matrix2::new(-g.h_p[j] / eps, 1.0, -g.h_v[j] / (eps * eps), 0.0);
        for e in a.complex_eigenvalues().iter() {
            assert!(e.re < 0.0, "continuous eigenvalue {e}");
        }
        // Discretised (RK4 sub-steps) error map: inside the unit circle and close to exp(A Ts).
        let m = o.error_transition(j);
        let rho = spectral_radius(&m);
        assert!(rho < 1.0, "joint {j}: spectral radius {rho}");
        let exact = pendubot_core::linalg::expm(&(a * TS));
        assert!(
            (m - exact).norm() < 1e-5 * exact.norm(),
            "RK4 map {m} vs exp {exact}"
        );
        // Double pole at 1/ε = 100 rad/s → e^{−0.05} per sample.
        assert!((rho - (-TS / eps).exp()).abs() < 1e-3, "rho = {rho}");
    }
    // A very small ε is handled by more sub-steps, not by an unstable step.
    let stiff = HighGainGains { epsilon: 1e-4, ..g };
    let o = HighGain::new(&p1(), &stiff, TS);
    assert!(o.substeps() >= 5, "substeps {}", o.substeps());
    for j in 0..2 {
        assert!(spectral_radius(&o.error_transition(j)) < 1.0);
    }
}

#[test]
fn hgo_gains_must_be_positive() {
    let bad = ObserverConfig::HighGain {
        epsilon: 0.01,
        h_p: [2.0, 0.0],
        h_v: [1.0, 1.0],
        model_term: true,
        start: HgoStart::Measured,
        velocity_limit: VelocityLimit::Off,
        substeps: 1,
    };
    let e = bad.check().expect_err("h_p = 0 is not Hurwitz");
    assert_eq!(e.path, "h_p[1]", "{}", e.message);
    let bad = ObserverConfig::HighGain {
        epsilon: 0.0,
        h_p: [2.0, 2.0],
        h_v: [1.0, -1.0],
        model_term: true,
        start: HgoStart::Measured,
        velocity_limit: VelocityLimit::Off,
        substeps: 1,
    };
    assert_eq!(bad.check().unwrap_err().path, "epsilon");
}

#[test]
fn smo_gains_satisfy_the_sliding_and_layer_conditions() {
    let g = smo_gains();
    // Λ1 dominates the initial velocity error of the convergence tests (3 rad/s) with margin.
    assert!(g.lambda1.iter().all(|l| *l > 3.0 * 2.0));
    let o = SlidingMode::new(&p1(), &g, TS);
    let h = TS / o.substeps() as f64;
    for j in 0..2 {
        // Sliding convergence rate Λ2/Λ1 > 0; the layer is no thinner than the dead-beat width.
        assert!(g.lambda2[j] / g.lambda1[j] > 0.0);
        let min = h * g.lambda1[j] / (1.0 - h * g.gamma1[j]);
        assert!(o.layer()[j] >= min - 1e-15);
        let m = o.layer_error_transition(j).expect("layer on");
        let rho = spectral_radius(&m);
        assert!(rho < 1.0, "joint {j}: layer error spectral radius {rho}");
    }
    // Asking for a thinner layer than the sub-step move gives the dead-beat width, still stable.
    let thin = SlidingModeGains {
        boundary_layer: 1e-9,
        ..g
    };
    let o = SlidingMode::new(&p1(), &thin, TS);
    for j in 0..2 {
        assert!(o.layer()[j] > 1e-4);
        assert!(spectral_radius(&o.layer_error_transition(j).unwrap()) < 1.0);
    }
    // No layer: the sign function, no linear map.
    let sgn = SlidingModeGains {
        boundary_layer: 0.0,
        ..g
    };
    assert!(SlidingMode::new(&p1(), &sgn, TS)
        .layer_error_transition(0)
        .is_none());
}

#[test]
fn luenberger_full_order_places_the_requested_poles() {
    for eq in [
        Equilibrium::Upright,
        Equilibrium::Rest,
        Equilibrium::UprightRest,
        Equilibrium::RestUpright,
    ] {
        for (omega, zeta) in [([100.0, 100.0], [1.0, 1.0]), ([60.0, 150.0], [0.7, 1.5])] {
            let o = Luenberger::new(&p1(), eq, omega, zeta, TS);
            let m = o.error_transition();
            let mut got: Vec<_> = m.complex_eigenvalues().iter().copied().collect();
            let want = o.placed_poles();
            for w in &want {
                assert!(w.norm() < 1.0);
                // Match each wanted pole to the nearest eigenvalue (double poles are perturbed
                // by rounding to O(sqrt(machine eps))).
                let (i, d) = got
                    .iter()
                    .enumerate()
                    .map(|(i, g)| (i, (g - w).norm()))
                    .min_by(|a, b| a.1.total_cmp(&b.1))
                    .unwrap();
                assert!(
                    d < 1e-6,
                    "{eq:?} {omega:?} {zeta:?}: pole {w} missing in {got:?}"
                );
                got.remove(i);
            }
            assert!(spectral_radius(&m) < 1.0);
        }
    }
    // The gain is computed from the model: another bandwidth gives another gain.
    let a = Luenberger::new(&p1(), Equilibrium::Upright, [100.0; 2], [1.0; 2], TS).gain();
    let b = Luenberger::new(&p1(), Equilibrium::Upright, [50.0; 2], [1.0; 2], TS).gain();
    assert!((a - b).norm() > 1.0);
}

#[test]
fn luenberger_reduced_order_places_the_requested_poles() {
    for eq in [Equilibrium::Upright, Equilibrium::Rest] {
        let o = LuenbergerReduced::new(&p1(), eq, [80.0, 120.0], TS);
        let m = o.error_transition();
        let mut eig: Vec<f64> = m.complex_eigenvalues().iter().map(|e| e.re).collect();
        eig.sort_by(f64::total_cmp);
        let want = [(-120.0 * TS).exp(), (-80.0 * TS).exp()];
        for (e, w) in eig.iter().zip(want.iter()) {
            assert!((e - w).abs() < 1e-12, "{eq:?}: {e} vs {w}");
        }
    }
}

#[test]
fn ekf_jacobian_matches_finite_differences() {
    let mut seed004 = p1();
    seed004.shoulder_friction = ShoulderFriction::Seed004 {
        gamma: SEED004_FRICTION_GAMMA,
    };
    for p in [p1(), seed004] {
        for x in [
            [0.3, -2.0, 1.1, 4.0],
            [3.0, 5.0, -0.4, -7.0],
            [-1.2, 0.1, 2.5, 0.0],
        ] {
            let u = 1.3;
            let j = jacobian(&p, &x, u);
            for c in 0..4 {
                let h = 1e-6;
                let (mut xp, mut xm) = (x, x);
                xp[c] += h;
                xm[c] -= h;
                let fp = derivative(&p, &xp, u, [0.0; 2]);
                let fm = derivative(&p, &xm, u, [0.0; 2]);
                for r in 0..4 {
                    let fd = (fp[r] - fm[r]) / (2.0 * h);
                    assert!(
                        (j[(r, c)] - fd).abs() < 1e-5 * (1.0 + fd.abs()),
                        "J[{r},{c}] = {} vs {fd} at {x:?}",
                        j[(r, c)]
                    );
                }
            }
        }
    }
}

#[test]
fn ekf_models_the_quantization_noise() {
    let o = Ekf::new(&p1(), &ekf_noise(), TS);
    let q = TAU / 5000.0;
    assert!((o.measurement_variance() - q * q / 12.0).abs() < 1e-20);
    let noisy = EkfNoise {
        measurement_noise_std: 1e-3,
        ..ekf_noise()
    };
    let o = Ekf::new(&p1(), &noisy, TS);
    assert!((o.measurement_variance() - (q * q / 12.0 + 1e-6)).abs() < 1e-18);
    let bad = ObserverConfig::Ekf {
        process_noise: [0.01; 2],
        counts_per_rev: 0,
        measurement_noise_std: 0.0,
        initial_velocity_std: 5.0,
    };
    assert_eq!(bad.check().unwrap_err().path, "measurement_noise_std");
}

// ---------------------------------------------------------------------------------------------
// Peaking and chattering
// ---------------------------------------------------------------------------------------------

#[test]
fn hgo_peaking_is_visible_and_limited_by_the_options() {
    // The true velocities stay below 7 rad/s on this trajectory.
    let peak = |g: HighGainGains| -> f64 {
        let mut o = HighGain::new(&p1(), &g, TS);
        let tr = track(&mut o, X0, sinusoid, 0.2);
        tr.iter()
            .map(|(_, _, xh)| xh[1].abs().max(xh[3].abs()))
            .fold(0.0, f64::max)
    };
    let true_peak = {
        let mut o = HighGain::new(&p1(), &hgo_gains(), TS);
        track(&mut o, X0, sinusoid, 0.2)
            .iter()
            .map(|(_, x, _)| x[1].abs().max(x[3].abs()))
            .fold(0.0, f64::max)
    };
    let base = HighGainGains {
        velocity_limit: None,
        ..hgo_gains()
    };
    // Seed 000's start: x̂(0) = 0 while φ1 ≈ 3 rad → e1(0)/ε ≈ 300 → the estimate peaks.
    let zero = peak(HighGainGains {
        start: HgoStart::Zero,
        ..base
    });
    // Remedy 1: start at the measured angles.
    let measured = peak(base);
    // Remedy 2: saturate the velocity estimate (here at 20 rad/s).
    let saturated = peak(HighGainGains {
        start: HgoStart::Zero,
        velocity_limit: Some(20.0),
        ..base
    });
    eprintln!(
        "hgo peak: true {true_peak:.2}, zero start {zero:.1}, measured start {measured:.2}, \
         saturated {saturated:.2} rad/s"
    );
    assert!(zero > 10.0 * true_peak, "peaking not visible: {zero}");
    assert!(
        measured < true_peak + 0.5,
        "measured start peaks: {measured}"
    );
    assert!(saturated <= 20.0 + 1e-12);
    assert!(zero > 5.0 * saturated);
    // Even with the zero start the (saturated) observer converges.
    let mut o = HighGain::new(
        &p1(),
        &HighGainGains {
            start: HgoStart::Zero,
            ..hgo_gains()
        },
        TS,
    );
    let tr = track(&mut o, X0, sinusoid, 1.0);
    assert!(max_velocity_error(&tr, 0.2, 1.0) < 0.3);
}

/// Total variation Σ|Δv̂| of both velocity estimates over `[t0, t1]`.
fn total_variation(tr: &Trace, t0: f64, t1: f64) -> f64 {
    let w: Vec<_> = tr
        .iter()
        .filter(|(t, ..)| *t >= t0 && *t <= t1)
        .map(|(_, _, xh)| [xh[1], xh[3]])
        .collect();
    w.windows(2)
        .map(|p| (p[1][0] - p[0][0]).abs() + (p[1][1] - p[0][1]).abs())
        .sum()
}

#[test]
fn smo_boundary_layer_removes_the_chattering_at_rest() {
    // Hanging still: the encoders read a constant; any motion of v̂ is the observer's own.
    let rest = [PI, 0.0, 0.0, 0.0];
    let tv = |layer: f64| -> (f64, f64) {
        let g = SlidingModeGains {
            boundary_layer: layer,
            ..smo_gains()
        };
        let mut o = SlidingMode::new(&p1(), &g, TS);
        let tr = track(&mut o, rest, |_| 0.0, 2.0);
        (
            total_variation(&tr, 1.0, 2.0),
            max_velocity_error(&tr, 1.0, 2.0),
        )
    };
    let (tv_sgn, e_sgn) = tv(0.0);
    let (tv_layer, e_layer) = tv(smo_gains().boundary_layer);
    eprintln!(
        "smo at rest over 1 s: TV sgn {tv_sgn:.3} (max |v̂| {e_sgn:.4}), layer {tv_layer:.2e} \
         (max |v̂| {e_layer:.2e}) rad/s"
    );
    assert!(
        tv_sgn > 10.0,
        "the sign function should chatter: TV {tv_sgn}"
    );
    assert!(tv_layer < 1e-3, "chattering with the layer: TV {tv_layer}");
    assert!(tv_layer < tv_sgn / 1e3);
    // What is left is a constant bias: the quantized angle is not exactly the equilibrium, so
    // the model term sees a small gravity torque.
    assert!(e_layer < 0.01, "velocity estimate at rest {e_layer}");
}

// ---------------------------------------------------------------------------------------------
// Interface semantics shared with the finite difference
// ---------------------------------------------------------------------------------------------

fn all_default_observers() -> Vec<ObserverConfig> {
    vec![
        ObserverConfig::high_gain(),
        ObserverConfig::HighGain {
            epsilon: 0.01,
            h_p: [2.0; 2],
            h_v: [1.0; 2],
            model_term: false,
            start: HgoStart::Measured,
            velocity_limit: VelocityLimit::Off,
            substeps: 1,
        },
        ObserverConfig::sliding_mode(),
        ObserverConfig::Luenberger {
            equilibrium: Equilibrium::Rest,
            omega: [100.0; 2],
            zeta: [1.0; 2],
        },
        ObserverConfig::LuenbergerReduced {
            equilibrium: Equilibrium::Rest,
            omega: [100.0; 2],
        },
        ObserverConfig::lqg(),
    ]
}

#[test]
fn shift_angles_by_whole_turns_does_not_disturb_any_estimate() {
    // Re-zeroing by ±2π changes nothing physical; every model is 2π-periodic in the angles.
    let delta = [TAU, -TAU];
    for c in all_default_observers() {
        let run = |shift: bool| -> Vec<State> {
            let mut o = c.build(&p1(), TS);
            let mut plant = SimulatedPlant::new(p1(), RigConfig::default(), TS, X0, vec![], 7);
            let mut out = Vec::new();
            let mut u_prev = 0.0;
            let mut offset = [0.0; 2];
            for k in 0..1200 {
                if k == 600 {
                    offset = delta;
                    if shift {
                        o.shift_angles(delta);
                    }
                }
                let t = plant.time();
                let raw = plant.measure();
                let y = [raw[0] - offset[0], raw[1] - offset[1]];
                let xh = if k == 0 {
                    o.reset(y);
                    o.update(y, 0.0)
                } else {
                    o.update(y, u_prev)
                };
                out.push(xh);
                u_prev = plant.advance(sinusoid(t));
            }
            out
        };
        let reference = {
            // The same run without any re-zero.
            let mut o = c.build(&p1(), TS);
            track(o.as_mut(), X0, sinusoid, 0.6)
        };
        let shifted = run(true);
        let mut worst: f64 = 0.0;
        for (k, xh) in shifted.iter().enumerate() {
            let r = reference[k].2;
            worst = worst.max((xh[1] - r[1]).abs()).max((xh[3] - r[3]).abs());
        }
        assert!(
            worst < 1e-6,
            "{c:?}: velocity disturbed by the re-zero: {worst}"
        );
        let unshifted = run(false);
        let spike = unshifted[600..700]
            .iter()
            .map(|x| x[1].abs().max(x[3].abs()))
            .fold(0.0, f64::max);
        assert!(
            spike > 5.0,
            "{c:?}: control run should be disturbed: {spike}"
        );
    }
}

#[test]
fn initialize_at_the_true_state_starts_converged() {
    // As for the finite difference, `initialize(x)` gives the state one sample before the next
    // measurement. On the gentle swing, over the first 0.1 s: within 0.15 rad/s (the linear HGO:
    // within its lag band of 1 rad/s), i.e. no start transient.
    for c in all_default_observers() {
        let bound = match c {
            ObserverConfig::HighGain {
                model_term: false, ..
            } => 1.0,
            _ => 0.15,
        };
        let mut o = c.build(&p1(), TS);
        let mut plant = SimulatedPlant::new(p1(), RigConfig::default(), TS, X0, vec![], 7);
        o.initialize(&X0, TS);
        let mut u = gentle(0.0);
        plant.advance(u);
        let mut worst: f64 = 0.0;
        for _ in 0..200 {
            let t = plant.time();
            let y = plant.measure();
            let xh = o.update(y, u);
            let x = plant.state();
            worst = worst.max((xh[1] - x[1]).abs()).max((xh[3] - x[3]).abs());
            u = gentle(t);
            plant.advance(u);
        }
        eprintln!("{:20} {worst:.4} rad/s after initialize", o.name());
        assert!(worst < bound, "{c:?}: error {worst} rad/s after initialize");
    }
}

#[test]
fn update_does_not_allocate_and_its_cost_is_small() {
    for c in all_default_observers() {
        let mut o = c.build(&p1(), TS);
        let mut plant = SimulatedPlant::new(p1(), RigConfig::default(), TS, X0, vec![], 7);
        let n = 4000;
        let mut ys = Vec::with_capacity(n);
        for k in 0..n {
            ys.push((plant.measure(), sinusoid(k as f64 * TS)));
            plant.advance(sinusoid(k as f64 * TS));
        }
        o.reset(ys[0].0);
        let before = allocations();
        let t0 = std::time::Instant::now();
        let mut acc = 0.0;
        for (y, u) in &ys {
            acc += o.update(*y, *u)[1];
        }
        let ns = t0.elapsed().as_nanos() as f64 / n as f64;
        let allocated = allocations() - before;
        eprintln!("{:20} {ns:7.0} ns per update", o.name());
        assert!(acc.is_finite());
        assert_eq!(allocated, 0, "{}: update allocated", o.name());
        // The loop budget is 500 µs; a generous bound that only catches pathologies.
        assert!(ns < 20_000.0, "{}: {ns} ns per update", o.name());
    }
}

// ---------------------------------------------------------------------------------------------
// Configuration
// ---------------------------------------------------------------------------------------------

#[test]
fn observer_kinds_parse_with_documented_defaults() {
    let parse = |s: &str| serde_yaml::from_str::<ObserverConfig>(s).expect(s);
    assert_eq!(parse("kind: high_gain"), ObserverConfig::high_gain());
    assert_eq!(parse("kind: sliding_mode"), ObserverConfig::sliding_mode());
    assert_eq!(parse("kind: ekf"), ObserverConfig::lqg());
    assert_eq!(parse("kind: lqg"), ObserverConfig::lqg());
    assert_eq!(
        parse("kind: luenberger"),
        ObserverConfig::Luenberger {
            equilibrium: Equilibrium::Upright,
            omega: [100.0; 2],
            zeta: [1.0; 2]
        }
    );
    assert_eq!(
        parse("kind: luenberger_reduced\nequilibrium: rest"),
        ObserverConfig::LuenbergerReduced {
            equilibrium: Equilibrium::Rest,
            omega: [100.0; 2]
        }
    );
    assert_eq!(
        parse(
            "kind: high_gain\nepsilon: 0.02\nmodel_term: false\nstart: zero\nvelocity_limit: null"
        ),
        ObserverConfig::HighGain {
            epsilon: 0.02,
            h_p: [2.0; 2],
            h_v: [1.0; 2],
            model_term: false,
            start: HgoStart::Zero,
            velocity_limit: VelocityLimit::Off,
            substeps: 1,
        }
    );
    assert_eq!(
        parse("kind: reduced_luenberger"),
        parse("kind: luenberger_reduced")
    );
    assert!(serde_yaml::from_str::<ObserverConfig>("kind: high_gain\neps: 0.01").is_err());
    assert!(serde_yaml::from_str::<ObserverConfig>("kind: ekf\npole: 3").is_err());
    // The model-based high-gain observer is the default (issue 12: best measured).
    assert_eq!(ObserverConfig::default(), ObserverConfig::high_gain());
    assert!(matches!(
        ObserverConfig::default(),
        ObserverConfig::HighGain {
            model_term: true,
            ..
        }
    ));
    for c in all_default_observers() {
        c.check().unwrap_or_else(|e| panic!("{c:?}: {e:?}"));
    }
}

#[test]
fn bad_observer_values_are_reported_at_their_path() {
    let yaml = "name: t\nduration: 1.0\ninitial: { state: [3.1, 0, 0, 0] }\n\
                controller: { observer: { kind: sliding_mode, lambda1: [10.0, -1.0] } }\n";
    let s: Scenario = serde_yaml::from_str(yaml).unwrap();
    let e = s.validate().unwrap_err();
    assert_eq!(e.path, "controller.observer.lambda1[1]", "{e}");
    let yaml = "name: t\nduration: 1.0\ninitial: { state: [3.1, 0, 0, 0] }\n\
                controller: { observer: { kind: luenberger, zeta: [1.0, .nan] } }\n";
    let s: Scenario = serde_yaml::from_str(yaml).unwrap();
    assert_eq!(
        s.validate().unwrap_err().path,
        "controller.observer.zeta[1]"
    );
    let yaml = "name: t\nduration: 1.0\ninitial: { state: [3.1, 0, 0, 0] }\n\
                controller: { observer: { kind: ekf, process_noise: [0.0, 1.0] } }\n";
    let s: Scenario = serde_yaml::from_str(yaml).unwrap();
    assert_eq!(
        s.validate().unwrap_err().path,
        "controller.observer.process_noise[0]"
    );
}

// ---------------------------------------------------------------------------------------------
// Closed loop: the default swing-up with model-based observers
// ---------------------------------------------------------------------------------------------

fn swing_up_with(observer: ObserverConfig) -> pendubot_core::sim::RunSummary {
    let root = concat!(env!("CARGO_MANIFEST_DIR"), "/../launch-configs");
    let design: Design = serde_yaml::from_str(
        &std::fs::read_to_string(format!("{root}/designs/p1.design.yaml")).unwrap(),
    )
    .unwrap();
    let mut sc: Scenario = serde_yaml::from_str(
        &std::fs::read_to_string(format!("{root}/scenarios/swing-up-from-rest.yaml")).unwrap(),
    )
    .unwrap();
    sc.controller.observer = observer;
    sc.validate().unwrap();
    let stack = design.assemble(&sc).unwrap();
    run(&sc, stack, StopRule::FullDuration, |_| {})
}

#[test]
fn swing_up_is_caught_with_the_high_gain_observer() {
    let s = swing_up_with(ObserverConfig::high_gain());
    assert!(s.caught, "{s:?}");
    assert!(s.catch_time_s.unwrap() < 6.0, "{s:?}");
}

#[test]
fn swing_up_is_caught_with_the_ekf_lqg() {
    let s = swing_up_with(ObserverConfig::lqg());
    assert!(s.caught, "{s:?}");
    assert!(s.catch_time_s.unwrap() < 6.0, "{s:?}");
}

#[test]
fn swing_up_is_caught_with_the_sliding_mode_observer() {
    let s = swing_up_with(ObserverConfig::sliding_mode());
    assert!(s.caught, "{s:?}");
    assert!(s.catch_time_s.unwrap() < 6.0, "{s:?}");
}

#[test]
fn hgo_velocity_limit_is_auto_a_number_or_null() {
    let parse = |s: &str| serde_yaml::from_str::<ObserverConfig>(s);
    let vl = |c: ObserverConfig| match c {
        ObserverConfig::HighGain { velocity_limit, .. } => velocity_limit,
        other => panic!("{other:?}"),
    };
    assert_eq!(vl(parse("kind: high_gain").unwrap()), VelocityLimit::Auto);
    assert_eq!(
        vl(parse("kind: high_gain\nvelocity_limit: auto").unwrap()),
        VelocityLimit::Auto
    );
    assert_eq!(
        vl(parse("kind: high_gain\nvelocity_limit: 55.5").unwrap()),
        VelocityLimit::Fixed(55.5)
    );
    assert_eq!(
        vl(parse("kind: high_gain\nvelocity_limit: 55").unwrap()),
        VelocityLimit::Fixed(55.0)
    );
    assert_eq!(
        vl(parse("kind: high_gain\nvelocity_limit: null").unwrap()),
        VelocityLimit::Off
    );
    let e = parse("kind: high_gain\nvelocity_limit: fast")
        .unwrap_err()
        .to_string();
    assert!(e.contains("auto"), "{e}");
    let bad = parse("kind: high_gain\nvelocity_limit: -3").unwrap();
    assert_eq!(bad.check().unwrap_err().path, "velocity_limit");
    assert_eq!(VelocityLimit::Auto.resolve(Some(98.0)), Some(98.0));
    assert_eq!(VelocityLimit::Auto.resolve(None), None);
    assert_eq!(VelocityLimit::Fixed(40.0).resolve(Some(98.0)), Some(40.0));
    assert_eq!(VelocityLimit::Off.resolve(Some(98.0)), None);
    for v in [
        VelocityLimit::Auto,
        VelocityLimit::Fixed(55.5),
        VelocityLimit::Off,
    ] {
        let c = match ObserverConfig::high_gain() {
            ObserverConfig::HighGain {
                epsilon,
                h_p,
                h_v,
                model_term,
                start,
                substeps,
                ..
            } => ObserverConfig::HighGain {
                epsilon,
                h_p,
                h_v,
                model_term,
                start,
                velocity_limit: v,
                substeps,
            },
            _ => unreachable!(),
        };
        let text = serde_yaml::to_string(&c).unwrap();
        assert_eq!(parse(&text).unwrap(), c, "{text}");
    }
}
