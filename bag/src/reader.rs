//! [`BagReader`]: a bag's topics (from `metadata.yaml`, the MCAP summary or a scan) and its
//! messages.

use crate::metadata::{BagMetadata, FileInformation, TopicMetadata};
use crate::qos::{describe_profiles, parse_offered_qos, Qos};
use crate::writer::BagSummary;
use crate::{io_err, BagError, Result, METADATA_VERSION};
use mcap::records::Record;
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions, SummaryReadEvent};
use pendubot_msgs::RosMessage;
use std::collections::{BTreeMap, HashMap};
use std::fs::{self, File};
use std::io::{BufReader, Read, Seek};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Where [`BagReader`] took the bag's metadata from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MetadataSource {
    /// `metadata.yaml`.
    MetadataYaml,
    /// No `metadata.yaml`: the MCAP summary (statistics, channels) and `rosbag2` record.
    McapSummary,
    /// No `metadata.yaml` and an MCAP file without summary (recorder killed): counted by
    /// reading the file up to its last complete chunk.
    Scan,
}

/// One topic of a bag.
#[derive(Debug, Clone, PartialEq)]
pub struct TopicInfo {
    pub name: String,
    /// `pkg/msg/Type`.
    pub type_name: String,
    pub serialization_format: String,
    pub qos: Vec<Qos>,
    pub type_description_hash: String,
    pub message_count: u64,
    /// Dropped before recording (from `custom_data`).
    pub dropped: u64,
    /// Schema encoding and text from the MCAP file (`ros2msg`), if found.
    pub schema_encoding: String,
    pub schema_text: Option<String>,
}

impl TopicInfo {
    /// The QoS as short text (`"best_effort, volatile, keep_last(4)"`).
    pub fn qos_description(&self) -> String {
        describe_profiles(&self.qos)
    }
}

/// One recorded message.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BagMessage {
    pub topic: Arc<str>,
    /// Receive time (ns).
    pub log_time_ns: u64,
    /// Send time (ns).
    pub publish_time_ns: u64,
    pub sequence: u32,
    /// Encapsulation header and CDR, as on the wire.
    pub data: Vec<u8>,
}

impl BagMessage {
    pub fn decode<M: RosMessage>(&self) -> Result<M> {
        crate::from_cdr(&self.data)
    }
}

#[derive(Debug, Clone, Default)]
struct ChannelInfo {
    topic: String,
    schema_name: String,
    schema_encoding: String,
    schema_text: Option<String>,
    message_encoding: String,
    metadata: BTreeMap<String, String>,
}

/// What one MCAP file holds, from its summary or a scan.
#[derive(Debug, Clone, Default)]
struct McapFile {
    path: PathBuf,
    /// Footer and summary present.
    complete: bool,
    channels: BTreeMap<u16, ChannelInfo>,
    counts: BTreeMap<u16, u64>,
    message_count: u64,
    bounds: Option<(u64, u64)>,
    /// From the statistics (0 for a scanned file).
    chunk_count: u64,
    serialized_metadata: Option<String>,
}

fn read_summary(path: &Path) -> Result<Option<mcap::Summary>> {
    let mut file = File::open(path).map_err(|e| io_err(path, e))?;
    let size = file.metadata().map_err(|e| io_err(path, e))?.len();
    let mut reader = mcap::sans_io::SummaryReader::new_with_options(
        mcap::sans_io::SummaryReaderOptions::default().with_file_size(size),
    );
    while let Some(event) = reader.next_event() {
        match event? {
            SummaryReadEvent::ReadRequest(need) => {
                let n = file
                    .read(reader.insert(need))
                    .map_err(|e| io_err(path, e))?;
                reader.notify_read(n);
            }
            SummaryReadEvent::SeekRequest(to) => {
                let pos = file.seek(to).map_err(|e| io_err(path, e))?;
                reader.notify_seeked(pos);
            }
        }
    }
    Ok(reader.finish())
}

fn read_metadata_record(path: &Path, index: &mcap::records::MetadataIndex) -> Result<String> {
    let mut file = File::open(path).map_err(|e| io_err(path, e))?;
    file.seek(std::io::SeekFrom::Start(index.offset))
        .map_err(|e| io_err(path, e))?;
    let mut buf = vec![0u8; index.length as usize];
    file.read_exact(&mut buf).map_err(|e| io_err(path, e))?;
    if buf.len() < 9 {
        return Err(BagError::Mcap(mcap::McapError::BadIndex));
    }
    match mcap::parse_record(buf[0], &buf[9..])? {
        Record::Metadata(m) => Ok(m
            .metadata
            .get("serialized_metadata")
            .cloned()
            .unwrap_or_default()),
        _ => Err(BagError::Mcap(mcap::McapError::BadIndex)),
    }
}

impl McapFile {
    /// From the summary section, or (no summary: a killed recording) by a scan.
    fn inspect(path: &Path) -> Result<Self> {
        match read_summary(path) {
            Ok(Some(summary)) if summary.stats.is_some() => Self::from_summary(path, &summary),
            _ => Self::scan(path),
        }
    }

    fn from_summary(path: &Path, summary: &mcap::Summary) -> Result<Self> {
        let stats = summary.stats.as_ref().expect("checked by the caller");
        let channels = summary
            .channels
            .iter()
            .map(|(id, c)| {
                (
                    *id,
                    ChannelInfo {
                        topic: c.topic.clone(),
                        schema_name: c
                            .schema
                            .as_ref()
                            .map(|s| s.name.clone())
                            .unwrap_or_default(),
                        schema_encoding: c
                            .schema
                            .as_ref()
                            .map(|s| s.encoding.clone())
                            .unwrap_or_default(),
                        schema_text: c
                            .schema
                            .as_ref()
                            .map(|s| String::from_utf8_lossy(&s.data).into_owned()),
                        message_encoding: c.message_encoding.clone(),
                        metadata: c.metadata.clone(),
                    },
                )
            })
            .collect();
        let mut serialized_metadata = None;
        for idx in summary
            .metadata_indexes
            .iter()
            .filter(|m| m.name == "rosbag2")
        {
            let text = read_metadata_record(path, idx)?;
            if !text.is_empty() {
                serialized_metadata = Some(text);
            }
        }
        Ok(Self {
            path: path.to_path_buf(),
            complete: true,
            channels,
            counts: stats.channel_message_counts.clone(),
            message_count: stats.message_count,
            bounds: (stats.message_count > 0)
                .then_some((stats.message_start_time, stats.message_end_time)),
            chunk_count: u64::from(stats.chunk_count),
            serialized_metadata,
        })
    }

    /// Reads records from the start up to the end or the first damage (a truncated tail).
    fn scan(path: &Path) -> Result<Self> {
        let mut file = BufReader::new(File::open(path).map_err(|e| io_err(path, e))?);
        let mut out = Self {
            path: path.to_path_buf(),
            ..Self::default()
        };
        let mut schemas: HashMap<u16, (String, String, String)> = HashMap::new();
        let mut reader = LinearReader::new_with_options(
            LinearReaderOptions::default().with_skip_end_magic(true),
        );
        let mut saw_footer = false;
        while let Some(event) = reader.next_event() {
            let event = match event {
                Ok(e) => e,
                Err(_) => break, // truncated or damaged tail: keep what came before
            };
            match event {
                LinearReadEvent::ReadRequest(need) => {
                    let n = file
                        .read(reader.insert(need))
                        .map_err(|e| io_err(path, e))?;
                    reader.notify_read(n);
                }
                LinearReadEvent::Record { opcode, data } => {
                    let Ok(record) = mcap::parse_record(opcode, data) else {
                        break;
                    };
                    match record {
                        Record::Schema { header, data } => {
                            schemas.insert(
                                header.id,
                                (
                                    header.name,
                                    header.encoding,
                                    String::from_utf8_lossy(&data).into_owned(),
                                ),
                            );
                        }
                        Record::Channel(c) => {
                            let s = schemas.get(&c.schema_id).cloned();
                            out.channels.insert(
                                c.id,
                                ChannelInfo {
                                    topic: c.topic,
                                    schema_name: s
                                        .as_ref()
                                        .map(|s| s.0.clone())
                                        .unwrap_or_default(),
                                    schema_encoding: s
                                        .as_ref()
                                        .map(|s| s.1.clone())
                                        .unwrap_or_default(),
                                    schema_text: s.map(|s| s.2),
                                    message_encoding: c.message_encoding,
                                    metadata: c.metadata,
                                },
                            );
                        }
                        Record::Message { header, .. } => {
                            *out.counts.entry(header.channel_id).or_insert(0) += 1;
                            out.message_count += 1;
                            let t = header.log_time;
                            out.bounds = Some(match out.bounds {
                                Some((a, b)) => (a.min(t), b.max(t)),
                                None => (t, t),
                            });
                        }
                        Record::Metadata(m) if m.name == "rosbag2" => {
                            if let Some(s) = m.metadata.get("serialized_metadata") {
                                out.serialized_metadata = Some(s.clone());
                            }
                        }
                        Record::Footer(_) => saw_footer = true,
                        _ => {}
                    }
                }
            }
        }
        out.complete = saw_footer;
        Ok(out)
    }
}

/// A rosbag2 MCAP bag opened for reading.
#[derive(Debug, Clone)]
pub struct BagReader {
    dir: PathBuf,
    metadata: BagMetadata,
    source: MetadataSource,
    files: Vec<McapFile>,
    topics: Vec<TopicInfo>,
    bag_size: u64,
}

fn dir_size(dir: &Path) -> u64 {
    fs::read_dir(dir)
        .map(|rd| {
            rd.filter_map(|e| e.ok())
                .filter_map(|e| e.metadata().ok())
                .filter(|m| m.is_file())
                .map(|m| m.len())
                .sum()
        })
        .unwrap_or(0)
}

impl BagReader {
    /// Opens the bag directory `dir`: `metadata.yaml` if present (versions 1–9), otherwise
    /// the `.mcap` files in it (summary, or a scan of a file whose writer was killed).
    pub fn open(dir: &Path) -> Result<Self> {
        let yaml_path = dir.join("metadata.yaml");
        if yaml_path.is_file() {
            let text = fs::read_to_string(&yaml_path).map_err(|e| io_err(&yaml_path, e))?;
            let metadata = BagMetadata::from_yaml(&text)?;
            if metadata.storage_identifier != "mcap" {
                return Err(BagError::Metadata(format!(
                    "storage_identifier {:?}: only mcap bags are supported",
                    metadata.storage_identifier
                )));
            }
            let mut files = Vec::new();
            for rel in &metadata.relative_file_paths {
                // As rosbag2 (version >= 4) and rosbags: file names relative to the bag.
                let name = Path::new(rel).file_name().unwrap_or(rel.as_ref());
                files.push(McapFile::inspect(&dir.join(name))?);
            }
            Ok(Self::assemble(
                dir,
                metadata,
                MetadataSource::MetadataYaml,
                files,
            ))
        } else {
            let mut paths: Vec<PathBuf> = fs::read_dir(dir)
                .map_err(|e| io_err(dir, e))?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.is_file() && p.extension().is_some_and(|x| x == "mcap"))
                .collect();
            if paths.is_empty() {
                return Err(BagError::NotABag(dir.to_path_buf()));
            }
            paths.sort();
            let files = paths
                .iter()
                .map(|p| McapFile::inspect(p))
                .collect::<Result<Vec<_>>>()?;
            let source = if files.iter().all(|f| f.complete) {
                MetadataSource::McapSummary
            } else {
                MetadataSource::Scan
            };
            let metadata = Self::metadata_from_files(&files);
            Ok(Self::assemble(dir, metadata, source, files))
        }
    }

    /// Metadata of a bag without `metadata.yaml`, as rosbag2's MCAP plugin derives it: counts
    /// and times from the statistics (or scan), the rest from the `rosbag2` record if any.
    fn metadata_from_files(files: &[McapFile]) -> BagMetadata {
        let embedded = files
            .iter()
            .find_map(|f| f.serialized_metadata.as_deref())
            .and_then(|t| BagMetadata::from_yaml(t).ok());
        let mut topics: Vec<TopicMetadata> = Vec::new();
        for f in files {
            for (id, c) in &f.channels {
                let n = f.counts.get(id).copied().unwrap_or(0);
                if let Some(t) = topics.iter_mut().find(|t| t.name == c.topic) {
                    t.message_count += n;
                    continue;
                }
                topics.push(TopicMetadata {
                    name: c.topic.clone(),
                    type_name: c.schema_name.clone(),
                    serialization_format: c.message_encoding.clone(),
                    offered_qos_profiles: c
                        .metadata
                        .get("offered_qos_profiles")
                        .and_then(|q| parse_offered_qos(q).ok())
                        .unwrap_or_default(),
                    type_description_hash: c
                        .metadata
                        .get("topic_type_hash")
                        .cloned()
                        .unwrap_or_default(),
                    message_count: n,
                });
            }
        }
        let bounds = files
            .iter()
            .filter_map(|f| f.bounds)
            .reduce(|a, b| (a.0.min(b.0), a.1.max(b.1)));
        let (start, end) = bounds.unwrap_or((0, 0));
        let name = |f: &McapFile| {
            f.path
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default()
        };
        BagMetadata {
            version: embedded.as_ref().map_or(METADATA_VERSION, |m| m.version),
            storage_identifier: "mcap".into(),
            duration_ns: end - start,
            starting_time_ns: start,
            message_count: files.iter().map(|f| f.message_count).sum(),
            topics,
            compression_format: String::new(),
            compression_mode: String::new(),
            relative_file_paths: files.iter().map(name).collect(),
            files: files
                .iter()
                .map(|f| {
                    let (s, e) = f.bounds.unwrap_or((0, 0));
                    FileInformation {
                        path: name(f),
                        starting_time_ns: s,
                        duration_ns: e - s,
                        message_count: f.message_count,
                    }
                })
                .collect(),
            custom_data: embedded
                .as_ref()
                .map(|m| m.custom_data.clone())
                .unwrap_or_default(),
            ros_distro: embedded.map(|m| m.ros_distro).unwrap_or_default(),
        }
    }

    fn assemble(
        dir: &Path,
        metadata: BagMetadata,
        source: MetadataSource,
        files: Vec<McapFile>,
    ) -> Self {
        let topics = metadata
            .topics
            .iter()
            .map(|t| {
                let channel = files
                    .iter()
                    .flat_map(|f| f.channels.values())
                    .find(|c| c.topic == t.name);
                TopicInfo {
                    name: t.name.clone(),
                    type_name: t.type_name.clone(),
                    serialization_format: t.serialization_format.clone(),
                    qos: t.offered_qos_profiles.clone(),
                    type_description_hash: t.type_description_hash.clone(),
                    message_count: t.message_count,
                    dropped: metadata.dropped(&t.name),
                    schema_encoding: channel
                        .map(|c| c.schema_encoding.clone())
                        .unwrap_or_default(),
                    schema_text: channel.and_then(|c| c.schema_text.clone()),
                }
            })
            .collect();
        Self {
            dir: dir.to_path_buf(),
            bag_size: dir_size(dir),
            metadata,
            source,
            files,
            topics,
        }
    }

    pub fn dir(&self) -> &Path {
        &self.dir
    }

    pub fn metadata(&self) -> &BagMetadata {
        &self.metadata
    }

    pub fn source(&self) -> MetadataSource {
        self.source
    }

    /// Bytes of all files in the bag directory (as rosbag2 computes it).
    pub(crate) fn bag_size(&self) -> u64 {
        self.bag_size
    }

    /// Every MCAP file has its summary (the writer finished).
    pub fn is_complete(&self) -> bool {
        self.files.iter().all(|f| f.complete)
    }

    pub fn topics(&self) -> &[TopicInfo] {
        &self.topics
    }

    pub fn topic(&self, name: &str) -> Option<&TopicInfo> {
        self.topics.iter().find(|t| t.name == name)
    }

    /// The MCAP files, in order.
    pub fn files(&self) -> Vec<PathBuf> {
        self.files.iter().map(|f| f.path.clone()).collect()
    }

    /// All messages in file order (the writer's order). A complete file is read strictly (an
    /// error is yielded); one without summary is read up to its last complete record.
    pub fn messages(&self) -> Messages {
        Messages {
            files: self
                .files
                .iter()
                .map(|f| (f.path.clone(), f.complete))
                .collect::<Vec<_>>()
                .into_iter(),
            current: None,
            topics: HashMap::new(),
            truncated: false,
        }
    }

    /// Counts of the bag as [`BagWriter::finish`] reports them.
    pub fn summary(&self) -> BagSummary {
        let m = &self.metadata;
        BagSummary {
            dir: self.dir.clone(),
            mcap_path: self
                .files
                .first()
                .map(|f| f.path.clone())
                .unwrap_or_default(),
            metadata: m.clone(),
            topics: self
                .topics
                .iter()
                .map(|t| crate::TopicSummary {
                    name: t.name.clone(),
                    type_name: t.type_name.clone(),
                    message_count: t.message_count,
                    dropped: t.dropped,
                })
                .collect(),
            message_count: m.message_count,
            start_ns: m.starting_time_ns,
            end_ns: m.starting_time_ns + m.duration_ns,
            chunk_count: self.files.iter().map(|f| f.chunk_count).sum(),
            dropped_total: m.dropped_total(),
            file_size: self
                .files
                .iter()
                .filter_map(|f| fs::metadata(&f.path).ok())
                .map(|md| md.len())
                .sum(),
        }
    }

    /// The same bag with its single MCAP file read from `path` ([`crate::repair`] reads the
    /// renamed original).
    pub(crate) fn with_file_at(&self, path: PathBuf) -> Self {
        let mut moved = self.clone();
        if let Some(f) = moved.files.first_mut() {
            f.path = path;
        }
        moved.files.truncate(1);
        moved
    }
}

type FileMessages = mcap::io::MessageReader<BufReader<File>>;

/// Iterator over a bag's messages (see [`BagReader::messages`]).
pub struct Messages {
    files: std::vec::IntoIter<(PathBuf, bool)>,
    current: Option<(FileMessages, bool)>,
    topics: HashMap<String, Arc<str>>,
    truncated: bool,
}

impl Messages {
    /// A file without summary ended in a partial record (the tail a killed writer leaves).
    pub fn truncated(&self) -> bool {
        self.truncated
    }
}

impl Iterator for Messages {
    type Item = Result<BagMessage>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            if self.current.is_none() {
                let (path, complete) = self.files.next()?;
                let file = match File::open(&path) {
                    Ok(f) => f,
                    Err(e) => return Some(Err(io_err(&path, e))),
                };
                let options = LinearReaderOptions::default().with_skip_end_magic(!complete);
                self.current = Some((
                    mcap::io::MessageReader::new_with_options(
                        BufReader::with_capacity(256 * 1024, file),
                        options,
                    ),
                    complete,
                ));
            }
            let (reader, complete) = self.current.as_mut().expect("set above");
            match reader.next() {
                Some(Ok(m)) => {
                    let topic = match self.topics.get(&m.channel.topic) {
                        Some(t) => t.clone(),
                        None => {
                            let t: Arc<str> = Arc::from(m.channel.topic.as_str());
                            self.topics.insert(m.channel.topic.clone(), t.clone());
                            t
                        }
                    };
                    return Some(Ok(BagMessage {
                        topic,
                        log_time_ns: m.log_time,
                        publish_time_ns: m.publish_time,
                        sequence: m.sequence,
                        data: m.data.into_owned(),
                    }));
                }
                Some(Err(e)) => {
                    let complete = *complete;
                    self.current = None;
                    if complete {
                        return Some(Err(e.into()));
                    }
                    self.truncated = true;
                }
                None => self.current = None,
            }
        }
    }
}
