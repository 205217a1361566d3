//! [`info`] / [`BagInfo`]: what `pendubot bag info` prints, laid out as `ros2 bag info`.

use crate::reader::{BagReader, MetadataSource, TopicInfo};
use crate::Result;
use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};

/// Summary of a bag for `pendubot bag info`; `Display` lays it out as `ros2 bag info` (Jazzy)
/// does, with QoS, dropped counts and completeness after it. Times are printed in UTC.
#[derive(Debug, Clone, PartialEq)]
pub struct BagInfo {
    pub dir: PathBuf,
    pub files: Vec<String>,
    /// Bytes of all files in the bag directory (as rosbag2 computes it).
    pub bag_size: u64,
    pub storage_identifier: String,
    pub ros_distro: String,
    pub version: u32,
    pub duration_ns: u64,
    pub start_ns: u64,
    pub end_ns: u64,
    pub message_count: u64,
    pub topics: Vec<TopicInfo>,
    pub dropped_total: u64,
    pub custom_data: BTreeMap<String, String>,
    pub source: MetadataSource,
    pub complete: bool,
    /// The samples held by each loop topic (joint_states, state_estimate, supervisor/status,
    /// torque_command) found in the bag.
    pub samples: Vec<SampleSpan>,
}

/// Which samples k of a loop topic a bag holds (from the `sample` field, or the stamp k·Ts).
#[derive(Debug, Clone, PartialEq)]
pub struct SampleSpan {
    pub topic: String,
    /// First and last sample index in the bag.
    pub first: u64,
    pub last: u64,
    /// Distinct samples held.
    pub distinct: u64,
    /// Messages that repeat a sample already held.
    pub repeated: u64,
    /// Samples missing between `first` and `last`, and in how many runs.
    pub missing_inside: u64,
    pub gaps: u64,
}

impl SampleSpan {
    /// Samples missing before the first one held (a recorder that joined late).
    pub fn missing_start(&self) -> u64 {
        self.first
    }
}

impl fmt::Display for SampleSpan {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{}: samples {}..{} ({} held)",
            self.topic, self.first, self.last, self.distinct
        )?;
        let mut notes = Vec::new();
        if self.first > 0 {
            notes.push(format!(
                "{} missing at the start (the recorder joined late)",
                self.first
            ));
        }
        if self.missing_inside > 0 {
            notes.push(format!(
                "{} missing in {} gap{}",
                self.missing_inside,
                self.gaps,
                if self.gaps == 1 { "" } else { "s" }
            ));
        }
        if self.repeated > 0 {
            notes.push(format!("{} repeated", self.repeated));
        }
        if notes.is_empty() {
            write!(f, ", none missing")
        } else {
            write!(f, ": {}", notes.join(", "))
        }
    }
}

/// The loop topics `bag info` checks for completeness, by name suffix and type.
const LOOP_TOPICS: [(&str, &str); 4] = [
    ("/joint_states", "sensor_msgs/msg/JointState"),
    ("/state_estimate", "pendubot_msgs/msg/StateEstimate"),
    ("/supervisor/status", "pendubot_msgs/msg/SupervisorStatus"),
    ("/torque_command", "pendubot_msgs/msg/TorqueCommand"),
];

fn stamp_ns(t: &pendubot_msgs::builtin_interfaces::Time) -> i64 {
    i64::from(t.sec) * 1_000_000_000 + i64::from(t.nanosec)
}

/// Scans the loop topics of `reader`: the samples each holds. JointState carries only its
/// stamp k·Ts; Ts comes from a message with a sample field (stamp / sample), else from the
/// smallest step between stamps. Undecodable messages are left out.
pub fn sample_spans(reader: &BagReader) -> Result<Vec<SampleSpan>> {
    use pendubot_msgs::pendubot_msgs::{StateEstimate, SupervisorStatus, TorqueCommand};
    use pendubot_msgs::sensor_msgs::JointState;
    let kind = |name: &str, ty: &str| {
        LOOP_TOPICS
            .iter()
            .position(|(suffix, t)| name.ends_with(suffix) && ty == *t)
    };
    let mut topic_kind: BTreeMap<String, usize> = BTreeMap::new();
    for t in reader.topics() {
        if let Some(k) = kind(&t.name, &t.type_name) {
            topic_kind.insert(t.name.clone(), k);
        }
    }
    if topic_kind.is_empty() {
        return Ok(Vec::new());
    }
    // Per topic: sample indices (Ok) or stamps still to convert (Err).
    let mut samples: BTreeMap<String, Vec<u64>> = BTreeMap::new();
    let mut stamps: BTreeMap<String, Vec<i64>> = BTreeMap::new();
    let mut ts_ns: Option<i64> = None;
    for m in reader.messages() {
        let m = m?;
        let Some(&k) = topic_kind.get(&*m.topic) else {
            continue;
        };
        let with_sample = |stamp: i64, sample: u64, ts: &mut Option<i64>| {
            if sample > 0 && ts.is_none() && stamp > 0 {
                *ts = Some((stamp as f64 / sample as f64).round() as i64);
            }
            sample
        };
        let sample = match k {
            0 => {
                if let Ok(js) = m.decode::<JointState>() {
                    stamps
                        .entry(m.topic.to_string())
                        .or_default()
                        .push(stamp_ns(&js.header.stamp));
                }
                continue;
            }
            1 => m
                .decode::<StateEstimate>()
                .ok()
                .map(|x| with_sample(stamp_ns(&x.header.stamp), x.sample, &mut ts_ns)),
            2 => m
                .decode::<SupervisorStatus>()
                .ok()
                .map(|x| with_sample(stamp_ns(&x.header.stamp), x.sample, &mut ts_ns)),
            _ => m
                .decode::<TorqueCommand>()
                .ok()
                .map(|x| with_sample(stamp_ns(&x.header.stamp), x.sample, &mut ts_ns)),
        };
        if let Some(s) = sample {
            samples.entry(m.topic.to_string()).or_default().push(s);
        }
    }
    for (topic, mut st) in stamps {
        st.sort_unstable();
        let ts = ts_ns
            .or_else(|| st.windows(2).map(|w| w[1] - w[0]).filter(|&d| d > 0).min())
            .filter(|&t| t > 0);
        let Some(ts) = ts else {
            // One stamp only: sample 0 if it is at t = 0.
            if st.iter().all(|&s| s == 0) {
                samples.insert(topic, vec![0; st.len()]);
            }
            continue;
        };
        samples.insert(
            topic,
            st.iter()
                .map(|&s| ((s.max(0) + ts / 2) / ts) as u64)
                .collect(),
        );
    }
    let mut out = Vec::new();
    for (topic, mut s) in samples {
        if s.is_empty() {
            continue;
        }
        let total = s.len() as u64;
        s.sort_unstable();
        s.dedup();
        let (first, last) = (s[0], s[s.len() - 1]);
        let mut gaps = 0;
        let mut missing_inside = 0;
        for w in s.windows(2) {
            if w[1] > w[0] + 1 {
                gaps += 1;
                missing_inside += w[1] - w[0] - 1;
            }
        }
        out.push(SampleSpan {
            topic,
            first,
            last,
            distinct: s.len() as u64,
            repeated: total - s.len() as u64,
            missing_inside,
            gaps,
        });
    }
    Ok(out)
}

/// Info of the bag in `dir` (see [`BagReader::open`]).
pub fn info(dir: &Path) -> Result<BagInfo> {
    let reader = BagReader::open(dir)?;
    let mut info = reader.info();
    info.samples = sample_spans(&reader)?;
    Ok(info)
}

/// rosbag2's `format_file_size`.
fn format_size(bytes: u64) -> String {
    const UNITS: [&str; 5] = ["B", "KiB", "MiB", "GiB", "TiB"];
    let mut size = bytes as f64;
    let mut i = 0;
    while size >= 1024.0 && i < 4 {
        size /= 1024.0;
        i += 1;
    }
    if i == 0 {
        format!("{size:.0} {}", UNITS[i])
    } else {
        format!("{size:.1} {}", UNITS[i])
    }
}

/// `sec.nnnnnnnnn`.
fn format_secs(ns: u64) -> String {
    format!("{}.{:09}", ns / 1_000_000_000, ns % 1_000_000_000)
}

/// rosbag2's `format_time_point` (`%b %e %Y %H:%M:%S.nnnnnnnnn (sec.nnnnnnnnn)`), in UTC.
fn format_time(ns: u64) -> String {
    const MONTHS: [&str; 12] = [
        "Jan", "Feb", "Mar", "Apr", "May", "Jun", "Jul", "Aug", "Sep", "Oct", "Nov", "Dec",
    ];
    let secs = ns / 1_000_000_000;
    let days = (secs / 86_400) as i64;
    let rem = secs % 86_400;
    // Civil date from days since 1970-01-01 (H. Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!(
        "{} {:>2} {} {:02}:{:02}:{:02}.{:09} ({})",
        MONTHS[(month - 1) as usize],
        day,
        year,
        rem / 3600,
        rem % 3600 / 60,
        rem % 60,
        ns % 1_000_000_000,
        format_secs(ns)
    )
}

impl fmt::Display for BagInfo {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        const INDENT: &str = "                   "; // 19 columns, as ros2 bag info
        writeln!(f)?;
        write!(f, "Files:             ")?;
        if self.files.is_empty() {
            writeln!(f)?;
        }
        for (i, p) in self.files.iter().enumerate() {
            if i > 0 {
                write!(f, "{INDENT}")?;
            }
            writeln!(f, "{p}")?;
        }
        writeln!(f, "Bag size:          {}", format_size(self.bag_size))?;
        writeln!(f, "Storage id:        {}", self.storage_identifier)?;
        let distro = if self.ros_distro.is_empty() {
            "unknown"
        } else {
            &self.ros_distro
        };
        writeln!(f, "ROS Distro:        {distro}")?;
        writeln!(f, "Duration:          {}s", format_secs(self.duration_ns))?;
        writeln!(f, "Start:             {}", format_time(self.start_ns))?;
        writeln!(f, "End:               {}", format_time(self.end_ns))?;
        writeln!(f, "Messages:          {}", self.message_count)?;
        write!(f, "Topic information: ")?;
        if self.topics.is_empty() {
            writeln!(f)?;
        }
        for (i, t) in self.topics.iter().enumerate() {
            if i > 0 {
                write!(f, "{INDENT}")?;
            }
            writeln!(
                f,
                "Topic: {} | Type: {} | Count: {} | Serialization Format: {}",
                t.name, t.type_name, t.message_count, t.serialization_format
            )?;
        }
        writeln!(f, "Service:           0")?;
        writeln!(f, "Service information: ")?;
        write!(f, "QoS information:   ")?;
        if self.topics.is_empty() {
            writeln!(f)?;
        }
        for (i, t) in self.topics.iter().enumerate() {
            if i > 0 {
                write!(f, "{INDENT}")?;
            }
            writeln!(f, "Topic: {} | QoS: {}", t.name, t.qos_description())?;
        }
        write!(f, "Dropped messages:  {}", self.dropped_total)?;
        let per_topic: Vec<String> = self
            .topics
            .iter()
            .filter(|t| t.dropped > 0)
            .map(|t| format!("{}: {}", t.name, t.dropped))
            .collect();
        if !per_topic.is_empty() {
            write!(f, " ({})", per_topic.join(", "))?;
        }
        // Drops count only what was lost after a writer matched: a late recorder is not "0".
        if let Some(late) = self
            .samples
            .iter()
            .map(|s| s.first)
            .max()
            .filter(|&m| m > 0)
        {
            write!(
                f,
                "; but up to {late} loop samples before the recorder joined are missing"
            )?;
        }
        writeln!(f)?;
        if !self.samples.is_empty() {
            write!(f, "Loop samples:      ")?;
            for (i, s) in self.samples.iter().enumerate() {
                if i > 0 {
                    write!(f, "{INDENT}")?;
                }
                writeln!(f, "{s}")?;
            }
        }
        writeln!(
            f,
            "Metadata:          version {} ({})",
            self.version,
            match self.source {
                MetadataSource::MetadataYaml => "metadata.yaml",
                MetadataSource::McapSummary => "no metadata.yaml: from the MCAP summary",
                MetadataSource::Scan => "no metadata.yaml: from a scan of the MCAP file",
            }
        )?;
        if !self.complete {
            writeln!(
                f,
                "Complete:          no: the recorder did not finish; counts are the messages of \
                 its closed chunks (`pendubot bag repair` completes the bag)"
            )?;
        }
        Ok(())
    }
}

impl BagReader {
    /// The `bag info` view from the metadata ([`info`] adds the loop samples, a scan).
    pub fn info(&self) -> BagInfo {
        let m = &self.metadata();
        BagInfo {
            dir: self.dir().to_path_buf(),
            files: m.relative_file_paths.clone(),
            bag_size: self.bag_size(),
            storage_identifier: m.storage_identifier.clone(),
            ros_distro: m.ros_distro.clone(),
            version: m.version,
            duration_ns: m.duration_ns,
            start_ns: m.starting_time_ns,
            end_ns: m.starting_time_ns + m.duration_ns,
            message_count: m.message_count,
            topics: self.topics().to_vec(),
            dropped_total: m.dropped_total(),
            custom_data: m.custom_data.clone(),
            source: self.source(),
            complete: self.is_complete(),
            samples: Vec::new(),
        }
    }
}
