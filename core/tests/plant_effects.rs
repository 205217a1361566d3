//! The plant-only effects (`plant.mismatch`, `plant.actuator`, `plant.sensing`,
//! `random_pulses`): each changes the simulated plant the way its documentation says, none
//! changes anything when absent, and bad values are rejected naming the key.

use pendubot_core::config::{ModelSpec, PlantConfig, Scenario};
use pendubot_core::model::energy::w;
use pendubot_core::model::{Equilibrium, Link, Params, State};
use pendubot_core::plant::{Actuator, Mismatch, RandomPulses, RigConfig, Sensing, SimulatedPlant};

const TS: f64 = 0.002;

fn links() -> (Link, Link) {
    (
        Link {
            mass: 0.5234602302310271,
            length: 0.2,
            com: 0.2,
            inertia: 0.01094879038227203,
            friction: 0.0,
        },
        Link {
            mass: 0.6255677234174437,
            length: 0.3,
            com: 0.25569305436052964,
            inertia: 0.009970894693799519,
            friction: 0.0,
        },
    )
}

fn physical() -> PlantConfig {
    let (link1, link2) = links();
    PlantConfig {
        model: ModelSpec::Physical {
            link1,
            link2,
            g: 9.81,
        },
        hardware: RigConfig {
            counts_per_rev: 0,
            noise_std: 0.0,
            torque_limit: 6.0,
        },
        ..PlantConfig::default()
    }
}

/// The plant of `pc` with its effects, from `x0`.
fn plant(pc: &PlantConfig, x0: State, seed: u64) -> SimulatedPlant {
    SimulatedPlant::new(pc.params(), pc.hardware, TS, x0, vec![], seed).with_effects(
        pc.true_params(),
        &pc.mismatch,
        pc.actuator,
        pc.sensing,
        vec![],
        seed,
    )
}

/// Runs `n` samples with torque `u(k)`; returns the states after each and the applied torques.
fn drive(p: &mut SimulatedPlant, n: usize, u: impl Fn(usize) -> f64) -> (Vec<State>, Vec<f64>) {
    let mut xs = Vec::new();
    let mut us = Vec::new();
    for k in 0..n {
        us.push(p.advance(u(k)));
        xs.push(p.state());
    }
    (xs, us)
}

fn torque(k: usize) -> f64 {
    2.0 * (k as f64 * 0.01).sin()
}

#[test]
fn no_effects_is_the_original_plant_bit_for_bit() {
    let pc = physical();
    let x0 = [2.5, 0.3, -0.4, 1.0];
    let mut a = SimulatedPlant::new(pc.params(), pc.hardware, TS, x0, vec![], 3);
    let mut b = plant(&pc, x0, 3);
    let (xa, ua) = drive(&mut a, 3000, torque);
    let (xb, ub) = drive(&mut b, 3000, torque);
    assert_eq!(xa, xb);
    assert_eq!(ua, ub);
    assert_eq!(a.measure(), b.measure());
}

#[test]
fn physical_factors_match_the_changed_links() {
    // Each factor equals the plant built from links changed the benchmark's way (inertias about
    // the joints kept).
    let (l1, l2) = links();
    let base = physical();
    let i1j = l1.inertia + l1.mass * l1.com * l1.com;
    let i2j = l2.inertia + l2.mass * l2.com * l2.com;
    let cases: Vec<(Mismatch, Link, Link)> = vec![
        (
            Mismatch {
                m1r1: 1.1,
                ..Mismatch::default()
            },
            Link {
                com: 1.1 * l1.com,
                inertia: i1j - l1.mass * (1.1 * l1.com).powi(2),
                ..l1
            },
            l2,
        ),
        (
            Mismatch {
                i1: 0.8,
                ..Mismatch::default()
            },
            Link {
                inertia: 0.8 * i1j - l1.mass * l1.com * l1.com,
                ..l1
            },
            l2,
        ),
        (
            Mismatch {
                m2r2: 0.9,
                ..Mismatch::default()
            },
            l1,
            Link {
                com: 0.9 * l2.com,
                inertia: i2j - l2.mass * (0.9 * l2.com).powi(2),
                ..l2
            },
        ),
        (
            Mismatch {
                m2: 1.2,
                ..Mismatch::default()
            },
            l1,
            Link {
                mass: 1.2 * l2.mass,
                inertia: i2j - 1.2 * l2.mass * l2.com * l2.com,
                ..l2
            },
        ),
        (
            Mismatch {
                i2: 1.25,
                ..Mismatch::default()
            },
            l1,
            Link {
                inertia: 1.25 * i2j - l2.mass * l2.com * l2.com,
                ..l2
            },
        ),
    ];
    for (m, a, b) in cases {
        let pc = PlantConfig {
            mismatch: m,
            ..base
        };
        pc.validate("plant").unwrap();
        let got = pc.true_params().theta;
        let want = Params::from_links(&a, &b, 9.81).theta;
        for i in 0..7 {
            assert!(
                (got[i] - want[i]).abs() < 1e-12,
                "{m:?}: theta{} = {} != {}",
                i + 1,
                got[i],
                want[i]
            );
        }
        // The controller's model stays nominal.
        assert_eq!(pc.params(), base.params());
    }
}

#[test]
fn theta_factors_and_offsets() {
    let pc = PlantConfig {
        mismatch: Mismatch {
            theta_scale: [1.0, 1.0, 1.0, 1.1, 1.0, 1.0, 1.0],
            theta_offset: [0.0, 0.0, 0.0, 0.0, 0.0, 0.001, 0.0],
            ..Mismatch::default()
        },
        ..PlantConfig::default()
    };
    pc.validate("plant").unwrap();
    let (n, t) = (Params::p1().theta, pc.true_params().theta);
    assert_eq!(t[3], n[3] * 1.1);
    assert_eq!(t[5], n[5] + 0.001);
    assert_eq!(t[0], n[0]);
}

/// Mechanical energy relative to the hanging rest after `n` free samples from `x0`.
fn energy_after(pc: &PlantConfig, x0: State, n: usize) -> f64 {
    let mut p = plant(pc, x0, 1);
    drive(&mut p, n, |_| 0.0);
    w(&pc.params(), Equilibrium::Rest, &p.state())
}

#[test]
fn friction_removes_energy_and_negative_friction_adds_it() {
    let x0 = [std::f64::consts::PI - 0.6, 0.0, 0.4, 0.0];
    let nominal = energy_after(&physical(), x0, 1500);
    for (name, m) in [
        (
            "viscous b1",
            Mismatch {
                viscous: [0.05, 0.0],
                ..Mismatch::default()
            },
        ),
        (
            "viscous b2",
            Mismatch {
                viscous: [0.0, 0.05],
                ..Mismatch::default()
            },
        ),
        (
            "coulomb cf1",
            Mismatch {
                coulomb: [0.1, 0.0],
                ..Mismatch::default()
            },
        ),
        (
            "coulomb cf2",
            Mismatch {
                coulomb: [0.0, 0.1],
                ..Mismatch::default()
            },
        ),
    ] {
        let lossy = PlantConfig {
            mismatch: m,
            ..physical()
        };
        let mut neg = m;
        for v in neg.viscous.iter_mut().chain(neg.coulomb.iter_mut()) {
            *v = -*v;
        }
        let pumping = PlantConfig {
            mismatch: neg,
            ..physical()
        };
        let (lo, hi) = (energy_after(&lossy, x0, 1500), energy_after(&pumping, x0, 1500));
        assert!(lo < 0.9 * nominal, "{name}: {lo} vs nominal {nominal}");
        assert!(hi > 1.05 * nominal, "{name} negative: {hi} vs nominal {nominal}");
    }
}

#[test]
fn motor_inertia_slows_the_shoulder() {
    let x0 = [std::f64::consts::PI, 0.0, 0.0, 0.0];
    let mut a = plant(&physical(), x0, 1);
    let pc = PlantConfig {
        mismatch: Mismatch {
            motor_inertia: 1e-4,
            ..Mismatch::default()
        },
        ..physical()
    };
    let mut b = plant(&pc, x0, 1);
    drive(&mut a, 50, |_| 1.0);
    drive(&mut b, 50, |_| 1.0);
    let (va, vb) = (a.state()[1].abs(), b.state()[1].abs());
    assert!(vb < 0.9 * va && vb > 0.5 * va, "shoulder speed {vb} vs nominal {va}");
}

#[test]
fn actuation_delay_shifts_the_applied_torque() {
    let pc = PlantConfig {
        actuator: Actuator {
            delay: 0.01,
            ..Actuator::default()
        },
        ..physical()
    };
    let mut p = plant(&pc, [3.0, 0.0, 0.0, 0.0], 1);
    let (_, us) = drive(&mut p, 100, |k| 0.01 * k as f64 + 0.5);
    // 0.01 s at 2 ms: 5 samples late, nothing applied before the first command arrives.
    assert_eq!(&us[..5], &[0.0; 5]);
    for k in 5..100 {
        assert_eq!(us[k], 0.01 * (k - 5) as f64 + 0.5);
    }
}

#[test]
fn torque_response_moves_a_fraction_of_the_step() {
    for k_resp in [0.5, 1.5] {
        let pc = PlantConfig {
            actuator: Actuator {
                response: k_resp,
                ..Actuator::default()
            },
            ..physical()
        };
        let mut p = plant(&pc, [3.0, 0.0, 0.0, 0.0], 1);
        let (_, us) = drive(&mut p, 4, |_| 1.0);
        let mut prev = 0.0;
        for u in us {
            let want = prev + k_resp * (1.0 - prev);
            assert!((u - want).abs() < 1e-15, "k = {k_resp}: {u} != {want}");
            prev = u;
        }
    }
}

#[test]
fn torque_noise_has_the_configured_spread_and_the_limit() {
    let pc = PlantConfig {
        actuator: Actuator {
            torque_noise_std: 0.5,
            ..Actuator::default()
        },
        ..physical()
    };
    let mut p = plant(&pc, [std::f64::consts::PI, 0.0, 0.0, 0.0], 9);
    let (_, us) = drive(&mut p, 20000, |_| 0.0);
    let n = us.len() as f64;
    let mean = us.iter().sum::<f64>() / n;
    let sd = (us.iter().map(|u| (u - mean) * (u - mean)).sum::<f64>() / n).sqrt();
    assert!(mean.abs() < 0.02, "mean {mean}");
    assert!((sd - 0.5).abs() < 0.02, "std {sd}");
    // Saturated after the noise.
    let mut q = plant(&pc, [std::f64::consts::PI, 0.0, 0.0, 0.0], 9);
    let (_, us) = drive(&mut q, 2000, |_| 6.0);
    assert!(us.iter().all(|u| *u <= 6.0) && us.iter().any(|u| *u < 6.0));
}

#[test]
fn measurement_delay_reports_an_old_state() {
    let pc = PlantConfig {
        sensing: Sensing {
            delay: 0.006,
            ..Sensing::default()
        },
        ..physical()
    };
    let x0 = [2.0, 1.0, 0.5, -1.0];
    let mut p = plant(&pc, x0, 1);
    let mut truth = vec![x0];
    for k in 0..40usize {
        let y = p.measure();
        let v = p.measure_velocities();
        // 0.006 s at 2 ms = 3 samples (the initial state before that).
        let old = truth[k.saturating_sub(3)];
        assert_eq!(y, [old[0], old[2]], "sample {k}");
        assert_eq!(v, [old[1], old[3]], "sample {k}");
        p.advance(torque(k));
        truth.push(p.state());
    }
}

#[test]
fn measured_velocity_noise_has_the_configured_spread() {
    let pc = PlantConfig {
        sensing: Sensing {
            measured_velocity: true,
            velocity_noise_std: 0.3,
            ..Sensing::default()
        },
        ..physical()
    };
    let mut p = plant(&pc, [std::f64::consts::PI, 0.0, 0.0, 0.0], 5);
    let mut e = Vec::new();
    for _ in 0..10000 {
        let v = p.measure_velocities();
        let x = p.state();
        e.push(v[0] - x[1]);
        e.push(v[1] - x[3]);
        p.advance(0.0);
    }
    let sd = (e.iter().map(|d| d * d).sum::<f64>() / e.len() as f64).sqrt();
    assert!((sd - 0.3).abs() < 0.01, "std {sd}");
}

#[test]
fn random_pulses_follow_the_benchmark_recipe() {
    let r = RandomPulses::default();
    let a = r.draw(10.0, 4);
    assert_eq!(a, r.draw(10.0, 4), "reproducible from the seed");
    assert_ne!(a, r.draw(10.0, 5));
    assert_eq!(a.len(), 6);
    assert_eq!(a.iter().filter(|p| p.joint.index() == 0).count(), 3);
    let mut c: Vec<f64> = a.iter().map(|p| p.centre).collect();
    c.sort_by(f64::total_cmp);
    assert!(c[0] >= 1.0 && c[0] <= 1.5);
    for w in c.windows(2) {
        let d = w[1] - w[0];
        assert!((1.0..=1.5).contains(&d), "spacing {d}");
    }
    for p in &a {
        assert!((0.05..=0.1).contains(&p.sigma));
        assert!((0.5..=5.0).contains(&p.amplitude.abs()));
        assert_eq!(p.at(p.centre), p.amplitude);
    }
}

fn scenario(extra: &str) -> Scenario {
    let text = format!(
        "name: t\nduration: 10.0\nts: 0.002\ninitial: {{ state: [3.0, 0.0, 0.0, 0.0] }}\n{extra}"
    );
    serde_yaml::from_str(&text).unwrap()
}

#[test]
fn pulses_push_the_arm() {
    let x0 = [std::f64::consts::PI, 0.0, 0.0, 0.0];
    let pc = physical();
    let pulse = pendubot_core::plant::GaussPulse {
        centre: 0.2,
        joint: pendubot_core::plant::Joint::Elbow,
        amplitude: 1.0,
        sigma: 0.05,
    };
    let mut p = SimulatedPlant::new(pc.params(), pc.hardware, TS, x0, vec![], 1).with_effects(
        pc.true_params(),
        &pc.mismatch,
        pc.actuator,
        pc.sensing,
        vec![pulse],
        1,
    );
    drive(&mut p, 200, |_| 0.0);
    // A positive elbow pulse turns link 2 positively (without it the arm stays at rest).
    assert!(p.state()[2] > 0.3, "{:?}", p.state());
}

#[test]
fn bad_values_name_their_key() {
    let cases = [
        (
            "plant: { actuator: { response: 3.0 } }",
            "plant.actuator.response",
        ),
        (
            "plant: { actuator: { torque_noise_std: -1.0 } }",
            "plant.actuator.torque_noise_std",
        ),
        ("plant: { sensing: { delay: -0.1 } }", "plant.sensing.delay"),
        (
            "plant: { sensing: { velocity_noise_std: .nan } }",
            "plant.sensing.velocity_noise_std",
        ),
        // The P-1 is given by theta: m2 cannot be separated from l1.
        ("plant: { mismatch: { m2: 1.1 } }", "plant.mismatch.m2"),
        (
            "plant: { mismatch: { theta_scale: [1, 1, 1, 1, 1, 1, -1] } }",
            "plant.mismatch.theta_scale[6]",
        ),
        (
            "plant: { mismatch: { coulomb: [0.0, 20.0] } }",
            "plant.mismatch.coulomb[1]",
        ),
        (
            "plant: { mismatch: { motor_inertia: -1e-4 } }",
            "plant.mismatch.motor_inertia",
        ),
        (
            "random_pulses: { min_spacing: 2.0 }",
            "random_pulses.min_spacing",
        ),
        (
            "random_pulses: { amplitude: [5.0, 1.0] }",
            "random_pulses.amplitude",
        ),
    ];
    for (yaml, key) in cases {
        let e = scenario(yaml).validate().expect_err(yaml);
        assert!(e.to_string().starts_with(key), "{yaml}: {e}");
    }
    // A mismatch that makes the plant unphysical is rejected too.
    let e = scenario("plant: { mismatch: { theta_scale: [0.1, 1, 5, 1, 1, 1, 1] } }")
        .validate()
        .expect_err("unphysical");
    assert!(e.to_string().starts_with("plant.mismatch"), "{e}");
    // Unknown keys are rejected by the parser.
    let r: Result<Scenario, _> = serde_yaml::from_str(
        "name: t\nduration: 1.0\ninitial: { state: [3.0, 0.0, 0.0, 0.0] }\nplant: { actuator: { lag: 1 } }",
    );
    assert!(r.unwrap_err().to_string().contains("lag"));
}
