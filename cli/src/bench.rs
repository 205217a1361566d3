//! `pendubot bench sim`: closed-loop steps per second on one core, beside the bare plant
//! integration measured in the same run, and the allocations counted inside the step loop.

use anyhow::Result;
use clap::{Args, Subcommand};
use pendubot_core::model::integrate::rk4_step;
use pendubot_core::sim::build;
use pendubot_nodes::files::LoadedScenario;
use serde::Serialize;
use std::hint::black_box;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

/// Counts heap allocations so the bench can prove the step loop makes none.
pub struct CountingAlloc;
static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);

unsafe impl std::alloc::GlobalAlloc for CountingAlloc {
    unsafe fn alloc(&self, layout: std::alloc::Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        pendubot_nodes::alloc_probe::record();
        std::alloc::System.alloc(layout)
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: std::alloc::Layout) {
        std::alloc::System.dealloc(ptr, layout)
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: std::alloc::Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        pendubot_nodes::alloc_probe::record();
        std::alloc::System.realloc(ptr, layout, new_size)
    }
}

#[global_allocator]
static GLOBAL: CountingAlloc = CountingAlloc;

/// Heap allocations so far (process-wide).
pub fn allocation_count() -> u64 {
    ALLOCATIONS.load(Ordering::Relaxed)
}

#[derive(Args)]
pub struct BenchArgs {
    #[command(subcommand)]
    pub what: BenchWhat,
}

#[derive(Subcommand)]
pub enum BenchWhat {
    /// The real-time graph in each layout (distributed: 5 processes; split: plant + control
    /// container; single: one process) at each rate, side by side: loop latency percentiles,
    /// missed deadlines and safe-torque samples, beside one-hop DDS yardsticks measured in the
    /// same run (RustDDS ping-pong with the loop's QoS; Cyclone DDS `ddsperf` ping-pong when
    /// installed). Run it inside a private network namespace:
    /// `tools/netns-run target/release/pendubot bench loop`.
    Loop {
        /// Layouts of the default graph to measure.
        #[arg(long, value_delimiter = ',', default_values_t = vec!["distributed".to_string(), "split".to_string(), "single".to_string()])]
        layouts: Vec<String>,
        /// Load the graph during every run: a bag recorder of all topics and a `watch`.
        #[arg(long)]
        load: bool,
        /// Loop rates [Hz] (designs exist for 1000 and 2000; others are designed at start-up).
        #[arg(long, value_delimiter = ',', default_values_t = vec![1000.0, 2000.0])]
        rates: Vec<f64>,
        /// Wall-clock seconds per rate.
        #[arg(long, default_value_t = 10.0)]
        seconds: f64,
        /// Skip the yardsticks.
        #[arg(long)]
        no_yardstick: bool,
        /// Also run every layout and rate under DDS Security (governance protection `encrypt`
        /// or `sign`, a fresh keystore from `security generate-artifacts`), each secured run
        /// right after its unsecured twin, printed side by side.
        #[arg(long)]
        security: Option<String>,
        /// Run the graph's nodes with SCHED_FIFO at this priority (needs CAP_SYS_NICE).
        #[arg(long)]
        priority: Option<u8>,
        /// Run even if the network namespace has interfaces other than loopback.
        #[arg(long)]
        allow_network: bool,
        /// During every run, N live parameter changes of the supervisor from one client
        /// (`pendubot param set supervisor timers.t_reset 30 --repeat N`): compare the loop
        /// figures with a run without (docs/parameters.md).
        #[arg(long, default_value_t = 0)]
        param_burst: u32,
        /// Run the seed-004 unified graph instead (scenarios/seed004-unforced.yaml: the NMPC
        /// alone on an mpc_controller node, solving on its worker thread); with --param-burst
        /// the burst is N live NMPC reconfigurations (`param set mpc_controller nmpc.horizon 80
        /// --alternate 100 --repeat N`: each builds a new controller off the loop and swaps it).
        #[arg(long)]
        mpc: bool,
        #[arg(long)]
        json: bool,
    },
    /// Every observer on a recorded swing-up (quantized, two noise levels): velocity RMS/max
    /// error, lag, ns per update, and the Monte Carlo success rate with it in the loop.
    Observers {
        /// Scenario whose swing-up is recorded (default: the swing-up from rest).
        #[arg(long)]
        scenario: Option<PathBuf>,
        /// Campaign runs per observer (0 skips the campaign).
        #[arg(long, default_value_t = 100)]
        runs: usize,
        #[arg(long, default_value_t = 1)]
        seed: u64,
        #[arg(long)]
        json: bool,
    },
    /// NMHE(50) + NMPC(100) per-sample cost over seed 004's unforced sequence: preparation,
    /// feedback, total (mean, p99, max), QP iterations, each QP solver side by side, beside
    /// seed 004's figures.
    Mpc {
        /// Torque limit of the NMPC [N·m].
        #[arg(long, default_value_t = 10.0)]
        torque_limit: f64,
        /// Repetitions per solver (alternating); with more than one, the per-sample minimum
        /// over repetitions (the deterministic work without preemption) is reported too.
        #[arg(long, default_value_t = 1)]
        repeat: usize,
        /// Setpoint sequence: `unforced` (↓↑ at 0 s, ↑↑ at 5 s, ↓↓ at 10 s) or `forced` (the
        /// four forced equilibria at ±π/4, 5 s apart, then rest at 20 s).
        #[arg(long, default_value = "unforced")]
        sequence: String,
        /// Simulated seconds (default: 15 unforced, 28 forced; the setpoints commanded before
        /// the end are used).
        #[arg(long)]
        seconds: Option<f64>,
        #[arg(long)]
        json: bool,
    },
    /// A swing-up from rest in the leaderboards' figures (swing-up time: tip above 90 % of its
    /// maximum height until the end; energy ∫|u·φ̇1|dt; torque cost ∫u²dt; smoothness std(Δu);
    /// velocity cost ∫(φ̇1²+φ̇2²)dt; max |u|) for the scenario's design beside the PFL-search
    /// throws designed in the same run.
    Swingup {
        /// Scenario (default: the swing-up from rest).
        #[arg(long)]
        scenario: Option<PathBuf>,
        /// Closed-loop trials per throw of the PFL design made for the comparison (0: its
        /// timers come from the nominal landing times alone).
        #[arg(long, default_value_t = 0)]
        trials: usize,
        #[arg(long)]
        json: bool,
    },
    /// The pendubot robustness protocol of the RealAIGym double-pendulum benchmark
    /// ("robustness v2"): model, velocity noise, torque noise, torque response, delay and
    /// perturbation criteria, 21 levels each, swing-up from rest in 10 s; scores per criterion
    /// and overall, for the measured-velocity feed and for the plant file's observer.
    Robustness {
        /// Plant file (default: the benchmark's pendubot, launch-configs/plants/realaigym-pendubot.yaml).
        #[arg(long)]
        plant: Option<PathBuf>,
        /// Control sample time [s] (default: the plant file's; a design is computed when the
        /// plant file's design is for another Ts).
        #[arg(long)]
        ts: Option<f64>,
        /// Reduced protocol: 5 levels per criterion, 3 repetitions, 6 perturbation profiles.
        #[arg(long)]
        quick: bool,
        /// Criteria to run (default all): model, velocity_noise, torque_noise, torque_response,
        /// delay, perturbation.
        #[arg(long, value_delimiter = ',')]
        criteria: Vec<String>,
        /// Feeds: measured (positions and velocities measured, like the benchmark) and/or
        /// observer (the plant file's observer from the angles only).
        #[arg(long, value_delimiter = ',', default_values_t = vec!["measured".to_string(), "observer".to_string()])]
        feeds: Vec<String>,
        /// Campaign seed (every run's seed derives from it).
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Write the success-against-level plot here (SVG).
        #[arg(long)]
        plot: Option<PathBuf>,
        /// Also print, per feed, criterion and parameter, which levels pass (`#`) and fail (`.`).
        #[arg(long)]
        levels: bool,
        #[arg(long)]
        json: bool,
    },
    /// One side of the RustDDS ping-pong yardstick (used by `bench loop`).
    #[command(hide = true)]
    Pong,
    /// Offline closed loop (plant + observer + supervisor + laws) throughput.
    Sim {
        /// Scenario to run (default: the swing-up from rest).
        #[arg(long)]
        scenario: Option<PathBuf>,
        /// Simulated seconds per repetition.
        #[arg(long, default_value_t = 60.0)]
        seconds: f64,
        /// Repetitions (the best is reported, as well as the median).
        #[arg(long, default_value_t = 7)]
        repeat: usize,
        #[arg(long)]
        json: bool,
    },
}

#[derive(Serialize)]
struct SimBench {
    steps_per_s: f64,
    steps_per_s_median: f64,
    realtime_factor: f64,
    ts: f64,
    steps_per_repetition: u64,
    repetitions: usize,
    allocations_in_step_loop: u64,
    /// Bare RK4 plant steps per second in the same run (the yardstick).
    yardstick_rk4_steps_per_s: f64,
    closed_loop_cost_vs_rk4: f64,
    target_steps_per_s: f64,
}

pub fn run(a: BenchArgs) -> Result<bool> {
    match a.what {
        BenchWhat::Sim {
            scenario,
            seconds,
            repeat,
            json,
        } => sim(scenario, seconds, repeat, json),
        BenchWhat::Loop {
            layouts,
            load,
            rates,
            seconds,
            no_yardstick,
            security,
            priority,
            allow_network,
            param_burst,
            mpc,
            json,
        } => {
            crate::bench_loop::set_param_burst(param_burst);
            crate::bench_loop::set_mpc_graph(mpc);
            crate::bench_loop::run(
            &layouts,
            &rates,
            seconds,
            !no_yardstick,
            priority,
            load,
            allow_network,
            security.as_deref(),
            json,
        )
        }
        BenchWhat::Robustness {
            plant,
            ts,
            quick,
            criteria,
            feeds,
            seed,
            plot,
            levels,
            json,
        } => crate::bench_robustness::run(plant, ts, quick, criteria, feeds, seed, plot, levels, json),
        BenchWhat::Observers {
            scenario,
            runs,
            seed,
            json,
        } => crate::bench_observers::run(scenario, runs, seed, json),
        BenchWhat::Mpc {
            torque_limit,
            repeat,
            sequence,
            seconds,
            json,
        } => crate::bench_mpc::run(torque_limit, repeat, &sequence, seconds, json),
        BenchWhat::Swingup {
            scenario,
            trials,
            json,
        } => crate::bench_swingup::run(scenario, trials, json),
        BenchWhat::Pong => {
            let stop = pendubot_nodes::stop_flag()?;
            let net = pendubot_nodes::dds::Network {
                domain_id: crate::bench_loop::BENCH_DOMAIN,
                localhost_only: true,
                security: None,
            };
            pendubot_nodes::pingpong::pong(&net, &stop)?;
            Ok(true)
        }
    }
}

fn sim(scenario: Option<PathBuf>, seconds: f64, repeat: usize, json: bool) -> Result<bool> {
    let path = scenario.unwrap_or_else(crate::default_scenario);
    let loaded = LoadedScenario::load(&path)?;
    let mut sc = loaded.scenario.clone();
    sc.duration = seconds;
    let design = loaded.design(None, true)?;
    let n = (seconds / sc.ts) as u64;
    let mut rates = Vec::new();
    let mut allocs = 0;
    for _ in 0..repeat.max(1) {
        let mut r = build(&sc, design.assemble(&sc)?);
        let before = ALLOCATIONS.load(Ordering::Relaxed);
        let t0 = Instant::now();
        for _ in 0..n {
            black_box(r.step());
        }
        let dt = t0.elapsed().as_secs_f64();
        allocs += ALLOCATIONS.load(Ordering::Relaxed) - before;
        rates.push(n as f64 / dt);
    }
    // Yardstick: the plant's integrator alone.
    let params = sc.plant.params();
    let mut x = sc.initial.state;
    let t0 = Instant::now();
    for k in 0..n {
        x = rk4_step(
            &params,
            black_box(&x),
            black_box((k as f64 * 1e-3).sin()),
            [0.0; 2],
            sc.ts,
        );
    }
    black_box(x);
    let rk4_rate = n as f64 / t0.elapsed().as_secs_f64();
    rates.sort_by(f64::total_cmp);
    let best = *rates.last().unwrap_or(&0.0);
    let median = rates[rates.len() / 2];
    let b = SimBench {
        steps_per_s: best,
        steps_per_s_median: median,
        realtime_factor: best * sc.ts,
        ts: sc.ts,
        steps_per_repetition: n,
        repetitions: rates.len(),
        allocations_in_step_loop: allocs,
        yardstick_rk4_steps_per_s: rk4_rate,
        closed_loop_cost_vs_rk4: rk4_rate / best,
        target_steps_per_s: 2.0e6,
    };
    if json {
        println!("{}", serde_json::to_string_pretty(&b)?);
    } else {
        println!("closed loop, one core: {:.3e} steps/s (median {:.3e}), real-time factor {:.0}x at Ts = {} s", b.steps_per_s, b.steps_per_s_median, b.realtime_factor, b.ts);
        println!("yardstick (bare RK4 plant step): {:.3e} steps/s; a closed-loop step costs {:.2} RK4 steps", b.yardstick_rk4_steps_per_s, b.closed_loop_cost_vs_rk4);
        println!(
            "allocations inside the step loop: {} over {} steps x {} repetitions",
            b.allocations_in_step_loop, n, b.repetitions
        );
        println!(
            "target >= 2.0e6 steps/s: {}",
            if best >= 2.0e6 { "met" } else { "MISSED" }
        );
    }
    Ok(true)
}
