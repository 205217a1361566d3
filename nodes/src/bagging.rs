//! `pendubot bag record` and `bag play` over DDS, for the message types this build knows
//! (the pendubot_msgs types and the standard ones the graph uses). Samples are written as their
//! CDR bytes (re-serialized, identical to the wire), log time = reception, publish time = the
//! writer's source timestamp; drops are counted from each writer's sequence numbers.

use crate::dds::{self, Network, Reactor};
use crate::topic_tools::{discover_in, matching_qos, TopicInfo};
use crate::types::{known_type, DynPub, DynSub};
use anyhow::{Context as _, Result};
use pendubot_bag::{BagReader, BagWriter, Qos, TopicId, WriterOptions};
use ros2_client::{
    qos::{Durability, History, WhenFull},
    QosProfile,
};
use std::collections::BTreeMap;
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

/// The offered QoS of a topic as rosbag2 records it (from the first writer's description).
fn offered(t: &TopicInfo) -> Vec<Qos> {
    t.publishers
        .iter()
        .filter_map(|p| {
            Qos::from_description(&p.qos.replace("history unset", "keep_last(10)")).ok()
        })
        .collect()
}

fn now_ns() -> i64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as i64)
}

/// What a recording ended with.
#[derive(Debug, Clone)]
pub struct RecordReport {
    pub topics: Vec<(String, String, u64, u64)>,
    pub messages: u64,
    pub dropped: u64,
    pub skipped_types: Vec<(String, String)>,
    /// Samples received but not recorded: could not be read / re-serialized.
    pub read_errors: u64,
    pub serialize_errors: u64,
}

/// Records `wanted` topics (all when empty) into `out` until `stop`; new topics are picked up
/// as they are discovered. SIGINT and SIGTERM (the `stop` flag) finalize the bag identically.
pub fn record(
    net: &Network,
    wanted: &[String],
    out: &Path,
    stop: &AtomicBool,
    log: &mut dyn FnMut(&str),
) -> Result<RecordReport> {
    record_ready(net, wanted, out, None, stop, log)
}

/// After its subscriptions are created, a reader needs the writers to learn of it (SEDP) before
/// it is matched; on one host that takes milliseconds; this margin covers a loaded machine.
pub const MATCH_SETTLE: Duration = Duration::from_millis(600);

/// Where and when a recorder reports ready (`bag record --ready-file FILE --wait-for TOPIC`).
#[derive(Debug, Clone)]
pub struct Readiness {
    /// Created (empty) once ready.
    pub file: std::path::PathBuf,
    /// Topics that must be subscribed first; empty: the explicitly wanted ones.
    pub topics: Vec<String>,
}

/// As [`record`]; with `ready`, the file is created once every required topic has a
/// subscription and [`MATCH_SETTLE`] has passed since the last one was created.
pub fn record_ready(
    net: &Network,
    wanted: &[String],
    out: &Path,
    ready: Option<&Readiness>,
    stop: &AtomicBool,
    log: &mut dyn FnMut(&str),
) -> Result<RecordReport> {
    let required: Vec<String> = match ready {
        Some(r) if !r.topics.is_empty() => r.topics.clone(),
        Some(_) => wanted.to_vec(),
        None => vec![],
    };
    let mut last_required_at: Option<Instant> = None;
    let mut announced = ready.is_none();
    let mut waiting_logged = Instant::now();
    let ctx = dds::context(net)?;
    let mut node = dds::tool_node(&ctx, "bag_record")?;
    let mut writer = BagWriter::create(out, WriterOptions::default())
        .with_context(|| format!("cannot create the bag {}", out.display()))?;
    let mut reactor = Reactor::new()?;
    struct Rec {
        sub: Box<dyn DynSub>,
        id: TopicId,
        name: String,
        type_name: String,
        count: u64,
        dropped: u64,
        last_seq: BTreeMap<String, i64>,
    }
    let mut recs: Vec<Rec> = Vec::new();
    let mut skipped: BTreeMap<String, String> = BTreeMap::new();
    let mut last_discovery = Instant::now() - Duration::from_secs(10);
    let self_prefix = dds::TOOLS_NAMESPACE;
    loop {
        let stopping = stop.load(Ordering::Relaxed);
        if !stopping && last_discovery.elapsed() >= Duration::from_millis(500) {
            last_discovery = Instant::now();
            for t in discover_in(&ctx) {
                let want = if wanted.is_empty() {
                    !t.name.starts_with(self_prefix)
                        && !t.name.starts_with("/rosout")
                        && t.name != "/parameter_events"
                } else {
                    wanted.contains(&t.name)
                };
                if !want
                    || t.publishers.is_empty()
                    || recs.iter().any(|r| r.name == t.name)
                    || skipped.contains_key(&t.name)
                {
                    continue;
                }
                let Some(ty) = known_type(&t.type_name) else {
                    log(&format!(
                        "bag record: skipping {} (type {} unknown to this build)",
                        t.name, t.type_name
                    ));
                    skipped.insert(t.name.clone(), t.type_name.clone());
                    continue;
                };
                let mut sub = ty.subscribe(&mut node, &t.name, &matching_qos(&t, 5000))?;
                if required.contains(&t.name) {
                    last_required_at = Some(Instant::now());
                }
                sub.register(&reactor, recs.len())?;
                let qos = offered(&t);
                let id = writer.add_topic_with_hash(
                    &t.name,
                    &ty.full_name(),
                    &ty.schema_text(),
                    &qos,
                    "",
                )?;
                log(&format!(
                    "bag record: recording {} ({}; offered {})",
                    t.name,
                    t.type_name,
                    t.publishers
                        .iter()
                        .map(|p| p.qos.as_str())
                        .collect::<Vec<_>>()
                        .join(" | ")
                ));
                recs.push(Rec {
                    sub,
                    id,
                    name: t.name.clone(),
                    type_name: t.type_name.clone(),
                    count: 0,
                    dropped: 0,
                    last_seq: BTreeMap::new(),
                });
            }
        }
        // Drain everything that arrived (also once more after the stop signal).
        for r in recs.iter_mut() {
            while let Some(s) = r.sub.take() {
                let rx = s.received_ns.unwrap_or_else(now_ns);
                let tx = s.source_ns.unwrap_or(rx);
                writer.write(r.id, rx.max(0) as u64, tx.max(0) as u64, &s.cdr)?;
                r.count += 1;
                if let Some(prev) = r.last_seq.insert(s.writer, s.sequence) {
                    let gap = (s.sequence - prev - 1).max(0) as u64;
                    if gap > 0 {
                        r.dropped += gap;
                        writer.note_dropped(r.id, gap);
                    }
                }
            }
        }
        if stopping {
            break;
        }
        if !announced {
            let missing: Vec<&str> = required
                .iter()
                .filter(|t| !recs.iter().any(|r| &r.name == *t))
                .map(String::as_str)
                .collect();
            let settled = last_required_at.is_none_or(|t| t.elapsed() >= MATCH_SETTLE);
            if missing.is_empty() && settled {
                if let Some(r) = ready {
                    std::fs::write(&r.file, b"")
                        .with_context(|| format!("cannot create {}", r.file.display()))?;
                    log(&format!(
                        "bag record: subscribed to {} required topics: ready",
                        required.len()
                    ));
                }
                announced = true;
            } else if !missing.is_empty() && waiting_logged.elapsed() >= Duration::from_secs(5) {
                waiting_logged = Instant::now();
                log(&format!(
                    "bag record: waiting for the topics {}",
                    missing.join(", ")
                ));
            }
        }
        writer.flush_due(now_ns().max(0) as u64)?;
        reactor.wait(Instant::now() + Duration::from_millis(20));
    }
    writer.finish()?;
    let topics = recs
        .iter()
        .map(|r| (r.name.clone(), r.type_name.clone(), r.count, r.dropped))
        .collect();
    Ok(RecordReport {
        topics,
        messages: recs.iter().map(|r| r.count).sum(),
        dropped: recs.iter().map(|r| r.dropped).sum(),
        skipped_types: skipped.into_iter().collect(),
        read_errors: recs.iter().map(|r| r.sub.errors().0).sum(),
        serialize_errors: recs.iter().map(|r| r.sub.errors().1).sum(),
    })
}

fn profile_of(q: &[Qos]) -> QosProfile {
    use pendubot_bag::qos::{Durability as BD, History as BH, Reliability as BR};
    let Some(q) = q.first() else {
        return QosProfile::publisher_default()
            .reliability_reliable(WhenFull::Wait(Duration::from_millis(5)));
    };
    let mut p = QosProfile::publisher_default();
    p = match q.reliability {
        BR::BestEffort => p.reliability_best_effort(),
        _ => p.reliability_reliable(WhenFull::Wait(Duration::from_millis(5))),
    };
    p = p.durability(if matches!(q.durability, BD::TransientLocal) {
        Durability::TransientLocal
    } else {
        Durability::Volatile
    });
    p.history(match q.history {
        BH::KeepAll => History::KeepAll,
        _ => History::KeepLast {
            depth: q.depth.max(1) as usize,
        },
    })
}

/// Re-publishes a bag with its original timing scaled by `rate` (2 = twice as fast), each topic
/// with the QoS it was recorded with; `looping` starts over at the end.
pub fn play(
    net: &Network,
    dir: &Path,
    rate: f64,
    looping: bool,
    stop: &AtomicBool,
    log: &mut dyn FnMut(&str),
) -> Result<u64> {
    let reader =
        BagReader::open(dir).with_context(|| format!("cannot open the bag {}", dir.display()))?;
    let ctx = dds::context(net)?;
    let mut node = dds::tool_node(&ctx, "bag_play")?;
    let mut pubs: BTreeMap<String, Box<dyn DynPub>> = BTreeMap::new();
    for t in reader.topics() {
        match known_type(&t.type_name) {
            Some(ty) => {
                pubs.insert(
                    t.name.clone(),
                    ty.publisher(&mut node, &t.name, &profile_of(&t.qos))?,
                );
            }
            None => log(&format!(
                "bag play: skipping {} (type {} unknown to this build)",
                t.name, t.type_name
            )),
        }
    }
    // Give subscribers a moment to discover the new writers.
    std::thread::sleep(Duration::from_millis(500));
    let mut sent = 0u64;
    loop {
        let mut first: Option<u64> = None;
        let t0 = Instant::now();
        for m in reader.messages() {
            let m = m?;
            if stop.load(Ordering::Relaxed) {
                return Ok(sent);
            }
            let f = *first.get_or_insert(m.log_time_ns);
            let due = t0 + Duration::from_nanos(((m.log_time_ns - f) as f64 / rate) as u64);
            if let Some(wait) = due.checked_duration_since(Instant::now()) {
                std::thread::sleep(wait);
            }
            if let Some(p) = pubs.get(&*m.topic) {
                p.publish_cdr(&m.data)?;
                sent += 1;
            }
        }
        if !looping || stop.load(Ordering::Relaxed) {
            return Ok(sent);
        }
    }
}
