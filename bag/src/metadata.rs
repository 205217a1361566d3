//! `metadata.yaml` (`rosbag2_bagfile_information`) and the same mapping serialized into the
//! MCAP file's `rosbag2` metadata record.
//!
//! We write **version 8** (see [`METADATA_VERSION`]); the reader accepts versions 1–9.

use crate::qos::{offered_qos_yaml, parse_offered_qos_value, Qos};
use crate::{io_err, BagError, Result};
use serde_yaml::Value;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::fs::{self, File};
use std::io::Write as _;
use std::path::Path;

/// The metadata version written.
///
/// Version 8 is the newest that both Humble (writes 5) and Jazzy (writes 9) read:
/// * Humble's `rosbag2_storage` decoder has no upper version check; from version 4 it reads
///   `offered_qos_profiles` as a *string*, from 5 `files`, and ignores the keys added later
///   (`custom_data` 6, `type_description_hash` 7, `ros_distro` 8). Version 9 breaks it: the
///   profiles become a YAML list, which yaml-cpp will not convert to a string.
/// * Jazzy reads 8 fully: the string profiles (integer enums, auto-detected), `custom_data`,
///   `type_description_hash` (required from 7 on) and `ros_distro`.
/// * rosbags reads versions up to 9 and itself writes 8 or 9.
pub const METADATA_VERSION: u32 = 8;

/// Key prefix of the per-topic dropped-message counts in `custom_data`
/// (`pendubot.dropped:/ns/topic: "3"`).
pub const DROPPED_KEY_PREFIX: &str = "pendubot.dropped:";
/// `custom_data` key of the total of dropped messages.
pub const DROPPED_TOTAL_KEY: &str = "pendubot.dropped_total";

/// One topic of `topics_with_message_count`.
#[derive(Debug, Clone, PartialEq)]
pub struct TopicMetadata {
    /// Absolute topic name.
    pub name: String,
    /// `pkg/msg/Type`.
    pub type_name: String,
    /// `cdr`.
    pub serialization_format: String,
    pub offered_qos_profiles: Vec<Qos>,
    /// `RIHS01_…` or empty.
    pub type_description_hash: String,
    pub message_count: u64,
}

/// One entry of `files`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FileInformation {
    /// Relative to the bag directory.
    pub path: String,
    pub starting_time_ns: u64,
    pub duration_ns: u64,
    pub message_count: u64,
}

/// The content of `metadata.yaml`.
#[derive(Debug, Clone, PartialEq)]
pub struct BagMetadata {
    pub version: u32,
    pub storage_identifier: String,
    /// Last minus first message log time.
    pub duration_ns: u64,
    /// First message log time (ns since the epoch of the recording clock).
    pub starting_time_ns: u64,
    pub message_count: u64,
    pub topics: Vec<TopicMetadata>,
    pub compression_format: String,
    pub compression_mode: String,
    pub relative_file_paths: Vec<String>,
    pub files: Vec<FileInformation>,
    pub custom_data: BTreeMap<String, String>,
    pub ros_distro: String,
}

/// A YAML double-quoted scalar (JSON string syntax is valid YAML 1.2 and yaml-cpp 0.6+).
fn q(s: &str) -> String {
    serde_json::to_string(s).expect("strings serialize")
}

impl BagMetadata {
    /// The document of `metadata.yaml`: the mapping under `rosbag2_bagfile_information`, in
    /// the key order rosbag2 writes.
    pub fn to_yaml(&self) -> String {
        let mut out = String::from("rosbag2_bagfile_information:\n");
        self.write_mapping(&mut out, "  ");
        out
    }

    /// The mapping alone (no root key), as rosbag2 stores it in the MCAP `rosbag2` metadata
    /// record under `serialized_metadata` (Jazzy: `YAML::Dump(encode(metadata))`).
    pub fn to_serialized_yaml(&self) -> String {
        let mut out = String::new();
        self.write_mapping(&mut out, "");
        out
    }

    fn write_mapping(&self, o: &mut String, i: &str) {
        let _ = writeln!(o, "{i}version: {}", self.version);
        let _ = writeln!(o, "{i}storage_identifier: {}", q(&self.storage_identifier));
        let _ = writeln!(o, "{i}duration:\n{i}  nanoseconds: {}", self.duration_ns);
        let _ = writeln!(
            o,
            "{i}starting_time:\n{i}  nanoseconds_since_epoch: {}",
            self.starting_time_ns
        );
        let _ = writeln!(o, "{i}message_count: {}", self.message_count);
        if self.topics.is_empty() {
            let _ = writeln!(o, "{i}topics_with_message_count: []");
        } else {
            let _ = writeln!(o, "{i}topics_with_message_count:");
            for t in &self.topics {
                let _ = writeln!(o, "{i}  - topic_metadata:");
                let _ = writeln!(o, "{i}      name: {}", q(&t.name));
                let _ = writeln!(o, "{i}      type: {}", q(&t.type_name));
                let _ = writeln!(
                    o,
                    "{i}      serialization_format: {}",
                    q(&t.serialization_format)
                );
                let _ = writeln!(
                    o,
                    "{i}      offered_qos_profiles: {}",
                    q(&offered_qos_yaml(&t.offered_qos_profiles))
                );
                let _ = writeln!(
                    o,
                    "{i}      type_description_hash: {}",
                    q(&t.type_description_hash)
                );
                let _ = writeln!(o, "{i}    message_count: {}", t.message_count);
            }
        }
        let _ = writeln!(o, "{i}compression_format: {}", q(&self.compression_format));
        let _ = writeln!(o, "{i}compression_mode: {}", q(&self.compression_mode));
        if self.relative_file_paths.is_empty() {
            let _ = writeln!(o, "{i}relative_file_paths: []");
        } else {
            let _ = writeln!(o, "{i}relative_file_paths:");
            for p in &self.relative_file_paths {
                let _ = writeln!(o, "{i}  - {}", q(p));
            }
        }
        if self.files.is_empty() {
            let _ = writeln!(o, "{i}files: []");
        } else {
            let _ = writeln!(o, "{i}files:");
            for f in &self.files {
                let _ = writeln!(o, "{i}  - path: {}", q(&f.path));
                let _ = writeln!(
                    o,
                    "{i}    starting_time:\n{i}      nanoseconds_since_epoch: {}",
                    f.starting_time_ns
                );
                let _ = writeln!(
                    o,
                    "{i}    duration:\n{i}      nanoseconds: {}",
                    f.duration_ns
                );
                let _ = writeln!(o, "{i}    message_count: {}", f.message_count);
            }
        }
        if self.custom_data.is_empty() {
            // What yaml-cpp writes for an empty map; every reader takes it as "none".
            let _ = writeln!(o, "{i}custom_data: ~");
        } else {
            let _ = writeln!(o, "{i}custom_data:");
            for (k, v) in &self.custom_data {
                let _ = writeln!(o, "{i}  {}: {}", q(k), q(v));
            }
        }
        let _ = writeln!(o, "{i}ros_distro: {}", q(&self.ros_distro));
    }

    /// Parses `metadata.yaml` (with the `rosbag2_bagfile_information` root) or a serialized
    /// mapping without it. Accepts versions 1–9 (fields missing in old versions default).
    pub fn from_yaml(text: &str) -> Result<Self> {
        let doc: Value =
            serde_yaml::from_str(text).map_err(|e| BagError::Metadata(format!("not YAML: {e}")))?;
        let m = doc.get("rosbag2_bagfile_information").unwrap_or(&doc);
        let err = |what: &str| BagError::Metadata(what.to_string());
        let u64_at = |v: &Value, path: &[&str]| -> Result<u64> {
            let mut cur = v;
            for p in path {
                cur = cur
                    .get(*p)
                    .ok_or_else(|| err(&format!("missing {}", path.join("."))))?;
            }
            cur.as_u64()
                .ok_or_else(|| err(&format!("{}: expected an unsigned integer", path.join("."))))
        };
        let str_at = |v: &Value, key: &str| -> Result<String> {
            match v.get(key) {
                Some(Value::String(s)) => Ok(s.clone()),
                Some(Value::Null) | None => Ok(String::new()),
                Some(Value::Number(n)) => Ok(n.to_string()),
                Some(Value::Bool(b)) => Ok(b.to_string()),
                Some(other) => Err(err(&format!("{key}: expected a string, got {other:?}"))),
            }
        };
        let version = u64_at(m, &["version"])? as u32;
        if !(1..=9).contains(&version) {
            return Err(err(&format!(
                "version {version} is not supported (1 to 9 are)"
            )));
        }
        let mut topics = Vec::new();
        match m.get("topics_with_message_count") {
            Some(Value::Sequence(items)) => {
                for t in items {
                    let tm = t
                        .get("topic_metadata")
                        .ok_or_else(|| err("topic without topic_metadata"))?;
                    topics.push(TopicMetadata {
                        name: str_at(tm, "name")?,
                        type_name: str_at(tm, "type")?,
                        serialization_format: str_at(tm, "serialization_format")?,
                        offered_qos_profiles: match tm.get("offered_qos_profiles") {
                            Some(v) => parse_offered_qos_value(v)?,
                            None => Vec::new(),
                        },
                        type_description_hash: str_at(tm, "type_description_hash")?,
                        message_count: u64_at(t, &["message_count"])?,
                    });
                }
            }
            Some(Value::Null) | None => {}
            Some(_) => return Err(err("topics_with_message_count: expected a list")),
        }
        let relative_file_paths = match m.get("relative_file_paths") {
            Some(Value::Sequence(items)) => items
                .iter()
                .map(|v| {
                    v.as_str()
                        .map(str::to_string)
                        .ok_or_else(|| err("relative_file_paths: expected strings"))
                })
                .collect::<Result<Vec<_>>>()?,
            Some(Value::Null) | None => Vec::new(),
            Some(_) => return Err(err("relative_file_paths: expected a list")),
        };
        let mut files = Vec::new();
        if let Some(Value::Sequence(items)) = m.get("files") {
            for f in items {
                files.push(FileInformation {
                    path: str_at(f, "path")?,
                    starting_time_ns: u64_at(f, &["starting_time", "nanoseconds_since_epoch"])?,
                    duration_ns: u64_at(f, &["duration", "nanoseconds"])?,
                    message_count: u64_at(f, &["message_count"])?,
                });
            }
        }
        let mut custom_data = BTreeMap::new();
        if let Some(Value::Mapping(map)) = m.get("custom_data") {
            for (k, v) in map {
                let key = match k {
                    Value::String(s) => s.clone(),
                    other => serde_yaml::to_string(other)
                        .unwrap_or_default()
                        .trim()
                        .to_string(),
                };
                let value = match v {
                    Value::String(s) => s.clone(),
                    Value::Null => String::new(),
                    other => serde_yaml::to_string(other)
                        .unwrap_or_default()
                        .trim()
                        .to_string(),
                };
                custom_data.insert(key, value);
            }
        }
        Ok(Self {
            version,
            storage_identifier: str_at(m, "storage_identifier")?,
            duration_ns: u64_at(m, &["duration", "nanoseconds"])?,
            starting_time_ns: u64_at(m, &["starting_time", "nanoseconds_since_epoch"])?,
            message_count: u64_at(m, &["message_count"])?,
            topics,
            compression_format: str_at(m, "compression_format")?,
            compression_mode: str_at(m, "compression_mode")?,
            relative_file_paths,
            files,
            custom_data,
            ros_distro: str_at(m, "ros_distro")?,
        })
    }

    /// Dropped-message count of `topic` recorded in `custom_data` (0 if none).
    pub fn dropped(&self, topic: &str) -> u64 {
        self.custom_data
            .get(&format!("{DROPPED_KEY_PREFIX}{topic}"))
            .and_then(|v| v.trim().parse().ok())
            .unwrap_or(0)
    }

    /// Total dropped-message count recorded in `custom_data` (0 if none).
    pub fn dropped_total(&self) -> u64 {
        self.custom_data
            .get(DROPPED_TOTAL_KEY)
            .and_then(|v| v.trim().parse().ok())
            .unwrap_or_else(|| self.topics.iter().map(|t| self.dropped(&t.name)).sum())
    }
}

/// Writes `dir/metadata.yaml` atomically (temporary file, fsync, rename, fsync of the
/// directory), always as version [`METADATA_VERSION`] (the form this module emits).
pub(crate) fn write_metadata_yaml(dir: &Path, metadata: &BagMetadata) -> Result<()> {
    let metadata = BagMetadata {
        version: METADATA_VERSION,
        ..metadata.clone()
    };
    let path = dir.join("metadata.yaml");
    let tmp = dir.join(".metadata.yaml.tmp");
    {
        let mut f = File::create(&tmp).map_err(|e| io_err(&tmp, e))?;
        f.write_all(metadata.to_yaml().as_bytes())
            .map_err(|e| io_err(&tmp, e))?;
        f.sync_all().map_err(|e| io_err(&tmp, e))?;
    }
    fs::rename(&tmp, &path).map_err(|e| io_err(&path, e))?;
    if let Ok(d) = File::open(dir) {
        let _ = d.sync_all();
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> BagMetadata {
        BagMetadata {
            version: METADATA_VERSION,
            storage_identifier: "mcap".into(),
            duration_ns: 1_500,
            starting_time_ns: 1_000_000_000,
            message_count: 3,
            topics: vec![TopicMetadata {
                name: "/pendubot/joint_states".into(),
                type_name: "sensor_msgs/msg/JointState".into(),
                serialization_format: "cdr".into(),
                offered_qos_profiles: vec![Qos::keep_last(4).best_effort()],
                type_description_hash: String::new(),
                message_count: 3,
            }],
            compression_format: String::new(),
            compression_mode: String::new(),
            relative_file_paths: vec!["run_0.mcap".into()],
            files: vec![FileInformation {
                path: "run_0.mcap".into(),
                starting_time_ns: 1_000_000_000,
                duration_ns: 1_500,
                message_count: 3,
            }],
            custom_data: [(
                format!("{DROPPED_KEY_PREFIX}/pendubot/joint_states"),
                "2".to_string(),
            )]
            .into_iter()
            .collect(),
            ros_distro: "jazzy".into(),
        }
    }

    #[test]
    fn round_trip() {
        let m = sample();
        assert_eq!(BagMetadata::from_yaml(&m.to_yaml()).unwrap(), m);
        assert_eq!(BagMetadata::from_yaml(&m.to_serialized_yaml()).unwrap(), m);
        assert_eq!(m.dropped("/pendubot/joint_states"), 2);
        assert_eq!(m.dropped_total(), 2);
        let mut empty = m.clone();
        empty.custom_data.clear();
        empty.topics.clear();
        empty.files.clear();
        assert!(empty.to_yaml().contains("custom_data: ~\n"));
        assert_eq!(BagMetadata::from_yaml(&empty.to_yaml()).unwrap(), empty);
    }

    #[test]
    fn reads_a_jazzy_v9_file() {
        // Shape of a `ros2 bag record` metadata.yaml on Jazzy (version 9, QoS as a list).
        let text = r#"rosbag2_bagfile_information:
  version: 9
  storage_identifier: mcap
  duration:
    nanoseconds: 2000000000
  starting_time:
    nanoseconds_since_epoch: 1700000000000000000
  message_count: 20
  topics_with_message_count:
    - topic_metadata:
        name: /chatter
        type: std_msgs/msg/String
        serialization_format: cdr
        offered_qos_profiles:
          - history: unknown
            depth: 0
            reliability: reliable
            durability: volatile
            deadline:
              sec: 9223372036
              nsec: 854775807
            lifespan:
              sec: 9223372036
              nsec: 854775807
            liveliness: automatic
            liveliness_lease_duration:
              sec: 9223372036
              nsec: 854775807
            avoid_ros_namespace_conventions: false
        type_description_hash: RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18
      message_count: 20
  compression_format: ""
  compression_mode: ""
  relative_file_paths:
    - b_0.mcap
  files:
    - path: b_0.mcap
      starting_time:
        nanoseconds_since_epoch: 1700000000000000000
      duration:
        nanoseconds: 2000000000
      message_count: 20
  custom_data: ~
  ros_distro: jazzy
"#;
        let m = BagMetadata::from_yaml(text).unwrap();
        assert_eq!(m.version, 9);
        assert_eq!(m.topics[0].offered_qos_profiles[0].depth, 0);
        assert!(m.topics[0].type_description_hash.starts_with("RIHS01_"));
        assert!(m.custom_data.is_empty());
        assert_eq!(m.ros_distro, "jazzy");
    }
}
