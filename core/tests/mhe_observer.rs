//! The NMHE as a loop-rate observer (`observer: {kind: mhe}`): convergence on the simulated
//! P-1 from a wrong start, model prediction between window steps, allocation-free updates,
//! configuration checks with the key path.

use pendubot_core::model::{Params, State};
use pendubot_core::observers::{MovingHorizon, Observer, ObserverConfig};
use pendubot_core::plant::{RigConfig, SimulatedPlant};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::f64::consts::TAU;

const TS: f64 = 0.0005;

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

/// Near the hanging rest, 3 rad/s on link 1 and −3 rad/s on the elbow (unknown to the observer).
const X0: State = [3.0, 3.0, 0.2, -3.0];

fn sinusoid(t: f64) -> f64 {
    0.5 * (TAU * t).sin()
}

type Trace = Vec<(f64, State, State)>;

fn track(obs: &mut dyn Observer, duration: f64, count_allocs_after: Option<usize>) -> (Trace, u64) {
    let mut plant = SimulatedPlant::new(Params::p1(), RigConfig::default(), TS, X0, vec![], 7);
    let n = (duration / TS).round() as usize;
    let mut out = Vec::with_capacity(n);
    let mut u_prev = 0.0;
    let mut allocs = 0;
    for k in 0..n {
        let t = plant.time();
        let y = plant.measure();
        let before = allocations();
        let xh = if k == 0 {
            obs.reset(y);
            obs.update(y, 0.0)
        } else {
            obs.update(y, u_prev)
        };
        if count_allocs_after.is_some_and(|k0| k >= k0) {
            allocs += allocations() - before;
        }
        out.push((t, plant.state(), xh));
        u_prev = plant.advance(sinusoid(t));
    }
    (out, allocs)
}

fn velocity_errors(tr: &Trace, t0: f64, t1: f64) -> (f64, f64) {
    let (mut s, mut n, mut mx) = (0.0, 0usize, 0.0f64);
    for (t, x, xh) in tr {
        if *t >= t0 - 1e-12 && *t <= t1 + 1e-12 {
            for j in [1, 3] {
                let e = xh[j] - x[j];
                s += e * e;
                n += 1;
                mx = mx.max(e.abs());
            }
        }
    }
    (mx, (s / n as f64).sqrt())
}

#[test]
fn mhe_observer_converges_and_answers_every_sample() {
    let cfg = ObserverConfig::mhe();
    cfg.check().expect("defaults are valid");
    let mut obs = cfg.build(&Params::p1(), TS);
    assert_eq!(obs.name(), "mhe");
    let (tr, allocs) = track(obs.as_mut(), 3.0, Some(10));
    let (e0, _) = velocity_errors(&tr, 0.0, 0.0);
    assert!(e0 >= 2.9, "starts wrong: {e0}");
    // After the window has filled (50 × 10 ms) the estimate tracks, every loop sample.
    let (emax, erms) = velocity_errors(&tr, 0.8, 3.0);
    eprintln!("mhe: |e_v| max {emax:.4} rms {erms:.4} rad/s over 0.8..3 s");
    assert!(emax < 0.3, "max velocity error {emax}");
    assert!(erms < 0.05, "rms velocity error {erms}");
    // Between window steps the estimate moves with the model (not held).
    let moved = tr.windows(2).skip(2000).take(19).all(|w| w[0].2 != w[1].2);
    assert!(moved, "estimate held between window steps");
    assert_eq!(allocs, 0, "update allocated");
}

#[test]
fn mhe_window_steps_every_ts_mhe() {
    let mut o = MovingHorizon::new(
        &Params::p1(),
        ObserverConfig::mhe().nmhe_config().unwrap(),
        TS,
    );
    assert_eq!(o.ratio(), 20);
    let (_tr, _) = track(&mut o, 1.0, None);
    let solves = o.nmhe().map(|n| n.stats().solves).unwrap_or(0);
    // 2000 samples, one window step per 20 samples.
    assert_eq!(solves, 100);
    assert_eq!(o.nmhe().map(|n| n.stats().failures), Some(0));
}

#[test]
fn mhe_config_keys_and_checks() {
    let c: ObserverConfig =
        serde_yaml::from_str("{kind: mhe, horizon: 30, arrival: {kind: none}}").unwrap();
    let n = c.nmhe_config().unwrap();
    assert_eq!(n.horizon, 30);
    assert_eq!(n.ts, 0.01);
    let alias: ObserverConfig = serde_yaml::from_str("{kind: moving_horizon}").unwrap();
    assert_eq!(alias, ObserverConfig::mhe());
    assert!(serde_yaml::from_str::<ObserverConfig>("{kind: mhe, horizn: 3}").is_err());
    for (text, key) in [
        ("{kind: mhe, horizon: 1}", "horizon"),
        ("{kind: mhe, ts: 0.0}", "ts"),
        ("{kind: mhe, q_meas: [3.0, -1.0]}", "q_meas[1]"),
        ("{kind: mhe, r_input: .nan}", "r_input"),
        (
            "{kind: mhe, arrival: {kind: fixed, weights: [1, 1, 0, 1]}}",
            "arrival.weights[2]",
        ),
        ("{kind: mhe, velocity_bound: 0}", "velocity_bound"),
    ] {
        let c: ObserverConfig = serde_yaml::from_str(text).unwrap();
        let e = c.check().expect_err(text);
        assert_eq!(e.path, key, "{text}: {e}");
        assert_eq!(
            e.under("controller.observer").path,
            format!("controller.observer.{key}")
        );
    }
}
