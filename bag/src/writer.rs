//! [`BagWriter`]: one MCAP file plus `metadata.yaml`, crash tolerant.
//!
//! Chunks are assembled in memory and appended whole (the `mcap` writer's no-seek mode), and
//! every chunk we close is pushed to the operating system at once. The file on disk is thus
//! always a valid MCAP prefix ending at a record boundary: a SIGKILL loses the open chunk only
//! (at most [`WriterOptions::chunk_size`] bytes or [`WriterOptions::chunk_interval_ns`] of log
//! time), and [`crate::BagReader`] reads such a file without `metadata.yaml` or summary.
//! [`WriterOptions::sync_chunks`] adds an `fsync` per chunk against power loss.

use crate::metadata::{
    BagMetadata, FileInformation, TopicMetadata, DROPPED_KEY_PREFIX, DROPPED_TOTAL_KEY,
    METADATA_VERSION,
};
use crate::qos::{offered_qos_yaml, parse_offered_qos, Qos};
use crate::{io_err, BagError, Result};
use pendubot_msgs::type_hash::schema_type_hash;
use pendubot_msgs::RosMessage;
use std::collections::{BTreeMap, HashMap};
use std::fs::{self, File};
use std::io::BufWriter;
use std::path::{Path, PathBuf};

/// Options of [`BagWriter::create`].
#[derive(Debug, Clone)]
pub struct WriterOptions {
    /// A chunk is closed before it would exceed this many (uncompressed) bytes. Exceptions: a
    /// single larger message gets a chunk of its own, and the chunk open when topics are added
    /// also carries their schema and channel records (never split) plus one message.
    pub chunk_size: u64,
    /// A chunk is closed before a message whose log time is this far after the chunk's first
    /// message (and by [`BagWriter::flush_due`]).
    pub chunk_interval_ns: u64,
    /// Chunk compression (`zstd`/`lz4` features); `None` as rosbag2's MCAP plugin defaults.
    pub compression: Option<mcap::Compression>,
    /// `fsync` the file after every closed chunk (survives power loss, costs a disk flush).
    pub sync_chunks: bool,
    /// `ros_distro` of the metadata; `None`: `$ROS_DISTRO`, or [`DEFAULT_ROS_DISTRO`] when
    /// that is unset or empty.
    pub ros_distro: Option<String>,
    /// Extra `custom_data` entries of the metadata.
    pub custom_data: BTreeMap<String, String>,
}

impl Default for WriterOptions {
    fn default() -> Self {
        Self {
            chunk_size: 256 * 1024,
            chunk_interval_ns: 1_000_000_000,
            compression: None,
            sync_chunks: false,
            ros_distro: None,
            custom_data: BTreeMap::new(),
        }
    }
}

/// The ROS 2 distribution a bag claims when neither [`WriterOptions::ros_distro`] nor
/// `$ROS_DISTRO` names one: the distribution whose formats (RIHS01 type hashes, metadata
/// version 8 readers) the bags are written and tested for.
pub const DEFAULT_ROS_DISTRO: &str = "jazzy";

/// `$ROS_DISTRO`, or [`DEFAULT_ROS_DISTRO`] when unset or empty.
pub fn ros_distro_from_env() -> String {
    std::env::var("ROS_DISTRO")
        .ok()
        .map(|s| s.trim().to_string())
        .filter(|s| !s.is_empty())
        .unwrap_or_else(|| DEFAULT_ROS_DISTRO.to_string())
}

/// A topic of a [`BagWriter`] (returned by [`BagWriter::add_topic`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct TopicId(pub(crate) u16);

struct Topic {
    name: String,
    type_name: String,
    qos: Vec<Qos>,
    type_hash: String,
    schema_text: String,
    channel_id: u16,
    count: u64,
    dropped: u64,
    sequence: u32,
}

/// Per-topic counts of a finished bag.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TopicSummary {
    pub name: String,
    pub type_name: String,
    pub message_count: u64,
    pub dropped: u64,
}

/// What [`BagWriter::finish`] wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct BagSummary {
    pub dir: PathBuf,
    /// The MCAP file.
    pub mcap_path: PathBuf,
    pub metadata: BagMetadata,
    pub topics: Vec<TopicSummary>,
    pub message_count: u64,
    /// First and last log time (0 if no message).
    pub start_ns: u64,
    pub end_ns: u64,
    pub chunk_count: u64,
    pub dropped_total: u64,
    /// Size of the MCAP file.
    pub file_size: u64,
}

/// Writes one rosbag2 MCAP bag directory: `<dir>/<dirname>_0.mcap` and, on
/// [`finish`](Self::finish), `<dir>/metadata.yaml`.
///
/// Dropping an unfinished writer finishes it (errors are printed, not returned).
pub struct BagWriter {
    dir: PathBuf,
    file_name: String,
    mcap_path: PathBuf,
    mcap: Option<mcap::Writer<BufWriter<File>>>,
    options: WriterOptions,
    topics: Vec<Topic>,
    by_name: HashMap<String, TopicId>,
    /// type name -> schema text, to refuse two definitions of one type.
    schemas: HashMap<String, String>,
    open_chunk_bytes: u64,
    open_chunk_first_log: Option<u64>,
    open_chunk_messages: u64,
    durable_messages: u64,
    chunks_closed: u64,
    message_count: u64,
    bounds: Option<(u64, u64)>,
    custom_data: BTreeMap<String, String>,
    /// `finish` ran (successfully or not): nothing left for `Drop`.
    finished: bool,
    /// Serialization buffer of `write_msg`.
    scratch: Vec<u8>,
}

/// Bytes of a record header (opcode + length).
const RECORD_HEADER: u64 = 9;

impl BagWriter {
    /// Creates the bag directory `dir` (an existing empty directory is used; a non-empty one
    /// is an error) and starts `<dir>/<dirname>_0.mcap` (profile `ros2`).
    pub fn create(dir: &Path, options: WriterOptions) -> Result<Self> {
        let dir_name = dir
            .file_name()
            .and_then(|n| n.to_str())
            .filter(|n| !n.is_empty() && *n != "." && *n != "..")
            .ok_or_else(|| BagError::InvalidPath(dir.to_path_buf()))?
            .to_string();
        if dir.exists() {
            let mut entries = fs::read_dir(dir).map_err(|e| io_err(dir, e))?;
            if entries.next().is_some() {
                return Err(BagError::DirNotEmpty(dir.to_path_buf()));
            }
        } else {
            fs::create_dir_all(dir).map_err(|e| io_err(dir, e))?;
        }
        let file_name = format!("{dir_name}_0.mcap");
        Self::create_file(dir, file_name, options)
    }

    /// Starts `dir/file_name` in an existing directory (also used by [`crate::repair`]).
    pub(crate) fn create_file(
        dir: &Path,
        file_name: String,
        options: WriterOptions,
    ) -> Result<Self> {
        let mcap_path = dir.join(&file_name);
        let file = fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&mcap_path)
            .map_err(|e| io_err(&mcap_path, e))?;
        let opts = mcap::WriteOptions::new()
            .profile("ros2")
            .library(format!(
                "pendubot-bag/{} ({})",
                env!("CARGO_PKG_VERSION"),
                mcap::LIBRARY_IDENTIFIER
            ))
            .compression(options.compression)
            .use_chunks(true)
            // Chunks are buffered in memory and appended whole: no seeking back into a chunk,
            // so a killed writer leaves a clean prefix.
            .disable_seeking(true)
            // We close chunks ourselves (size and log-time interval) and flush each one.
            .chunk_size(None);
        let mut mcap = opts.create(BufWriter::with_capacity(64 * 1024, file))?;
        // Header and magic reach the file now: even an immediate kill leaves a valid start.
        mcap.flush()?;
        let custom_data = options.custom_data.clone();
        Ok(Self {
            dir: dir.to_path_buf(),
            file_name,
            mcap_path,
            mcap: Some(mcap),
            options,
            topics: Vec::new(),
            by_name: HashMap::new(),
            schemas: HashMap::new(),
            open_chunk_bytes: 0,
            open_chunk_first_log: None,
            open_chunk_messages: 0,
            durable_messages: 0,
            chunks_closed: 0,
            message_count: 0,
            bounds: None,
            custom_data,
            finished: false,
            scratch: Vec::new(),
        })
    }

    fn mcap(&mut self) -> &mut mcap::Writer<BufWriter<File>> {
        self.mcap
            .as_mut()
            .expect("the MCAP writer lives until finish")
    }

    /// Adds a topic: schema `type_name` (`pkg/msg/Type`, encoding `ros2msg`, data
    /// `schema_text`), channel `name` (encoding `cdr`) with metadata `offered_qos_profiles`
    /// (normalized to the version 4–8 string form) and `topic_type_hash`: the RIHS01 hash
    /// computed from `schema_text` (empty if the text is not a complete `ros2msg` definition).
    ///
    /// `offered_qos_yaml` may be in the 4–8 or the 9 form (see [`crate::qos`]); build it with
    /// [`crate::offered_qos_yaml`]. Adding the same topic again returns its id; the same name
    /// with another type or QoS is an error.
    pub fn add_topic(
        &mut self,
        name: &str,
        type_name: &str,
        schema_text: &str,
        offered_qos_yaml: &str,
    ) -> Result<TopicId> {
        let qos = parse_offered_qos(offered_qos_yaml)?;
        self.add_topic_with_hash(name, type_name, schema_text, &qos, "")
    }

    /// [`Self::add_topic`] for a message type of ours, with QoS profiles and its type hash.
    pub fn add_msg_topic<M: RosMessage>(&mut self, name: &str, qos: &[Qos]) -> Result<TopicId> {
        let hash = M::type_hash().map_err(|e| BagError::InvalidTopic(format!("{name}: {e}")))?;
        self.add_topic_with_hash(name, &M::full_name(), &M::schema_text(), qos, &hash)
    }

    /// [`Self::add_topic`] with parsed profiles and a type description hash (`RIHS01_…`) for
    /// the channel's `topic_type_hash` and the metadata's `type_description_hash`. An empty
    /// `type_hash` means: the RIHS01 hash computed from `schema_text`, or empty if that is not
    /// a complete `ros2msg` definition.
    pub fn add_topic_with_hash(
        &mut self,
        name: &str,
        type_name: &str,
        schema_text: &str,
        qos: &[Qos],
        type_hash: &str,
    ) -> Result<TopicId> {
        let computed;
        let type_hash = if type_hash.is_empty() {
            computed = schema_type_hash(type_name, schema_text).unwrap_or_default();
            computed.as_str()
        } else {
            type_hash
        };
        if !name.starts_with('/') || name.len() < 2 || name.contains(char::is_whitespace) {
            return Err(BagError::InvalidTopic(format!(
                "{name:?}: topic names in a bag are absolute (\"/ns/name\")"
            )));
        }
        let parts: Vec<&str> = type_name.split('/').collect();
        if parts.len() != 3 || parts.iter().any(|p| p.is_empty()) {
            return Err(BagError::InvalidTopic(format!(
                "{name}: type {type_name:?} is not of the form pkg/msg/Type"
            )));
        }
        if let Some(&id) = self.by_name.get(name) {
            let t = &self.topics[id.0 as usize];
            if t.type_name == type_name
                && t.qos == qos
                && t.schema_text == schema_text
                && t.type_hash == type_hash
            {
                return Ok(id);
            }
            return Err(BagError::InvalidTopic(format!(
                "{name} was added already with type {} and QoS {}",
                t.type_name,
                crate::qos::describe_profiles(&t.qos)
            )));
        }
        if let Some(text) = self.schemas.get(type_name) {
            if text != schema_text {
                return Err(BagError::InvalidTopic(format!(
                    "{name}: type {type_name} was added already with another definition"
                )));
            }
        }
        let index = u16::try_from(self.topics.len())
            .map_err(|_| BagError::InvalidTopic("more than 65535 topics".into()))?;
        let qos_yaml = offered_qos_yaml(qos);
        let schema_id = self
            .mcap()
            .add_schema(type_name, "ros2msg", schema_text.as_bytes())?;
        let metadata: BTreeMap<String, String> = [
            ("offered_qos_profiles".to_string(), qos_yaml.clone()),
            ("topic_type_hash".to_string(), type_hash.to_string()),
        ]
        .into_iter()
        .collect();
        let channel_id = self.mcap().add_channel(schema_id, name, "cdr", &metadata)?;
        // Schema and channel records go into the open chunk.
        self.open_chunk_bytes +=
            RECORD_HEADER + 2 + 4 + type_name.len() as u64 + 4 + 7 + 4 + schema_text.len() as u64;
        self.open_chunk_bytes += RECORD_HEADER
            + 2
            + 2
            + 4
            + name.len() as u64
            + 4
            + 3
            + 4
            + metadata
                .iter()
                .map(|(k, v)| 8 + k.len() as u64 + v.len() as u64)
                .sum::<u64>();
        self.schemas
            .insert(type_name.to_string(), schema_text.to_string());
        let id = TopicId(index);
        self.topics.push(Topic {
            name: name.to_string(),
            type_name: type_name.to_string(),
            qos: qos.to_vec(),
            type_hash: type_hash.to_string(),
            schema_text: schema_text.to_string(),
            channel_id,
            count: 0,
            dropped: 0,
            sequence: 0,
        });
        self.by_name.insert(name.to_string(), id);
        Ok(id)
    }

    /// Writes one message. `cdr_bytes` is the serialized message as on the wire, starting with
    /// the 4-byte encapsulation header. `log_time_ns` is the receive time, `publish_time_ns`
    /// the send time (both ns since the epoch of the recording clock).
    pub fn write(
        &mut self,
        topic: TopicId,
        log_time_ns: u64,
        publish_time_ns: u64,
        cdr_bytes: &[u8],
    ) -> Result<()> {
        let t = self
            .topics
            .get(topic.0 as usize)
            .ok_or(BagError::UnknownTopic(topic.0))?;
        if cdr_bytes.len() < 4 || cdr_bytes[0] != 0 {
            return Err(BagError::BadMessage {
                topic: t.name.clone(),
                reason: "no CDR encapsulation header (expected 00 01 00 00 or 00 00 00 00)".into(),
            });
        }
        let record = RECORD_HEADER + 22 + cdr_bytes.len() as u64;
        // Close the open chunk first if this message would overflow it or is too late for it.
        let too_big = self.open_chunk_messages > 0
            && self.open_chunk_bytes + record > self.options.chunk_size;
        let too_late = self.open_chunk_first_log.is_some_and(|first| {
            log_time_ns >= first.saturating_add(self.options.chunk_interval_ns)
        });
        if too_big || too_late {
            self.flush()?;
        }
        let t = &self.topics[topic.0 as usize];
        let header = mcap::records::MessageHeader {
            channel_id: t.channel_id,
            sequence: t.sequence,
            log_time: log_time_ns,
            publish_time: publish_time_ns,
        };
        self.mcap
            .as_mut()
            .expect("the MCAP writer lives until finish")
            .write_to_known_channel(&header, cdr_bytes)?;
        let t = &mut self.topics[topic.0 as usize];
        t.sequence = t.sequence.wrapping_add(1);
        t.count += 1;
        self.message_count += 1;
        self.open_chunk_messages += 1;
        self.open_chunk_bytes += record;
        self.open_chunk_first_log = Some(match self.open_chunk_first_log {
            Some(first) => first.min(log_time_ns),
            None => log_time_ns,
        });
        self.bounds = Some(match self.bounds {
            Some((a, b)) => (a.min(log_time_ns), b.max(log_time_ns)),
            None => (log_time_ns, log_time_ns),
        });
        Ok(())
    }

    /// Serializes `msg` as our DDS layer puts it on the wire (encapsulation CDR_LE 00 01 00 00,
    /// then `cdr_encoding` little endian) and writes it. `M` must be the topic's type.
    pub fn write_msg<M: RosMessage>(
        &mut self,
        topic: TopicId,
        log_time_ns: u64,
        publish_time_ns: u64,
        msg: &M,
    ) -> Result<()> {
        let t = self
            .topics
            .get(topic.0 as usize)
            .ok_or(BagError::UnknownTopic(topic.0))?;
        let expected = t
            .type_name
            .strip_prefix(M::PACKAGE)
            .and_then(|r| r.strip_prefix("/msg/"))
            .is_some_and(|n| n == M::NAME);
        if !expected {
            return Err(BagError::BadMessage {
                topic: t.name.clone(),
                reason: format!(
                    "message of type {} on a {} topic",
                    M::full_name(),
                    t.type_name
                ),
            });
        }
        // Serialized into a reused buffer: no allocation per message once it has grown.
        let mut buf = std::mem::take(&mut self.scratch);
        buf.clear();
        buf.extend_from_slice(&crate::CDR_LE_HEADER);
        let result = cdr_encoding::to_writer::<M, byteorder::LittleEndian, _>(&mut buf, msg)
            .map_err(|e| BagError::Cdr(e.to_string()))
            .and_then(|()| self.write(topic, log_time_ns, publish_time_ns, &buf));
        self.scratch = buf;
        result
    }

    /// Counts `n` messages of `topic` lost before they reached the writer (queue overflow,
    /// ...). Totals go into `custom_data` (`pendubot.dropped:<topic>`, `pendubot.dropped_total`).
    pub fn note_dropped(&mut self, topic: TopicId, n: u64) {
        if let Some(t) = self.topics.get_mut(topic.0 as usize) {
            t.dropped = t.dropped.saturating_add(n);
        }
    }

    /// Sets a `custom_data` entry of the metadata.
    pub fn set_custom_data(&mut self, key: &str, value: &str) {
        self.custom_data.insert(key.to_string(), value.to_string());
    }

    /// Closes the open chunk (if any) and hands everything written so far to the operating
    /// system (and to the disk with [`WriterOptions::sync_chunks`]).
    pub fn flush(&mut self) -> Result<()> {
        let had_messages = self.open_chunk_messages > 0;
        let sync = self.options.sync_chunks;
        let mcap = self.mcap();
        mcap.flush()?;
        if sync {
            // `flush` pushed the BufWriter; reach the File through a second handle.
            let f = File::options()
                .append(true)
                .open(&self.mcap_path)
                .map_err(|e| io_err(&self.mcap_path, e))?;
            f.sync_data().map_err(|e| io_err(&self.mcap_path, e))?;
        }
        if had_messages {
            self.chunks_closed += 1;
        }
        self.durable_messages = self.message_count;
        self.open_chunk_bytes = 0;
        self.open_chunk_first_log = None;
        self.open_chunk_messages = 0;
        Ok(())
    }

    /// Closes the open chunk if its first message is `chunk_interval_ns` older than
    /// `now_log_time_ns`. Recorders call this from a timer so that a quiet period does not
    /// hold data in memory. Returns whether a chunk was closed.
    pub fn flush_due(&mut self, now_log_time_ns: u64) -> Result<bool> {
        match self.open_chunk_first_log {
            Some(first)
                if now_log_time_ns >= first.saturating_add(self.options.chunk_interval_ns) =>
            {
                self.flush()?;
                Ok(true)
            }
            _ => Ok(false),
        }
    }

    /// Messages written so far.
    pub fn message_count(&self) -> u64 {
        self.message_count
    }

    /// Messages in closed chunks: what survives if the process is killed now.
    pub fn durable_message_count(&self) -> u64 {
        self.durable_messages
    }

    /// Chunks closed so far.
    pub fn chunk_count(&self) -> u64 {
        self.chunks_closed
    }

    pub fn dir(&self) -> &Path {
        &self.dir
    }

    pub fn mcap_path(&self) -> &Path {
        &self.mcap_path
    }

    fn build_metadata(&self) -> BagMetadata {
        let (start, end) = self.bounds.unwrap_or((0, 0));
        let mut custom_data = self.custom_data.clone();
        let mut dropped_total = 0u64;
        for t in &self.topics {
            if t.dropped > 0 {
                custom_data.insert(
                    format!("{DROPPED_KEY_PREFIX}{}", t.name),
                    t.dropped.to_string(),
                );
            }
            dropped_total += t.dropped;
        }
        custom_data.insert(DROPPED_TOTAL_KEY.to_string(), dropped_total.to_string());
        BagMetadata {
            version: METADATA_VERSION,
            storage_identifier: "mcap".into(),
            duration_ns: end - start,
            starting_time_ns: start,
            message_count: self.message_count,
            topics: self
                .topics
                .iter()
                .map(|t| TopicMetadata {
                    name: t.name.clone(),
                    type_name: t.type_name.clone(),
                    serialization_format: "cdr".into(),
                    offered_qos_profiles: t.qos.clone(),
                    type_description_hash: t.type_hash.clone(),
                    message_count: t.count,
                })
                .collect(),
            compression_format: String::new(),
            compression_mode: String::new(),
            relative_file_paths: vec![self.file_name.clone()],
            files: vec![FileInformation {
                path: self.file_name.clone(),
                starting_time_ns: start,
                duration_ns: end - start,
                message_count: self.message_count,
            }],
            custom_data,
            ros_distro: self
                .options
                .ros_distro
                .clone()
                .unwrap_or_else(ros_distro_from_env),
        }
    }

    /// Closes the last chunk, writes the `rosbag2` metadata record (`serialized_metadata`),
    /// the summary (statistics with per-channel counts, schemas, channels, indexes), syncs
    /// the file, then writes `metadata.yaml` (atomically, via a temporary file).
    pub fn finish(mut self) -> Result<BagSummary> {
        self.finish_inner()
    }

    fn finish_inner(&mut self) -> Result<BagSummary> {
        self.finished = true;
        self.flush()?;
        let metadata = self.build_metadata();
        let mut mcap = self.mcap.take().expect("finish runs once");
        mcap.write_metadata(&mcap::records::Metadata {
            name: "rosbag2".into(),
            metadata: [(
                "serialized_metadata".to_string(),
                metadata.to_serialized_yaml(),
            )]
            .into_iter()
            .collect(),
        })?;
        let summary = mcap.finish()?;
        let chunk_count = summary.chunk_indexes.len() as u64;
        let file = mcap
            .into_inner()
            .into_inner()
            .map_err(|e| io_err(&self.mcap_path, e.into_error()))?;
        file.sync_all().map_err(|e| io_err(&self.mcap_path, e))?;
        let file_size = file
            .metadata()
            .map_err(|e| io_err(&self.mcap_path, e))?
            .len();
        drop(file);

        crate::metadata::write_metadata_yaml(&self.dir, &metadata)?;

        let (start_ns, end_ns) = self.bounds.unwrap_or((0, 0));
        Ok(BagSummary {
            dir: self.dir.clone(),
            mcap_path: self.mcap_path.clone(),
            topics: self
                .topics
                .iter()
                .map(|t| TopicSummary {
                    name: t.name.clone(),
                    type_name: t.type_name.clone(),
                    message_count: t.count,
                    dropped: t.dropped,
                })
                .collect(),
            message_count: self.message_count,
            start_ns,
            end_ns,
            chunk_count,
            dropped_total: self.topics.iter().map(|t| t.dropped).sum(),
            file_size,
            metadata,
        })
    }
}

impl Drop for BagWriter {
    fn drop(&mut self) {
        if !self.finished {
            if let Err(e) = self.finish_inner() {
                eprintln!("warning: closing bag {} failed: {e}", self.dir.display());
            }
        }
    }
}
