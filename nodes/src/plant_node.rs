//! The plant/driver node: a loop over a [`Driver`] (read the encoders, write the torque, both
//! fallible) that publishes joint states (and, simulated, the true state and /clock) and applies
//! the torque command through the safety layer. It is the clock of its process: publishing a
//! sample runs the process's other nodes in-process (`runner::Host`).
//!
//! Lockstep: sample k is published, the node waits for the torque command answering k, then
//! advances. Until it comes, k is re-published after an adaptive interval (the measured
//! loss-free round trip: smoothed + 4 × deviation, as TCP's RTO, within `retry_min_s` ..
//! `retry_interval_s`, doubling after two unanswered re-publications); every downstream node
//! answers a re-publication from its cache, so a message lost at any hop costs one interval and
//! no stage runs twice. Sim time does not advance while the graph does not answer (a stopped,
//! restarting or cut-off node): the stall is reported every second (log and /diagnostics) and
//! the run stays the offline run. `command_timeout_s` (absent by default) gives up on a sample
//! after that long: the safe torque, reported.
//! Real time: a tick every Ts; at tick k the interval [k−1, k] is integrated with the newest
//! command the watchdog accepts (ZOH), then sample k is published. A command for k−1 that has not
//! arrived by tick k (plus `plant.deadline_slack` of a period while a command from another
//! process may still be on its way) is a missed deadline.

use crate::command_gaps::{CommandGaps, LONG_GAP_S};
use crate::dds::{self, topics};
use crate::driver::{Driver, Override, Safety, SimDriver};
use crate::graph::Setup;
use crate::logging::RateLimit;
use crate::runner::{wall_nanos, Endpoints, Host, Sample};
use crate::stats::{LatSnap, Latency};
use crate::warn_limited;
use crate::writer_filter::FilterSnap;
use anyhow::Result;
use pendubot_core::laws::Law;
use pendubot_core::mpc::SetpointTracker;
use pendubot_core::plant::{Disturbance, Joint, SimulatedPlant};
use pendubot_msgs::diagnostic_msgs::{DiagnosticStatus, KeyValue};
use pendubot_msgs::pendubot_msgs::{DisturbanceAck, DisturbanceRequest};
use ros2_client::{Publisher, Subscription};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};
use tracing::{error, info, warn};

/// How often a lockstep stall (no command for the current sample) is reported.
const STALL_REPORT: Duration = Duration::from_secs(1);
/// While a controller node's `ros_discovery_info` has not arrived (its commands are all
/// dropped), the plant replaces its reader of that topic this often
/// ([`WriterFilter::resubscribe`]): under DDS Security a lost key exchange leaves one
/// (reader, writer) pair deaf for good, and a new reader gets a new one.
const RESUBSCRIBE_EVERY: Duration = Duration::from_secs(5);

/// [`WriterFilter::resubscribe`], said in the log.
fn resubscribe_discovery(f: &mut crate::writer_filter::WriterFilter, name: &str, waited_s: f64) {
    let missing = f.unannounced();
    match f.resubscribe() {
        Ok(()) => warn!(
            "{name}: no ros_discovery_info from controller node(s) {missing:?} after {waited_s:.1} s: re-subscribed to it with a new reader ({} so far)",
            f.readers_created()
        ),
        Err(e) => warn!("{name}: re-subscribing to ros_discovery_info failed: {e:#}"),
    }
}

/// The lockstep re-publication interval: RFC 6298's retransmission timeout over the round
/// trips of samples answered at their first publication (Karn: re-published samples are not
/// measured), bounded by `retry_min_s` and `retry_interval_s`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct RetryTimer {
    min: f64,
    max: f64,
    srtt: Option<f64>,
    rttvar: f64,
}

impl RetryTimer {
    pub(crate) fn new(min_s: f64, max_s: f64) -> Self {
        Self {
            min: min_s,
            max: max_s,
            srtt: None,
            rttvar: 0.0,
        }
    }
    /// A round trip [s] of a sample answered at its first publication.
    pub(crate) fn measured(&mut self, rtt: f64) {
        match self.srtt {
            None => {
                self.srtt = Some(rtt);
                self.rttvar = rtt / 2.0;
            }
            Some(s) => {
                self.rttvar = 0.75 * self.rttvar + 0.25 * (s - rtt).abs();
                self.srtt = Some(0.875 * s + 0.125 * rtt);
            }
        }
    }
    /// The wait before re-publication number `n + 1` of a sample (`n` made so far): the RTO,
    /// doubled from the third on (a node away, a blackout), never beyond the cap.
    pub(crate) fn interval(&self, n: u32) -> Duration {
        let rto = self.srtt.map_or(self.max, |s| {
            (s + 4.0 * self.rttvar).clamp(self.min, self.max)
        });
        let backoff = 2f64.powi(n.saturating_sub(1).min(16) as i32);
        Duration::from_secs_f64((rto * backoff).min(self.max))
    }
}

/// Lockstep: the DDS writers of the loop topics the plant's process does not publish itself.
/// Once a participant of every other process of the launch has been seen, a writer of a new
/// participant is a node that restarted (or a foreign writer): the plant says so, because a
/// restarted node starts from a fresh state.
struct WriterWatch {
    dp: rustdds::DomainParticipant,
    /// The plant's own participant (its writers are left out).
    own: rustdds::GUID,
    /// DDS topic name and the node kind that publishes it.
    topics: Vec<(String, &'static str)>,
    known: Vec<rustdds::GUID>,
    /// One writer of each participant seen, and how many participants (the launch's other
    /// processes) make the graph complete.
    participants: Vec<rustdds::GUID>,
    expected: usize,
}

impl WriterWatch {
    fn new(ctx: &ros2_client::Context, ns: &str, expected: usize) -> Self {
        use rustdds::RTPSEntity;
        let dp = ctx.domain_participant();
        let own = dp.guid();
        let topics = [
            (topics::STATE_ESTIMATE.0, "an observer"),
            (topics::STATUS.0, "a supervisor"),
            (topics::TORQUE_COMMAND.0, "a controller"),
        ]
        .iter()
        .map(|(t, who)| (format!("rt{}", dds::topic_name(ns, t)), *who))
        .collect();
        Self {
            dp,
            own,
            topics,
            known: Vec::new(),
            participants: Vec::new(),
            expected,
        }
    }
    /// Looks at the discovered writers; returns how many writers of new participants appeared
    /// after the graph was complete (each reported).
    fn check(&mut self, k: u64) -> u64 {
        let mut new = 0;
        for w in self.dp.discovered_writers() {
            let d = &w.publication_topic_data;
            if d.key.prefix == self.own.prefix || self.known.contains(&d.key) {
                continue;
            }
            let Some((topic, who)) = self.topics.iter().find(|(t, _)| *t == d.topic_name) else {
                continue;
            };
            self.known.push(d.key);
            if self.participants.iter().any(|p| p.prefix == d.key.prefix) {
                continue;
            }
            let complete = self.participants.len() >= self.expected;
            self.participants.push(d.key);
            if complete {
                new += 1;
                warn!(
                    "lockstep: a new writer of {topic} appeared at sample {k}: {who} node restarted (it lost its state: from here the run is no longer the offline run) or a foreign node publishes there"
                );
            }
        }
        new
    }
}

/// Publication instants kept for latency matching (real time).
const RING: usize = 64;
/// Edges of the loop-latency histogram on /diagnostics [µs]: [0, 50), [50, 100), … , ≥ 3200.
pub const HIST_EDGES_US: [usize; 8] = [50, 100, 200, 400, 800, 1600, 3200, usize::MAX];

/// The plant's side channel (disturbance requests and their acknowledgements).
struct Io {
    ack: Publisher<DisturbanceAck>,
    dist: Subscription<DisturbanceRequest>,
}

/// Run statistics, reported on /diagnostics and at exit.
#[derive(Default)]
struct Report {
    latency: Latency,
    missed_deadlines: u64,
    timeouts: u64,
    retries: u64,
    /// Lockstep: stalls (a sample that waited at least `STALL_REPORT` for its command), the
    /// longest one and the one open now [s], new writers on the loop topics (restarted nodes).
    stalls: u64,
    longest_stall_s: f64,
    stall_open_s: f64,
    new_writers: u64,
    /// Lockstep: the current first re-publication interval [s].
    retry_s: f64,
    ignored_commands: u64,
    late_ticks: u64,
    disturbances: u64,
    driver_errors: u64,
    /// joint_states samples published (re-publications included).
    published: u64,
    /// Samples integrated by the driver.
    steps: u64,
    /// The largest |torque| written to the driver, and non-finite torques written (none).
    max_abs_torque: f64,
    non_finite_written: u64,
    /// Heap allocations on the loop path of this thread (driver read/write, the in-process
    /// chain of the container's stages, the command hand-off, safety), and the samples counted.
    loop_allocations: u64,
    counted_samples: u64,
    /// Acknowledgements sent (requests are few; a repeated id is answered from here).
    answered: Vec<DisturbanceAck>,
    /// `plant.test_drop_commands`: commands dropped, and whether the drop has begun.
    test_dropped: u64,
    test_drop_started: bool,
    /// Stretches without a fresh command (real time) and which controller nodes sent commands.
    gaps: CommandGaps,
    /// The controller node of each law (a command names its law; the launch config says which
    /// node computes it).
    law_nodes: Vec<(Law, String)>,
    /// Unified mode: the scenario's setpoints judged on the true state at each sample, as the
    /// offline run judges them (its labels beside it).
    setpoints: Option<(SetpointTracker, Vec<String>)>,
}

impl Report {
    /// The true state of the sample about to be published (unified mode only).
    fn observe_setpoints(&mut self, driver: &dyn Driver) {
        if let (Some((tracker, _)), Some(x)) = (self.setpoints.as_mut(), driver.true_state()) {
            let t = driver.time();
            tracker.change_at(t);
            tracker.observe(t, &x);
        }
    }

    /// An accepted command for `sample` that says it computed `law`.
    fn command_from(&mut self, law: Option<Law>, sample: u64) {
        let node = law.and_then(|l| self.law_nodes.iter().find(|(n, _)| *n == l));
        self.gaps
            .command_from(node.map_or("unknown", |(_, name)| name.as_str()), sample);
    }
}

/// The state of the plant loop (one value instead of seven threaded through every function).
struct PlantLoop<'a> {
    setup: &'a Setup,
    host: &'a mut Host,
    io: Io,
    driver: Box<dyn Driver>,
    safety: Safety,
    report: Report,
    stop: &'a AtomicBool,
    /// Lockstep: new writers on the loop topics (restarted nodes).
    watch: Option<WriterWatch>,
}

type Parts<'s> = (
    &'s Setup,
    &'s mut Host,
    &'s Io,
    &'s mut dyn Driver,
    &'s mut Safety,
    &'s mut Report,
    &'s AtomicBool,
);

impl PlantLoop<'_> {
    /// Its parts, borrowed apart.
    fn parts(&mut self) -> Parts<'_> {
        (
            self.setup,
            &mut *self.host,
            &self.io,
            self.driver.as_mut(),
            &mut self.safety,
            &mut self.report,
            self.stop,
        )
    }
}

/// Counts this thread's allocations over the segments of the loop path.
struct AllocMeter {
    at: u64,
}

impl AllocMeter {
    fn begin() -> Self {
        Self {
            at: crate::alloc_probe::this_thread(),
        }
    }
    fn end(self, r: &mut Report) {
        r.loop_allocations += crate::alloc_probe::this_thread() - self.at;
    }
}

/// What the plant says on /diagnostics (a `Copy` value made in the loop, formatted by the
/// mirror thread).
#[derive(Debug, Clone, Copy)]
pub struct PlantSnap {
    latency: LatSnap,
    hist: [u64; 8],
    t: f64,
    commands: u64,
    saturated: u64,
    non_finite: u64,
    stale: u64,
    horizon: u64,
    held: u64,
    missed: u64,
    late_ticks: u64,
    timeouts: u64,
    retries: u64,
    stalls: u64,
    longest_stall_s: f64,
    stall_open_s: f64,
    new_writers: u64,
    retry_s: f64,
    published: u64,
    disturbances: u64,
    driver_errors: u64,
    /// Ticks of the open command gap (0: none), where it began, the longest gap so far, and
    /// the count of long gaps (real time).
    gap_open_ticks: u64,
    gap_from_tick: u64,
    longest_gap_ticks: u64,
    long_gaps: u64,
    ts: f64,
    layout: &'static str,
    last: bool,
    /// DDS commands refused by writer (foreign participants), and unreadable loop samples.
    filter: FilterSnap,
    read_errors: u64,
}

impl PlantSnap {
    fn of(r: &Report, s: &Safety, t: f64, host: &Host, ts: f64, last: bool) -> Self {
        let c = &s.counters;
        let open = r.gaps.open();
        Self {
            filter: host.filter_snap(),
            read_errors: host.read_errors,
            gap_open_ticks: open.map_or(0, |g| g.ticks),
            gap_from_tick: open.map_or(0, |g| g.from_tick),
            longest_gap_ticks: r.gaps.longest_so_far().map_or(0, |g| g.ticks),
            long_gaps: r.gaps.long_gaps,
            ts,
            latency: r.latency.snap(),
            hist: r.latency.buckets(HIST_EDGES_US),
            t,
            commands: c.commands,
            saturated: c.saturated,
            non_finite: c.non_finite,
            stale: c.stale,
            horizon: c.horizon,
            held: c.held,
            missed: r.missed_deadlines,
            late_ticks: r.late_ticks,
            timeouts: r.timeouts,
            retries: r.retries,
            stalls: r.stalls,
            longest_stall_s: r.longest_stall_s,
            stall_open_s: r.stall_open_s,
            new_writers: r.new_writers,
            retry_s: r.retry_s,
            published: r.published,
            disturbances: r.disturbances,
            driver_errors: r.driver_errors,
            layout: host.layout,
            last,
        }
    }

    fn summary(&self, lockstep: bool) -> String {
        let mut line = format!(
            "loop latency (joint_states -> torque_command) {}; commands {}, saturated {}, non-finite rejected {}, safe-torque samples {}",
            self.latency.summary(),
            self.commands,
            self.saturated,
            self.non_finite,
            self.stale
        );
        if self.held > 0 {
            line += &format!(", held by the operator {}", self.held);
        }
        if lockstep {
            line += &format!(
                ", timeouts {}, re-publications {}, joint_states published {}, stalls {} (longest {:.2} s), new loop writers {}, retry interval {:.2} ms",
                self.timeouts,
                self.retries,
                self.published,
                self.stalls,
                self.longest_stall_s,
                self.new_writers,
                self.retry_s * 1e3
            );
        } else {
            line += &format!(
                ", missed deadlines {}, late ticks {}, horizon samples {}",
                self.missed, self.late_ticks, self.horizon
            );
        }
        if self.driver_errors > 0 {
            line += &format!(", driver errors {}", self.driver_errors);
        }
        let f = &self.filter;
        if f.foreign_writers > 0 || f.early_commands > 0 || self.read_errors > 0 {
            line += &format!(
                ", foreign writers {} (their commands dropped, never applied: {}), commands dropped before their writer was identified {}, unreadable samples {}",
                f.foreign_writers, f.foreign_commands, f.early_commands, self.read_errors
            );
        }
        line
    }

    /// The /diagnostics status: counters, loop-latency percentiles and the histogram of the
    /// layout this run uses (`layout`, `loop_latency_hist_<lo>_<hi>us`).
    pub fn status(&self, namespace: &str, name: &str, lockstep: bool) -> DiagnosticStatus {
        let kv = |k: &str, v: String| KeyValue {
            key: k.into(),
            value: v,
        };
        let mut values = self.latency.key_values("loop_latency_");
        values.push(kv("layout", self.layout.to_string()));
        let mut lo = 0;
        for (i, &hi) in HIST_EDGES_US.iter().enumerate() {
            let key = if hi == usize::MAX {
                format!("loop_latency_hist_{lo}us_up")
            } else {
                format!("loop_latency_hist_{lo}_{hi}us")
            };
            values.push(kv(&key, self.hist[i].to_string()));
            lo = hi;
        }
        values.extend([
            kv("sim_time_s", format!("{:.4}", self.t)),
            kv("commands", self.commands.to_string()),
            kv("saturated", self.saturated.to_string()),
            kv("non_finite_rejected", self.non_finite.to_string()),
            kv("safe_torque_samples", self.stale.to_string()),
            kv("horizon_samples", self.horizon.to_string()),
            kv("missed_deadlines", self.missed.to_string()),
            kv("timeouts", self.timeouts.to_string()),
            kv("republications", self.retries.to_string()),
            kv("lockstep_stalls", self.stalls.to_string()),
            kv("lockstep_stall_open_s", format!("{:.1}", self.stall_open_s)),
            kv(
                "lockstep_longest_stall_s",
                format!("{:.2}", self.longest_stall_s),
            ),
            kv(
                "lockstep_retry_interval_ms",
                format!("{:.2}", self.retry_s * 1e3),
            ),
            kv("new_loop_writers", self.new_writers.to_string()),
            kv("disturbances", self.disturbances.to_string()),
            kv("driver_errors", self.driver_errors.to_string()),
            kv(
                "command_gap_open_ms",
                format!("{:.0}", self.gap_open_ticks as f64 * self.ts * 1e3),
            ),
            kv(
                "longest_command_gap_ms",
                format!("{:.0}", self.longest_gap_ticks as f64 * self.ts * 1e3),
            ),
            kv("long_command_gaps", self.long_gaps.to_string()),
            kv("foreign_writers", self.filter.foreign_writers.to_string()),
            kv("foreign_commands_dropped", self.filter.foreign_commands.to_string()),
            kv("early_commands_dropped", self.filter.early_commands.to_string()),
            kv("trusted_command_writers", self.filter.trusted_writers.to_string()),
            kv("unreadable_samples", self.read_errors.to_string()),
            kv("final", self.last.to_string()),
        ]);
        // A long stretch without commands (a stopped or dead upstream node) is an error now.
        let open_ms = self.gap_open_ticks as f64 * self.ts * 1e3;
        let stale_now = (open_ms >= LONG_GAP_S * 1e3).then(|| {
            format!(
                "commands stale since tick {}: no torque command for {open_ms:.0} ms (safe torque held); ",
                self.gap_from_tick
            )
        });
        let stall_now = (lockstep && self.stall_open_s > 0.0).then(|| {
            format!(
                "lockstep stalled: no torque command for the current sample for {:.0} s (sim time held at {:.4} s); ",
                self.stall_open_s, self.t
            )
        });
        let stale_now = stale_now.or(stall_now);
        let level = if stale_now.is_some() {
            DiagnosticStatus::ERROR
        } else if self.timeouts > 0
            || self.missed > 0
            || self.driver_errors > 0
            || self.filter.foreign_writers > 0
            || self.read_errors > 0
            || self.new_writers > 0
            || self.stalls > 0
        {
            DiagnosticStatus::WARN
        } else {
            DiagnosticStatus::OK
        };
        DiagnosticStatus {
            level,
            name: format!("{namespace}/{name}"),
            message: stale_now.unwrap_or_default() + &self.summary(lockstep),
            hardware_id: "simulated_pendubot".into(),
            values,
        }
    }
}

/// The driver of this launch (the simulated rig; a real rig implements [`Driver`] too).
fn driver_for(setup: &Setup) -> Box<dyn Driver> {
    let sc = &setup.scenario;
    Box::new(SimDriver {
        plant: SimulatedPlant::new(
            setup.params,
            sc.plant.hardware,
            sc.ts,
            sc.initial.state,
            sc.disturbances.clone(),
            sc.seed,
        )
        // The plant-only effects (docs/configuration.md); the velocity feed is offline only.
        .with_effects(
            sc.plant.true_params(),
            &sc.plant.mismatch,
            sc.plant.actuator,
            sc.plant.sensing,
            sc.random_pulses
                .map(|r| r.draw(sc.duration, sc.seed))
                .unwrap_or_default(),
            sc.seed,
        ),
    })
}

/// The plant/driver loop of the process that hosts node `name`; the host runs the process's
/// other nodes in-process whenever a sample is published.
pub fn run(
    setup: &Setup,
    name: &str,
    host: &mut Host,
    ep: &mut Endpoints,
    stop: &AtomicBool,
) -> Result<bool> {
    let ns = setup.namespace().to_string();
    let node = ep.node(name)?;
    let io = Io {
        ack: dds::publisher(node, &ns, topics::DISTURBANCE_ACK)?,
        dist: dds::subscription(node, &ns, topics::DISTURBANCE)?,
    };
    let sc = &setup.scenario;
    let p = &setup.launch.config.plant;
    let mut pl = PlantLoop {
        setup,
        host,
        io,
        driver: driver_for(setup),
        safety: Safety::new(
            sc.plant.hardware.torque_limit,
            p.watchdog_periods,
            p.safe_torque,
        )
        .with_horizon(if setup.lockstep() {
            0
        } else {
            p.horizon_periods
        }),
        report: Report::default(),
        stop,
        watch: setup.lockstep().then(|| {
            let others = setup.launch.config.processes().len().saturating_sub(1);
            WriterWatch::new(&ep.ctx, &ns, others)
        }),
    };
    // Every controller node is known before the loop: counting its commands never allocates.
    for (node_name, spec) in &setup.launch.config.nodes {
        for law in &spec.laws {
            pl.report.law_nodes.push((*law, node_name.clone()));
        }
        if !spec.laws.is_empty() {
            pl.report.gaps.expect(node_name);
        }
    }
    if sc.unified() {
        let schedule = sc
            .setpoint_schedule()
            .map_err(|e| anyhow::anyhow!("{name}: setpoints: {e}"))?;
        let labels = sc.setpoints.iter().map(|s| s.target.label()).collect();
        pl.report.setpoints = Some((SetpointTracker::new(schedule), labels));
    }
    let mode = if setup.lockstep() {
        "lockstep"
    } else {
        "real time"
    };
    info!(
        "{} samples at Ts = {} s ({mode}), {} layout, domain {}, {}",
        setup.samples(),
        sc.ts,
        pl.host.layout,
        setup.network.domain_id,
        if setup.network.localhost_only {
            "localhost only"
        } else {
            "all interfaces"
        }
    );
    // A recording launch: sample 0 only once the recorder's subscriptions matched.
    if !crate::launch::wait_for_recorder(Duration::from_secs_f64(p.startup_timeout_s), stop)
        .map_err(|e| e.context(format!("node {name}")))?
    {
        return Ok(false);
    }
    // Lockstep with the writer filter: sample 0 only once every controller node's discovery
    // data has arrived, so the run does not depend on how late it is (see
    // WriterFilter::all_controllers_announced). Bounded by plant.startup_timeout_s.
    if setup.lockstep() {
        if let Some(f) = pl.host.filter.as_mut() {
            let start = std::time::Instant::now();
            let deadline = start + Duration::from_secs_f64(p.startup_timeout_s);
            let mut last_sub = start;
            while !f.all_controllers_announced() {
                if stop.load(std::sync::atomic::Ordering::Relaxed) {
                    return Ok(false);
                }
                let now = std::time::Instant::now();
                if now >= deadline {
                    warn!(
                        "{name}: no ros_discovery_info from controller node(s) {:?} within {:.1} s (plant.startup_timeout_s): starting anyway, their commands are dropped until it arrives (re-subscribing every {} s while sim time waits)",
                        f.unannounced(),
                        p.startup_timeout_s,
                        RESUBSCRIBE_EVERY.as_secs()
                    );
                    break;
                }
                if now - last_sub >= RESUBSCRIBE_EVERY {
                    resubscribe_discovery(f, &name, (now - start).as_secs_f64());
                    last_sub = now;
                }
                std::thread::sleep(Duration::from_millis(5));
            }
            if f.readers_created() > 1 && f.unannounced().is_empty() {
                info!(
                    "{name}: every controller node's ros_discovery_info arrived after {:.2} s ({} re-subscription(s))",
                    start.elapsed().as_secs_f64(),
                    f.readers_created() - 1
                );
            }
        }
    }
    // A launch whose launcher drives the lifecycle: sample 0 once every managed node is up.
    if !crate::bringup::wait_for_bringup(
        Duration::from_secs_f64(3.0 * p.startup_timeout_s),
        stop,
    )
    .map_err(|e| e.context(format!("node {name}")))?
    {
        return Ok(false);
    }
    if p.startup_delay_s > 0.0 {
        std::thread::sleep(Duration::from_secs_f64(p.startup_delay_s));
    }
    let mut gate = pl.host.driver.take();
    let finished = if setup.lockstep() {
        lockstep(&mut pl, &mut gate)
    } else {
        realtime(&mut pl, &mut gate)
    };
    let PlantLoop {
        host,
        driver,
        safety,
        mut report,
        ..
    } = pl;
    let snap = PlantSnap::of(&report, &safety, driver.time(), host, sc.ts, true);
    if let Some(g) = &gate {
        info!("{}", g.summary(&safety));
    }
    if let Some(f) = &host.filter {
        for (w, n) in f.foreign_list() {
            warn!("foreign torque_command writer {w}: {n} commands dropped, none applied");
        }
    }
    if setup.lockstep() {
        info!("{}", snap.summary(true));
    } else {
        info!("{}; {}", snap.summary(false), report.gaps.summary(sc.ts));
    }
    info!(
        "torque written to the driver: max |u| {:.4} N·m (limit {}), non-finite {}",
        report.max_abs_torque, sc.plant.hardware.torque_limit, report.non_finite_written
    );
    if setup.launch.config.plant.test_drop_commands.is_some() {
        info!(
            "plant.test_drop_commands: {} torque commands dropped (fault injection)",
            report.test_dropped
        );
    }
    if crate::alloc_probe::installed() {
        info!(
            "loop path: {} heap allocations over {} samples ({} layout)",
            report.loop_allocations, report.counted_samples, host.layout
        );
    }
    if let Some(x) = driver.true_state() {
        let w_u = pendubot_core::model::energy::w(
            &setup.params,
            pendubot_core::model::Equilibrium::Upright,
            &x,
        );
        // Printed exactly (shortest round-trip form) so a run can be compared with `pendubot sim`.
        println!(
            "plant: final true state {x:?} after {} samples, W_u = {w_u:.6}",
            report.steps
        );
    }
    if let Some((tracker, labels)) = report.setpoints.take() {
        // One line per setpoint, times exact, for comparison with `pendubot sim --json`.
        for (o, label) in tracker.finish().iter().zip(&labels) {
            println!(
                "plant: setpoint {label} commanded_at_s {:?} reached_at_s {} held {}",
                o.commanded_at_s,
                o.reached_at_s
                    .map_or("none".to_string(), |r| format!("{r:?}")),
                o.held
            );
        }
    }
    host.plant_diagnostics(snap, true);
    if let Some(path) = setup.launch.report_path() {
        let json = report_json(setup, host, &report, &safety, finished);
        if let Err(e) = std::fs::write(&path, json) {
            error!("cannot write the report {}: {e}", path.display());
        }
    }
    Ok(finished)
}

/// The run's statistics as JSON (for `pendubot bench loop`).
fn report_json(setup: &Setup, host: &Host, r: &Report, s: &Safety, finished: bool) -> String {
    let layout = host.layout;
    let (filter, read_errors) = (host.filter_snap(), host.read_errors);
    let l = &r.latency;
    let c = &s.counters;
    let num = |v: f64| {
        if v.is_finite() {
            format!("{v:.1}")
        } else {
            "null".into()
        }
    };
    let gap_ms = r
        .gaps
        .longest_so_far()
        .map_or(0.0, |g| g.ms(setup.clock.ts));
    let allocs = if crate::alloc_probe::installed() {
        r.loop_allocations.to_string()
    } else {
        "null".into()
    };
    format!(
        "{{\"clock\": \"{}\", \"layout\": \"{layout}\", \"ts\": {}, \"samples\": {}, \"finished\": {finished}, \"latency_samples\": {}, \"latency_p50_us\": {}, \"latency_p99_us\": {}, \"latency_p999_us\": {}, \"latency_max_us\": {}, \"latency_mean_us\": {}, \"missed_deadlines\": {}, \"late_ticks\": {}, \"timeouts\": {}, \"republications\": {}, \"safe_torque_samples\": {}, \"non_finite_rejected\": {}, \"saturated\": {}, \"driver_errors\": {}, \"loop_path_allocations\": {allocs}, \"allocation_counted_samples\": {}, \"longest_command_gap_ms\": {gap_ms:.1}, \"long_command_gaps\": {}, \"foreign_writers\": {}, \"foreign_commands_dropped\": {}, \"unreadable_samples\": {}}}\n",
        if setup.lockstep() { "lockstep" } else { "realtime" },
        setup.clock.ts,
        r.steps,
        l.count(),
        num(l.percentile_us(0.5)),
        num(l.percentile_us(0.99)),
        num(l.percentile_us(0.999)),
        num(l.max_us()),
        num(l.mean_us()),
        r.missed_deadlines,
        r.late_ticks,
        r.timeouts,
        r.retries,
        c.stale,
        c.non_finite,
        c.saturated,
        r.driver_errors,
        r.counted_samples,
        r.gaps.long_gaps,
        filter.foreign_writers,
        filter.foreign_commands,
        read_errors
    )
}

/// Reads the encoders; an error is counted and reported (rate-limited), the sample skipped.
fn read(driver: &mut dyn Driver, k: u64, r: &mut Report) -> Option<[f64; 2]> {
    match driver.read() {
        Ok(y) => Some(y),
        Err(e) => {
            r.driver_errors += 1;
            warn_limited!("driver: reading sample {k} failed: {e}");
            None
        }
    }
}

/// Commands the motor; an error is counted and reported (rate-limited).
fn write(driver: &mut dyn Driver, k: u64, u: f64, r: &mut Report) -> f64 {
    // What reached the actuator, for the fault reports: the largest |torque| and any
    // non-finite value (the safety layer lets none through).
    if u.is_finite() {
        r.max_abs_torque = r.max_abs_torque.max(u.abs());
    } else {
        r.non_finite_written += 1;
    }
    match driver.write(u) {
        Ok(applied) => {
            r.steps += 1;
            applied
        }
        Err(e) => {
            r.driver_errors += 1;
            warn_limited!("driver: writing the torque of sample {k} failed: {e}");
            u
        }
    }
}

fn joints(setup: &Setup, driver: &dyn Driver, k: u64, y: [f64; 2], effort: f64) -> Sample {
    Sample::Joints {
        k,
        y,
        effort,
        truth: if setup.launch.config.plant.publish_true_state {
            driver.true_state()
        } else {
            None
        },
    }
}

/// Handles pending disturbance requests (simulated plant); each is acknowledged.
fn serve_disturbances(setup: &Setup, io: &Io, driver: &mut dyn Driver, report: &mut Report) {
    while let Some(req) = dds::take(&io.dist, "plant/disturbance") {
        // Requesters re-send until acknowledged: a repeated id is answered, not re-applied.
        if let Some(ack) = report.answered.iter().find(|a| a.id == req.id) {
            dds::send(&io.ack, ack.clone(), "plant/disturbance_ack");
            continue;
        }
        let now = driver.time();
        let at = if req.at < 0.0 { now } else { req.at.max(now) };
        let joint = Joint::try_from(req.joint);
        let d = match (req.kind, joint) {
            (DisturbanceRequest::TORQUE_PULSE, Ok(joint)) => Ok(Disturbance::TorquePulse { at, joint, torque: req.value, duration: req.duration }),
            (DisturbanceRequest::VELOCITY_KICK, Ok(joint)) => Ok(Disturbance::VelocityKick { at, joint, delta: req.value }),
            (DisturbanceRequest::ENCODER_OFFSET, Ok(joint)) => {
                if req.value.fract() != 0.0 || !req.value.is_finite() {
                    Err(format!("counts: {}: expected a whole number of encoder counts", req.value))
                } else {
                    Ok(Disturbance::EncoderOffset { at, joint, counts: req.value as i64 })
                }
            }
            (DisturbanceRequest::SENSOR_NOISE, _) => Ok(Disturbance::SensorNoise { at, std: req.value }),
            (k, Ok(_)) => Err(format!("kind {k}: expected 0 (torque pulse), 1 (velocity kick), 2 (encoder offset) or 3 (sensor noise)")),
            (_, Err(e)) => Err(e.to_string()),
        };
        let result = d.and_then(|d| driver.inject(d));
        // Disturbances fire at the first sample whose time is within half a sample of `at`.
        let ts = setup.clock.ts;
        let applied_at = ((at / ts - 0.5).ceil().max(0.0)) * ts;
        let ack = match &result {
            Ok(()) => {
                report.disturbances += 1;
                info!("disturbance {} (kind {}, joint {}, value {}) scheduled at t = {applied_at:.4} s", req.id, req.kind, req.joint, req.value);
                DisturbanceAck {
                    header: setup.clock.header(0),
                    id: req.id,
                    applied: true,
                    applied_at,
                    reason: String::new(),
                }
            }
            Err(why) => {
                warn!("disturbance {} rejected: {why}", req.id);
                DisturbanceAck {
                    header: setup.clock.header(0),
                    id: req.id,
                    applied: false,
                    applied_at: f64::NAN,
                    reason: why.clone(),
                }
            }
        };
        dds::send(&io.ack, ack.clone(), "plant/disturbance_ack");
        report.answered.push(ack);
    }
}

/// The driver's lifecycle state at sample `k` (a driver without a gate is always active).
fn driver_active(gate: &mut Option<crate::bringup::DriverGate>, k: u64) -> bool {
    gate.as_mut().is_none_or(|g| g.start_sample(k))
}

fn lockstep(pl: &mut PlantLoop, gate: &mut Option<crate::bringup::DriverGate>) -> bool {
    let mut watch = pl.watch.take();
    let (setup, host, io, driver, safety, report, stop) = pl.parts();
    let p = &setup.launch.config.plant;
    let mut timer = RetryTimer::new(p.retry_min_s, p.retry_interval_s);
    let mut effort = 0.0;
    let n = setup.samples();
    let mut last_diag = Instant::now();
    let operator = host.plant_mailbox.clone();
    for k in 0..n {
        if stop.load(Ordering::Relaxed) {
            return false;
        }
        // Operator requests due at this sample (the `hold` service), before anything of it.
        crate::services::plant_sample(operator.as_deref(), k, safety);
        serve_disturbances(setup, io, driver, report);
        report.observe_setpoints(driver);
        let active = driver_active(gate, k);
        let meter = AllocMeter::begin();
        let Some(y) = read(driver, k, report) else {
            // No measurement: the safe torque for this sample.
            meter.end(report);
            effort = write(driver, k, p.safe_torque, report);
            safety.counters.stale += 1;
            continue;
        };
        let t_pub = Instant::now();
        let wall_pub = wall_nanos();
        let sample = joints(setup, driver, k, y, effort);
        report.published += 1;
        host.publish(sample);
        meter.end(report);
        // Sample 0 waits for discovery (up to `startup_timeout_s`); the others as long as it
        // takes unless `command_timeout_s` is set.
        let give_up = if k == 0 {
            Some(p.startup_timeout_s)
        } else {
            p.command_timeout_s
        }
        .map(Duration::from_secs_f64);
        let mut last_send = t_pub;
        let mut resent = 0u32;
        let mut answered = false;
        let mut next_report = t_pub + STALL_REPORT;
        let mut last_resubscribe = t_pub;
        loop {
            host.pump();
            let meter = AllocMeter::begin();
            for i in 0..host.inbox.len() {
                let c = host.inbox[i];
                if answered || c.k != k {
                    report.ignored_commands += 1;
                    continue;
                }
                if !c.torque.is_finite() {
                    let _ = safety.on_command(k, c.torque);
                    warn_limited!(
                        "sample {k}: non-finite torque {} rejected: safe torque",
                        c.torque
                    );
                    answered = true;
                    continue;
                }
                if safety.on_command(k, c.torque).is_ok() {
                    // Sample 0 waits for discovery and re-sent samples wait for a retry: neither
                    // is a loop latency (nor a round trip the retry interval learns from).
                    if k > 0 && resent == 0 {
                        report.latency.record((c.rx_wall - wall_pub).max(0) as u64);
                        timer.measured(t_pub.elapsed().as_secs_f64());
                    }
                    answered = true;
                }
            }
            host.inbox.clear();
            meter.end(report);
            if answered || stop.load(Ordering::Relaxed) {
                break;
            }
            let now = Instant::now();
            if let Some(g) = give_up.filter(|g| now - t_pub >= *g) {
                report.timeouts += 1;
                warn_limited!("no torque command for sample {k} (t = {:.4} s) within {:.3} s: applying the safe torque {}", setup.clock.t(k), g.as_secs_f64(), p.safe_torque);
                break;
            }
            if k > 0 && now >= next_report {
                // Sim time is held: say so, in the log and on /diagnostics, every second.
                let waited = (now - t_pub).as_secs_f64();
                report.stall_open_s = waited;
                if let Some(w) = watch.as_mut() {
                    report.new_writers += w.check(k);
                }
                warn!(
                    "lockstep: sample {k} (t = {:.4} s) has waited {waited:.0} s for its torque command ({resent} re-publications): sim time is held until the graph answers (a node stopped, restarting or cut off?)",
                    setup.clock.t(k)
                );
                report.retry_s = timer.interval(0).as_secs_f64();
                let snap = PlantSnap::of(report, safety, driver.time(), host, setup.clock.ts, false);
                host.plant_diagnostics(snap, false);
                next_report = now + STALL_REPORT;
            }
            // A controller whose discovery data never arrived has all its commands dropped:
            // ask for it again with a new reader (WriterFilter::resubscribe).
            if now - last_resubscribe >= RESUBSCRIBE_EVERY {
                last_resubscribe = now;
                if let Some(f) = host.filter.as_mut() {
                    if !f.all_controllers_announced() {
                        resubscribe_discovery(f, &format!("sample {k}"), (now - t_pub).as_secs_f64());
                    }
                }
            }
            if now - last_send >= timer.interval(resent) {
                report.published += 1;
                host.republish(sample);
                report.retries += 1;
                resent += 1;
                last_send = now;
            }
            let mut wake = (last_send + timer.interval(resent))
                .min(next_report)
                .min(last_resubscribe + RESUBSCRIBE_EVERY)
                .min(host.next_wake(now));
            if let Some(g) = give_up {
                wake = wake.min(t_pub + g);
            }
            host.reactor.wait(wake);
        }
        if k == 0 {
            if let Some(w) = watch.as_mut() {
                report.new_writers += w.check(0);
            }
        }
        let waited = t_pub.elapsed().as_secs_f64();
        if k > 0 && waited >= STALL_REPORT.as_secs_f64() {
            if let Some(w) = watch.as_mut() {
                report.new_writers += w.check(k);
            }
            report.stalls += 1;
            report.longest_stall_s = report.longest_stall_s.max(waited);
            report.stall_open_s = 0.0;
            if answered {
                info!(
                    "lockstep: sample {k} answered after a stall of {waited:.2} s ({resent} re-publications); the run goes on unchanged"
                );
            }
        }
        let meter = AllocMeter::begin();
        // Lockstep applies only the command of this very sample.
        let (u, why) = if answered && safety.latest_sample() == Some(k) {
            safety.torque_for(k)
        } else {
            (p.safe_torque, Some(Override::Stale))
        };
        if why.is_some_and(|w| w != Override::Held) && answered {
            safety.counters.stale += 1;
        }
        // Not active (lifecycle): the safe torque, whatever was commanded.
        let (u, _why) = safety.gate(active, (u, why));
        effort = write(driver, k, u, report);
        if k > 0 {
            report.counted_samples += 1;
        }
        meter.end(report);
        if last_diag.elapsed() >= Duration::from_secs(1) {
            if let Some(w) = watch.as_mut() {
                report.new_writers += w.check(k);
            }
            report.retry_s = timer.interval(0).as_secs_f64();
        }
        let meter = AllocMeter::begin();
        diagnostics_1hz(setup.clock.ts, host, report, safety, driver, &mut last_diag);
        meter.end(report);
    }
    report.retry_s = timer.interval(0).as_secs_f64();
    true
}

/// Makes [`diagnostics_1hz`] publish at its next call (a long command gap began or ended).
fn force_diagnostics(last: &mut Instant) {
    if let Some(t) = Instant::now().checked_sub(Duration::from_secs(1)) {
        *last = t;
    }
}

/// The plant's and the process's nodes' /diagnostics, once a second.
fn diagnostics_1hz(
    ts: f64,
    host: &mut Host,
    report: &Report,
    safety: &Safety,
    driver: &dyn Driver,
    last: &mut Instant,
) {
    if last.elapsed() >= Duration::from_secs(1) {
        let snap = PlantSnap::of(report, safety, driver.time(), host, ts, false);
        host.plant_diagnostics(snap, false);
        host.diagnostics(false);
        *last = Instant::now();
    }
}

/// `plant.test_drop_commands`: whether the commands reaching the plant before tick `k` are
/// dropped (a test's command-only loss; counted, said once when it starts).
fn test_drop(setup: &Setup, report: &mut Report, k: u64) -> bool {
    let Some(d) = setup.launch.config.plant.test_drop_commands else {
        return false;
    };
    let drops = d.drops(setup.clock.t(k));
    if drops && !report.test_drop_started {
        report.test_drop_started = true;
        warn!(
            "plant.test_drop_commands: dropping every torque command from tick {k} for {:.3} s (fault injection)",
            d.for_s
        );
    }
    drops
}

/// Takes the commands that reached the plant: into the safety layer, latency of those that
/// answer a sample published before tick `k`.
fn take_commands(
    host: &mut Host,
    safety: &mut Safety,
    report: &mut Report,
    k: u64,
    pub_wall: &[i64; RING],
    drop_all: bool,
) {
    if drop_all {
        report.test_dropped += host.inbox.len() as u64;
        host.inbox.clear();
    }
    for i in 0..host.inbox.len() {
        let c = host.inbox[i];
        if safety.on_command_with(c.k, c.torque, &c.horizon).is_err() {
            warn_limited!("sample {}: non-finite torque {} rejected", c.k, c.torque);
            continue;
        }
        report.command_from(c.law, c.k);
        if c.k + (RING as u64) > k && c.k < k {
            report
                .latency
                .record((c.rx_wall - pub_wall[(c.k as usize) % RING]).max(0) as u64);
        }
    }
    host.inbox.clear();
}

fn realtime(pl: &mut PlantLoop, gate: &mut Option<crate::bringup::DriverGate>) -> bool {
    let (setup, host, io, driver, safety, report, stop) = pl.parts();
    let p = &setup.launch.config.plant;
    let operator = host.plant_mailbox.clone();
    let n = setup.samples();
    let period = Duration::from_secs_f64(setup.clock.ts);
    let slack = Duration::from_secs_f64(setup.clock.ts * p.deadline_slack);
    // Start only once the graph answers: sample 0 is re-published until its command arrives.
    report.observe_setpoints(driver);
    let y0 = loop {
        if let Some(y) = read(driver, 0, report) {
            break y;
        }
        if stop.load(Ordering::Relaxed) {
            return false;
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let s0 = joints(setup, driver, 0, y0, 0.0);
    let t_start = Instant::now();
    let mut pub_wall = [0i64; RING];
    let startup = Duration::from_secs_f64(p.startup_timeout_s);
    loop {
        pub_wall[0] = wall_nanos();
        host.publish(s0);
        let until = Instant::now() + Duration::from_millis(20);
        let mut got = false;
        loop {
            host.pump();
            got |= host.inbox.iter().any(|c| c.k == 0);
            host.inbox.clear();
            let now = Instant::now();
            if got || now >= until {
                break;
            }
            host.reactor.wait(until.min(host.next_wake(now)));
        }
        if got {
            break;
        }
        if stop.load(Ordering::Relaxed) {
            return false;
        }
        if t_start.elapsed() > startup {
            warn!("no controller answered within {:.1} s; starting anyway (safe torque until commands arrive)", startup.as_secs_f64());
            break;
        }
    }
    // Sample 0 was just answered with a command computed from y0; the clock starts now.
    let t0 = Instant::now();
    info!(
        "real-time clock started: tick k is due k × {:.3} ms from now (sample 0 answered after {:.2} s)",
        setup.clock.ts * 1e3,
        t_start.elapsed().as_secs_f64()
    );
    pub_wall[0] = wall_nanos();
    report.published += 1;
    host.publish(s0);
    let mut effort;
    let mut in_watchdog = false;
    // A loaded machine can trip the watchdog at loop rate: report the first ones, then 1/s.
    let (mut watchdog_limit, mut resumed_limit) = (RateLimit::LOOP, RateLimit::LOOP);
    let mut last_diag = Instant::now();
    let long_gap_ticks = ((LONG_GAP_S / setup.clock.ts).ceil() as u64).max(1);
    for k in 1..=n {
        let tick = t0 + period * k as u32;
        sleep_until(tick);
        if stop.load(Ordering::Relaxed) {
            return false;
        }
        if Instant::now() > tick + period / 2 {
            report.late_ticks += 1;
        }
        // Everything that arrived during the period.
        host.pump();
        let drop_all = test_drop(setup, report, k);
        let meter = AllocMeter::begin();
        take_commands(host, safety, report, k, &pub_wall, drop_all);
        meter.end(report);
        // The deadline wait: a command for k − 1 still on its way over DDS may take the
        // slack of this period (in-process commands are there already or not at all).
        if host.remote_commands && safety.latest_sample().is_none_or(|s| s < k - 1) {
            let until = tick + slack;
            while Instant::now() < until {
                host.reactor.wait(until);
                host.pump();
                take_commands(host, safety, report, k, &pub_wall, drop_all);
                if safety.latest_sample().is_some_and(|s| s >= k - 1) {
                    break;
                }
            }
        }
        let meter = AllocMeter::begin();
        if safety.latest_sample().is_none_or(|s| s < k - 1) {
            report.missed_deadlines += 1;
        }
        meter.end(report);
        serve_disturbances(setup, io, driver, report);
        let meter = AllocMeter::begin();
        crate::services::plant_sample(operator.as_deref(), k - 1, safety);
        let (u, why) = safety.torque_for(k - 1);
        // A long stretch without commands (a stopped or dead upstream node) is always reported,
        // when it becomes long and when it ends, whatever the rate limit of the short ones.
        let ended = report.gaps.tick(k, why.is_some_and(|w| w != Override::Held), safety.latest_sample());
        meter.end(report);
        if let Some(g) = report.gaps.open().filter(|g| g.ticks == long_gap_ticks) {
            warn!(
                "watchdog: no torque command for {:.0} ms (since tick {}; the newest command answers sample {}): holding the safe torque {}",
                g.ms(setup.clock.ts),
                g.from_tick,
                g.newest_before.map_or("none".to_string(), |s| s.to_string()),
                p.safe_torque
            );
            // /diagnostics says it now, not up to a second later (the supervisor's process
            // watches for it: a command-only loss is invisible on its own loop).
            force_diagnostics(&mut last_diag);
        }
        let long_gap = ended.filter(|g| g.ticks >= long_gap_ticks);
        if let Some(g) = ended {
            report.gaps.closed(g, setup.clock.ts);
        }
        if let (Some(g), true) = (long_gap, in_watchdog) {
            in_watchdog = false;
            info!(
                "commands resumed at tick {k} after {:.0} ms without a fresh torque command: the safe torque {} was held over ticks {}..={} ({} samples)",
                g.ms(setup.clock.ts),
                p.safe_torque,
                g.from_tick,
                k - 1,
                g.ticks
            );
            force_diagnostics(&mut last_diag);
        }
        match (why, in_watchdog) {
            (Some(_), false) => {
                in_watchdog = true;
                if let Some(s) = watchdog_limit.allow(Instant::now()) {
                    warn!(
                        "watchdog: at tick {k} the newest command answers sample {}: applying the safe torque {} (its horizon used up or none; held at most {} periods){s}",
                        safety.latest_sample().map_or("none".to_string(), |s| s.to_string()),
                        p.safe_torque,
                        p.watchdog_periods
                    );
                }
            }
            (None, true) => {
                in_watchdog = false;
                if let Some(s) = resumed_limit.allow(Instant::now()) {
                    info!("commands resumed at tick {k}{s}");
                }
            }
            _ => {}
        }
        let active = driver_active(gate, k);
        let meter = AllocMeter::begin();
        // Not active (lifecycle): the safe torque, whatever was commanded.
        let (u, _why) = safety.gate(active, (u, why));
        effort = write(driver, k, u, report);
        report.counted_samples += 1;
        if k == n {
            meter.end(report);
            break;
        }
        meter.end(report);
        report.observe_setpoints(driver);
        let meter = AllocMeter::begin();
        let Some(y) = read(driver, k, report) else {
            meter.end(report);
            continue;
        };
        pub_wall[(k as usize) % RING] = wall_nanos();
        report.published += 1;
        host.publish(joints(setup, driver, k, y, effort));
        diagnostics_1hz(setup.clock.ts, host, report, safety, driver, &mut last_diag);
        meter.end(report);
    }
    let held_back = watchdog_limit.take_suppressed();
    if held_back > 0 {
        warn!("watchdog: {held_back} further reports suppressed");
    }
    true
}

/// Sleeps until `t` with sub-100 µs precision: the kernel sleep gets close, a short yield loop
/// finishes (keeps the plant's tick on time without burning a core).
pub(crate) fn sleep_until(t: Instant) {
    const SPIN: Duration = Duration::from_micros(80);
    let now = Instant::now();
    if t > now + SPIN {
        std::thread::sleep(t - now - SPIN);
    }
    while Instant::now() < t {
        std::thread::yield_now();
    }
}

#[cfg(test)]
mod tests {
    use super::RetryTimer;
    use std::time::Duration;

    #[test]
    fn the_retry_interval_follows_the_round_trip_within_its_bounds_and_backs_off() {
        let ms = |d: Duration| (d.as_secs_f64() * 1e3 * 1e6).round() / 1e6;
        let mut t = RetryTimer::new(0.001, 0.05);
        // No round trip measured yet: the cap.
        assert_eq!(ms(t.interval(0)), 50.0);
        // A steady 2 ms round trip: srtt 2 ms, the deviation decays towards 0.
        for _ in 0..200 {
            t.measured(0.002);
        }
        assert!(
            (ms(t.interval(0)) - 2.0).abs() < 1e-3,
            "{:?}",
            t.interval(0)
        );
        // Twice at the same interval, then doubling, never beyond the cap.
        assert_eq!(ms(t.interval(1)), ms(t.interval(0)));
        assert!((ms(t.interval(2)) - 4.0).abs() < 1e-3);
        assert!((ms(t.interval(3)) - 8.0).abs() < 1e-3);
        assert_eq!(ms(t.interval(10)), 50.0);
        // A fast loop is held at the floor.
        let mut f = RetryTimer::new(0.001, 0.05);
        f.measured(0.0001);
        assert_eq!(ms(f.interval(0)), 1.0);
        // The first measurement: srtt = R, rttvar = R/2, so RTO = 3 R (RFC 6298).
        let mut g = RetryTimer::new(0.001, 0.05);
        g.measured(0.004);
        assert!((ms(g.interval(0)) - 12.0).abs() < 1e-3);
    }
}
