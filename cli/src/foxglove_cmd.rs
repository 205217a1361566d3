//! `pendubot foxglove`: a live bridge from the DDS graph to Foxglove (or Lichtblick) over the
//! Foxglove WebSocket protocol, on the official `foxglove` SDK and tokio.
//!
//! * Every topic of the domain whose type this build knows is advertised as a channel with its
//!   `ros2msg` schema (`cdr` messages, the bytes ROS 2 puts on the wire), as discovery finds it;
//!   channels whose publishers are gone are withdrawn.
//! * Lazy: a DDS subscription exists only while a client is subscribed to the channel (or `/tf`
//!   needs the joint states), so a topic nobody views costs nothing.
//! * Per client down-sampling of best-effort (loop) topics to at most `max_rate_hz` (each client
//!   its own limiter, so one client's subscription never changes what another receives);
//!   reliable topics (jumps, /rosout, diagnostics) are forwarded in full. Both are said in each
//!   channel's metadata. Latched topics are replayed to a client that subscribes later.
//! * `robot_description` (std_msgs/String, reliable + transient local: latched) with the URDF of
//!   the launch's plant, and `/tf` (tf2_msgs/TFMessage) from `joint_states`, both on DDS (for
//!   ROS 2 tools) and as channels, so the 3D panel shows the arm moving; and
//!   `supervisor/thresholds` (JSON, Foxglove only): the design's thresholds, to plot the
//!   energies against.
//!
//! The bridge is a separate process with its own DDS participant: the loop's writers are best
//! effort (they never wait for a reader), so a slow bridge or client can drop samples, never
//! delay the loop.

use crate::urdf::{self, ArmGeometry};
use anyhow::{anyhow, Context as _, Result};
use clap::Args;
use foxglove::websocket::{ChannelView, Client, ServerListener};
use foxglove::{ChannelId, PartialMetadata, RawChannel, Schema, SinkId};
use pendubot_msgs::builtin_interfaces::Time;
use pendubot_msgs::sensor_msgs::JointState;
use pendubot_msgs::std_msgs::StringMsg;
use pendubot_msgs::tf2_msgs::TFMessage;
use pendubot_msgs::RosMessage;
use pendubot_nodes::dds::{self, topic_name, QosClass, Reactor};
use pendubot_nodes::graph::Setup;
use pendubot_nodes::topic_tools::{discover_in, matching_qos, TopicInfo};
use pendubot_nodes::types::{known_type, DynSub, DynType};
use std::collections::{BTreeMap, HashMap, VecDeque};
use std::path::PathBuf;
use std::sync::atomic::Ordering;
use std::sync::{mpsc, Arc, Mutex};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

#[derive(Args)]
pub struct FoxgloveArgs {
    /// Launch config: domain, namespace, localhost-only, the plant of the URDF, and the
    /// `foxglove:` defaults.
    #[arg(long, default_value = "launch-configs/default.yaml")]
    pub config: PathBuf,
    /// TCP port (default: the config's foxglove.port, else 8765).
    #[arg(long)]
    pub port: Option<u16>,
    /// Listen address (default: the config's foxglove.address, else 127.0.0.1).
    #[arg(long)]
    pub address: Option<String>,
    /// Per-client rate limit of best-effort topics [Hz] (default: the config's, else 200).
    #[arg(long)]
    pub max_rate: Option<f64>,
}

/// Samples kept per latched topic for clients that subscribe later (the writers' depth).
const LATCHED_DEPTH: usize = 100;
/// Discovery is re-read this often.
const DISCOVERY_PERIOD: Duration = Duration::from_millis(300);
/// A channel whose topic has had no publisher this long is withdrawn.
const GONE_AFTER: Duration = Duration::from_secs(3);

enum Event {
    Subscribe(ChannelId, SinkId),
    Unsubscribe(ChannelId, SinkId),
}

struct Listener(Mutex<mpsc::Sender<Event>>);

impl Listener {
    fn send(&self, e: Event) {
        if let Ok(tx) = self.0.lock() {
            let _ = tx.send(e);
        }
    }
}

impl ServerListener for Listener {
    fn on_subscribe(&self, client: Client, channel: ChannelView) {
        if let Some(sink) = client.sink_id() {
            self.send(Event::Subscribe(channel.id(), sink));
        }
    }
    fn on_unsubscribe(&self, client: Client, channel: ChannelView) {
        if let Some(sink) = client.sink_id() {
            self.send(Event::Unsubscribe(channel.id(), sink));
        }
    }
}

/// One client's view of one channel.
struct ClientState {
    sink: SinkId,
    last_sent_ns: Option<i64>,
    sent: u64,
    skipped: u64,
}

/// Per-client limiter: at most one sample per `min_gap_ns` (0: every sample, in arrival order:
/// e.g. /rosout of several processes), in source-time order. A sample older than the last one sent is a late copy (lockstep sends every loop sample
/// from two writers, `plant.lockstep_copies`) and is skipped; only a jump back of more than 1 s
/// (a new run on the same topic) starts over.
fn due(c: &mut ClientState, t_ns: i64, min_gap_ns: i64) -> bool {
    const NEW_RUN_NS: i64 = 1_000_000_000;
    let ok = min_gap_ns == 0
        || c
            .last_sent_ns
            .is_none_or(|l| t_ns - l >= min_gap_ns || t_ns < l - NEW_RUN_NS);
    if ok {
        c.last_sent_ns = Some(t_ns);
        c.sent += 1;
    } else {
        c.skipped += 1;
    }
    ok
}

/// A bridged DDS topic.
struct Bridged {
    info: TopicInfo,
    ty: Box<dyn DynType>,
    channel: Arc<RawChannel>,
    min_gap_ns: i64,
    latched: bool,
    sub: Option<Box<dyn DynSub>>,
    clients: Vec<ClientState>,
    /// Latched topics: the samples received since the subscription was made.
    history: VecDeque<(Vec<u8>, u64)>,
    last_seen: Instant,
    /// Down-sampled topics are polled (a reader of depth 1, read every half limiter period)
    /// instead of woken per sample: the bridge then decodes about 2·max_rate samples a second
    /// of such a topic, not the loop rate.
    last_poll: Instant,
    /// The DDS subscription could not be made (reported once, not retried).
    broken: bool,
    forwarded: u64,
}

fn now_ns() -> i64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as i64)
}

fn schema_of(type_name: &str, text: String) -> Schema {
    Schema::new(type_name, "ros2msg", text.into_bytes())
}

/// `ros2msg` channel of a known message type.
fn channel_for<M: RosMessage>(
    ctx: &Arc<foxglove::Context>,
    topic: &str,
    metadata: BTreeMap<String, String>,
) -> Result<Arc<RawChannel>> {
    ctx.channel_builder(topic)
        .message_encoding("cdr")
        .schema(schema_of(&M::full_name(), M::schema_text()))
        .metadata(metadata)
        .build_raw()
        .map_err(|e| anyhow!("cannot create the Foxglove channel {topic}: {e}"))
}

fn downsampling_note(min_gap_ns: i64, max_rate: f64) -> String {
    if min_gap_ns > 0 {
        format!(
            "per client to at most {max_rate} Hz (best-effort loop topic: 1 or 2 kHz in real time, as fast as the loop in lockstep; a slower topic passes whole)"
        )
    } else {
        "none: every sample (reliable topic)".into()
    }
}

pub fn run(a: FoxgloveArgs) -> Result<bool> {
    let setup = Setup::load(&a.config)?;
    let cfg = &setup.launch.config;
    let mut fx = cfg.foxglove.clone().unwrap_or_default();
    if let Some(p) = a.port {
        fx.port = p;
    }
    if let Some(ad) = a.address {
        fx.address = ad;
    }
    if let Some(r) = a.max_rate {
        fx.max_rate_hz = r;
    }
    fx.validate("foxglove")
        .map_err(|e| anyhow!("{e} (from {} and the command line)", a.config.display()))?;
    let ns = cfg.namespace.clone();
    let stop = pendubot_nodes::stop_flag()?;

    // ---- WebSocket server on tokio ------------------------------------------------------
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .thread_name("foxglove-ws")
        .enable_all()
        .build()
        .context("cannot start the tokio runtime")?;
    let fctx = foxglove::Context::new();
    let (tx, rx) = mpsc::channel::<Event>();
    let server = rt
        .block_on(
            fctx.websocket_server()
                .name(format!("pendubot {}", cfg.name))
                .bind(fx.address.clone(), fx.port)
                .tokio_runtime(rt.handle())
                .listener(Arc::new(Listener(Mutex::new(tx))))
                .start(),
        )
        .map_err(|e| anyhow!("foxglove: cannot listen on {}:{}: {e}", fx.address, fx.port))?;
    let url = format!("ws://{}:{}", fx.address, server.port());
    println!(
        "foxglove: serving domain {} ({}) on {url} — in Foxglove or Lichtblick: Open connection → Foxglove WebSocket → {url}; layout: docs/foxglove-layout.json",
        setup.network.domain_id, ns
    );

    // ---- DDS side -------------------------------------------------------------------------
    let mut net = setup.network.clone();
    net.security = pendubot_nodes::security::for_tool(Some(&setup.launch), None, "tools")?;
    let dctx = dds::context(&net)?;
    let mut node = dds::node(&dctx, &ns, "foxglove_bridge")?;
    let geometry = ArmGeometry::of(&setup.scenario.plant);
    let urdf_text = urdf::urdf(
        &geometry,
        &setup.scenario.name,
        &setup.launch.scenario_path().display().to_string(),
    );
    let desc_topic = topic_name(&ns, "robot_description");
    let desc_qos = QosClass::Latched.profile();
    let desc_pub = dds::publisher_at::<StringMsg>(&mut node, &desc_topic, &desc_qos)?;
    desc_pub
        .publish(StringMsg {
            data: urdf_text.clone(),
        })
        .map_err(|e| anyhow!("publishing {desc_topic}: {e}"))?;
    let tf_topic = "/tf".to_string();
    let tf_pub = dds::publisher_at::<TFMessage>(&mut node, &tf_topic, &QosClass::Loop.profile())?;
    let js_topic = topic_name(&ns, dds::topics::JOINT_STATES.0);

    let max_rate = fx.max_rate_hz;
    let loop_gap_ns = (1e9 / max_rate).round() as i64;
    let meta = |pairs: &[(&str, String)]| -> BTreeMap<String, String> {
        pairs
            .iter()
            .map(|(k, v)| (k.to_string(), v.clone()))
            .collect()
    };
    let desc_channel = channel_for::<StringMsg>(
        &fctx,
        &desc_topic,
        meta(&[
            ("qos", QosClass::Latched.describe().into()),
            (
                "source",
                "this bridge: the URDF of the launch's plant (`pendubot urdf`)".into(),
            ),
            ("downsampling", downsampling_note(0, max_rate)),
        ]),
    )?;
    let desc_cdr = pendubot_bag::to_cdr(&StringMsg {
        data: urdf_text.clone(),
    })?;
    let tf_channel = channel_for::<TFMessage>(
        &fctx,
        &tf_topic,
        meta(&[
            ("qos", QosClass::Loop.describe().into()),
            (
                "source",
                format!("this bridge: base_link -> link1 -> link2 from {js_topic}"),
            ),
            ("downsampling", downsampling_note(loop_gap_ns, max_rate)),
        ]),
    )?;
    // The supervisor's thresholds (of the design the graph loads), for plotting the energies
    // against them: a Foxglove-only JSON channel, sent to its subscribers at 10 Hz.
    let th = &setup.design.supervisor.thresholds;
    let thresholds_topic = topic_name(&ns, "supervisor/thresholds");
    let thresholds_json = serde_json::json!({
        "c_u": th.c_u, "c_u_exit": th.c_u_exit, "c_r": th.c_r, "c_r_exit": th.c_r_exit,
        "c_r_to_u": th.c_r_to_u, "c_ur_to_r": th.c_ur_to_r, "c_ru_to_r": th.c_ru_to_r,
    });
    let thresholds_bytes = serde_json::to_vec(&thresholds_json)?;
    let schema_props: serde_json::Map<String, serde_json::Value> = thresholds_json
        .as_object()
        .map(|o| {
            o.keys()
                .map(|k| (k.clone(), serde_json::json!({"type": "number"})))
                .collect()
        })
        .unwrap_or_default();
    let thresholds_schema = serde_json::json!({"type": "object", "properties": schema_props});
    let thresholds_channel = fctx
        .channel_builder(&thresholds_topic)
        .message_encoding("json")
        .schema(Schema::new(
            "pendubot.SupervisorThresholds",
            "jsonschema",
            serde_json::to_vec(&thresholds_schema)?,
        ))
        .metadata(meta(&[
            (
                "source",
                "this bridge: the thresholds of the design the graph loads (W_* are compared with them)"
                    .into(),
            ),
            ("rate", "10 Hz to each subscriber".into()),
        ]))
        .build_raw()
        .map_err(|e| anyhow!("cannot create the Foxglove channel {thresholds_topic}: {e}"))?;
    let mut thresholds_clients: Vec<SinkId> = Vec::new();
    let mut last_thresholds = Instant::now();
    let mut desc_clients: Vec<SinkId> = Vec::new();
    let mut tf_clients: Vec<ClientState> = Vec::new();
    let mut tf_dds_readers = false;
    let mut tf_last_dds_ns: Option<i64> = None;
    let mut tf_published = 0u64;

    let mut bridged: BTreeMap<String, Bridged> = BTreeMap::new();
    let mut by_channel: HashMap<ChannelId, String> = HashMap::new();
    let mut reactor = Reactor::new()?;
    let mut next_token = 1usize;
    let mut last_discovery = Instant::now() - DISCOVERY_PERIOD;
    let mut totals: BTreeMap<String, u64> = BTreeMap::new();
    let mut unbridgeable: std::collections::BTreeSet<String> = std::collections::BTreeSet::new();
    let own_topics = [
        desc_topic.clone(),
        tf_topic.clone(),
        thresholds_topic.clone(),
    ];

    while !stop.load(Ordering::Relaxed) {
        // Discovery: new channels, vanished ones.
        if last_discovery.elapsed() >= DISCOVERY_PERIOD {
            last_discovery = Instant::now();
            let topics = discover_in(&dctx);
            tf_dds_readers = topics
                .iter()
                .any(|t| t.name == tf_topic && !t.subscribers.is_empty());
            for t in topics {
                if own_topics.contains(&t.name)
                    || t.publishers.is_empty()
                    || unbridgeable.contains(&t.name)
                {
                    continue;
                }
                if let Some(b) = bridged.get_mut(&t.name) {
                    b.last_seen = Instant::now();
                    b.info = t;
                    continue;
                }
                let Some(ty) = known_type(&t.type_name) else {
                    tracing::debug!(
                        "foxglove: {} has type {} which this build cannot decode; not bridged",
                        t.name,
                        t.type_name
                    );
                    continue;
                };
                let latched = t
                    .publishers
                    .iter()
                    .any(|p| p.qos.contains("transient_local"));
                let reliable = t.publishers.iter().all(|p| p.qos.starts_with("reliable"));
                let min_gap_ns = if reliable { 0 } else { loop_gap_ns };
                let qos = t
                    .publishers
                    .first()
                    .map(|p| p.qos.clone())
                    .unwrap_or_default();
                let hash =
                    pendubot_msgs::type_hash::schema_type_hash(&t.type_name, &ty.schema_text())
                        .unwrap_or_default();
                let channel = fctx
                    .channel_builder(&t.name)
                    .message_encoding("cdr")
                    .schema(schema_of(&t.type_name, ty.schema_text()))
                    .metadata(meta(&[
                        ("qos", qos),
                        ("type_hash", hash),
                        ("downsampling", downsampling_note(min_gap_ns, max_rate)),
                        (
                            "latched",
                            if latched {
                                format!("yes: a late subscriber gets the last {LATCHED_DEPTH}")
                            } else {
                                "no".into()
                            },
                        ),
                    ]))
                    .build_raw();
                // A name from the network that the SDK refuses costs that topic, not the bridge.
                let channel = match channel {
                    Ok(c) => c,
                    Err(e) => {
                        if unbridgeable.insert(t.name.clone()) {
                            tracing::warn!("foxglove: cannot advertise {}: {e}; skipped", t.name);
                        }
                        continue;
                    }
                };
                tracing::info!(
                    "foxglove: advertising {} ({}{})",
                    t.name,
                    t.type_name,
                    if min_gap_ns > 0 {
                        format!(", down-sampled per client to {max_rate} Hz")
                    } else {
                        String::new()
                    }
                );
                by_channel.insert(channel.id(), t.name.clone());
                bridged.insert(
                    t.name.clone(),
                    Bridged {
                        info: t,
                        ty,
                        channel,
                        min_gap_ns,
                        latched,
                        sub: None,
                        clients: Vec::new(),
                        history: VecDeque::new(),
                        last_seen: Instant::now(),
                        last_poll: Instant::now(),
                        broken: false,
                        forwarded: 0,
                    },
                );
            }
            let gone: Vec<String> = bridged
                .iter()
                .filter(|(_, b)| b.last_seen.elapsed() > GONE_AFTER)
                .map(|(n, _)| n.clone())
                .collect();
            for name in gone {
                if let Some(b) = bridged.remove(&name) {
                    tracing::info!("foxglove: {name} has no publisher any more; withdrawn");
                    *totals.entry(name.clone()).or_default() += b.forwarded;
                    by_channel.remove(&b.channel.id());
                    b.channel.close();
                }
            }
        }

        // Client subscriptions.
        while let Ok(ev) = rx.try_recv() {
            match ev {
                Event::Subscribe(id, sink) => {
                    if id == desc_channel.id() {
                        desc_clients.push(sink);
                        desc_channel.log_with_meta_to_sink(
                            &desc_cdr,
                            PartialMetadata::default(),
                            Some(sink),
                        );
                    } else if id == thresholds_channel.id() {
                        thresholds_clients.push(sink);
                    } else if id == tf_channel.id() {
                        tf_clients.push(ClientState {
                            sink,
                            last_sent_ns: None,
                            sent: 0,
                            skipped: 0,
                        });
                    } else if let Some(b) = by_channel.get(&id).and_then(|n| bridged.get_mut(n)) {
                        // Latched history first, to this client only.
                        for (cdr, t) in &b.history {
                            b.channel.log_with_meta_to_sink(
                                cdr,
                                PartialMetadata { log_time: Some(*t) },
                                Some(sink),
                            );
                        }
                        b.clients.push(ClientState {
                            sink,
                            last_sent_ns: None,
                            sent: 0,
                            skipped: 0,
                        });
                        tracing::info!(
                            "foxglove: a client subscribed to {} ({} now)",
                            b.info.name,
                            b.clients.len()
                        );
                    }
                }
                Event::Unsubscribe(id, sink) => {
                    desc_clients.retain(|s| *s != sink);
                    if id == thresholds_channel.id() {
                        thresholds_clients.retain(|s| *s != sink);
                    }
                    if id == tf_channel.id() {
                        tf_clients.retain(|c| c.sink != sink);
                    } else if let Some(b) = by_channel.get(&id).and_then(|n| bridged.get_mut(n)) {
                        b.clients.retain(|c| {
                            if c.sink == sink {
                                tracing::info!(
                                    "foxglove: a client left {}: {} sent, {} down-sampled away",
                                    b.info.name,
                                    c.sent,
                                    c.skipped
                                );
                            }
                            c.sink != sink
                        });
                    }
                }
            }
        }

        // Lazy DDS subscriptions: exactly the topics someone views (joint states also for /tf).
        let tf_needed = !tf_clients.is_empty() || tf_dds_readers;
        for (name, b) in bridged.iter_mut() {
            let wanted = !b.clients.is_empty() || (tf_needed && *name == js_topic);
            match (&b.sub, wanted) {
                (None, true) if !b.broken => {
                    let polled = b.min_gap_ns > 0;
                    let depth = if polled { 1 } else { 64 };
                    let made =
                        b.ty.subscribe(&mut node, name, &matching_qos(&b.info, depth))
                            .and_then(|mut sub| {
                                if !polled {
                                    sub.register(&reactor, next_token)?;
                                    next_token += 1;
                                }
                                Ok(sub)
                            });
                    let sub = match made {
                        Ok(sub) => sub,
                        Err(e) => {
                            // Reported once; its clients get nothing, the bridge goes on.
                            tracing::warn!("foxglove: cannot subscribe to {name}: {e:#}");
                            b.broken = true;
                            continue;
                        }
                    };
                    b.sub = Some(sub);
                    b.history.clear();
                    tracing::info!("foxglove: subscribed to {name} on DDS");
                }
                (Some(_), false) => {
                    b.sub = None;
                    b.history.clear();
                    tracing::info!("foxglove: nobody views {name}: DDS subscription dropped");
                }
                _ => {}
            }
        }

        // Forward what arrived.
        let poll_period = Duration::from_nanos((loop_gap_ns / 2).max(1) as u64);
        let mut polling = false;
        for (name, b) in bridged.iter_mut() {
            let Some(sub) = &b.sub else { continue };
            if b.min_gap_ns > 0 {
                polling = true;
                if b.last_poll.elapsed() < poll_period {
                    continue;
                }
                b.last_poll = Instant::now();
            }
            while let Some(s) = sub.take() {
                let t_ns = s.source_ns.unwrap_or_else(now_ns);
                let log_time = PartialMetadata {
                    log_time: Some(t_ns.max(0) as u64),
                };
                for c in b.clients.iter_mut() {
                    if due(c, t_ns, b.min_gap_ns) {
                        b.channel
                            .log_with_meta_to_sink(&s.cdr, log_time, Some(c.sink));
                        b.forwarded += 1;
                    }
                }
                if tf_needed && *name == js_topic {
                    let want_dds = tf_dds_readers
                        && tf_last_dds_ns.is_none_or(|l| t_ns - l >= loop_gap_ns || t_ns < l);
                    let mut targets: Vec<SinkId> = Vec::new();
                    for c in tf_clients.iter_mut() {
                        if due(c, t_ns, loop_gap_ns) {
                            targets.push(c.sink);
                        }
                    }
                    if want_dds || !targets.is_empty() {
                        match pendubot_bag::from_cdr::<JointState>(&s.cdr) {
                            Ok(js) if js.position.len() >= 2 => {
                                let phi = [js.position[0], js.position[1]];
                                if !targets.is_empty() {
                                    // Foxglove: stamped with the wall clock of the sample, as
                                    // the log times (the 3D panel looks transforms up by it).
                                    let tf = urdf::tf_message(&geometry, wall_time(t_ns), phi);
                                    let cdr = pendubot_bag::to_cdr(&tf)?;
                                    for sink in targets {
                                        tf_channel.log_with_meta_to_sink(
                                            &cdr,
                                            log_time,
                                            Some(sink),
                                        );
                                    }
                                }
                                if want_dds {
                                    // ROS 2: the joint states' stamp, as robot_state_publisher
                                    // does (sim time in lockstep, with /clock).
                                    let tf = urdf::tf_message(&geometry, js.header.stamp, phi);
                                    tf_last_dds_ns = Some(t_ns);
                                    tf_published += 1;
                                    dds::send(&tf_pub, tf, "/tf");
                                }
                            }
                            Ok(_) => pendubot_nodes::warn_limited!(
                                "foxglove: {js_topic}: fewer than two joint positions; no /tf"
                            ),
                            Err(e) => pendubot_nodes::warn_limited!(
                                "foxglove: {js_topic}: cannot decode a sample: {e}"
                            ),
                        }
                    }
                }
                if b.latched {
                    if b.history.len() == LATCHED_DEPTH {
                        b.history.pop_front();
                    }
                    b.history.push_back((s.cdr, t_ns.max(0) as u64));
                }
            }
        }
        if !thresholds_clients.is_empty() && last_thresholds.elapsed() >= Duration::from_millis(100)
        {
            last_thresholds = Instant::now();
            for sink in &thresholds_clients {
                thresholds_channel.log_with_meta_to_sink(
                    &thresholds_bytes,
                    PartialMetadata::default(),
                    Some(*sink),
                );
            }
        }
        let nap = if polling {
            poll_period.min(Duration::from_millis(10))
        } else {
            Duration::from_millis(10)
        };
        reactor.wait(Instant::now() + nap);
    }
    for (n, b) in &bridged {
        *totals.entry(n.clone()).or_default() += b.forwarded;
    }
    let summary: Vec<String> = totals
        .iter()
        .filter(|(_, f)| **f > 0)
        .map(|(n, f)| format!("{n} {f}"))
        .collect();
    println!(
        "foxglove: stopped; messages forwarded: {}; /tf published on DDS: {tf_published}",
        if summary.is_empty() {
            "none".to_string()
        } else {
            summary.join(", ")
        }
    );
    drop(server);
    Ok(true)
}

/// `builtin_interfaces/Time` of nanoseconds since the epoch.
fn wall_time(t_ns: i64) -> Time {
    let t = t_ns.max(0);
    Time {
        sec: (t / 1_000_000_000) as i32,
        nanosec: (t % 1_000_000_000) as u32,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_client_is_limited_on_its_own() {
        let mk = || ClientState {
            sink: SinkId::next(),
            last_sent_ns: None,
            sent: 0,
            skipped: 0,
        };
        let (mut a, mut b) = (mk(), mk());
        let gap = 5_000_000; // 200 Hz
                             // 2 kHz for 100 ms; b joins halfway.
        for k in 0..200i64 {
            let t = k * 500_000;
            due(&mut a, t, gap);
            if k >= 100 {
                due(&mut b, t, gap);
            }
        }
        assert_eq!((a.sent, a.skipped), (20, 180));
        assert_eq!((b.sent, b.skipped), (10, 90));
        // Reliable topics: every sample.
        let mut c = mk();
        for k in 0..50 {
            assert!(due(&mut c, k, 0));
        }
    }
}
