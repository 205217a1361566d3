//! RustDDS yardstick for `pendubot bench loop`: a two-process ping-pong with the loop topics' QoS
//! and a loop-sized message, paced at the loop rate — one DDS round trip, to set beside the
//! graph's loop latency (two round trips: plant → observer → supervisor → controller → plant).

use crate::dds::{self, Network, QosClass, Reactor};
use crate::stats::Latency;
use anyhow::Result;
use pendubot_msgs::pendubot_msgs::StateEstimate;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

const PING: (&str, QosClass) = ("/pendubot_bench/ping", QosClass::Loop);
const PONG: (&str, QosClass) = ("/pendubot_bench/pong", QosClass::Loop);

fn wall_nanos() -> i64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as i64)
}

/// Echoes pings until stopped (or 60 s without a ping).
pub fn pong(net: &Network, stop: &AtomicBool) -> Result<()> {
    let ctx = dds::context(net)?;
    let mut node = dds::node(&ctx, "/pendubot_bench", "pong")?;
    let mut sub = dds::subscription::<StateEstimate>(&mut node, "/pendubot_bench", PING)?;
    let publ = dds::publisher::<StateEstimate>(&mut node, "/pendubot_bench", PONG)?;
    let mut reactor = Reactor::new()?;
    reactor.register(&mut sub, 0)?;
    let mut last = Instant::now();
    while !stop.load(Ordering::Relaxed) && last.elapsed() < Duration::from_secs(60) {
        while let Some(m) = dds::take(&sub, "ping") {
            last = Instant::now();
            if m.sample == u64::MAX {
                return Ok(());
            }
            dds::send(&publ, m, "pong");
        }
        reactor.wait(Instant::now() + Duration::from_millis(100));
    }
    Ok(())
}

/// Sends `count` pings at `rate_hz` (waits for the pong to appear first); returns the RTTs and
/// how many pings got no answer within one period.
pub fn ping(net: &Network, rate_hz: f64, count: u64, stop: &AtomicBool) -> Result<(Latency, u64)> {
    let ctx = dds::context(net)?;
    let mut node = dds::node(&ctx, "/pendubot_bench", "ping")?;
    let publ = dds::publisher::<StateEstimate>(&mut node, "/pendubot_bench", PING)?;
    let mut sub = dds::subscription::<StateEstimate>(&mut node, "/pendubot_bench", PONG)?;
    let mut reactor = Reactor::new()?;
    reactor.register(&mut sub, 0)?;
    let msg = |k: u64| StateEstimate {
        header: Default::default(),
        sample: k,
        observer: "finite_difference".into(),
        x_hat: [0.0; 4],
    };
    // Discovery: ping sample 0 until answered.
    let t_start = Instant::now();
    'warm: loop {
        dds::send(&publ, msg(0), "ping");
        reactor.wait(Instant::now() + Duration::from_millis(20));
        while let Some(m) = dds::take(&sub, "pong") {
            if m.sample == 0 {
                break 'warm;
            }
        }
        if stop.load(Ordering::Relaxed) || t_start.elapsed() > Duration::from_secs(20) {
            anyhow::bail!("no pong within 20 s");
        }
    }
    let period = Duration::from_secs_f64(1.0 / rate_hz);
    let mut rtt = Latency::default();
    let mut late = 0u64;
    let mut sent_at = vec![0i64; count as usize + 1];
    let t0 = Instant::now() + period;
    for k in 1..=count {
        let tick = t0 + period * (k as u32);
        crate::plant_node::sleep_until(tick);
        // Answers that arrived during the last period.
        let mut answered_prev = k == 1;
        while let Ok(Some((m, info))) = sub.take() {
            if m.sample >= 1 && m.sample < k {
                let rx = info
                    .received_timestamp()
                    .map_or_else(wall_nanos, |t| t.to_nanos());
                rtt.record((rx - sent_at[m.sample as usize]).max(0) as u64);
                answered_prev |= m.sample == k - 1;
            }
        }
        if !answered_prev {
            late += 1;
        }
        if stop.load(Ordering::Relaxed) {
            break;
        }
        sent_at[k as usize] = wall_nanos();
        dds::send(&publ, msg(k), "ping");
    }
    std::thread::sleep(period * 4);
    while let Ok(Some((m, info))) = sub.take() {
        if m.sample >= 1 && m.sample <= count {
            let rx = info
                .received_timestamp()
                .map_or_else(wall_nanos, |t| t.to_nanos());
            rtt.record((rx - sent_at[m.sample as usize]).max(0) as u64);
        }
    }
    for _ in 0..3 {
        dds::send(&publ, msg(u64::MAX), "ping");
    }
    std::thread::sleep(Duration::from_millis(20));
    Ok((rtt, late))
}
