//! Write a bag of our message types, read it back with our reader, with the `mcap` crate's
//! own summary reader, and with independent Python readers (tests/read_bag.py).

mod common;

use common::*;
use pendubot_bag::{
    BagError, BagReader, BagWriter, MetadataSource, Qos, WriterOptions, METADATA_VERSION,
};
use pendubot_msgs::pendubot_msgs::{Jump, SupervisorStatus};
use pendubot_msgs::sensor_msgs::JointState;
use pendubot_msgs::RosMessage;

/// `ros2 topic info --verbose` of a ROS 2 Jazzy `joint_states` publisher.
const JAZZY_JOINT_STATE_HASH: &str =
    "RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e";

fn options() -> WriterOptions {
    WriterOptions {
        ros_distro: Some("jazzy".into()),
        ..WriterOptions::default()
    }
}

#[test]
fn write_and_read_back() {
    let dir = fresh_dir("roundtrip");
    let fx = write_fixture(&dir, 1500, options());
    let s = &fx.summary;
    assert_eq!(s.message_count, fx.written.len() as u64);
    assert_eq!(s.mcap_path, dir.join("roundtrip_0.mcap"));
    assert!(dir.join("metadata.yaml").is_file());
    assert!(s.chunk_count >= 2, "chunks: {}", s.chunk_count);
    assert_eq!(s.dropped_total, 3);

    let r = BagReader::open(&dir).unwrap();
    assert_eq!(r.source(), MetadataSource::MetadataYaml);
    assert!(r.is_complete());
    let m = r.metadata();
    assert_eq!(m.version, METADATA_VERSION);
    assert_eq!(m.storage_identifier, "mcap");
    assert_eq!(m.message_count, fx.written.len() as u64);
    let start = fx.written.iter().map(|w| w.log_time).min().unwrap();
    let end = fx.written.iter().map(|w| w.log_time).max().unwrap();
    assert_eq!((m.starting_time_ns, m.duration_ns), (start, end - start));
    assert_eq!(m.ros_distro, "jazzy");

    let names: Vec<&str> = r.topics().iter().map(|t| t.name.as_str()).collect();
    assert_eq!(names, [JOINT_STATES, STATUS, JUMPS, DISTURBANCE_ACK]);
    let count = |topic: &str| fx.written.iter().filter(|w| w.topic == topic).count() as u64;
    for t in r.topics() {
        assert_eq!(t.message_count, count(&t.name), "{}", t.name);
        assert_eq!(t.serialization_format, "cdr");
        assert_eq!(t.schema_encoding, "ros2msg");
        assert_eq!(t.qos.len(), 1);
    }
    let js = r.topic(JOINT_STATES).unwrap();
    assert_eq!(js.type_name, "sensor_msgs/msg/JointState");
    assert_eq!(
        js.schema_text.as_deref(),
        Some(JointState::schema_text().as_str())
    );
    assert_eq!(js.qos_description(), LOOP_QOS);
    assert_eq!(js.dropped, 3);
    let jumps = r.topic(JUMPS).unwrap();
    assert_eq!(jumps.qos[0], Qos::keep_last(100).transient_local());
    assert_eq!(jumps.message_count, 5);
    assert_eq!(r.topic(DISTURBANCE_ACK).unwrap().message_count, 0);
    assert_eq!(r.topic(STATUS).unwrap().dropped, 0);

    // Every message: topic, times and bytes as written, and decodable into our types.
    let read: Vec<_> = r.messages().collect::<Result<_, _>>().unwrap();
    assert_eq!(read.len(), fx.written.len());
    for (k, (got, want)) in read.iter().zip(&fx.written).enumerate() {
        assert_eq!(&*got.topic, want.topic, "message {k}");
        assert_eq!(got.log_time_ns, want.log_time, "message {k}");
        assert_eq!(got.publish_time_ns, want.publish_time, "message {k}");
        assert_eq!(got.data, want.bytes, "message {k}");
    }
    let states: Vec<JointState> = read
        .iter()
        .filter(|m| &*m.topic == JOINT_STATES)
        .map(|m| m.decode().unwrap())
        .collect();
    assert_eq!(states.len(), 1500);
    for (k, s) in states.iter().enumerate() {
        assert_eq!(s, &joint_state(k as u64));
    }
    let statuses: Vec<SupervisorStatus> = read
        .iter()
        .filter(|m| &*m.topic == STATUS)
        .map(|m| m.decode().unwrap())
        .collect();
    assert_eq!(statuses[899], status(899));
    assert_eq!(statuses[1200].q, 2);
    let jump_msgs: Vec<Jump> = read
        .iter()
        .filter(|m| &*m.topic == JUMPS)
        .map(|m| m.decode().unwrap())
        .collect();
    assert_eq!(jump_msgs[3], jump(900));

    // The `mcap` crate's own reading of the summary (whole file in memory).
    let bytes = std::fs::read(&s.mcap_path).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().expect("summary");
    let stats = summary.stats.expect("statistics");
    assert_eq!(stats.message_count, fx.written.len() as u64);
    assert_eq!(
        (stats.message_start_time, stats.message_end_time),
        (start, end)
    );
    assert_eq!(stats.channel_count, 4);
    assert_eq!(stats.schema_count, 4);
    assert_eq!(stats.metadata_count, 1);
    assert_eq!(stats.chunk_count as u64, s.chunk_count);
    for (id, ch) in &summary.channels {
        assert_eq!(
            stats.channel_message_counts.get(id).copied().unwrap_or(0),
            count(&ch.topic),
            "{}",
            ch.topic
        );
        assert_eq!(ch.message_encoding, "cdr");
        assert!(ch.metadata["offered_qos_profiles"].starts_with("- history: 1\n"));
        let schema = ch.schema.as_ref().unwrap();
        assert_eq!(schema.encoding, "ros2msg");
        // The RIHS01 hash of the channel's schema, in the channel and in metadata.yaml.
        let hash = &ch.metadata["topic_type_hash"];
        let text = std::str::from_utf8(&schema.data).unwrap();
        assert_eq!(
            hash,
            &pendubot_msgs::type_hash::schema_type_hash(&schema.name, text).unwrap(),
            "{}",
            ch.topic
        );
        let t = m.topics.iter().find(|t| t.name == ch.topic).unwrap();
        assert_eq!(&t.type_description_hash, hash, "{}", ch.topic);
        if schema.name == "sensor_msgs/msg/JointState" {
            assert_eq!(hash, JAZZY_JOINT_STATE_HASH);
        }
    }
    let idx = &summary.metadata_indexes[0];
    assert_eq!(idx.name, "rosbag2");
    let rec = mcap::read::metadata(&bytes, idx).unwrap();
    let embedded =
        pendubot_bag::BagMetadata::from_yaml(&rec.metadata["serialized_metadata"]).unwrap();
    assert_eq!(&embedded, m);
    // Every chunk stays within the configured size.
    for c in &summary.chunk_indexes {
        assert!(c.uncompressed_size <= 256 * 1024, "{}", c.uncompressed_size);
    }
    assert_eq!(
        &bytes[..8],
        mcap::MAGIC,
        "MCAP magic at the start of the file"
    );

    // `bag info`, laid out as `ros2 bag info`.
    let info = pendubot_bag::info(&dir).unwrap();
    let text = info.to_string();
    println!("{text}");
    assert!(text.starts_with("\nFiles:             roundtrip_0.mcap\n"));
    assert!(text.contains("\nStorage id:        mcap\n"));
    assert!(text.contains("\nROS Distro:        jazzy\n"));
    assert!(
        text.contains("\nDuration:          1.499130000s\n"),
        "{text}"
    );
    assert!(
        text.contains(
            "\nStart:             Nov 14 2023 22:13:20.000020000 (1700000000.000020000)\n"
        ),
        "{text}"
    );
    assert!(text.contains(&format!("\nMessages:          {}\n", fx.written.len())));
    assert!(text.contains(
        "\nTopic information: Topic: /pendubot/joint_states | Type: sensor_msgs/msg/JointState | \
         Count: 1500 | Serialization Format: cdr\n"
    ));
    assert!(text.contains(
        "\n                   Topic: /pendubot/supervisor/jumps | Type: pendubot_msgs/msg/Jump | \
         Count: 5 | Serialization Format: cdr\n"
    ));
    assert!(text.contains(
        "\n                   Topic: /pendubot/supervisor/jumps | QoS: reliable, transient_local, keep_last(100)\n"
    ));
    assert!(text.contains("\nDropped messages:  3 (/pendubot/joint_states: 3)\n"));
    assert!(!text.contains("Complete:"));
}

/// Without `ros_distro` in the options a bag claims `$ROS_DISTRO`, or Jazzy; the string API
/// computes the type hash from the schema text, and leaves it empty for a text it cannot read.
#[test]
fn distro_default_and_hash_of_the_string_api() {
    let dir = fresh_dir("distro-default");
    let mut w = BagWriter::create(&dir, WriterOptions::default()).unwrap();
    let q = [Qos::keep_last(4).best_effort()];
    let yaml = pendubot_bag::offered_qos_yaml(&q);
    let js = w
        .add_topic(
            JOINT_STATES,
            &JointState::full_name(),
            &JointState::schema_text(),
            &yaml,
        )
        .unwrap();
    // A definition without its nested types: no hash rather than a wrong one.
    w.add_topic(
        "/partial",
        "sensor_msgs/msg/JointState",
        &JointState::schema_text(),
        &yaml,
    )
    .unwrap();
    w.add_topic("/incomplete", "a/msg/B", "std_msgs/Header header\n", &yaml)
        .unwrap();
    w.write_msg(js, T0, T0, &joint_state(0)).unwrap();
    let s = w.finish().unwrap();
    let env = std::env::var("ROS_DISTRO").unwrap_or_default();
    let want = if env.trim().is_empty() {
        "jazzy"
    } else {
        env.trim()
    };
    assert_eq!(s.metadata.ros_distro, want);
    assert_eq!(pendubot_bag::DEFAULT_ROS_DISTRO, "jazzy");
    let hashes: Vec<(&str, &str)> = s
        .metadata
        .topics
        .iter()
        .map(|t| (t.name.as_str(), t.type_description_hash.as_str()))
        .collect();
    assert_eq!(
        hashes,
        [
            (JOINT_STATES, JAZZY_JOINT_STATE_HASH),
            ("/partial", JAZZY_JOINT_STATE_HASH),
            ("/incomplete", "")
        ]
    );
    let r = BagReader::open(&dir).unwrap();
    assert_eq!(r.metadata().ros_distro, want);
    assert_eq!(
        r.topic(JOINT_STATES).unwrap().type_description_hash,
        JAZZY_JOINT_STATE_HASH
    );
}

#[test]
fn python_readers() {
    let dir = fresh_dir("python");
    let fx = write_fixture(&dir, 1500, options());
    run_python_readers(&dir, &fx.expected);
}

#[test]
fn wire_bytes_match_the_dds_serializer() {
    // The fixture tests' construction (msgs/tests/cdr_fixtures.rs): payload from offset 0,
    // then the encapsulation header prepended.
    let m = status(7);
    let payload = cdr_encoding::to_vec::<_, byteorder::LittleEndian>(&m).unwrap();
    let mut want = vec![0x00, 0x01, 0x00, 0x00];
    want.extend_from_slice(&payload);
    assert_eq!(pendubot_bag::to_cdr(&m).unwrap(), want);
    let js = joint_state(3);
    let payload = cdr_encoding::to_vec::<_, byteorder::LittleEndian>(&js).unwrap();
    assert_eq!(pendubot_bag::to_cdr(&js).unwrap()[4..], payload[..]);
    assert_eq!(
        pendubot_bag::from_cdr::<JointState>(&pendubot_bag::to_cdr(&js).unwrap()).unwrap(),
        js
    );
}

#[test]
fn chunks_close_by_size_and_by_log_time() {
    // By size: 4 KiB chunks.
    let dir = fresh_dir("chunk-size");
    let fx = write_fixture(
        &dir,
        400,
        WriterOptions {
            chunk_size: 4096,
            ..options()
        },
    );
    let bytes = std::fs::read(&fx.summary.mcap_path).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    assert!(
        summary.chunk_indexes.len() > 20,
        "{}",
        summary.chunk_indexes.len()
    );
    // The first chunk also holds the schema and channel records (~9 KB of .msg text here),
    // which are never split; every other chunk stays within the limit.
    for c in &summary.chunk_indexes[1..] {
        assert!(c.uncompressed_size <= 4096, "{}", c.uncompressed_size);
    }

    // By log time: 100 ms chunks at 1 kHz (each sample well below the size limit).
    let dir = fresh_dir("chunk-interval");
    let mut w = BagWriter::create(
        &dir,
        WriterOptions {
            chunk_interval_ns: 100 * MS,
            ..options()
        },
    )
    .unwrap();
    let js = w
        .add_msg_topic::<JointState>(JOINT_STATES, &[Qos::keep_last(4).best_effort()])
        .unwrap();
    for k in 0..1000 {
        w.write_msg(js, T0 + k * MS, T0 + k * MS, &joint_state(k))
            .unwrap();
    }
    // A quiet topic: the timer closes the open chunk.
    assert!(!w.flush_due(T0 + 999 * MS).unwrap());
    assert_eq!(w.durable_message_count(), 900);
    assert!(w.flush_due(T0 + 1000 * MS).unwrap());
    assert_eq!(w.durable_message_count(), 1000);
    let s = w.finish().unwrap();
    assert_eq!(s.chunk_count, 10);
    let bytes = std::fs::read(&s.mcap_path).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    for c in &summary.chunk_indexes {
        assert!(c.message_end_time - c.message_start_time < 100 * MS);
    }
}

#[test]
fn writer_errors() {
    let dir = fresh_dir("errors");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("other"), b"x").unwrap();
    assert!(matches!(
        BagWriter::create(&dir, options()),
        Err(BagError::DirNotEmpty(_))
    ));
    std::fs::remove_file(dir.join("other")).unwrap();
    // An existing empty directory is used.
    let mut w = BagWriter::create(&dir, options()).unwrap();
    let q = [Qos::keep_last(4).best_effort()];
    assert!(w.add_msg_topic::<JointState>("joint_states", &q).is_err());
    let js = w.add_msg_topic::<JointState>(JOINT_STATES, &q).unwrap();
    assert_eq!(w.add_msg_topic::<JointState>(JOINT_STATES, &q).unwrap(), js);
    assert!(w
        .add_msg_topic::<SupervisorStatus>(JOINT_STATES, &q)
        .is_err());
    assert!(w.add_topic("/x", "not_a_type", "int32 a\n", "").is_err());
    assert!(w
        .add_topic("/y", "a/msg/B", "int32 a\n", "- nonsense")
        .is_err());
    assert!(matches!(
        w.write_msg(js, 1, 1, &status(0)),
        Err(BagError::BadMessage { .. })
    ));
    assert!(matches!(
        w.write(js, 1, 1, &[1, 2]),
        Err(BagError::BadMessage { .. })
    ));
    w.write_msg(js, 5, 5, &joint_state(0)).unwrap();
    let s = w.finish().unwrap();
    assert_eq!(s.message_count, 1);
}

#[test]
fn dropping_an_unfinished_writer_finishes_the_bag() {
    let dir = fresh_dir("drop");
    {
        let mut w = BagWriter::create(&dir, options()).unwrap();
        let js = w
            .add_msg_topic::<JointState>(JOINT_STATES, &[Qos::keep_last(4).best_effort()])
            .unwrap();
        for k in 0..10 {
            w.write_msg(js, T0 + k * MS, T0 + k * MS, &joint_state(k))
                .unwrap();
        }
    }
    let r = BagReader::open(&dir).unwrap();
    assert_eq!(r.source(), MetadataSource::MetadataYaml);
    assert_eq!(r.metadata().message_count, 10);
    assert_eq!(r.messages().count(), 10);
}

/// `cargo test -p pendubot-bag --features zstd`: zstd chunks, read by us and by Python.
#[cfg(feature = "zstd")]
#[test]
fn zstd_chunks() {
    let dir = fresh_dir("zstd");
    let fx = write_fixture(
        &dir,
        1500,
        WriterOptions {
            compression: Some(pendubot_bag::Compression::Zstd),
            ..options()
        },
    );
    let r = BagReader::open(&dir).unwrap();
    let read: Vec<_> = r.messages().collect::<Result<_, _>>().unwrap();
    assert_eq!(read.len(), fx.written.len());
    assert!(read.iter().zip(&fx.written).all(|(a, b)| a.data == b.bytes));
    let bytes = std::fs::read(&fx.summary.mcap_path).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    assert!(summary
        .chunk_indexes
        .iter()
        .all(|c| c.compression == "zstd"));
    run_python_readers(&dir, &fx.expected);
}
