//! `pendubot topic list | info | echo | hz` against any ROS 2 DDS graph on the domain.
//!
//! `hz` times samples by their *source* timestamps (when the writer sent them), not by when
//! they were deserialized, so a fast topic is not under-reported by the reader's own delays, and
//! it counts dropped samples from the writers' sequence numbers.

use crate::dds::{self, Network, Reactor};
use crate::stats::Latency;
use anyhow::{anyhow, Result};
use ros2_client::{
    qos::{Durability, History, WhenFull},
    Context, QosProfile,
};
use rustdds::policy;
use serde::Serialize;
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// A topic as seen in discovery.
#[derive(Debug, Clone, Serialize)]
pub struct TopicInfo {
    pub name: String,
    pub type_name: String,
    pub publishers: Vec<Endpoint>,
    pub subscribers: Vec<Endpoint>,
}

#[derive(Debug, Clone, Serialize)]
pub struct Endpoint {
    pub guid: String,
    pub qos: String,
    /// RIHS01 type hash the endpoint announced in its USER_DATA (ROS 2 Iron and later do;
    /// RustDDS endpoints, ours included, announce none).
    pub type_hash: Option<String>,
}

/// `rt/ns/name` → `/ns/name` (non-ROS DDS topics are kept as they are).
pub fn ros_topic(dds_name: &str) -> String {
    dds_name
        .strip_prefix("rt")
        .map_or_else(|| dds_name.to_string(), |r| r.to_string())
}

/// `pkg::msg::dds_::Type_` → `pkg/msg/Type`.
pub fn ros_type(dds_type: &str) -> String {
    match dds_type.split_once("::msg::dds_::") {
        Some((pkg, t)) => format!("{pkg}/msg/{}", t.strip_suffix('_').unwrap_or(t)),
        None => dds_type.to_string(),
    }
}

fn describe_qos(q: &rustdds::QosPolicies) -> String {
    let rel = match q.reliability() {
        Some(policy::Reliability::Reliable { .. }) => "reliable",
        Some(policy::Reliability::BestEffort) => "best_effort",
        None => "reliability unset",
    };
    let dur = match q.durability() {
        Some(policy::Durability::Volatile) => "volatile",
        Some(policy::Durability::TransientLocal) => "transient_local",
        Some(policy::Durability::Transient) => "transient",
        Some(policy::Durability::Persistent) => "persistent",
        None => "durability unset",
    };
    let hist = match q.history() {
        Some(policy::History::KeepLast { depth }) => format!("keep_last({depth})"),
        Some(policy::History::KeepAll) => "keep_all".into(),
        None => "history unset".into(),
    };
    format!("{rel}, {dur}, {hist}")
}

/// Everything discovered on the domain after `wait`.
pub fn discover(net: &Network, wait: Duration) -> Result<(Context, Vec<TopicInfo>)> {
    let ctx = dds::context(net)?;
    std::thread::sleep(wait);
    let list = discover_in(&ctx);
    Ok((ctx, list))
}

/// Topics discovered so far by an existing context.
pub fn discover_in(ctx: &Context) -> Vec<TopicInfo> {
    let dp = ctx.domain_participant();
    let mut topics: BTreeMap<String, TopicInfo> = BTreeMap::new();
    fn entry<'a>(
        topics: &'a mut BTreeMap<String, TopicInfo>,
        dds_name: &str,
        dds_type: &str,
    ) -> &'a mut TopicInfo {
        topics
            .entry(ros_topic(dds_name))
            .or_insert_with(|| TopicInfo {
                name: ros_topic(dds_name),
                type_name: ros_type(dds_type),
                publishers: vec![],
                subscribers: vec![],
            })
    }
    for w in dp.discovered_writers() {
        let t = &w.publication_topic_data;
        let e = Endpoint {
            guid: format!("{:?}", w.writer_proxy.remote_writer_guid),
            qos: describe_qos(&t.qos()),
            type_hash: pendubot_msgs::type_hash::hash_from_user_data(&w.user_data),
        };
        entry(&mut topics, t.topic_name(), &t.type_name)
            .publishers
            .push(e);
    }
    for r in dp.discovered_readers() {
        let t = &r.subscription_topic_data;
        let e = Endpoint {
            guid: format!("{:?}", r.reader_proxy.remote_reader_guid),
            qos: describe_qos(&t.qos()),
            type_hash: pendubot_msgs::type_hash::hash_from_user_data(&r.user_data),
        };
        entry(&mut topics, t.topic_name(), t.type_name())
            .subscribers
            .push(e);
    }
    // Our own discovery machinery is not part of the graph.
    topics
        .into_values()
        .filter(|t| !t.name.starts_with("DCPS") && t.name != "ros_discovery_info")
        .collect()
}

/// Subscription QoS that matches what the topic's writers offer: reliable + transient local
/// when any writer latches (to get its history), best effort otherwise (matches every writer);
/// `depth` samples are buffered.
pub fn matching_qos(t: &TopicInfo, depth: usize) -> QosProfile {
    let latched = t
        .publishers
        .iter()
        .any(|p| p.qos.contains("transient_local"));
    let base = QosProfile::subscription_default().history(History::KeepLast { depth });
    if latched {
        base.reliability_reliable(WhenFull::Wait(Duration::from_millis(5)))
            .durability(Durability::TransientLocal)
    } else {
        base.reliability_best_effort()
            .durability(Durability::Volatile)
    }
}

/// What to do with each sample of a typed subscription.
pub enum Action {
    Echo {
        json: bool,
        once: bool,
        field: Option<String>,
        max_array: usize,
    },
    Hz {
        window: usize,
        duration: Option<f64>,
    },
}

/// Runs `action` on `topic` (type found by discovery) until stopped.
pub fn run_on_topic(
    net: &Network,
    topic: &str,
    action: Action,
    wait: Duration,
    stop: &AtomicBool,
) -> Result<()> {
    let (ctx, topics) = discover(net, wait)?;
    let t = topics
        .iter()
        .find(|t| t.name == topic)
        .ok_or_else(|| anyhow!("topic {topic} not found on domain {} (after {:.1} s of discovery; `pendubot topic list` shows what is there)", net.domain_id, wait.as_secs_f64()))?
        .clone();
    let ty = crate::types::known_type(&t.type_name).ok_or_else(|| {
        anyhow!(
            "{topic} has type {} which this build cannot decode (known: {})",
            t.type_name,
            crate::types::known_type_names().join(", ")
        )
    })?;
    sample_loop(&ctx, &t, ty.as_ref(), action, stop)
}

/// Shortens arrays longer than `max` to their first items and a count (like ros2's --no-arr,
/// but keeping a preview).
fn summarise(v: &mut serde_json::Value, max: usize) {
    match v {
        serde_json::Value::Array(a) => {
            if a.len() > max {
                let n = a.len();
                a.truncate(max);
                a.push(serde_json::Value::String(format!("... ({n} items)")));
            }
            a.iter_mut().for_each(|x| summarise(x, max));
        }
        serde_json::Value::Object(o) => o.values_mut().for_each(|x| summarise(x, max)),
        _ => {}
    }
}

fn select<'a>(v: &'a serde_json::Value, field: &str) -> Option<&'a serde_json::Value> {
    field
        .split('.')
        .filter(|s| !s.is_empty())
        .try_fold(v, |v, key| match key.parse::<usize>() {
            Ok(i) => v.get(i),
            Err(_) => v.get(key),
        })
}

fn sample_loop(
    ctx: &Context,
    t: &TopicInfo,
    ty: &dyn crate::types::DynType,
    action: Action,
    stop: &AtomicBool,
) -> Result<()> {
    let mut node = dds::tool_node(ctx, "topic")?;
    let mut sub = ty.subscribe(&mut node, &t.name, &matching_qos(t, 1000))?;
    let reactor = Reactor::new()?;
    sub.register(&reactor, 0)?;
    let mut reactor = reactor;
    let t0 = Instant::now();
    // hz state
    let mut stamps: Vec<i64> = Vec::new();
    let mut last_seq: BTreeMap<String, i64> = BTreeMap::new();
    let (mut received, mut dropped) = (0u64, 0u64);
    let mut last_report = Instant::now();
    while !stop.load(Ordering::Relaxed) {
        while let Some(sample) = sub.take() {
            match &action {
                Action::Echo {
                    json,
                    once,
                    field,
                    max_array,
                } => {
                    let mut v = ty.to_json(&sample.cdr)?;
                    summarise(&mut v, *max_array);
                    let shown = match field {
                        Some(f) => select(&v, f)
                            .cloned()
                            .ok_or_else(|| anyhow!("no field {f:?} in {}", t.type_name))?,
                        None => v,
                    };
                    if *json {
                        println!("{}", serde_json::to_string(&shown)?);
                    } else {
                        print!("{}---\n", serde_yaml::to_string(&shown)?);
                    }
                    if *once {
                        return Ok(());
                    }
                }
                Action::Hz { window, .. } => {
                    received += 1;
                    if let Some(st) = sample.source_ns {
                        stamps.push(st);
                        if stamps.len() > *window + 1 {
                            stamps.remove(0);
                        }
                    }
                    let seq = sample.sequence;
                    if let Some(prev) = last_seq.insert(sample.writer, seq) {
                        dropped += (seq - prev - 1).max(0) as u64;
                    }
                }
            }
        }
        if let Action::Hz { duration, .. } = &action {
            if last_report.elapsed() >= Duration::from_secs(1) {
                last_report = Instant::now();
                print_hz(&stamps, received, dropped);
            }
            if duration.is_some_and(|d| t0.elapsed().as_secs_f64() >= d) {
                print_hz(&stamps, received, dropped);
                return Ok(());
            }
        }
        reactor.wait(Instant::now() + Duration::from_millis(100));
    }
    Ok(())
}

fn print_hz(stamps: &[i64], received: u64, dropped: u64) {
    if stamps.len() < 2 {
        println!("no samples with source timestamps yet (received {received})");
        return;
    }
    let mut gaps = Latency::default();
    for w in stamps.windows(2) {
        gaps.record((w[1] - w[0]).max(0) as u64);
    }
    let span = (stamps[stamps.len() - 1] - stamps[0]) as f64 * 1e-9;
    let rate = (stamps.len() - 1) as f64 / span;
    println!(
        "average rate: {rate:.3} Hz (source timestamps, window {})\n  period p50 {:.0} us  p99 {:.0} us  max {:.0} us  mean {:.1} us   received {received}  dropped {dropped} ({:.3} %)",
        stamps.len(),
        gaps.percentile_us(0.5),
        gaps.percentile_us(0.99),
        gaps.max_us(),
        gaps.mean_us(),
        100.0 * dropped as f64 / (received + dropped).max(1) as f64
    );
}

#[cfg(test)]
mod tests {
    use super::*;
    #[test]
    fn dds_names_map_to_ros_names() {
        assert_eq!(
            ros_topic("rt/pendubot/joint_states"),
            "/pendubot/joint_states"
        );
        assert_eq!(
            ros_type("sensor_msgs::msg::dds_::JointState_"),
            "sensor_msgs/msg/JointState"
        );
        assert_eq!(
            ros_type("pendubot_msgs::msg::dds_::SupervisorStatus_"),
            "pendubot_msgs/msg/SupervisorStatus"
        );
    }
    #[test]
    fn long_arrays_are_summarised_and_fields_selected() {
        let mut v = serde_json::json!({"a": {"b": [1, 2, 3, 4, 5]}, "c": 7});
        summarise(&mut v, 2);
        assert_eq!(v["a"]["b"], serde_json::json!([1, 2, "... (5 items)"]));
        assert_eq!(select(&v, "a.b.1"), Some(&serde_json::json!(2)));
        assert_eq!(select(&v, "c"), Some(&serde_json::json!(7)));
        assert_eq!(select(&v, "nope"), None);
    }
}
