//! rosbag2-compatible MCAP bags without ROS.
//!
//! A bag is a directory with `metadata.yaml` and one MCAP file `<dirname>_0.mcap` in the
//! `ros2` profile: schemas `pkg/msg/Type` in the `ros2msg` encoding (our
//! [`RosMessage::schema_text`]), channels with `cdr` messages and the metadata
//! `offered_qos_profiles` / `topic_type_hash` (RIHS01, computed from the definitions by
//! [`pendubot_msgs::type_hash`]), messages as on the wire (4-byte encapsulation
//! header, then CDR), chunked and indexed, a summary with statistics, and a `rosbag2` metadata
//! record holding the serialized metadata. See `shared/notes/rosbag2-mcap.md`.
//!
//! * [`BagWriter`]: crash tolerant (chunks closed by size and log time and pushed to the OS at
//!   once; a SIGKILL loses only the open chunk), dropped-message counts in `custom_data`,
//!   `metadata.yaml` version [`METADATA_VERSION`] (read by Humble and Jazzy alike).
//! * [`BagReader`]: topics (name, type, QoS, count) and messages; also reads a bag whose
//!   recorder was killed (no `metadata.yaml`, no summary), and [`repair`] completes one.
//! * [`info`] / [`BagInfo`]: what `pendubot bag info` prints, laid out as `ros2 bag info`.

mod info;
pub mod metadata;
pub mod qos;
mod reader;
mod repair;
mod writer;

pub use info::{info, sample_spans, BagInfo, SampleSpan};
pub use metadata::{BagMetadata, FileInformation, TopicMetadata, METADATA_VERSION};
pub use qos::{offered_qos_yaml, parse_offered_qos, Qos};
pub use reader::{BagMessage, BagReader, Messages, MetadataSource, TopicInfo};
pub use repair::repair;
pub use writer::{
    ros_distro_from_env, BagSummary, BagWriter, TopicId, TopicSummary, WriterOptions,
    DEFAULT_ROS_DISTRO,
};

/// Chunk compression of [`WriterOptions::compression`] (variants with the `zstd`/`lz4`
/// features).
pub use mcap::Compression;

use pendubot_msgs::RosMessage;
use std::path::{Path, PathBuf};

/// Encapsulation header of little-endian plain CDR (representation CDR_LE, options 0), as
/// RustDDS and rmw put it before every serialized message.
pub const CDR_LE_HEADER: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

#[derive(Debug, thiserror::Error)]
pub enum BagError {
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{}: not a usable bag directory name", .0.display())]
    InvalidPath(PathBuf),
    #[error("bag directory {} exists and is not empty", .0.display())]
    DirNotEmpty(PathBuf),
    #[error("{}: no metadata.yaml and no .mcap file", .0.display())]
    NotABag(PathBuf),
    #[error("MCAP: {0}")]
    Mcap(#[from] mcap::McapError),
    #[error("CDR: {0}")]
    Cdr(String),
    #[error("topic: {0}")]
    InvalidTopic(String),
    #[error("unknown topic id {0}")]
    UnknownTopic(u16),
    #[error("message on {topic}: {reason}")]
    BadMessage { topic: String, reason: String },
    #[error("metadata.yaml: {0}")]
    Metadata(String),
    #[error("QoS: {0}")]
    Qos(String),
    #[error("repair: {0}")]
    Repair(String),
}

pub type Result<T> = std::result::Result<T, BagError>;

pub(crate) fn io_err(path: &Path, source: std::io::Error) -> BagError {
    BagError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// `msg` as our DDS layer sends it: [`CDR_LE_HEADER`], then `cdr_encoding` little endian
/// (RustDDS 0.15's `CDRSerializerAdapter<_, LittleEndian>`; the serializer aligns relative to
/// its own start, i.e. to the first byte after the header).
pub fn to_cdr<M: serde::Serialize>(msg: &M) -> Result<Vec<u8>> {
    let mut out = Vec::with_capacity(64);
    out.extend_from_slice(&CDR_LE_HEADER);
    cdr_encoding::to_writer::<M, byteorder::LittleEndian, _>(&mut out, msg)
        .map_err(|e| BagError::Cdr(e.to_string()))?;
    Ok(out)
}

/// Decodes wire bytes (encapsulation header, then CDR; little or big endian).
pub fn from_cdr<M: RosMessage>(bytes: &[u8]) -> Result<M> {
    if bytes.len() < 4 || bytes[0] != 0 {
        return Err(BagError::Cdr("no CDR encapsulation header".into()));
    }
    let body = &bytes[4..];
    let (msg, _used) = match bytes[1] {
        0x01 => cdr_encoding::from_bytes::<M, byteorder::LittleEndian>(body),
        0x00 => cdr_encoding::from_bytes::<M, byteorder::BigEndian>(body),
        other => {
            return Err(BagError::Cdr(format!(
                "representation 00 {other:02x} is not plain CDR"
            )))
        }
    }
    .map_err(|e| BagError::Cdr(e.to_string()))?;
    Ok(msg)
}
