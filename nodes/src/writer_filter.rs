//! Defence in depth at the plant (secured or not): a torque command received over DDS is
//! accepted only from a DDS writer of a controller node named in the launch config, matched by
//! discovery data. `ros_discovery_info` (rmw_dds_common) says which ROS node of which
//! participant owns which writer GID; each sample's writer GUID comes with the sample. A
//! command from any other writer — a foreign participant on our topic name, whatever its
//! `source` field says — is counted and never reaches the safety layer.
//!
//! What it does not stop, said plainly: in an unsecured graph, discovery data can be forged too
//! (a participant announcing itself as `/pendubot/catch_controller`, or spoofing a GUID prefix).
//! The announcement must come from the participant owning the writer (the writer GID's prefix
//! is the announcing participant's), which stops a naive forger, not a determined one; DDS
//! Security (docs/security.md) is what authenticates participants.

use anyhow::{anyhow, Result};
use ros2_client::{Context, MessageTypeName};
use rustdds::no_key::DataReaderCdr;
use serde::{Deserialize, Serialize};

/// `rmw_dds_common/msg/Gid` (Jazzy: 16 bytes).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct GidMsg {
    pub data: [u8; 16],
}

/// `rmw_dds_common/msg/NodeEntitiesInfo`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct NodeEntitiesInfoMsg {
    pub node_namespace: String,
    pub node_name: String,
    pub reader_gid_seq: Vec<GidMsg>,
    pub writer_gid_seq: Vec<GidMsg>,
}

/// `rmw_dds_common/msg/ParticipantEntitiesInfo`, the sample of `ros_discovery_info`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ParticipantEntitiesInfoMsg {
    pub gid: GidMsg,
    pub node_entities_info_seq: Vec<NodeEntitiesInfoMsg>,
}

/// Test hook: the first N `ros_discovery_info` readers of the plant discard every sample
/// (a deaf reader, as under a lost DDS Security key exchange), so that
/// `WriterFilter::resubscribe` can be tested (tests/security.rs).
pub const DEAF_READERS_ENV: &str = "PENDUBOT_TEST_DEAF_DISCOVERY_READERS";

/// Distinct foreign writers remembered (more are counted, not listed).
const MAX_LISTED: usize = 32;

/// One DDS reader of `ros_discovery_info` (its own subscriber, so that it can be replaced).
struct DiscoveryReader {
    reader: DataReaderCdr<ParticipantEntitiesInfoMsg>,
    _subscriber: rustdds::Subscriber,
}

impl DiscoveryReader {
    fn new(ctx: &Context, topic: &rustdds::Topic, qos: &rustdds::QosPolicies) -> Result<Self> {
        let subscriber = ctx
            .domain_participant()
            .create_subscriber(qos)
            .map_err(|e| anyhow!("cannot create the ros_discovery_info subscriber: {e:?}"))?;
        let reader = subscriber
            .create_datareader_no_key_cdr::<ParticipantEntitiesInfoMsg>(topic, Some(qos.clone()))
            .map_err(|e| anyhow!("cannot subscribe to ros_discovery_info: {e:?}"))?;
        Ok(Self { reader, _subscriber: subscriber })
    }
}

/// The plant's filter of DDS torque commands by writer.
pub struct WriterFilter {
    namespace: String,
    controllers: Vec<String>,
    ctx: Context,
    topic: rustdds::Topic,
    qos: rustdds::QosPolicies,
    discovery: DiscoveryReader,
    /// Readers of `ros_discovery_info` created so far (1 + re-subscriptions).
    readers_created: u32,
    /// Test hook (`PENDUBOT_TEST_DEAF_DISCOVERY_READERS`): the first this many readers
    /// discard what they receive, as a reader whose key exchange was lost would.
    deaf_readers: u32,
    /// Per participant: the writer GIDs of our controller nodes it announced.
    announced: Vec<([u8; 16], Vec<[u8; 16]>)>,
    /// GUID prefixes of the participants (processes) whose latest announcement names one of
    /// our controller nodes: a writer of such a participant is one of ours even when the
    /// announcement listing that very writer has not been read (ros2-client re-announces the
    /// whole participant on every entity change; one of those can arrive after the commands).
    hosts: Vec<[u8; 12]>,
    trusted: Vec<[u8; 16]>,
    /// Controller nodes seen in some participant's announcement.
    seen: Vec<String>,
    /// Writers whose commands were dropped, with the count dropped from each.
    rejected: Vec<([u8; 16], u64)>,
    rejected_overflow: u64,
}

/// What the filter says on /diagnostics and at exit.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FilterSnap {
    /// Writers never identified as ours, and the commands dropped from them.
    pub foreign_writers: u64,
    pub foreign_commands: u64,
    /// Commands of our own controllers dropped before their discovery data arrived.
    pub early_commands: u64,
    /// Writers of our controller nodes identified so far.
    pub trusted_writers: u64,
}

impl WriterFilter {
    /// Subscribes to `ros_discovery_info` in the participant of `ctx`; `controllers` are the
    /// controller nodes of the launch config (in `namespace`).
    pub fn new(ctx: &Context, namespace: &str, controllers: Vec<String>) -> Result<Self> {
        let qos = ros2_client::QosProfile::subscription_default()
            .reliability_reliable(ros2_client::qos::WhenFull::Wait(std::time::Duration::ZERO))
            .durability(ros2_client::qos::Durability::TransientLocal)
            // Keep all: the topic has one instance, so a bounded history shared by every
            // participant (tools that come and go publish here too) could push out a
            // controller's announcement of its torque writers before it is read.
            .history(ros2_client::qos::History::KeepAll);
        let topic = ctx
            .create_topic(
                "ros_discovery_info".to_string(),
                MessageTypeName::new("rmw_dds_common", "ParticipantEntitiesInfo"),
                &qos,
            )
            .map_err(|e| anyhow!("cannot create the topic ros_discovery_info: {e:?}"))?;
        let qos: rustdds::QosPolicies = (&qos).into();
        let discovery = DiscoveryReader::new(ctx, &topic, &qos)?;
        Ok(Self {
            namespace: namespace.trim_end_matches('/').to_string(),
            controllers,
            ctx: ctx.clone(),
            topic,
            qos,
            discovery,
            readers_created: 1,
            deaf_readers: std::env::var(DEAF_READERS_ENV)
                .ok()
                .and_then(|v| v.trim().parse().ok())
                .unwrap_or(0),
            announced: Vec::new(),
            hosts: Vec::new(),
            trusted: Vec::new(),
            seen: Vec::new(),
            rejected: Vec::new(),
            rejected_overflow: 0,
        })
    }

    /// Reads the discovery data that arrived; returns whether the trusted set changed.
    pub fn refresh(&mut self) -> bool {
        let mut changed = false;
        loop {
            let info = match self.discovery.reader.take_next_sample() {
                Ok(Some(_)) if self.readers_created <= self.deaf_readers => continue,
                Ok(Some(s)) => s.into_value(),
                Ok(None) => break,
                Err(e) => {
                    crate::warn_limited!("reading ros_discovery_info: {e:?}");
                    break;
                }
            };
            let p = info.gid.data;
            for n in &info.node_entities_info_seq {
                if n.node_namespace.trim_end_matches('/') == self.namespace
                    && self.controllers.iter().any(|c| *c == n.node_name)
                    && !self.seen.contains(&n.node_name)
                {
                    self.seen.push(n.node_name.clone());
                }
            }
            let ours: Vec<[u8; 16]> = info
                .node_entities_info_seq
                .iter()
                .filter(|n| {
                    n.node_namespace.trim_end_matches('/') == self.namespace
                        && self.controllers.iter().any(|c| *c == n.node_name)
                })
                .flat_map(|n| n.writer_gid_seq.iter().map(|g| g.data))
                // Only writers of the announcing participant itself.
                .filter(|w| w[..12] == p[..12])
                .collect();
            let mut prefix = [0u8; 12];
            prefix.copy_from_slice(&p[..12]);
            let hosts_controller = info.node_entities_info_seq.iter().any(|n| {
                n.node_namespace.trim_end_matches('/') == self.namespace
                    && self.controllers.iter().any(|c| *c == n.node_name)
            });
            self.hosts.retain(|h| *h != prefix);
            if hosts_controller {
                self.hosts.push(prefix);
            }
            match self.announced.iter_mut().find(|(g, _)| *g == p) {
                Some((_, w)) => *w = ours,
                None => self.announced.push((p, ours)),
            }
            changed = true;
        }
        if changed {
            self.trusted = self
                .announced
                .iter()
                .flat_map(|(_, w)| w.iter().copied())
                .collect();
        }
        changed
    }

    /// A writer announced by one of our controller nodes, or of a participant that hosts one.
    fn known(&self, writer: &[u8; 16]) -> bool {
        self.trusted.contains(writer) || self.hosts.iter().any(|h| h[..] == writer[..12])
    }

    /// Whether every controller node of the launch config has been announced on
    /// `ros_discovery_info` (reads what arrived first). The lockstep plant waits for this
    /// before sample 0, so that a controller's first commands are not dropped only because
    /// its discovery data is late (under DDS Security it can be: RustDDS's first sends to a
    /// just-matched reader fail until the key exchange is done, and the resend waits for the
    /// next heartbeat).
    pub fn all_controllers_announced(&mut self) -> bool {
        self.refresh();
        self.controllers.iter().all(|c| self.seen.contains(c))
    }

    /// Replaces the `ros_discovery_info` reader by a new one (a new reader GUID: a new
    /// discovery match with every announcing writer, and under DDS Security a new key exchange
    /// in both directions; the writers are transient-local, so their latest announcement
    /// arrives again). What was read so far is kept. For a controller whose announcement has
    /// not arrived long after start-up: with DDS Security, a (reader, writer) pair whose key
    /// exchange was lost stays deaf for good in RustDDS 0.15.1 (docs/security.md), while the
    /// same controller's torque commands do arrive (another pair) and would all be dropped.
    pub fn resubscribe(&mut self) -> Result<()> {
        // Read what the old reader holds before it goes.
        self.refresh();
        self.discovery = DiscoveryReader::new(&self.ctx, &self.topic, &self.qos)?;
        self.readers_created += 1;
        Ok(())
    }

    /// `ros_discovery_info` readers created so far (1 + the re-subscriptions).
    pub fn readers_created(&self) -> u32 {
        self.readers_created
    }

    /// The controller nodes not announced yet.
    pub fn unannounced(&self) -> Vec<String> {
        self.controllers.iter().filter(|c| !self.seen.contains(c)).cloned().collect()
    }

    /// Whether a command of `writer` may reach the driver; a refused one is counted.
    pub fn admit(&mut self, writer: [u8; 16]) -> bool {
        if self.known(&writer) {
            return true;
        }
        if self.refresh() && self.known(&writer) {
            return true;
        }
        match self.rejected.iter().position(|(w, _)| *w == writer) {
            Some(i) => self.rejected[i].1 += 1,
            None if self.rejected.len() < MAX_LISTED => {
                crate::warn_limited!(
                    "torque_command from a writer that is not a controller node of the launch config ({}): dropped, never applied",
                    hex(&writer)
                );
                self.rejected.push((writer, 1));
            }
            None => self.rejected_overflow += 1,
        }
        false
    }

    pub fn snap(&self) -> FilterSnap {
        let (mut fw, mut fc, mut early) = (0, self.rejected_overflow, 0);
        for (w, n) in &self.rejected {
            if self.trusted.contains(w) {
                early += n;
            } else {
                fw += 1;
                fc += n;
            }
        }
        if self.rejected_overflow > 0 {
            fw += 1;
        }
        FilterSnap {
            foreign_writers: fw,
            foreign_commands: fc,
            early_commands: early,
            trusted_writers: self.trusted.len() as u64,
        }
    }

    /// The foreign writers (GUIDs in hex) with the commands dropped from each.
    pub fn foreign_list(&self) -> Vec<(String, u64)> {
        self.rejected
            .iter()
            .filter(|(w, _)| !self.trusted.contains(w))
            .map(|(w, n)| (hex(w), *n))
            .collect()
    }
}

fn hex(b: &[u8; 16]) -> String {
    b.iter().map(|x| format!("{x:02x}")).collect()
}
