//! The plant/driver node: reads the rig, publishes joint states (and, simulated, the true state
//! and /clock), applies the torque command through the safety layer.
//!
//! Lockstep: sample k is published, the node waits for the torque command answering k
//! (re-publishing k every `retry_interval_s`; downstream nodes answer duplicates from cache),
//! then advances. No command within `command_timeout_s` → the safe torque, reported.
//! Real time: a tick every Ts; at tick k the interval [k−1, k] is integrated with the newest
//! command the watchdog accepts (ZOH), then sample k is published. A command for k−1 that has not
//! arrived by tick k is a missed deadline.

use crate::command_gaps::{CommandGaps, LONG_GAP_S};
use crate::dds::{self, topics, Reactor};
use crate::driver::{Driver, Override, Safety, SimDriver};
use crate::graph::Setup;
use crate::logging::{self, RateLimit};
use crate::stats::Latency;
use crate::warn_limited;
use anyhow::Result;
use pendubot_core::mpc::SetpointTracker;
use pendubot_core::plant::{Disturbance, Joint, SimulatedPlant};
use pendubot_msgs::diagnostic_msgs::{DiagnosticArray, DiagnosticStatus, KeyValue};
use pendubot_msgs::pendubot_msgs::{DisturbanceAck, DisturbanceRequest, TorqueCommand};
use pendubot_msgs::rosgraph_msgs::Clock;
use pendubot_msgs::sensor_msgs::JointState;
use ros2_client::{Publisher, Subscription};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};
use tracing::{error, info, warn};

const JOINTS: [&str; 2] = ["shoulder", "elbow"];
/// Publication instants kept for latency matching (real time).
const RING: usize = 64;

fn wall_nanos() -> i64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as i64)
}

struct Io {
    js: Publisher<JointState>,
    clock: Publisher<Clock>,
    truth: Publisher<JointState>,
    diag: Publisher<DiagnosticArray>,
    ack: Publisher<DisturbanceAck>,
    cmd: Subscription<TorqueCommand>,
    dist: Subscription<DisturbanceRequest>,
}

/// Run statistics, reported on /diagnostics and at exit.
#[derive(Default)]
struct Report {
    latency: Latency,
    missed_deadlines: u64,
    timeouts: u64,
    retries: u64,
    ignored_commands: u64,
    late_ticks: u64,
    disturbances: u64,
    /// joint_states samples published (re-publications included).
    published: u64,
    /// Acknowledgements sent (requests are few; a repeated id is answered from here).
    answered: Vec<DisturbanceAck>,
    /// Stretches without a fresh command (real time) and who sent commands.
    gaps: CommandGaps,
    /// Unified mode: the scenario's setpoints judged on the true state at each sample, as the
    /// offline run judges them (its labels beside it).
    setpoints: Option<(SetpointTracker, Vec<String>)>,
}

impl Report {
    /// The true state of the sample about to be published (unified mode only).
    fn observe_setpoints(&mut self, driver: &impl Driver) {
        if let (Some((tracker, _)), Some(x)) = (self.setpoints.as_mut(), driver.true_state()) {
            let t = driver.time();
            tracker.change_at(t);
            tracker.observe(t, &x);
        }
    }
}

pub fn run(setup: &Setup, name: &str, stop: &AtomicBool) -> Result<bool> {
    let ns = setup.namespace().to_string();
    let ctx = dds::context(&setup.network)?;
    let mut node = dds::node(&ctx, &ns, name)?;
    let rosout = logging::attach_rosout(&ctx, &node, &ns, name)?;
    let mut io = Io {
        js: dds::publisher(&mut node, &ns, topics::JOINT_STATES)?,
        clock: dds::publisher(&mut node, &ns, topics::CLOCK)?,
        truth: dds::publisher(&mut node, &ns, topics::TRUE_STATE)?,
        diag: dds::publisher(&mut node, &ns, topics::DIAGNOSTICS)?,
        ack: dds::publisher(&mut node, &ns, topics::DISTURBANCE_ACK)?,
        cmd: dds::subscription(&mut node, &ns, topics::TORQUE_COMMAND)?,
        dist: dds::subscription(&mut node, &ns, topics::DISTURBANCE)?,
    };
    let reactor = Reactor::new()?;
    reactor.register(&mut io.cmd, 0)?;
    reactor.register(&mut io.dist, 1)?;
    let sc = &setup.scenario;
    let plant = SimulatedPlant::new(
        setup.params,
        sc.plant.hardware,
        sc.ts,
        sc.initial.state,
        sc.disturbances.clone(),
        sc.seed,
    );
    let mut driver = SimDriver { plant };
    let p = &setup.launch.config.plant;
    let mut safety = Safety::new(
        sc.plant.hardware.torque_limit,
        p.watchdog_periods,
        p.safe_torque,
    );
    let mut report = Report::default();
    if sc.unified() {
        let schedule = sc
            .setpoint_schedule()
            .map_err(|e| anyhow::anyhow!("{name}: setpoints: {e}"))?;
        let labels = sc.setpoints.iter().map(|s| s.target.label()).collect();
        report.setpoints = Some((SetpointTracker::new(schedule), labels));
    }
    let mode = if setup.lockstep() {
        "lockstep"
    } else {
        "real time"
    };
    info!(
        "{} samples at Ts = {} s ({mode}), domain {}, {}",
        setup.samples(),
        sc.ts,
        setup.network.domain_id,
        if setup.network.localhost_only {
            "localhost only"
        } else {
            "all interfaces"
        }
    );
    if p.startup_delay_s > 0.0 {
        std::thread::sleep(Duration::from_secs_f64(p.startup_delay_s));
    }
    let finished = if setup.lockstep() {
        lockstep(
            setup,
            &io,
            reactor,
            &mut driver,
            &mut safety,
            &mut report,
            stop,
        )
    } else {
        realtime(setup, &io, &mut driver, &mut safety, &mut report, stop)
    };
    let summary = summary_line(&report, &safety, setup.lockstep(), sc.ts);
    info!("{summary}");
    if let Some(x) = driver.true_state() {
        let w_u = pendubot_core::model::energy::w(
            &setup.params,
            pendubot_core::model::Equilibrium::Upright,
            &x,
        );
        // Printed exactly (shortest round-trip form) so a run can be compared with `pendubot sim`.
        println!(
            "plant: final true state {x:?} after {} samples, W_u = {w_u:.6}",
            driver.plant.steps()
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
    publish_diagnostics(setup, &io, name, &report, &safety, driver.time(), true);
    if let Some(path) = setup.launch.report_path() {
        let json = report_json(setup, &report, &safety, driver.plant.steps(), finished);
        if let Err(e) = std::fs::write(&path, json) {
            error!("cannot write the report {}: {e}", path.display());
        }
    }
    // Drop order: /rosout (publishes what is queued), endpoints, node, context (disposes the
    // participant).
    drop(rosout);
    drop(io);
    drop(node);
    drop(ctx);
    Ok(finished)
}

/// The run's statistics as JSON (for `pendubot bench loop`).
fn report_json(setup: &Setup, r: &Report, s: &Safety, steps: u64, finished: bool) -> String {
    let l = &r.latency;
    let gap_ms = r
        .gaps
        .longest_so_far()
        .map_or(0.0, |g| g.ms(setup.clock.ts));
    let c = &s.counters;
    let num = |v: f64| {
        if v.is_finite() {
            format!("{v:.1}")
        } else {
            "null".into()
        }
    };
    format!(
        "{{\"clock\": \"{}\", \"ts\": {}, \"samples\": {steps}, \"finished\": {finished}, \"latency_samples\": {}, \"latency_p50_us\": {}, \"latency_p99_us\": {}, \"latency_p999_us\": {}, \"latency_max_us\": {}, \"latency_mean_us\": {}, \"missed_deadlines\": {}, \"late_ticks\": {}, \"timeouts\": {}, \"republications\": {}, \"safe_torque_samples\": {}, \"non_finite_rejected\": {}, \"saturated\": {}, \"longest_command_gap_ms\": {gap_ms:.1}, \"long_command_gaps\": {}}}\n",
        if setup.lockstep() { "lockstep" } else { "realtime" },
        setup.clock.ts,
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
        r.gaps.long_gaps
    )
}

fn summary_line(r: &Report, s: &Safety, lockstep: bool, ts: f64) -> String {
    let c = &s.counters;
    let mut line = format!(
        "loop latency (joint_states -> torque_command) {}; commands {}, saturated {}, non-finite rejected {}, safe-torque samples {}",
        r.latency.summary(),
        c.commands,
        c.saturated,
        c.non_finite,
        c.stale
    );
    if lockstep {
        line += &format!(
            ", timeouts {}, re-publications {}, joint_states published {}",
            r.timeouts, r.retries, r.published
        );
    } else {
        line += &format!(
            ", missed deadlines {}, late ticks {}; {}",
            r.missed_deadlines,
            r.late_ticks,
            r.gaps.summary(ts)
        );
    }
    line
}

fn publish_sample(
    setup: &Setup,
    io: &Io,
    driver: &impl Driver,
    k: u64,
    y: [f64; 2],
    effort: f64,
    report: &mut Report,
) {
    report.published += 1;
    let header = setup.clock.header(k);
    let js = JointState {
        header: header.clone(),
        name: JOINTS.iter().map(|s| s.to_string()).collect(),
        position: y.to_vec(),
        velocity: vec![],
        effort: vec![effort, 0.0],
    };
    dds::send(&io.js, js, "joint_states");
    dds::send(
        &io.clock,
        Clock {
            clock: header.stamp,
        },
        "/clock",
    );
    if setup.launch.config.plant.publish_true_state {
        if let Some(x) = driver.true_state() {
            let truth = JointState {
                header,
                name: JOINTS.iter().map(|s| s.to_string()).collect(),
                position: vec![x[0], x[2]],
                velocity: vec![x[1], x[3]],
                effort: vec![effort, 0.0],
            };
            dds::send(&io.truth, truth, "plant/true_state");
        }
    }
}

/// Handles pending disturbance requests (simulated plant); each is acknowledged.
fn serve_disturbances(setup: &Setup, io: &Io, driver: &mut impl Driver, report: &mut Report) {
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

fn lockstep(
    setup: &Setup,
    io: &Io,
    mut reactor: Reactor,
    driver: &mut SimDriver,
    safety: &mut Safety,
    report: &mut Report,
    stop: &AtomicBool,
) -> bool {
    let p = &setup.launch.config.plant;
    let retry = Duration::from_secs_f64(p.retry_interval_s);
    let mut effort = 0.0;
    let n = setup.samples();
    let mut last_diag = Instant::now();
    for k in 0..n {
        if stop.load(Ordering::Relaxed) {
            return false;
        }
        serve_disturbances(setup, io, driver, report);
        report.observe_setpoints(driver);
        let y = driver.read();
        let t_pub = Instant::now();
        let wall_pub = wall_nanos();
        publish_sample(setup, io, driver, k, y, effort, report);
        let timeout = Duration::from_secs_f64(if k == 0 {
            p.startup_timeout_s
        } else {
            p.command_timeout_s
        });
        let mut last_send = t_pub;
        let mut answered = false;
        loop {
            while let Ok(Some((c, info))) = io.cmd.take() {
                if c.sample != k {
                    report.ignored_commands += 1;
                    continue;
                }
                if !c.torque.is_finite() {
                    let _ = safety.on_command(k, c.torque);
                    warn_limited!(
                        "sample {k}: non-finite torque {} from {:?} rejected: safe torque",
                        c.torque,
                        c.source
                    );
                    answered = true;
                    break;
                }
                if safety.on_command(k, c.torque).is_ok() {
                    let rx = info
                        .received_timestamp()
                        .map_or_else(wall_nanos, |t| t.to_nanos());
                    // Sample 0 waits for discovery and re-sent samples wait for a retry: neither
                    // is a loop latency.
                    if k > 0 && last_send == t_pub {
                        report.latency.record((rx - wall_pub).max(0) as u64);
                    }
                    answered = true;
                    break;
                }
            }
            if answered || stop.load(Ordering::Relaxed) {
                break;
            }
            let now = Instant::now();
            if now - t_pub >= timeout {
                report.timeouts += 1;
                warn_limited!("no torque command for sample {k} (t = {:.4} s) within {:.3} s: applying the safe torque {}", setup.clock.t(k), timeout.as_secs_f64(), p.safe_torque);
                break;
            }
            if now - last_send >= retry {
                publish_sample(setup, io, driver, k, y, effort, report);
                report.retries += 1;
                last_send = now;
            }
            reactor.wait((last_send + retry).min(t_pub + timeout));
        }
        // Lockstep applies only the command of this very sample.
        let (u, why) = if answered && safety.latest_sample() == Some(k) {
            safety.torque_for(k)
        } else {
            (p.safe_torque, Some(Override::Stale))
        };
        if why.is_some() && answered {
            safety.counters.stale += 1;
        }
        effort = driver.apply(u);
        if last_diag.elapsed() >= Duration::from_secs(1) {
            publish_diagnostics(setup, io, "plant", report, safety, driver.time(), false);
            last_diag = Instant::now();
        }
    }
    true
}

fn realtime(
    setup: &Setup,
    io: &Io,
    driver: &mut SimDriver,
    safety: &mut Safety,
    report: &mut Report,
    stop: &AtomicBool,
) -> bool {
    let p = &setup.launch.config.plant;
    let n = setup.samples();
    let period = Duration::from_secs_f64(setup.clock.ts);
    // Start only once the graph answers: sample 0 is re-published until its command arrives.
    report.observe_setpoints(driver);
    let y0 = driver.read();
    let t_start = Instant::now();
    let mut pub_wall = [0i64; RING];
    let startup = Duration::from_secs_f64(p.startup_timeout_s);
    loop {
        pub_wall[0] = wall_nanos();
        publish_sample(setup, io, driver, 0, y0, 0.0, report);
        std::thread::sleep(Duration::from_millis(20));
        let mut got = false;
        while let Ok(Some((c, _))) = io.cmd.take() {
            got |= c.sample == 0;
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
    publish_sample(setup, io, driver, 0, y0, 0.0, report);
    let mut effort = 0.0;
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
        while let Ok(Some((c, info))) = io.cmd.take() {
            if safety.on_command(c.sample, c.torque).is_err() {
                warn_limited!(
                    "sample {}: non-finite torque {} from {:?} rejected",
                    c.sample,
                    c.torque,
                    c.source
                );
                continue;
            }
            report.gaps.command_from(&c.source, c.sample);
            if c.sample + (RING as u64) > k && c.sample < k {
                let rx = info
                    .received_timestamp()
                    .map_or_else(wall_nanos, |t| t.to_nanos());
                report
                    .latency
                    .record((rx - pub_wall[(c.sample as usize) % RING]).max(0) as u64);
            }
        }
        if safety.latest_sample().is_none_or(|s| s < k - 1) {
            report.missed_deadlines += 1;
        }
        serve_disturbances(setup, io, driver, report);
        let (u, why) = safety.torque_for(k - 1);
        // A long stretch without commands (a stopped or dead upstream node) is always reported,
        // when it becomes long and when it ends, whatever the rate limit of the short ones.
        let ended = report.gaps.tick(k, why.is_some(), safety.latest_sample());
        if let Some(g) = report.gaps.open().filter(|g| g.ticks == long_gap_ticks) {
            warn!(
                "watchdog: no torque command for {:.0} ms (since tick {}; the newest command answers sample {}): holding the safe torque {}",
                g.ms(setup.clock.ts),
                g.from_tick,
                g.newest_before.map_or("none".to_string(), |s| s.to_string()),
                p.safe_torque
            );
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
        }
        match (why, in_watchdog) {
            (Some(_), false) => {
                in_watchdog = true;
                if let Some(s) = watchdog_limit.allow(Instant::now()) {
                    warn!(
                        "watchdog: at tick {k} the newest command answers sample {}: applying the safe torque {} (held at most {} periods){s}",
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
        effort = driver.apply(u);
        if k == n {
            break;
        }
        report.observe_setpoints(driver);
        let y = driver.read();
        pub_wall[(k as usize) % RING] = wall_nanos();
        publish_sample(setup, io, driver, k, y, effort, report);
        if last_diag.elapsed() >= Duration::from_secs(1) {
            publish_diagnostics(setup, io, "plant", report, safety, driver.time(), false);
            last_diag = Instant::now();
        }
    }
    let _ = effort;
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

fn publish_diagnostics(
    setup: &Setup,
    io: &Io,
    name: &str,
    r: &Report,
    s: &Safety,
    t: f64,
    last: bool,
) {
    let c = &s.counters;
    let kv = |k: &str, v: String| KeyValue {
        key: k.into(),
        value: v,
    };
    let mut values = r.latency.key_values("loop_latency_");
    values.extend([
        kv("sim_time_s", format!("{t:.4}")),
        kv("commands", c.commands.to_string()),
        kv("saturated", c.saturated.to_string()),
        kv("non_finite_rejected", c.non_finite.to_string()),
        kv("safe_torque_samples", c.stale.to_string()),
        kv("missed_deadlines", r.missed_deadlines.to_string()),
        kv("timeouts", r.timeouts.to_string()),
        kv("republications", r.retries.to_string()),
        kv("disturbances", r.disturbances.to_string()),
        kv(
            "command_gap_open_ms",
            format!("{:.0}", r.gaps.open().map_or(0.0, |g| g.ms(setup.clock.ts))),
        ),
        kv(
            "longest_command_gap_ms",
            format!(
                "{:.0}",
                r.gaps
                    .longest_so_far()
                    .map_or(0.0, |g| g.ms(setup.clock.ts))
            ),
        ),
        kv("long_command_gaps", r.gaps.long_gaps.to_string()),
        kv("final", last.to_string()),
    ]);
    let stale_now = r.gaps.open_reason(setup.clock.ts);
    let level = if stale_now.is_some() {
        DiagnosticStatus::ERROR
    } else if r.timeouts > 0 || r.missed_deadlines > 0 {
        DiagnosticStatus::WARN
    } else {
        DiagnosticStatus::OK
    };
    let summary = summary_line(r, s, setup.lockstep(), setup.clock.ts);
    let status = DiagnosticStatus {
        level,
        name: format!("{}/{name}", setup.namespace()),
        message: match stale_now {
            Some(why) => format!("{why} (safe torque held); {summary}"),
            None => summary,
        },
        hardware_id: "simulated_pendubot".into(),
        values,
    };
    dds::send(
        &io.diag,
        DiagnosticArray {
            header: setup.clock.header(0),
            status: vec![status],
        },
        "/diagnostics",
    );
}
