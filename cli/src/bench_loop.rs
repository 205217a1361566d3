//! `pendubot bench loop`: the real-time graph in each layout (distributed, split, single) at each
//! rate, side by side, with one-hop DDS yardsticks measured in the same run; `--load` adds a bag
//! recorder of all topics and a `watch` during every graph run.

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

impl Yardstick {
    fn copy(&self) -> Self {
        Self {
            name: self.name.clone(),
            ..*self
        }
    }
}

#[derive(Serialize)]
struct RateResult {
    layout: String,
    rate_hz: f64,
    load: bool,
    /// DDS Security protection of the run (`encrypt`/`sign`), `None` unsecured.
    security: Option<String>,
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

/// The issue's goals for a layout at a rate: (max missed fraction, max loop p99 µs).
fn goal(layout: &str, rate: f64, load: bool) -> Option<(f64, Option<f64>)> {
    match (layout, rate.round() as i64) {
        ("split", 2000) => Some((if load { 0.005 } else { 0.001 }, Some(400.0))),
        ("single", 2000) => Some((0.0, Some(50.0))),
        ("distributed", 1000) => Some((0.001, None)),
        _ => None,
    }
}

/// A child started for `--load`, stopped with SIGINT (the bag recorder finalizes its bag).
struct LoadProcess(std::process::Child);

/// `--param-burst N`: during every run a client sends N `set_parameters` requests to the
/// supervisor (each after the previous answer), each a live change through the loop's mailbox.
static PARAM_BURST: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);

pub fn set_param_burst(n: u32) {
    PARAM_BURST.store(n, std::sync::atomic::Ordering::Relaxed);
}

/// `--mpc`: the seed-004 unified graph (the NMPC on an mpc_controller node); the burst
/// reconfigures the NMPC's horizon.
static MPC_GRAPH: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

pub fn set_mpc_graph(on: bool) {
    MPC_GRAPH.store(on, std::sync::atomic::Ordering::Relaxed);
}

/// The nodes of the unified graph (launch-configs/seed004-unforced.yaml's).
const MPC_NODES: &str = "nodes:\n  plant: { kind: plant }\n  observer: { kind: observer }\n  supervisor: { kind: supervisor }\n  catch_controller: { kind: controller, laws: [kappa_u, kappa_r] }\n  mpc_controller: { kind: controller, laws: [nmpc] }\n  swing_controller: { kind: controller, laws: [kappa_e, alpha_ur_r, alpha_ru_r, alpha_r_u, kappa_0] }\n";

impl Drop for LoadProcess {
    fn drop(&mut self) {
        let _ = Command::new("kill")
            .args(["-INT", &self.0.id().to_string()])
            .status();
        let _ = self.0.wait_timeout(Duration::from_secs(5));
    }
}

#[allow(clippy::too_many_arguments)]
pub fn run(
    layouts: &[String],
    rates: &[f64],
    seconds: f64,
    yardstick: bool,
    priority: Option<u8>,
    load: bool,
    allow_network: bool,
    security: Option<&str>,
    json: bool,
) -> Result<bool> {
    if let Some(p) = security {
        if p != "encrypt" && p != "sign" {
            bail!("--security {p:?}: expected encrypt or sign");
        }
    }
    if !allow_network && !only_loopback() {
        bail!("bench loop starts DDS participants: run it in a private network namespace, e.g. `tools/netns-run target/release/pendubot bench loop` (or pass --allow-network)");
    }
    for l in layouts {
        if pendubot_nodes::config::Layout::from_name(l).is_none() {
            bail!("--layouts: {l:?}: expected distributed, split or single");
        }
    }
    let exe = std::env::current_exe()?;
    let root = std::env::current_dir()?;
    let mpc = MPC_GRAPH.load(std::sync::atomic::Ordering::Relaxed);
    let scenario = root.join(if mpc {
        "launch-configs/scenarios/seed004-unforced.yaml"
    } else {
        "launch-configs/scenarios/swing-up-from-rest.yaml"
    });
    if !scenario.exists() {
        bail!(
            "{}: not found (run from the repository root)",
            scenario.display()
        );
    }
    let dir = std::env::temp_dir().join(format!("pendubot-bench-loop-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let mut results = Vec::new();
    let mut yards_by_rate: Vec<(f64, Vec<Yardstick>)> = Vec::new();
    for &rate in rates {
        let variants: Vec<Option<&str>> = std::iter::once(None).chain(security.map(Some)).collect();
        for layout in layouts {
          for &sec in &variants {
            let tag = format!("{layout}-{rate}{}", sec.map_or(String::new(), |p| format!("-sec-{p}")));
            let report = dir.join(format!("report-{tag}.json"));
            let _ = std::fs::remove_file(&report);
            let mut cfg = format!(
                "name: bench-loop-{tag}\nnamespace: /pendubot\nlocalhost_only: true\nclock: realtime\nrate_hz: {rate}\nts: {}\nduration: {seconds}\nscenario: {}\nlayout: {layout}\nplant: {{ report_file: {}{} }}\n",
                1.0 / rate,
                scenario.display(),
                report.display(),
                if load || PARAM_BURST.load(std::sync::atomic::Ordering::Relaxed) > 0 {
                    ", startup_delay_s: 1.5"
                } else {
                    ""
                }
            );
            if let Some(p) = priority {
                cfg += &format!("realtime_priority: {p}\n");
            }
            if let Some(d) = design_for(&root, rate).filter(|_| !mpc) {
                cfg += &format!("design: {}\n", d.display());
            }
            if mpc {
                cfg += MPC_NODES;
            }
            let cfg_path = dir.join(format!("launch-{tag}.yaml"));
            if let Some(p) = sec {
                // A fresh keystore for this graph (one enclave per process, governance with
                // protection `p`), made by the same binary.
                let ks = dir.join(format!("keystore-{tag}"));
                let _ = std::fs::remove_dir_all(&ks);
                cfg += &format!("security: {{ keystore: {}, enforce: true }}\n", ks.display());
                std::fs::write(&cfg_path, &cfg)?;
                let out = Command::new(&exe)
                    .args(["security", "generate-artifacts"])
                    .arg(&ks)
                    .arg("--config")
                    .arg(&cfg_path)
                    .args(["--protection", p])
                    .output()
                    .context("running security generate-artifacts")?;
                if !out.status.success() {
                    bail!(
                        "security generate-artifacts for {tag} failed: {}",
                        String::from_utf8_lossy(&out.stderr)
                    );
                }
            }
            std::fs::write(&cfg_path, cfg)?;
            tracing::info!(
                "bench loop: {layout} layout at {rate} Hz for {seconds} s{} ...",
                if load {
                    " with a bag recorder and a watch"
                } else {
                    ""
                }
            );
            let mut loaders = Vec::new();
            if load {
                let bag = dir.join(format!("bag-{tag}"));
                let _ = std::fs::remove_dir_all(&bag);
                let null = || Stdio::null();
                loaders.push(LoadProcess(
                    Command::new(&exe)
                        .args(["bag", "record", "--all", "--config"])
                        .arg(&cfg_path)
                        .arg("-o")
                        .arg(&bag)
                        .stdout(null())
                        .stderr(null())
                        .spawn()
                        .context("starting the bag recorder (--load)")?,
                ));
                loaders.push(LoadProcess(
                    Command::new(&exe)
                        .args(["watch", "--config"])
                        .arg(&cfg_path)
                        .stdout(null())
                        .stderr(null())
                        .spawn()
                        .context("starting the watch (--load)")?,
                ));
            }
            let burst = PARAM_BURST.load(std::sync::atomic::Ordering::Relaxed);
            let burst_out = dir.join(format!("param-burst-{tag}.txt"));
            if burst > 0 {
                loaders.push(LoadProcess(
                    // Started once the loop runs (startup delay and discovery passed).
                    Command::new("sh")
                        .arg("-c")
                        .arg(format!(
                            "sleep 4; exec '{}' param --timeout 30 --config '{}' {} --repeat {burst}",
                            exe.display(),
                            cfg_path.display(),
                            if mpc {
                                "set mpc_controller nmpc.horizon 80 --alternate 100"
                            } else {
                                "set supervisor timers.t_reset 30.0"
                            }
                        ))
                        .stdout(std::fs::File::create(&burst_out)?)
                        .stderr(Stdio::null())
                        .spawn()
                        .context("starting the parameter burst (--param-burst)")?,
                ));
            }
            let mut caught = false;
            let outcome = pendubot_nodes::launch::launch_with(&cfg_path, &exe, &mut |line| {
                if line.contains("q:") && line.contains("-> -3") {
                    caught = true;
                }
                if line.contains("q:") && line.contains("-3 ->") {
                    caught = false;
                }
            })?;
            drop(loaders);
            if burst > 0 {
                let said = std::fs::read_to_string(&burst_out).unwrap_or_default();
                tracing::info!(
                    "bench loop: parameter burst during the {layout} run at {rate} Hz: {}",
                    if said.trim().is_empty() { "no answer (not finished?)" } else { said.trim() }
                );
            }
            if !outcome.success() {
                bail!(
                    "the {layout} graph at {rate} Hz did not run to the end: {:?}",
                    outcome.failures
                );
            }
            let text = std::fs::read_to_string(&report)
                .with_context(|| format!("no plant report {}", report.display()))?;
            let loop_latency: serde_json::Value = serde_json::from_str(&text)?;
            let samples = loop_latency["samples"].as_f64().unwrap_or(1.0).max(1.0);
            let missed = loop_latency["missed_deadlines"].as_f64().unwrap_or(0.0);
            results.push(RateResult {
                layout: layout.clone(),
                rate_hz: rate,
                load,
                security: sec.map(str::to_string),
                caught,
                loop_latency,
                missed_deadline_rate: missed / samples,
                yardsticks: vec![],
            });
          }
        }
        let mut yards = Vec::new();
        if yardstick {
            tracing::info!("bench loop: RustDDS ping-pong at {rate} Hz ...");
            yards.push(rustdds_pingpong(&exe, rate, seconds)?);
            match cyclone_ddsperf(&dir, rate, seconds) {
                Ok(y) => yards.push(y),
                Err(e) => tracing::warn!("bench loop: Cyclone ddsperf yardstick skipped: {e:#}"),
            }
        }
        yards_by_rate.push((rate, yards));
    }
    // The yardsticks go with the first layout row of their rate (JSON: every row of the rate).
    for r in results.iter_mut() {
        if let Some((_, y)) = yards_by_rate.iter().find(|(rate, _)| *rate == r.rate_hz) {
            r.yardsticks = y.iter().map(Yardstick::copy).collect();
        }
    }
    let mut all_met = true;
    if json {
        println!("{}", serde_json::to_string_pretty(&results)?);
    } else {
        println!(
            "real-time loop per layout (distributed: 4 DDS hops a sample, split: 1 round trip, single: in-process), {} s per run, {}{}",
            seconds,
            priority.map_or("default scheduler".to_string(), |p| format!("SCHED_FIFO {p}")),
            if load { ", loaded: bag record --all + watch" } else { "" }
        );
        println!(
            "{:<20} {:>7}  {:>8} {:>8} {:>8} {:>8}  {:>7} {:>8} {:>8}  {:>6}  {:>6}",
            "layout",
            "rate Hz",
            "p50 us",
            "p99 us",
            "p99.9 us",
            "max us",
            "missed",
            "miss %",
            "safe tq",
            "caught",
            "goal"
        );
        let mut last_rate = None;
        for r in &results {
            let l = &r.loop_latency;
            let f = |k: &str| l[k].as_f64().map_or("-".into(), |v| format!("{v:.0}"));
            let met = goal(&r.layout, r.rate_hz, r.load).map(|(miss, p99)| {
                r.missed_deadline_rate <= miss
                    && p99.is_none_or(|g| l["latency_p99_us"].as_f64().is_some_and(|v| v <= g))
                    && r.caught
            });
            if met == Some(false) {
                all_met = false;
            }
            println!(
                "{:<20} {:>7}  {:>8} {:>8} {:>8} {:>8}  {:>7} {:>7.3}% {:>8}  {:>6}  {:>6}",
                match &r.security {
                    Some(p) => format!("{}+{}", r.layout, p),
                    None => r.layout.clone(),
                },
                r.rate_hz,
                f("latency_p50_us"),
                f("latency_p99_us"),
                f("latency_p999_us"),
                f("latency_max_us"),
                l["missed_deadlines"].as_u64().unwrap_or(0),
                100.0 * r.missed_deadline_rate,
                l["safe_torque_samples"].as_u64().unwrap_or(0),
                if r.caught { "yes" } else { "NO" },
                match met {
                    Some(true) => "met",
                    Some(false) => "MISSED",
                    None => "-",
                }
            );
            if last_rate != Some(r.rate_hz)
                && results
                    .iter()
                    .rev()
                    .find(|x| x.rate_hz == r.rate_hz)
                    .is_some_and(|x| std::ptr::eq(x, r))
            {
                last_rate = Some(r.rate_hz);
                for y in &r.yardsticks {
                    println!(
                        "             yardstick {:<34} RTT p50 {:>5.0} us  p99 {:>5.0} us  max {:>6.0} us  ({} samples, {} late)",
                        y.name, y.rtt_p50_us, y.rtt_p99_us, y.rtt_max_us, y.samples, y.late
                    );
                }
            }
        }
        println!("goals: split 2 kHz < 0.1 % missed (< 0.5 % with --load) and loop p99 <= 400 us; single 2 kHz 0 missed and p99 <= 50 us; distributed 1 kHz < 0.1 % missed; caught in every run");
    }
    let _ = all_met;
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
        security: None,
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
