//! Logging with `tracing`: one subscriber per process (levels from `--log-level` or `RUST_LOG`),
//! a compact console format, a rate limiter for warnings that can repeat at loop rate, and — in
//! node processes — a layer that publishes every record of this project's code on `/rosout` as
//! `rcl_interfaces/msg/Log`, as rcl does for a ROS 2 node.
//!
//! The layer never blocks the caller: it hands each record to a bounded queue (dropped and
//! counted when full); a thread of its own publishes them. Records logged before the node's DDS
//! participant exists are queued and published once [`attach_rosout`] runs.
//!
//! Console format (stderr; the launcher prefixes each child's lines with the node name):
//! `[LEVEL ][node: ]message[ key=value...]` — the level is shown for every level but INFO, the
//! node name in node processes, no timestamps (the launcher's output is read as it happens and
//! lockstep runs have no meaningful wall time), ANSI colours only when stderr is a terminal.

use crate::dds;
use anyhow::{anyhow, Result};
use pendubot_msgs::builtin_interfaces::Time;
use pendubot_msgs::rcl_interfaces::Log;
use ros2_client::{
    qos::{Durability, History, WhenFull},
    Context, Node, QosProfile,
};
use std::fmt::{self, Write as _};
use std::io::IsTerminal;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{self, Receiver, SyncSender};
use std::sync::{Mutex, OnceLock};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};
use tracing::{Event, Level, Subscriber};
use tracing_subscriber::field::Visit;
use tracing_subscriber::fmt::format::{FormatEvent, FormatFields, Writer};
use tracing_subscriber::fmt::FmtContext;
use tracing_subscriber::layer::{Context as LayerContext, SubscriberExt};
use tracing_subscriber::registry::LookupSpan;
use tracing_subscriber::util::SubscriberInitExt;
use tracing_subscriber::{EnvFilter, Layer};

/// Levels `--log-level` accepts.
pub const LEVELS: [&str; 6] = ["off", "error", "warn", "info", "debug", "trace"];

/// Filter when neither `--log-level` nor `RUST_LOG` is given: this project's records from INFO,
/// dependencies (RustDDS, ros2-client) only their errors.
pub const DEFAULT_FILTER: &str = "error,pendubot=info";

/// Target of records meant for `/rosout` only (a node's output that it already prints on
/// stdout, such as the supervisor's jumps): `info!(target: ROSOUT_ONLY, ...)`.
pub const ROSOUT_ONLY: &str = "pendubot_rosout";

/// Records queued for `/rosout` at most (rcl's /rosout history depth).
pub const ROSOUT_QUEUE: usize = 1000;

/// The `/rosout` QoS of rcl (`rcl_qos_profile_rosout_default`, Humble to Jazzy): reliable,
/// transient local, keep last 1000, lifespan 10 s.
pub fn rosout_qos() -> QosProfile {
    QosProfile::publisher_default()
        .reliability_reliable(WhenFull::Wait(Duration::from_millis(100)))
        .durability(Durability::TransientLocal)
        .history(History::KeepLast {
            depth: ROSOUT_QUEUE,
        })
        .lifespan(Some(Duration::from_secs(10)))
}

/// [`rosout_qos`] in words (docs/topics.md).
pub fn describe_rosout_qos() -> &'static str {
    "reliable, transient_local, keep_last(1000), lifespan 10 s"
}

/// `--log-level` as given, handed on to the launcher's children.
static CLI_LEVEL: OnceLock<String> = OnceLock::new();

/// The filter directives for `--log-level` (wins) or `RUST_LOG`, else [`DEFAULT_FILTER`].
pub fn filter_directives(cli_level: Option<&str>, rust_log: Option<&str>) -> Result<String> {
    match (cli_level, rust_log) {
        (Some(l), _) => {
            let l = l.trim().to_ascii_lowercase();
            if !LEVELS.contains(&l.as_str()) {
                return Err(anyhow!(
                    "--log-level {l}: expected one of {}",
                    LEVELS.join(", ")
                ));
            }
            // Dependencies (RustDDS, ros2-client) from WARN: their chatter only through RUST_LOG.
            let deps = if l == "off" || l == "error" {
                l.as_str()
            } else {
                "warn"
            };
            Ok(format!("{deps},pendubot={l}"))
        }
        (None, Some(r)) if !r.trim().is_empty() => {
            EnvFilter::try_new(r).map_err(|e| anyhow!("RUST_LOG={r:?}: {e}"))?;
            Ok(r.to_string())
        }
        _ => Ok(DEFAULT_FILTER.to_string()),
    }
}

/// Installs the process's subscriber. `node`: the node name of a node process (console prefix,
/// and records are queued for `/rosout`). A second call is a no-op.
pub fn init(cli_level: Option<&str>, node: Option<&str>) -> Result<()> {
    let rust_log = std::env::var("RUST_LOG").ok();
    let directives = filter_directives(cli_level, rust_log.as_deref())?;
    if let Some(l) = cli_level {
        let _ = CLI_LEVEL.set(l.to_string());
    }
    let filter = EnvFilter::try_new(&directives).map_err(|e| anyhow!("log filter: {e}"))?;
    let ansi = std::io::stderr().is_terminal() && std::env::var_os("NO_COLOR").is_none();
    let console = tracing_subscriber::fmt::layer()
        .with_writer(std::io::stderr)
        .with_ansi(ansi)
        .event_format(Compact {
            node: node.map(str::to_string),
            ansi,
        });
    let console = console.with_filter(tracing_subscriber::filter::filter_fn(|m| {
        m.target() != ROSOUT_ONLY
    }));
    let rosout = node.map(|_| RosoutLayer {
        queue: ROSOUT.get_or_init(RosoutQueue::new),
    });
    let _ = tracing_subscriber::registry()
        .with(filter)
        .with(console)
        .with(rosout)
        .try_init();
    Ok(())
}

/// Arguments that give a child process (`pendubot node`) the same log level.
pub fn child_args() -> Vec<String> {
    CLI_LEVEL
        .get()
        .map(|l| vec!["--log-level".to_string(), l.clone()])
        .unwrap_or_default()
}

/// The console format (see the module docs).
struct Compact {
    node: Option<String>,
    ansi: bool,
}

impl<S, N> FormatEvent<S, N> for Compact
where
    S: Subscriber + for<'a> LookupSpan<'a>,
    N: for<'a> FormatFields<'a> + 'static,
{
    fn format_event(
        &self,
        ctx: &FmtContext<'_, S, N>,
        mut w: Writer<'_>,
        event: &Event<'_>,
    ) -> fmt::Result {
        // Records bridged from the `log` crate (RustDDS) carry their real target here.
        let normalized = tracing_log::NormalizeEvent::normalized_metadata(event);
        let meta = normalized.as_ref().unwrap_or_else(|| event.metadata());
        let level = *meta.level();
        if level != Level::INFO {
            let (on, off) = match (self.ansi, level) {
                (false, _) => ("", ""),
                (true, Level::ERROR) => ("\x1b[1;31m", "\x1b[0m"),
                (true, Level::WARN) => ("\x1b[1;33m", "\x1b[0m"),
                (true, _) => ("\x1b[2m", "\x1b[0m"),
            };
            write!(w, "{on}{level}{off} ")?;
        }
        if let Some(n) = &self.node {
            write!(w, "{n}: ")?;
        }
        if !is_ours(meta.target()) {
            write!(w, "[{}] ", meta.target())?;
        }
        ctx.field_format().format_fields(w.by_ref(), event)?;
        writeln!(w)
    }
}

/// Records of this project's crates (`pendubot`, `pendubot_nodes`, ...).
fn is_ours(target: &str) -> bool {
    target.starts_with("pendubot")
}

/// Text of an event: its message, then ` key=value` for every other field.
#[derive(Default)]
struct Text(String);

impl Visit for Text {
    fn record_str(&mut self, field: &tracing::field::Field, value: &str) {
        if field.name() == "message" {
            self.0.insert_str(0, value);
        } else {
            let _ = write!(self.0, " {}={value}", field.name());
        }
    }
    fn record_debug(&mut self, field: &tracing::field::Field, value: &dyn fmt::Debug) {
        if field.name() == "message" {
            self.0.insert_str(0, &format!("{value:?}"));
        } else {
            let _ = write!(self.0, " {}={value:?}", field.name());
        }
    }
}

/// `rcl_interfaces/msg/Log` level of a tracing level (TRACE counts as DEBUG).
pub fn ros_level(l: Level) -> u8 {
    match l {
        Level::ERROR => Log::ERROR,
        Level::WARN => Log::WARN,
        Level::INFO => Log::INFO,
        _ => Log::DEBUG,
    }
}

/// rclcpp's logger name of a node: the namespace's segments and the node name joined by dots
/// (`/pendubot` + `plant` → `pendubot.plant`).
pub fn logger_name(namespace: &str, node: &str) -> String {
    namespace
        .split('/')
        .filter(|s| !s.is_empty())
        .chain(std::iter::once(node))
        .collect::<Vec<_>>()
        .join(".")
}

struct RosoutQueue {
    tx: SyncSender<Log>,
    rx: Mutex<Option<Receiver<Log>>>,
    dropped: AtomicU64,
}

impl RosoutQueue {
    fn new() -> Self {
        let (tx, rx) = mpsc::sync_channel(ROSOUT_QUEUE);
        Self {
            tx,
            rx: Mutex::new(Some(rx)),
            dropped: AtomicU64::new(0),
        }
    }
}

static ROSOUT: OnceLock<RosoutQueue> = OnceLock::new();

/// The layer: this project's records → the `/rosout` queue (never blocks).
struct RosoutLayer {
    queue: &'static RosoutQueue,
}

impl<S: Subscriber> Layer<S> for RosoutLayer {
    fn on_event(&self, event: &Event<'_>, _ctx: LayerContext<'_, S>) {
        let meta = event.metadata();
        if !is_ours(meta.target()) {
            return;
        }
        let mut text = Text::default();
        event.record(&mut text);
        let log = Log {
            stamp: Time::from_nanos(
                SystemTime::now()
                    .duration_since(UNIX_EPOCH)
                    .map_or(0, |d| d.as_nanos() as i64),
            ),
            level: ros_level(*meta.level()),
            // Filled in by the publisher thread (the namespace is known once the config is read).
            name: String::new(),
            msg: text.0,
            file: meta.file().unwrap_or_default().to_string(),
            function: meta.module_path().unwrap_or_default().to_string(),
            line: meta.line().unwrap_or(0),
        };
        if self.queue.tx.try_send(log).is_err() {
            self.queue.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }
}

/// What the `/rosout` publisher did, reported when it stops.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RosoutStats {
    pub published: u64,
    /// Records dropped because the queue was full (the loop never waits for logging).
    pub dropped: u64,
    /// Records the DDS writer refused.
    pub failed: u64,
}

/// The running `/rosout` publisher of a node; dropping it publishes what is queued, waits up to
/// 1 s for the readers' acknowledgements and stops the thread (drop it before the node).
pub struct RosoutHandle {
    closing: std::sync::Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<RosoutStats>>,
}

impl RosoutHandle {
    /// Stops the publisher (see the type's docs) and returns its counts.
    pub fn finish(mut self) -> RosoutStats {
        self.stop()
    }
    fn stop(&mut self) -> RosoutStats {
        self.closing.store(true, Ordering::Relaxed);
        let mut s = self
            .thread
            .take()
            .and_then(|t| t.join().ok())
            .unwrap_or_default();
        if let Some(q) = ROSOUT.get() {
            s.dropped = q.dropped.load(Ordering::Relaxed);
        }
        s
    }
}

impl Drop for RosoutHandle {
    fn drop(&mut self) {
        if self.thread.is_some() {
            let s = self.stop();
            if s.dropped > 0 || s.failed > 0 {
                tracing::warn!(
                    "/rosout: {} records published, {} dropped (queue full), {} refused by the writer",
                    s.published,
                    s.dropped,
                    s.failed
                );
            }
        }
    }
}

/// Starts publishing the queued records of this process on `/rosout` from node `name` in
/// `namespace` (logger name as rclcpp: [`logger_name`]). Without a node subscriber (not a node
/// process) the handle does nothing.
pub fn attach_rosout(
    ctx: &Context,
    node: &Node,
    namespace: &str,
    name: &str,
) -> Result<RosoutHandle> {
    let closing = std::sync::Arc::new(AtomicBool::new(false));
    let rx = ROSOUT
        .get()
        .and_then(|q| q.rx.lock().ok().and_then(|mut r| r.take()));
    let Some(rx) = rx else {
        return Ok(RosoutHandle {
            closing,
            thread: None,
        });
    };
    let qos = rosout_qos();
    let topic = dds::typed_topic::<Log>(node, "/rosout", &qos)?;
    let dds_qos: rustdds::QosPolicies = (&qos).into();
    let publisher = ctx
        .domain_participant()
        .create_publisher(&dds_qos)
        .map_err(|e| anyhow!("cannot create the /rosout publisher: {e:?}"))?;
    let writer = publisher
        .create_datawriter_no_key_cdr::<Log>(&topic, None)
        .map_err(|e| anyhow!("cannot create the /rosout writer: {e:?}"))?;
    let logger = logger_name(namespace, name);
    tracing::debug!(
        "/rosout: publishing as {logger} ({})",
        describe_rosout_qos()
    );
    let stop = std::sync::Arc::clone(&closing);
    let thread = std::thread::Builder::new()
        .name("rosout".into())
        .spawn(move || {
            let _publisher = publisher;
            let mut s = RosoutStats::default();
            let mut send = |mut log: Log| {
                log.name.clone_from(&logger);
                match writer.write(log, Some(rustdds::Timestamp::now())) {
                    Ok(()) => s.published += 1,
                    Err(_) => s.failed += 1,
                }
            };
            loop {
                if stop.load(Ordering::Relaxed) {
                    while let Ok(log) = rx.try_recv() {
                        send(log);
                    }
                    break;
                }
                match rx.recv_timeout(Duration::from_millis(20)) {
                    Ok(log) => send(log),
                    Err(mpsc::RecvTimeoutError::Timeout) => {}
                    Err(mpsc::RecvTimeoutError::Disconnected) => break,
                }
            }
            let _ = writer.wait_for_acknowledgments(Duration::from_secs(1));
            s
        })
        .map_err(|e| anyhow!("cannot start the /rosout thread: {e}"))?;
    Ok(RosoutHandle {
        closing,
        thread: Some(thread),
    })
}

/// Token bucket for repeated warnings: the first `burst` events pass, then one per `interval`;
/// each event that passes carries the number suppressed since the previous one.
#[derive(Debug, Clone)]
pub struct RateLimit {
    burst: u32,
    interval: Duration,
    tokens: u32,
    refilled: Option<Instant>,
    suppressed: u64,
}

/// Suppressed-event count of a passing event; displays as ` (suppressed K)`, or nothing for 0.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Suppressed(pub u64);

impl fmt::Display for Suppressed {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.0 > 0 {
            write!(f, " (suppressed {})", self.0)
        } else {
            Ok(())
        }
    }
}

impl RateLimit {
    /// The limit used for loop-rate warnings: 10 at once, then one per second.
    pub const LOOP: RateLimit = RateLimit::new(10, Duration::from_secs(1));

    pub const fn new(burst: u32, interval: Duration) -> Self {
        Self {
            burst,
            interval,
            tokens: burst,
            refilled: None,
            suppressed: 0,
        }
    }

    /// Whether an event at `now` is emitted (`Some`, with the count suppressed before it).
    pub fn allow(&mut self, now: Instant) -> Option<Suppressed> {
        match self.refilled {
            None => self.refilled = Some(now),
            Some(t) => {
                let n =
                    now.saturating_duration_since(t).as_nanos() / self.interval.as_nanos().max(1);
                if n >= u128::from(self.burst) {
                    self.tokens = self.burst;
                    self.refilled = Some(now);
                } else if n > 0 {
                    self.tokens = (self.tokens + n as u32).min(self.burst);
                    self.refilled = Some(t + self.interval * n as u32);
                }
            }
        }
        if self.tokens > 0 {
            self.tokens -= 1;
            Some(Suppressed(std::mem::take(&mut self.suppressed)))
        } else {
            self.suppressed += 1;
            None
        }
    }

    /// Events suppressed since the last emitted one (reset to 0): report them at the end.
    pub fn take_suppressed(&mut self) -> u64 {
        std::mem::take(&mut self.suppressed)
    }
}

/// `tracing::warn!` through a rate limit of its own call site ([`RateLimit::LOOP`]); the
/// message gets ` (suppressed K)` when earlier ones were held back.
#[macro_export]
macro_rules! warn_limited {
    ($($arg:tt)+) => {{
        static LIMIT: std::sync::Mutex<$crate::logging::RateLimit> =
            std::sync::Mutex::new($crate::logging::RateLimit::LOOP);
        let pass = LIMIT
            .lock()
            .map(|mut l| l.allow(std::time::Instant::now()))
            .unwrap_or(None);
        if let Some(s) = pass {
            tracing::warn!("{}{s}", format_args!($($arg)+));
        }
    }};
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rate_limit_passes_a_burst_then_one_per_interval_with_the_suppressed_count() {
        let t0 = Instant::now();
        let ms = |m: u64| t0 + Duration::from_millis(m);
        let mut r = RateLimit::new(3, Duration::from_secs(1));
        // 1 kHz for 2.5 s: the burst, then one per second.
        let passed: Vec<(u64, u64)> = (0..2500)
            .filter_map(|m| r.allow(ms(m)).map(|s| (m, s.0)))
            .collect();
        assert_eq!(passed, [(0, 0), (1, 0), (2, 0), (1000, 997), (2000, 999)]);
        assert_eq!(r.take_suppressed(), 499);
        assert_eq!(r.take_suppressed(), 0);
        // After a quiet spell the whole burst is available again.
        let later: Vec<u64> = (0..5)
            .filter_map(|i| r.allow(ms(10_000 + i)).map(|s| s.0))
            .collect();
        assert_eq!(later, [0, 0, 0]);
        // A partial refill: 1.5 s of quiet after an exhausted burst gives one token.
        let mut r = RateLimit::new(3, Duration::from_secs(1));
        for i in 0..3 {
            assert!(r.allow(ms(i)).is_some());
        }
        assert!(r.allow(ms(3)).is_none());
        assert_eq!(r.allow(ms(1500)), Some(Suppressed(1)));
        assert!(r.allow(ms(1501)).is_none());
        assert_eq!(format!("x{}", Suppressed(0)), "x");
        assert_eq!(format!("x{}", Suppressed(7)), "x (suppressed 7)");
    }

    #[test]
    fn levels_and_names_as_ros_2_spells_them() {
        assert_eq!(ros_level(Level::ERROR), 40);
        assert_eq!(ros_level(Level::WARN), 30);
        assert_eq!(ros_level(Level::INFO), 20);
        assert_eq!(ros_level(Level::DEBUG), 10);
        assert_eq!(ros_level(Level::TRACE), 10);
        assert_eq!(logger_name("/pendubot", "plant"), "pendubot.plant");
        assert_eq!(logger_name("/lab/arm1", "observer"), "lab.arm1.observer");
        assert_eq!(logger_name("/", "plant"), "plant");
    }

    #[test]
    fn log_level_wins_over_rust_log_and_both_are_checked() {
        assert_eq!(filter_directives(None, None).unwrap(), DEFAULT_FILTER);
        assert_eq!(filter_directives(None, Some("  ")).unwrap(), DEFAULT_FILTER);
        assert_eq!(
            filter_directives(None, Some("rustdds=debug")).unwrap(),
            "rustdds=debug"
        );
        assert_eq!(
            filter_directives(Some("debug"), Some("rustdds=debug")).unwrap(),
            "warn,pendubot=debug"
        );
        assert_eq!(
            filter_directives(Some("ERROR"), None).unwrap(),
            "error,pendubot=error"
        );
        assert!(filter_directives(Some("loud"), None)
            .unwrap_err()
            .to_string()
            .contains("expected one of off, error"));
        assert!(filter_directives(None, Some("pendubot=[")).is_err());
    }
}
