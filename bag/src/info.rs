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
}

/// Info of the bag in `dir` (see [`BagReader::open`]).
pub fn info(dir: &Path) -> Result<BagInfo> {
    Ok(BagReader::open(dir)?.info())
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
        writeln!(f)?;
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
    /// The `bag info` view.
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
        }
    }
}
