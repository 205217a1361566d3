//! DDS plumbing: participant and context (domain, localhost-only), the topic table with each
//! topic's QoS, typed publishers/subscriptions from our message types, and a reactor that
//! blocks on several subscriptions at once with a deadline (mio; no async executor, one thread
//! per node on top of RustDDS's own two).

use anyhow::{anyhow, Context as _, Result};
use pendubot_core::config;
use pendubot_msgs::RosMessage;
use ros2_client::{
    qos::{Durability, History, WhenFull},
    Context, MessageTypeName, Name, Node, NodeName, NodeOptions, Publisher, QosProfile,
    Subscription,
};
use rustdds::mio1::{Events, Interest, Poll, Token};
use std::net::Ipv4Addr;
use std::time::{Duration, Instant};

/// Network settings of the graph, resolved from the launch config and the ROS environment.
#[derive(Debug, Clone, PartialEq)]
pub struct Network {
    pub domain_id: u16,
    pub localhost_only: bool,
    /// DDS Security: the enclave this participant joins with (None: unsecured).
    pub security: Option<crate::security::Secure>,
}

impl Network {
    /// Config values win; otherwise the ROS 2 environment: `ROS_DOMAIN_ID`,
    /// `ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST` (Iron and later) or `ROS_LOCALHOST_ONLY=1`.
    pub fn resolve(domain_id: Option<u16>, localhost_only: Option<bool>) -> Result<Self> {
        let domain_id = match domain_id {
            Some(d) => {
                config::check_domain_id(d.into())?;
                d
            }
            None => match std::env::var("ROS_DOMAIN_ID") {
                Ok(v) if !v.trim().is_empty() => v
                    .trim()
                    .parse::<i64>()
                    .ok()
                    .filter(|d| config::check_domain_id(*d).is_ok())
                    .map(|d| d as u16)
                    .ok_or_else(|| {
                        anyhow!(
                            "ROS_DOMAIN_ID={v:?}: expected an integer 0..={}",
                            config::MAX_DOMAIN_ID
                        )
                    })?,
                _ => 0,
            },
        };
        let env_local = std::env::var("ROS_AUTOMATIC_DISCOVERY_RANGE")
            .is_ok_and(|v| v.eq_ignore_ascii_case("LOCALHOST"))
            || std::env::var("ROS_LOCALHOST_ONLY").is_ok_and(|v| v.trim() == "1");
        Ok(Self {
            domain_id,
            localhost_only: localhost_only.unwrap_or(env_local),
            security: None,
        })
    }
}

/// A ROS 2 context (one DDS participant) for one node process.
pub fn context(net: &Network) -> Result<Context> {
    let mut b = rustdds::DomainParticipantBuilder::new(net.domain_id);
    if net.localhost_only {
        // Only 127.0.0.1 is advertised and used; `lo` has no MULTICAST flag on Linux, so
        // discovery runs over loopback unicast.
        b = b.with_only_networks([Ipv4Addr::LOCALHOST]);
    }
    let mut secured = None;
    if let Some(s) = &net.security {
        // Our own checks first: RustDDS's errors do not say which file is wrong, and it does not
        // check certificate expiry.
        match crate::security::check_enclave(s) {
            Ok(()) => {
                b = crate::security::participant_builder(b, s)?;
                secured = Some(s);
            }
            Err(e) if s.enforce => {
                return Err(e.context(format!(
                    "DDS Security is enforced: refusing to start without valid credentials (enclave {})",
                    s.enclave
                )))
            }
            Err(e) => tracing::warn!(
                "DDS Security is permissive: joining WITHOUT security: {e:#}"
            ),
        }
    }
    let dp = b.same_host_loopback(true).build().map_err(|e| {
        let what = match secured {
            Some(s) => format!(
                "cannot create the secured DDS participant on domain {} with enclave {} ({})",
                net.domain_id,
                s.enclave,
                s.dir.display()
            ),
            None => format!(
                "cannot create the DDS participant on domain {}",
                net.domain_id
            ),
        };
        anyhow!("{what}: {e}")
    })?;
    if let Some(s) = secured {
        tracing::info!("DDS Security on: enclave {} ({})", s.enclave, s.dir.display());
    }
    Context::from_domain_participant(dp).context("cannot create the ROS 2 context")
}

/// A node without ros2-client's rosout writer and parameter services (both would need a spinner,
/// and one spinner per context steals the others' events; node processes publish `/rosout`
/// through `logging::attach_rosout`).
pub fn node(ctx: &Context, namespace: &str, name: &str) -> Result<Node> {
    let nn = NodeName::new(namespace, name)
        .map_err(|e| anyhow!("node name {namespace}/{name}: {e:?}"))?;
    ctx.new_node(
        nn,
        NodeOptions::new()
            .enable_rosout(false)
            .start_parameter_services(false),
    )
    .map_err(|e| anyhow!("cannot create node {namespace}/{name}: {e:?}"))
}

/// Namespace of the command-line tools' own nodes (`bag record` leaves their topics out).
pub const TOOLS_NAMESPACE: &str = "/pendubot_tools";

/// The node of a command-line tool: `TOOLS_NAMESPACE/<what>_<pid>`.
pub fn tool_node(ctx: &Context, what: &str) -> Result<Node> {
    node(
        ctx,
        TOOLS_NAMESPACE,
        &format!("{what}_{}", std::process::id()),
    )
}

/// QoS of a topic (documented in docs/topics.md).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum QosClass {
    /// Control-loop data: best effort, keep last 4, volatile. `publish()` never waits for
    /// acknowledgements (a reliable writer stalls up to its max blocking time once a dead reader
    /// fills its window); lockstep recovers the rare loss by re-publishing the sample.
    Loop,
    /// Events a late joiner must still see (jumps): reliable, transient local, keep last 100.
    Latched,
    /// Requests and acknowledgements: reliable, keep last 16, volatile, 5 ms max blocking.
    Command,
    /// Diagnostics: reliable, keep last 10, volatile (ROS's default profile).
    Diagnostics,
}

impl QosClass {
    pub fn profile(self) -> QosProfile {
        let reliable = |depth, durability| {
            QosProfile::publisher_default()
                .reliability_reliable(WhenFull::Wait(Duration::from_millis(5)))
                .durability(durability)
                .history(History::KeepLast { depth })
        };
        match self {
            Self::Loop => QosProfile::subscription_default()
                .reliability_best_effort()
                .durability(Durability::Volatile)
                .history(History::KeepLast { depth: 4 }),
            Self::Latched => reliable(100, Durability::TransientLocal),
            Self::Command => reliable(16, Durability::Volatile),
            Self::Diagnostics => reliable(10, Durability::Volatile),
        }
    }
    /// Text for docs, `topic info` and bag metadata.
    pub fn describe(self) -> &'static str {
        match self {
            Self::Loop => "best_effort, volatile, keep_last(4)",
            Self::Latched => "reliable, transient_local, keep_last(100)",
            Self::Command => "reliable, volatile, keep_last(16)",
            Self::Diagnostics => "reliable, volatile, keep_last(10)",
        }
    }
}

/// Every topic of the graph: relative name (under the namespace; absolute when it starts with
/// `/`), and QoS class.
pub mod topics {
    use super::QosClass;
    pub const JOINT_STATES: (&str, QosClass) = ("joint_states", QosClass::Loop);
    pub const STATE_ESTIMATE: (&str, QosClass) = ("state_estimate", QosClass::Loop);
    pub const STATUS: (&str, QosClass) = ("supervisor/status", QosClass::Loop);
    pub const JUMPS: (&str, QosClass) = ("supervisor/jumps", QosClass::Latched);
    pub const TORQUE_COMMAND: (&str, QosClass) = ("torque_command", QosClass::Loop);
    pub const TRUE_STATE: (&str, QosClass) = ("plant/true_state", QosClass::Loop);
    pub const DISTURBANCE: (&str, QosClass) = ("plant/disturbance", QosClass::Command);
    pub const DISTURBANCE_ACK: (&str, QosClass) = ("plant/disturbance_ack", QosClass::Command);
    /// Target of the NMPC in unified mode (`pendubot setpoint`), taken by the node computing
    /// law nmpc.
    pub const SETPOINT: (&str, QosClass) = ("setpoint", QosClass::Command);
    pub const CLOCK: (&str, QosClass) = ("/clock", QosClass::Loop);
    pub const DIAGNOSTICS: (&str, QosClass) = ("/diagnostics", QosClass::Diagnostics);
}

/// Full ROS name of a topic in `namespace`.
pub fn topic_name(namespace: &str, relative: &str) -> String {
    if relative.starts_with('/') {
        relative.to_string()
    } else {
        format!("{namespace}/{relative}")
    }
}

/// The DDS topic of message `M` under the full ROS name `full` with `qos`.
pub fn typed_topic<M: RosMessage>(
    node: &Node,
    full: &str,
    qos: &QosProfile,
) -> Result<rustdds::Topic> {
    let name = Name::parse(full).map_err(|e| anyhow!("topic name {full}: {e:?}"))?;
    node.create_topic(&name, MessageTypeName::new(M::PACKAGE, M::NAME), qos)
        .map_err(|e| anyhow!("cannot create topic {full}: {e:?}"))
}

/// Publisher of `M` on topic `full` with `qos`.
pub fn publisher_at<M: RosMessage>(
    node: &mut Node,
    full: &str,
    qos: &QosProfile,
) -> Result<Publisher<M>> {
    let topic = typed_topic::<M>(node, full, qos)?;
    node.create_publisher(&topic, None)
        .map_err(|e| anyhow!("cannot create a publisher on {full}: {e:?}"))
}

/// Subscription of `M` on topic `full` with `qos`.
pub fn subscription_at<M: RosMessage + 'static>(
    node: &mut Node,
    full: &str,
    qos: &QosProfile,
) -> Result<Subscription<M>> {
    let topic = typed_topic::<M>(node, full, qos)?;
    node.create_subscription(&topic, None)
        .map_err(|e| anyhow!("cannot subscribe to {full}: {e:?}"))
}

/// Typed publisher of message `M` on `(relative name, QoS)` under `namespace`.
pub fn publisher<M: RosMessage>(
    node: &mut Node,
    namespace: &str,
    t: (&str, QosClass),
) -> Result<Publisher<M>> {
    publisher_at(node, &topic_name(namespace, t.0), &t.1.profile())
}

/// Typed subscription of message `M` on `(relative name, QoS)` under `namespace`.
pub fn subscription<M: RosMessage + 'static>(
    node: &mut Node,
    namespace: &str,
    t: (&str, QosClass),
) -> Result<Subscription<M>> {
    subscription_at(node, &topic_name(namespace, t.0), &t.1.profile())
}

/// Publishes, logging (not failing) on a full best-effort queue: the loop must never stall.
pub fn send<M: RosMessage>(p: &Publisher<M>, m: M, what: &str) {
    if let Err(e) = p.publish(m) {
        let why = match e {
            ros2_client::WriteError::WouldBlock { .. } => "queue full".to_string(),
            other => format!("{other}"),
        };
        crate::warn_limited!("publishing {what} failed: {why}");
    }
}

/// Blocks until any registered subscription may have data or a deadline passes.
pub struct Reactor {
    poll: Poll,
    events: Events,
}

impl Reactor {
    pub fn new() -> Result<Self> {
        Ok(Self {
            poll: Poll::new().context("mio poll")?,
            events: Events::with_capacity(16),
        })
    }
    /// Registers a subscription; `token` is returned by [`Self::wait`] when it has data.
    pub fn register<M: RosMessage + 'static>(
        &self,
        sub: &mut Subscription<M>,
        token: usize,
    ) -> Result<()> {
        self.poll
            .registry()
            .register(sub, Token(token), Interest::READABLE)
            .context("registering a subscription")
    }
    /// Waits until `deadline` (or an event). Registrations are edge-triggered: callers drain
    /// every subscription with `take()` before waiting again.
    pub fn wait(&mut self, deadline: Instant) {
        let now = Instant::now();
        if deadline <= now {
            return;
        }
        let _ = self.poll.poll(&mut self.events, Some(deadline - now));
    }
}

/// Takes the next sample with its one-way DDS latency (source → reception timestamps, ns),
/// logging read errors.
pub fn take_timed<M: RosMessage + 'static>(
    sub: &Subscription<M>,
    what: &str,
) -> Option<(M, Option<u64>)> {
    match sub.take() {
        Ok(Some((m, info))) => {
            let hop = match (info.source_timestamp(), info.received_timestamp()) {
                (Some(s), Some(r)) => Some((r.to_nanos() - s.to_nanos()).max(0) as u64),
                _ => None,
            };
            Some((m, hop))
        }
        Ok(None) => None,
        Err(e) => {
            crate::warn_limited!("reading {what}: {e:?}");
            None
        }
    }
}

/// Takes the next sample of a subscription, logging read errors.
pub fn take<M: RosMessage + 'static>(sub: &Subscription<M>, what: &str) -> Option<M> {
    match sub.take() {
        Ok(Some((m, _info))) => Some(m),
        Ok(None) => None,
        Err(e) => {
            crate::warn_limited!("reading {what}: {e:?}");
            None
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One test touches the process environment (tests run in threads).
    #[test]
    fn network_settings_from_config_and_ros_environment() {
        let vars = [
            "ROS_DOMAIN_ID",
            "ROS_AUTOMATIC_DISCOVERY_RANGE",
            "ROS_LOCALHOST_ONLY",
        ];
        let saved: Vec<_> = vars.iter().map(|v| std::env::var(v).ok()).collect();
        let set = |k: &str, v: Option<&str>| match v {
            // SAFETY: only this test reads or writes these variables.
            Some(v) => unsafe { std::env::set_var(k, v) },
            None => unsafe { std::env::remove_var(k) },
        };
        for v in vars {
            set(v, None);
        }
        assert_eq!(
            Network::resolve(None, None).unwrap(),
            Network {
                domain_id: 0,
                localhost_only: false,
                security: None
            }
        );
        set("ROS_DOMAIN_ID", Some("17"));
        assert_eq!(
            Network::resolve(None, None).unwrap().domain_id,
            17,
            "ROS_DOMAIN_ID honoured"
        );
        assert_eq!(
            Network::resolve(Some(3), None).unwrap().domain_id,
            3,
            "the config wins"
        );
        assert!(Network::resolve(Some(233), None)
            .unwrap_err()
            .to_string()
            .contains("0..=232"));
        set("ROS_DOMAIN_ID", Some("999"));
        assert!(Network::resolve(None, None)
            .unwrap_err()
            .to_string()
            .contains("0..=232"));
        set("ROS_DOMAIN_ID", None);
        set("ROS_AUTOMATIC_DISCOVERY_RANGE", Some("LOCALHOST"));
        assert!(Network::resolve(None, None).unwrap().localhost_only);
        assert!(
            !Network::resolve(None, Some(false)).unwrap().localhost_only,
            "the config wins"
        );
        set("ROS_AUTOMATIC_DISCOVERY_RANGE", Some("SUBNET"));
        assert!(!Network::resolve(None, None).unwrap().localhost_only);
        set("ROS_LOCALHOST_ONLY", Some("1"));
        assert!(
            Network::resolve(None, None).unwrap().localhost_only,
            "the older variable"
        );
        for (v, s) in vars.iter().zip(saved) {
            set(v, s.as_deref());
        }
    }

    #[test]
    fn topic_names_live_in_the_namespace_unless_absolute() {
        assert_eq!(
            topic_name("/pendubot", topics::JOINT_STATES.0),
            "/pendubot/joint_states"
        );
        assert_eq!(
            topic_name("/lab/arm1", topics::STATUS.0),
            "/lab/arm1/supervisor/status"
        );
        assert_eq!(topic_name("/pendubot", topics::CLOCK.0), "/clock");
        assert_eq!(
            topic_name("/pendubot", topics::DIAGNOSTICS.0),
            "/diagnostics"
        );
    }
}
