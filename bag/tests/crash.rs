//! A writer that never finishes (killed) loses only its open chunk: the closed chunks are
//! read back by the `mcap` crate's linear reader and by `BagReader`, and `repair` completes
//! the bag.

mod common;

use common::*;
use pendubot_bag::{BagReader, BagWriter, MetadataSource, Qos, WriterOptions};
use pendubot_msgs::pendubot_msgs::SupervisorStatus;
use pendubot_msgs::sensor_msgs::JointState;
use std::io::{BufRead, BufReader, Write};
use std::path::Path;
use std::process::{Command, Stdio};

/// Messages the `mcap` crate's linear reader (no end magic required) gets from `path` up to
/// its end or the first damage, and whether it stopped on an error.
fn mcap_linear_read(path: &Path) -> (Vec<(String, u64, Vec<u8>)>, bool) {
    let file = BufReader::new(std::fs::File::open(path).unwrap());
    let mut out = Vec::new();
    let mut error = false;
    for m in mcap::io::MessageReader::new_with_options(
        file,
        mcap::sans_io::LinearReaderOptions::default().with_skip_end_magic(true),
    ) {
        match m {
            Ok(m) => out.push((m.channel.topic.clone(), m.log_time, m.data.into_owned())),
            Err(_) => {
                error = true;
                break;
            }
        }
    }
    (out, error)
}

fn writer_options() -> WriterOptions {
    WriterOptions {
        chunk_size: 16 * 1024,
        ros_distro: Some("jazzy".into()),
        ..WriterOptions::default()
    }
}

struct Topics {
    js: pendubot_bag::TopicId,
    st: pendubot_bag::TopicId,
}

fn add_topics(w: &mut BagWriter) -> Topics {
    let q = [Qos::from_description(LOOP_QOS).unwrap()];
    Topics {
        js: w.add_msg_topic::<JointState>(JOINT_STATES, &q).unwrap(),
        st: w.add_msg_topic::<SupervisorStatus>(STATUS, &q).unwrap(),
    }
}

fn write_sample(w: &mut BagWriter, t: &Topics, k: u64) {
    let publish = T0 + k * MS;
    w.write_msg(t.js, publish + 20_000, publish, &joint_state(k))
        .unwrap();
    w.write_msg(t.st, publish + 150_000, publish + 100_000, &status(k))
        .unwrap();
}

/// Checks a recovered message sequence: exactly the first `n` messages written.
fn assert_first_messages(read: &[(String, u64, Vec<u8>)], n: u64) {
    assert_eq!(read.len() as u64, n);
    for (i, (topic, log, data)) in read.iter().enumerate() {
        let k = i as u64 / 2;
        let publish = T0 + k * MS;
        if i % 2 == 0 {
            assert_eq!(topic, JOINT_STATES);
            assert_eq!(*log, publish + 20_000);
            assert_eq!(data, &pendubot_bag::to_cdr(&joint_state(k)).unwrap());
        } else {
            assert_eq!(topic, STATUS);
            assert_eq!(*log, publish + 150_000);
            assert_eq!(data, &pendubot_bag::to_cdr(&status(k)).unwrap());
        }
    }
}

fn read_with_bag_reader(dir: &Path) -> (BagReader, Vec<(String, u64, Vec<u8>)>) {
    let r = BagReader::open(dir).unwrap();
    let msgs = r
        .messages()
        .map(|m| {
            let m = m.unwrap();
            (m.topic.to_string(), m.log_time_ns, m.data)
        })
        .collect();
    (r, msgs)
}

#[test]
fn abandoned_writer_keeps_its_closed_chunks() {
    let dir = fresh_dir("abandoned");
    let mut w = BagWriter::create(&dir, writer_options()).unwrap();
    let t = add_topics(&mut w);
    for k in 0..600 {
        write_sample(&mut w, &t, k);
    }
    let durable = w.durable_message_count();
    let chunks = w.chunk_count();
    assert!(chunks >= 3, "{chunks} chunks closed");
    assert!(durable > 0 && durable < w.message_count());
    // A copy of the file as it is on disk now is what a SIGKILL at this instant leaves.
    let snapshot = fresh_dir("abandoned-snapshot");
    std::fs::create_dir_all(&snapshot).unwrap();
    let snap_file = snapshot.join(w.mcap_path().file_name().unwrap());
    std::fs::copy(w.mcap_path(), &snap_file).unwrap();
    // More messages go into the open chunk only; then the writer is abandoned (no finish, no
    // Drop, no flush of anything).
    write_sample(&mut w, &t, 600);
    let path = w.mcap_path().to_path_buf();
    std::mem::forget(w);

    for file in [&snap_file, &path] {
        // The file ends at a record boundary after the last closed chunk: the reader stops
        // there without error (chunks are appended whole, never patched in place).
        let (read, error) = mcap_linear_read(file);
        assert!(!error, "{}", file.display());
        assert_first_messages(&read, durable);
    }
    assert!(!dir.join("metadata.yaml").exists());

    // Our reader: no metadata.yaml, no summary -> a scan up to the last complete chunk.
    let (r, read) = read_with_bag_reader(&dir);
    assert_eq!(r.source(), MetadataSource::Scan);
    assert!(!r.is_complete());
    assert_eq!(r.metadata().message_count, durable);
    // Joint states come first in every sample.
    assert_eq!(
        r.topic(JOINT_STATES).unwrap().message_count,
        durable.div_ceil(2)
    );
    assert_eq!(r.topic(STATUS).unwrap().qos_description(), LOOP_QOS);
    assert_first_messages(&read, durable);
    let info = r.info().to_string();
    assert!(info.contains("Complete:          no"), "{info}");

    // Repair: the closed chunks become a complete bag with metadata.yaml.
    let s = pendubot_bag::repair(&dir).unwrap().expect("repaired");
    assert_eq!(s.message_count, durable);
    let (r, read) = read_with_bag_reader(&dir);
    assert_eq!(r.source(), MetadataSource::MetadataYaml);
    assert!(r.is_complete());
    assert_first_messages(&read, durable);
    assert!(r.metadata().custom_data["pendubot.repaired"].contains("truncated"));
    let file_name = path.file_name().unwrap().to_string_lossy().into_owned();
    assert!(dir.join(format!("{file_name}.truncated")).is_file());
    assert_eq!(r.metadata().relative_file_paths, vec![file_name]);
    assert!(
        pendubot_bag::repair(&dir).unwrap().is_none(),
        "nothing left to repair"
    );
}

#[test]
fn missing_metadata_yaml_is_rebuilt_from_the_summary() {
    let dir = fresh_dir("no-yaml");
    let fx = write_fixture(&dir, 300, writer_options());
    std::fs::remove_file(dir.join("metadata.yaml")).unwrap();
    let r = BagReader::open(&dir).unwrap();
    assert_eq!(r.source(), MetadataSource::McapSummary);
    assert!(r.is_complete());
    // Counts from the Statistics record, the rest from the embedded serialized_metadata.
    assert_eq!(r.metadata().message_count, fx.summary.message_count);
    assert_eq!(r.topic(JOINT_STATES).unwrap().dropped, 3);
    assert_eq!(r.metadata().ros_distro, "jazzy");
    let s = pendubot_bag::repair(&dir)
        .unwrap()
        .expect("metadata.yaml written");
    assert_eq!(s.message_count, fx.summary.message_count);
    let again = BagReader::open(&dir).unwrap();
    assert_eq!(again.source(), MetadataSource::MetadataYaml);
    assert_eq!(again.metadata(), &fx.summary.metadata);
}

/// Not a test on its own: the child process of `sigkill_loses_only_the_open_chunk`.
#[test]
fn sigkill_child_writer() {
    let Some(dir) = std::env::var_os("PENDUBOT_BAG_KILL_CHILD_DIR") else {
        return;
    };
    let mut w = BagWriter::create(Path::new(&dir), writer_options()).unwrap();
    let t = add_topics(&mut w);
    let mut k = 0;
    // Several closed chunks, then messages in the open one.
    while w.chunk_count() < 4 || w.message_count() - w.durable_message_count() < 20 {
        write_sample(&mut w, &t, k);
        k += 1;
    }
    let mut out = std::io::stdout().lock();
    writeln!(
        out,
        "READY durable={} written={}",
        w.durable_message_count(),
        w.message_count()
    )
    .unwrap();
    out.flush().unwrap();
    std::thread::sleep(std::time::Duration::from_secs(120));
    unreachable!("the parent kills this process");
}

#[test]
fn sigkill_loses_only_the_open_chunk() {
    let dir = fresh_dir("sigkill");
    let mut child = Command::new(std::env::current_exe().unwrap())
        .args([
            "sigkill_child_writer",
            "--exact",
            "--nocapture",
            "--test-threads=1",
        ])
        .env("PENDUBOT_BAG_KILL_CHILD_DIR", &dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .unwrap();
    let stdout = child.stdout.take().unwrap();
    let mut durable = None;
    let mut written = 0;
    for line in BufReader::new(stdout).lines() {
        let line = line.unwrap();
        // libtest prints "test sigkill_child_writer ... " before the child's own output.
        if let Some(rest) = line.split_once("READY ").map(|(_, r)| r) {
            let field = |name: &str| -> u64 {
                rest.split_whitespace()
                    .find_map(|kv| kv.strip_prefix(name))
                    .unwrap()
                    .parse()
                    .unwrap()
            };
            durable = Some(field("durable="));
            written = field("written=");
            break;
        }
    }
    let durable = durable.expect("child reported READY");
    child.kill().unwrap(); // SIGKILL
    let status = child.wait().unwrap();
    use std::os::unix::process::ExitStatusExt;
    assert_eq!(status.signal(), Some(9), "{status:?}");
    assert!(written > durable);

    let path = BagReader::open(&dir).unwrap().files()[0].clone();
    let (read, error) = mcap_linear_read(&path);
    assert!(!error);
    assert_first_messages(&read, durable);
    let (r, read) = read_with_bag_reader(&dir);
    assert_eq!(r.source(), MetadataSource::Scan);
    assert_first_messages(&read, durable);
    println!(
        "SIGKILL after {written} messages: {durable} recovered from the closed chunks, \
         {} lost with the open chunk",
        written - durable
    );
    let s = pendubot_bag::repair(&dir).unwrap().unwrap();
    assert_eq!(s.message_count, durable);
    // The repaired bag, checked by the independent readers.
    run_python_readers(&dir, &expected_from_bag(&dir, 1));
}
