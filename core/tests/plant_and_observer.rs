//! Integration tests of the finite-difference observer, the simulated plant (encoders,
//! disturbances, saturation) and the deterministic random numbers.

use pendubot_core::model::integrate::rk4_step;
use pendubot_core::model::{Params, State};
use pendubot_core::observers::{FiniteDifference, Observer, ObserverConfig};
use pendubot_core::plant::{Disturbance, Joint, RigConfig, SimulatedPlant};
use pendubot_core::rng::Rng;
use std::f64::consts::TAU;

/// A sample time that is an exact binary fraction (2⁻¹¹ s ≈ 0.49 ms), so that the plant's
/// `step · ts` clock hits the disturbance times exactly.
const TS_EXACT: f64 = 1.0 / 2048.0;
const RES_5000: f64 = TAU / 5000.0;

// ---------------------------------------------------------------------------------------------
// 11. Finite-difference observer
// ---------------------------------------------------------------------------------------------

#[test]
fn fd_coefficients_at_seed_sample_time() {
    let fd = FiniteDifference::new(100.0, 0.0005);
    let (gain, a) = fd.coefficients();
    // a = e^{−0.05} = 0.951229424…, (1 − a)/Ts = 97.5411510…
    assert!((a - 0.951_229_424_5).abs() < 1e-9, "a = {a}");
    assert!((gain - 97.541_151).abs() < 1e-5, "(1-a)/Ts = {gain}");
    // SPEC §4 rounds these as "97.6 and 0.95".
    assert!((gain - 97.6).abs() < 0.1 && (a - 0.95).abs() < 0.005);
    // `{kind: finite_difference}` without a pole is the seed's pole.
    assert_eq!(
        serde_yaml::from_str::<ObserverConfig>("kind: finite_difference").unwrap(),
        ObserverConfig::FiniteDifference { pole: 100.0 }
    );
}

#[test]
fn fd_velocity_converges_on_a_ramp() {
    let ts = 0.0005;
    let (c1, c2) = (3.0, -1.7);
    let mut fd = FiniteDifference::new(100.0, ts);
    fd.reset([0.4, -0.2]);
    let mut x = [0.0; 4];
    for k in 1..=400 {
        let t = k as f64 * ts;
        let y = [0.4 + c1 * t, -0.2 + c2 * t];
        x = fd.update(y, 0.0);
        assert_eq!([x[0], x[2]], y, "positions are passed through");
    }
    assert!((x[1] - c1).abs() < 1e-6, "phi1 rate {} vs {c1}", x[1]);
    assert!((x[3] - c2).abs() < 1e-6, "phi2 rate {} vs {c2}", x[3]);
}

#[test]
fn fd_first_order_step_response() {
    // From rest, a ramp of slope c switched on: the estimate follows c (1 − a^{k−1}) for k ≥ 1
    // (the difference is one sample old).
    let ts = 0.0005;
    let c = 2.0;
    let mut fd = FiniteDifference::new(100.0, ts);
    fd.reset([0.0, 0.0]);
    let a = (-100.0f64 * ts).exp();
    for k in 1..=50 {
        let y = c * k as f64 * ts;
        let x = fd.update([y, 0.0], 0.0);
        let want = c * (1.0 - a.powi(k - 1));
        assert!((x[1] - want).abs() < 1e-9, "k = {k}: {} vs {want}", x[1]);
        assert_eq!(x[3], 0.0);
    }
}

#[test]
fn fd_initialize_from_known_state_is_steady_on_a_consistent_ramp() {
    let ts = 0.0005;
    let x0: State = [1.0, 2.5, -0.5, -4.0];
    let mut fd = FiniteDifference::new(100.0, ts);
    fd.initialize(&x0, ts);
    for k in 1..=20 {
        let t = k as f64 * ts;
        let x = fd.update([x0[0] + x0[1] * t, x0[2] + x0[3] * t], 0.0);
        assert!(
            (x[1] - x0[1]).abs() < 1e-9 && (x[3] - x0[3]).abs() < 1e-9,
            "{x:?}"
        );
    }
}

#[test]
fn fd_shift_angles_does_not_disturb_the_velocity() {
    let ts = 0.0005;
    let c = 3.0;
    let delta = [0.37, -1.1];
    let run = |shift: bool| -> f64 {
        let mut fd = FiniteDifference::new(100.0, ts);
        fd.reset([0.0, 0.0]);
        let mut worst: f64 = 0.0;
        let mut offset = [0.0, 0.0];
        for k in 1..=800 {
            if k == 500 {
                // The angle reference moves by `delta`: readings are `delta` smaller from now on.
                offset = delta;
                if shift {
                    fd.shift_angles(delta);
                }
            }
            let t = k as f64 * ts;
            let x = fd.update([c * t - offset[0], c * t - offset[1]], 0.0);
            if k >= 400 {
                worst = worst.max((x[1] - c).abs()).max((x[3] - c).abs());
            }
        }
        worst
    };
    let with_shift = run(true);
    assert!(
        with_shift < 1e-6,
        "velocity disturbed by the re-zero: {with_shift}"
    );
    // Control: without shift_angles the same re-zero produces a large velocity spike.
    let without = run(false);
    assert!(without > 1.0, "control run should be disturbed: {without}");
}

// ---------------------------------------------------------------------------------------------
// 12. Simulated plant
// ---------------------------------------------------------------------------------------------

fn plant(x0: State, disturbances: Vec<Disturbance>) -> SimulatedPlant {
    SimulatedPlant::new(
        Params::p1(),
        RigConfig::default(),
        TS_EXACT,
        x0,
        disturbances,
        1,
    )
}

fn is_multiple_of(v: f64, res: f64) -> bool {
    let n = v / res;
    (n - n.round()).abs() < 1e-6
}

#[test]
fn default_rig_is_5000_counts_10_nm() {
    let rig = RigConfig::default();
    assert_eq!(rig.counts_per_rev, 5000);
    assert_eq!(rig.torque_limit, 10.0);
    assert_eq!(rig.noise_std, 0.0);
    assert!((rig.resolution() - RES_5000).abs() < 1e-18);
}

#[test]
fn encoder_readings_are_quantized_to_counts() {
    let mut pl = plant([3.1, 0.0, 0.2, 1.0], vec![]);
    for _ in 0..4000 {
        let y = pl.measure();
        let x = pl.state();
        for (j, (yj, xj)) in y.iter().zip([x[0], x[2]]).enumerate() {
            assert!(
                is_multiple_of(*yj, RES_5000),
                "joint {j}: reading {yj} is not a multiple of 2π/5000"
            );
            let err = xj - yj;
            assert!(
                (-1e-12..RES_5000 + 1e-12).contains(&err),
                "joint {j}: reading {yj} more than one count from {xj}"
            );
        }
        pl.advance(0.3);
    }
}

#[test]
fn encoder_offset_shifts_the_reading_after_its_time() {
    let at = 0.25;
    let counts = 7;
    let dist = vec![Disturbance::EncoderOffset {
        at,
        joint: Joint::Elbow,
        counts,
    }];
    let mut a = plant([3.0, 0.5, 0.1, -0.3], dist);
    let mut b = plant([3.0, 0.5, 0.1, -0.3], vec![]);
    for _ in 0..1024 {
        let t = a.time();
        let (ya, yb) = (a.measure(), b.measure());
        assert_eq!(a.state(), b.state(), "the miscount must not move the arm");
        assert_eq!(ya[0], yb[0], "joint 1 is not affected");
        if t < at {
            assert_eq!(ya[1], yb[1], "t = {t}: reading shifted before the miscount");
        } else if t > at {
            let d = ya[1] - yb[1];
            assert!(
                (d - counts as f64 * RES_5000).abs() < 1e-12,
                "t = {t}: shift {d}, expected {counts} counts"
            );
        }
        a.advance(0.1);
        b.advance(0.1);
    }
}

/// The miscount is scheduled at `at`: the reading taken at the sample t = at must already
/// carry it (a `TorquePulse` at `at` acts over the interval starting at that same sample).
#[test]
fn encoder_offset_applies_to_the_reading_at_its_time() {
    let at = 0.25;
    let dist = vec![Disturbance::EncoderOffset {
        at,
        joint: Joint::Shoulder,
        counts: -3,
    }];
    let mut a = plant([3.0, 0.0, 0.0, 0.0], dist);
    let mut b = plant([3.0, 0.0, 0.0, 0.0], vec![]);
    while a.time() < at {
        a.advance(0.0);
        b.advance(0.0);
    }
    assert_eq!(a.time(), at);
    let d = a.measure()[0] - b.measure()[0];
    assert!(
        (d + 3.0 * RES_5000).abs() < 1e-12,
        "reading at t = at shifted by {d}, expected -3 counts ({})",
        -3.0 * RES_5000
    );
}

#[test]
fn torque_pulse_on_elbow_acts_only_from_its_start() {
    let (at, duration, torque) = (0.25, 0.125, 0.4);
    let x0 = [3.0, 0.0, 0.05, 0.0];
    let dist = vec![Disturbance::TorquePulse {
        at,
        joint: Joint::Elbow,
        torque,
        duration,
    }];
    let mut a = plant(x0, dist);
    let mut b = plant(x0, vec![]);
    let p = Params::p1();
    let mut manual = x0;
    let u_of = |k: u64| 0.2 * (k as f64 * 0.01).sin();
    for k in 0..1024u64 {
        let t = a.time();
        if t <= at {
            assert_eq!(
                a.state(),
                b.state(),
                "t = {t}: trajectory changed before the pulse"
            );
        } else {
            let d = (a.state()[2] - b.state()[2]).abs() + (a.state()[3] - b.state()[3]).abs();
            assert!(d > 0.0, "t = {t}: pulse had no effect");
        }
        // Independent replay: τ_d = [0, torque] on the samples in [at, at + duration).
        let tau = if t >= at && t < at + duration {
            [0.0, torque]
        } else {
            [0.0, 0.0]
        };
        let u = u_of(k);
        manual = rk4_step(&p, &manual, u, tau, TS_EXACT);
        a.advance(u);
        b.advance(u);
        for i in 0..4 {
            assert!(
                (a.state()[i] - manual[i]).abs() < 1e-12,
                "t = {t}: plant {:?} vs replay {manual:?}",
                a.state()
            );
        }
    }
}

#[test]
fn velocity_kick_adds_delta_at_its_time() {
    let p = Params::p1();
    let x0 = [3.0, 0.2, 0.1, -0.1];
    for (joint, idx, delta) in [(Joint::Shoulder, 1usize, 0.7), (Joint::Elbow, 3usize, -1.3)] {
        let at = 0.25;
        let mut a = plant(x0, vec![Disturbance::VelocityKick { at, joint, delta }]);
        let mut b = plant(x0, vec![]);
        while a.time() < at {
            a.advance(0.1);
            b.advance(0.1);
            assert_eq!(a.state(), b.state());
        }
        let x_at = a.state();
        let mut kicked = x_at;
        kicked[idx] += delta;
        let want = rk4_step(&p, &kicked, 0.1, [0.0; 2], TS_EXACT);
        a.advance(0.1);
        b.advance(0.1);
        for i in 0..4 {
            assert!(
                (a.state()[i] - want[i]).abs() < 1e-14,
                "{joint:?}: {:?} vs {want:?}",
                a.state()
            );
        }
        // The velocity jumped by delta (up to one sample of dynamics).
        let jump = a.state()[idx] - b.state()[idx];
        assert!(
            (jump - delta).abs() < 0.05 * delta.abs(),
            "jump {jump} vs {delta}"
        );
        // It fires once.
        let mut c = a.clone();
        let mut d = SimulatedPlant::new(p, RigConfig::default(), TS_EXACT, a.state(), vec![], 1);
        for _ in 0..100 {
            c.advance(0.0);
            d.advance(0.0);
        }
        assert_eq!(c.state(), d.state());
    }
}

#[test]
fn torque_is_saturated_and_non_finite_commands_apply_zero() {
    let x0 = [3.0, 0.0, 0.0, 0.0];
    let p = Params::p1();
    let mut pl = plant(x0, vec![]);
    assert_eq!(pl.advance(50.0), 10.0);
    assert_eq!(pl.advance(-50.0), -10.0);
    assert_eq!(pl.advance(3.5), 3.5);
    let x = pl.state();
    assert_eq!(pl.advance(f64::NAN), 0.0);
    let want = rk4_step(&p, &x, 0.0, [0.0; 2], TS_EXACT);
    assert_eq!(pl.state(), want, "a NaN command must apply zero torque");
    assert_eq!(pl.advance(f64::INFINITY), 0.0);
    assert!(pl.state().iter().all(|v| v.is_finite()));
    // The saturated command is what moves the arm.
    let mut a = plant(x0, vec![]);
    let mut b = plant(x0, vec![]);
    a.advance(50.0);
    b.advance(10.0);
    assert_eq!(a.state(), b.state());
    // Configurable limit.
    let rig = RigConfig {
        torque_limit: 2.5,
        ..RigConfig::default()
    };
    let mut pl = SimulatedPlant::new(p, rig, TS_EXACT, x0, vec![], 0);
    assert_eq!(pl.advance(50.0), 2.5);
    assert_eq!(pl.advance(-3.0), -2.5);
}

#[test]
fn plant_clock_counts_samples() {
    let mut pl = plant([3.0, 0.0, 0.0, 0.0], vec![]);
    for _ in 0..10 {
        pl.advance(0.0);
    }
    assert_eq!(pl.steps(), 10);
    assert_eq!(pl.time(), 10.0 * TS_EXACT);
    assert_eq!(pl.sample_time(), TS_EXACT);
}

#[test]
fn sensor_noise_has_the_configured_std() {
    let rig = RigConfig {
        counts_per_rev: 0,
        noise_std: 0.01,
        torque_limit: 10.0,
    };
    let mut pl = SimulatedPlant::new(Params::p1(), rig, 0.0005, [0.3, 0.0, 0.2, 0.0], vec![], 42);
    let n = 20_000;
    let (mut s, mut s2) = (0.0, 0.0);
    for _ in 0..n {
        let e = pl.measure()[0] - 0.3;
        s += e;
        s2 += e * e;
    }
    let mean = s / n as f64;
    let std = (s2 / n as f64 - mean * mean).sqrt();
    assert!(mean.abs() < 3e-4, "mean {mean}");
    assert!((std - 0.01).abs() < 3e-4, "std {std}");
}

// ---------------------------------------------------------------------------------------------
// 13. Rng
// ---------------------------------------------------------------------------------------------

#[test]
fn rng_is_deterministic_per_seed() {
    let mut a = Rng::new(2024);
    let mut b = Rng::new(2024);
    let mut c = Rng::new(2025);
    let sa: Vec<u64> = (0..1000).map(|_| a.next_u64()).collect();
    let sb: Vec<u64> = (0..1000).map(|_| b.next_u64()).collect();
    let sc: Vec<u64> = (0..1000).map(|_| c.next_u64()).collect();
    assert_eq!(sa, sb);
    assert_ne!(sa, sc);
    let mut a = Rng::new(7);
    let mut b = Rng::new(7);
    for _ in 0..1000 {
        assert_eq!(a.normal().to_bits(), b.normal().to_bits());
        assert_eq!(a.uniform().to_bits(), b.uniform().to_bits());
    }
}

#[test]
fn rng_normal_has_zero_mean_unit_variance() {
    let mut r = Rng::new(1);
    let n = 100_000;
    let (mut s, mut s2) = (0.0, 0.0);
    for _ in 0..n {
        let v = r.normal();
        assert!(v.is_finite());
        s += v;
        s2 += v * v;
    }
    let mean = s / n as f64;
    let var = s2 / n as f64 - mean * mean;
    assert!(mean.abs() < 0.02, "mean {mean}");
    assert!((var - 1.0).abs() < 0.03, "variance {var}");
}

#[test]
fn rng_uniform_in_unit_interval() {
    let mut r = Rng::new(3);
    let n = 100_000;
    let mut s = 0.0;
    for _ in 0..n {
        let v = r.uniform();
        assert!((0.0..1.0).contains(&v));
        s += v;
        let w = r.range(-2.0, 5.0);
        assert!((-2.0..5.0).contains(&w));
    }
    assert!((s / n as f64 - 0.5).abs() < 0.01);
}
