//! [`repair`]: completes a bag whose recorder was killed.

use crate::metadata::DROPPED_KEY_PREFIX;
use crate::reader::{BagReader, MetadataSource};
use crate::writer::{BagSummary, BagWriter, WriterOptions};
use crate::{io_err, BagError, Result};
use std::collections::HashMap;
use std::fs;
use std::path::Path;

/// Completes a bag whose recorder did not finish: a missing `metadata.yaml` is written from
/// the MCAP summary; a truncated MCAP file (no summary) is renamed to `<name>.truncated` and
/// its readable messages (all closed chunks) are rewritten into a complete `<name>` with the
/// same topics, then `metadata.yaml` is written. Returns `None` if the bag was complete.
///
/// Dropped-message counts and custom data of a truncated file are lost (they are written at
/// finish); `custom_data` gets `pendubot.repaired`.
pub fn repair(dir: &Path) -> Result<Option<BagSummary>> {
    let reader = BagReader::open(dir)?;
    if reader.is_complete() && reader.source() == MetadataSource::MetadataYaml {
        return Ok(None);
    }
    if reader.is_complete() {
        // Killed between the MCAP summary and metadata.yaml: the summary and the embedded
        // `rosbag2` record have everything.
        crate::metadata::write_metadata_yaml(dir, reader.metadata())?;
        let m = BagReader::open(dir)?;
        return Ok(Some(m.summary()));
    }
    let files = reader.files();
    if files.len() != 1 {
        return Err(BagError::Repair(format!(
            "{}: {} MCAP files; only single-file bags are repaired",
            dir.display(),
            files.len()
        )));
    }
    let original = files[0].clone();
    let file_name = original
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .ok_or_else(|| BagError::Repair("MCAP file without a name".into()))?;
    let moved = dir.join(format!("{file_name}.truncated"));
    if moved.exists() {
        return Err(BagError::Repair(format!(
            "{} exists already",
            moved.display()
        )));
    }
    let yaml = dir.join("metadata.yaml");
    if yaml.exists() {
        let _ = fs::remove_file(&yaml);
    }
    fs::rename(&original, &moved).map_err(|e| io_err(&moved, e))?;
    let source = reader.with_file_at(moved.clone());
    let mut custom_data = source.metadata().custom_data.clone();
    custom_data.insert(
        "pendubot.repaired".into(),
        format!(
            "rewritten from {}, truncated: the messages of its closed chunks",
            moved.file_name().unwrap_or_default().to_string_lossy()
        ),
    );
    let options = WriterOptions {
        ros_distro: Some(source.metadata().ros_distro.clone()),
        custom_data,
        ..WriterOptions::default()
    };
    let mut writer = BagWriter::create_file(dir, file_name, options)?;
    let mut ids = HashMap::new();
    for t in source.topics() {
        let id = writer.add_topic_with_hash(
            &t.name,
            &t.type_name,
            t.schema_text.as_deref().unwrap_or(""),
            &t.qos,
            &t.type_description_hash,
        )?;
        ids.insert(t.name.clone(), id);
        let dropped = source
            .metadata()
            .custom_data
            .get(&format!("{DROPPED_KEY_PREFIX}{}", t.name))
            .and_then(|v| v.parse().ok())
            .unwrap_or(0);
        writer.note_dropped(id, dropped);
    }
    for m in source.messages() {
        let m = m?;
        let id = *ids
            .get(&*m.topic)
            .ok_or_else(|| BagError::Repair(format!("message on unknown topic {}", m.topic)))?;
        writer.write(id, m.log_time_ns, m.publish_time_ns, &m.data)?;
    }
    writer.finish().map(Some)
}
