//! `pendubot bench loop`: the real-time graph at each rate, with one-hop DDS yardsticks measured
//! in the same run.

use anyhow::{bail, Context, Result};
use pendubot_nodes::dds::Network;
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

/// Domain of the ping-pong yardstick (the graph uses its config's domain, 0 by default).
pub const BENCH_DOMAIN: u16 = 42;

#[derive(Serialize, Default)]
struct Yardstick {
    name: String,
    rtt_p50_us: f64,
    rtt_p99_us: f64,
    rtt_max_us: f64,
    samples: u64,
    late: u64,
}

#[derive(Serialize)]
struct RateResult {
    rate_hz: f64,
    caught: bool,
    loop_latency: serde_json::Value,
    missed_deadline_rate: f64,
    yardsticks: Vec<Yardstick>,
}

/// Whether this process's network namespace has no interface but `lo` (/proc/net/dev is per
/// namespace; /sys/class/net shows the namespace that mounted sysfs).
fn only_loopback() -> bool {
    std::fs::read_to_string("/proc/net/dev").is_ok_and(|t| {
        t.lines()
            .skip(2)
            .filter_map(|l| l.split(':').next())
            .all(|name| name.trim() == "lo")
    })
}

fn design_for(root: &Path, rate: f64) -> Option<PathBuf> {
    let file = match rate.round() as i64 {
        2000 => "p1.design.yaml",
        1000 => "p1-1khz.design.yaml",
        _ => return None,
    };
    Some(root.join("launch-configs/designs").join(file))
}

pub fn run(
    rates: &[f64],
    seconds: f64,
    yardstick: bool,
    priority: Option<u8>,
    allow_network: bool,
    json: bool,
) -> Result<bool> {
    if !allow_network && !only_loopback() {
        bail!("bench loop starts DDS participants: run it in a private network namespace, e.g. `tools/netns-run target/release/pendubot bench loop` (or pass --allow-network)");
    }
    let exe = std::env::current_exe()?;
    let root = std::env::current_dir()?;
    let scenario = root.join("launch-configs/scenarios/swing-up-from-rest.yaml");
    if !scenario.exists() {
        bail!(
            "{}: not found (run from the repository root)",
            scenario.display()
        );
    }
    let dir = std::env::temp_dir().join(format!("pendubot-bench-loop-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let mut results = Vec::new();
    for &rate in rates {
        let report = dir.join(format!("report-{rate}.json"));
        let _ = std::fs::remove_file(&report);
        let mut cfg = format!(
            "name: bench-loop-{rate}\nnamespace: /pendubot\nlocalhost_only: true\nclock: realtime\nrate_hz: {rate}\nts: {}\nduration: {seconds}\nscenario: {}\nplant: {{ report_file: {} }}\n",
            1.0 / rate,
            scenario.display(),
            report.display()
        );
        if let Some(p) = priority {
            cfg += &format!("realtime_priority: {p}\n");
        }
        if let Some(d) = design_for(&root, rate) {
            cfg += &format!("design: {}\n", d.display());
        }
        let cfg_path = dir.join(format!("launch-{rate}.yaml"));
        std::fs::write(&cfg_path, cfg)?;
        tracing::info!("bench loop: graph at {rate} Hz for {seconds} s ...");
        let mut caught = false;
        let outcome = pendubot_nodes::launch::launch_with(&cfg_path, &exe, &mut |line| {
            if line.contains("q:") && line.contains("-> -3") {
                caught = true;
            }
            if line.contains("q:") && line.contains("-3 ->") {
                caught = false;
            }
        })?;
        if !outcome.success() {
            bail!(
                "the graph at {rate} Hz did not run to the end: {:?}",
                outcome.failures
            );
        }
        let text = std::fs::read_to_string(&report)
            .with_context(|| format!("no plant report {}", report.display()))?;
        let loop_latency: serde_json::Value = serde_json::from_str(&text)?;
        let samples = loop_latency["samples"].as_f64().unwrap_or(1.0).max(1.0);
        let missed = loop_latency["missed_deadlines"].as_f64().unwrap_or(0.0);
        let mut yards = Vec::new();
        if yardstick {
            tracing::info!("bench loop: RustDDS ping-pong at {rate} Hz ...");
            yards.push(rustdds_pingpong(&exe, rate, seconds)?);
            match cyclone_ddsperf(&dir, rate, seconds) {
                Ok(y) => yards.push(y),
                Err(e) => tracing::warn!("bench loop: Cyclone ddsperf yardstick skipped: {e:#}"),
            }
        }
        results.push(RateResult {
            rate_hz: rate,
            caught,
            loop_latency,
            missed_deadline_rate: missed / samples,
            yardsticks: yards,
        });
    }
    if json {
        println!("{}", serde_json::to_string_pretty(&results)?);
    } else {
        println!(
            "real-time loop over DDS (plant -> observer -> supervisor -> controller -> plant: 4 one-way hops), {} s per rate, {}",
            seconds,
            priority.map_or("default scheduler".to_string(), |p| format!("SCHED_FIFO {p}"))
        );
        println!(
            "{:>7}  {:>8} {:>8} {:>8} {:>8}  {:>9} {:>8}  {:>6}",
            "rate Hz", "p50 us", "p99 us", "p99.9 us", "max us", "missed", "miss %", "caught"
        );
        for r in &results {
            let l = &r.loop_latency;
            let f = |k: &str| l[k].as_f64().map_or("-".into(), |v| format!("{v:.0}"));
            println!(
                "{:>7}  {:>8} {:>8} {:>8} {:>8}  {:>9} {:>7.3}%  {:>6}",
                r.rate_hz,
                f("latency_p50_us"),
                f("latency_p99_us"),
                f("latency_p999_us"),
                f("latency_max_us"),
                l["missed_deadlines"],
                100.0 * r.missed_deadline_rate,
                if r.caught { "yes" } else { "NO" }
            );
            for y in &r.yardsticks {
                println!(
                    "         yardstick {:<34} RTT p50 {:>5.0} us  p99 {:>5.0} us  max {:>6.0} us  ({} samples, {} late)",
                    y.name, y.rtt_p50_us, y.rtt_p99_us, y.rtt_max_us, y.samples, y.late
                );
            }
        }
        println!("targets: 2 kHz with < 0.1 % missed deadlines and loop p99 < 400 us");
    }
    Ok(true)
}

fn rustdds_pingpong(exe: &Path, rate: f64, seconds: f64) -> Result<Yardstick> {
    let mut pong = Command::new(exe)
        .args(["bench", "pong"])
        .stdout(Stdio::null())
        .spawn()
        .context("starting the pong process")?;
    let stop = pendubot_nodes::stop_flag()?;
    let net = Network {
        domain_id: BENCH_DOMAIN,
        localhost_only: true,
    };
    let count = (rate * seconds) as u64;
    let r = pendubot_nodes::pingpong::ping(&net, rate, count, &stop);
    let _ = pong.wait_timeout(Duration::from_secs(3));
    let (rtt, late) = r?;
    Ok(Yardstick {
        name: "RustDDS ping-pong (loop QoS, 1 hop)".into(),
        rtt_p50_us: rtt.percentile_us(0.5),
        rtt_p99_us: rtt.percentile_us(0.99),
        rtt_max_us: rtt.max_us(),
        samples: rtt.count(),
        late,
    })
}

trait WaitTimeout {
    fn wait_timeout(&mut self, t: Duration) -> std::io::Result<()>;
}

impl WaitTimeout for std::process::Child {
    fn wait_timeout(&mut self, t: Duration) -> std::io::Result<()> {
        let t0 = std::time::Instant::now();
        while t0.elapsed() < t {
            if self.try_wait()?.is_some() {
                return Ok(());
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        self.kill()?;
        self.wait().map(|_| ())
    }
}

/// Loopback-only Cyclone configuration: no multicast, unicast discovery on 127.0.0.1
/// (`ParticipantIndex auto` is needed for that in Cyclone 0.10).
const CYCLONE_LOOPBACK: &str = r#"<?xml version="1.0" encoding="UTF-8"?>
<CycloneDDS xmlns="https://cdds.io/config">
  <Domain Id="any">
    <General>
      <Interfaces><NetworkInterface name="lo" priority="default" multicast="false"/></Interfaces>
      <AllowMulticast>false</AllowMulticast>
      <DontRoute>true</DontRoute>
    </General>
    <Discovery>
      <ParticipantIndex>auto</ParticipantIndex>
      <MaxAutoParticipantIndex>9</MaxAutoParticipantIndex>
      <Peers><Peer address="127.0.0.1"/></Peers>
    </Discovery>
  </Domain>
</CycloneDDS>
"#;

/// Cyclone DDS `ddsperf` ping-pong (Debian `cyclonedds-tools`) at `rate` with 64-byte samples.
/// ddsperf prints half round-trip times per second; they are doubled here, and the per-second
/// percentiles are summarised by their median (p50, p99) and maximum (max).
fn cyclone_ddsperf(dir: &Path, rate: f64, seconds: f64) -> Result<Yardstick> {
    let which = Command::new("sh")
        .args(["-c", "command -v ddsperf"])
        .output()?;
    if !which.status.success() {
        bail!("ddsperf not installed (Debian package cyclonedds-tools)");
    }
    let xml = dir.join("cyclone-loopback.xml");
    std::fs::write(&xml, CYCLONE_LOOPBACK)?;
    let uri = format!("file://{}", xml.display());
    let dur = seconds.ceil() as u64 + 1;
    let mut pong = Command::new("ddsperf")
        .env("CYCLONEDDS_URI", &uri)
        .args(["-D", &(dur + 3).to_string(), "pong"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()?;
    std::thread::sleep(Duration::from_secs(1));
    let out = Command::new("ddsperf")
        .env("CYCLONEDDS_URI", &uri)
        .args([
            "-Qminmatch:1",
            "-Qinitwait:5",
            "-D",
            &dur.to_string(),
            "ping",
            &format!("{}Hz", rate.round() as u64),
            "size",
            "64",
        ])
        .output()?;
    let _ = pong.wait_timeout(Duration::from_secs(5));
    if !out.status.success() {
        bail!(
            "ddsperf ping failed: {}",
            String::from_utf8_lossy(&out.stderr).trim()
        );
    }
    let text = String::from_utf8_lossy(&out.stdout);
    let us = |s: &str| s.trim_end_matches("us").parse::<f64>().ok();
    let (mut p50s, mut p99s, mut maxs, mut n, mut timeouts) = (vec![], vec![], vec![], 0u64, 0u64);
    for (i, line) in text
        .lines()
        .filter(|l| {
            l.split_whitespace().nth(3) == Some("size")
                && l.split_whitespace().nth(5) == Some("mean")
        })
        .enumerate()
    {
        if i == 0 {
            continue; // the first second includes discovery
        }
        let f: Vec<&str> = line.split_whitespace().collect();
        if let (Some(p50), Some(p99), Some(mx), Some(c)) = (
            us(f[10]),
            us(f[14]),
            us(f[16]),
            f.get(18).and_then(|c| c.parse::<u64>().ok()),
        ) {
            p50s.push(2.0 * p50);
            p99s.push(2.0 * p99);
            maxs.push(2.0 * mx);
            n += c;
        }
    }
    for line in text.lines() {
        if let Some(t) = line
            .split_once("(total ")
            .and_then(|(_, r)| r.split_whitespace().next())
            .and_then(|v| v.parse::<u64>().ok())
        {
            timeouts = timeouts.max(t);
        }
    }
    if p50s.is_empty() {
        bail!("no latency lines in ddsperf's output");
    }
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    Ok(Yardstick {
        name: "Cyclone ddsperf ping-pong (64 B, 1 hop)".into(),
        rtt_p50_us: median(&mut p50s),
        rtt_p99_us: median(&mut p99s),
        rtt_max_us: maxs.iter().cloned().fold(0.0, f64::max),
        samples: n,
        late: timeouts,
    })
}
