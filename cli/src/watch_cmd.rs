//! `pendubot watch`: a live terminal dashboard of a running graph — mode q/p/τ and its history,
//! energies against their thresholds, angles, torque, topic rates, the jump log with rules.
//! Plain ANSI (works over SSH and in tmux); redraws at 10 Hz; Ctrl-C (or SIGTERM) quits.

use anyhow::Result;
use clap::Args;
use pendubot_core::supervisor::{Rule, Thresholds};
use pendubot_msgs::pendubot_msgs::{Jump, SupervisorStatus, TorqueCommand};
use pendubot_msgs::sensor_msgs::JointState;
use pendubot_nodes::dds::{self, topics, Reactor};
use pendubot_nodes::graph::Setup;
use std::collections::VecDeque;
use std::fmt::Write as _;
use std::io::Write;
use std::path::PathBuf;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

#[derive(Args)]
pub struct WatchArgs {
    /// Launch config of the running graph (namespace, domain, thresholds from its design).
    #[arg(long, default_value = "launch-configs/default.yaml")]
    pub config: PathBuf,
    /// Stop after this many seconds (default: until Ctrl-C).
    #[arg(long)]
    pub duration: Option<f64>,
    /// DDS Security enclave to join with (secured graphs; default: <namespace>/tools, see
    /// docs/security.md).
    #[arg(long)]
    pub enclave: Option<String>,
}

/// Sample counter over the last second.
#[derive(Default)]
struct Rate {
    times: VecDeque<Instant>,
}

impl Rate {
    fn tick(&mut self, now: Instant) {
        self.times.push_back(now);
        while self
            .times
            .front()
            .is_some_and(|t| now.duration_since(*t) > Duration::from_secs(1))
        {
            self.times.pop_front();
        }
    }
    fn hz(&mut self, now: Instant) -> usize {
        while self
            .times
            .front()
            .is_some_and(|t| now.duration_since(*t) > Duration::from_secs(1))
        {
            self.times.pop_front();
        }
        self.times.len()
    }
}

fn bar(w: f64, threshold_marks: &[(f64, &str)], width: usize) -> String {
    // Log scale 1e-4 .. 1e1 J.
    let pos = |v: f64| {
        (((v.max(1e-4).log10() + 4.0) / 5.0).clamp(0.0, 1.0) * (width as f64 - 1.0)).round()
            as usize
    };
    let mut cells: Vec<char> = (0..width)
        .map(|i| if i <= pos(w) { '█' } else { '·' })
        .collect();
    for (v, _) in threshold_marks {
        let p = pos(*v);
        cells[p] = if p <= pos(w) { '▓' } else { '|' };
    }
    cells.into_iter().collect()
}

pub fn run(a: WatchArgs) -> Result<bool> {
    let setup = Setup::load(&a.config)?;
    let ns = setup.namespace().to_string();
    let th: Thresholds = setup
        .scenario
        .controller
        .supervisor
        .unwrap_or(setup.design.supervisor)
        .thresholds;
    let mut net = setup.network.clone();
    net.security =
        pendubot_nodes::security::for_tool(Some(&setup.launch), a.enclave.as_deref(), "tools")?;
    let ctx = dds::context(&net)?;
    let mut node = dds::node(&ctx, &ns, &format!("watch_{}", std::process::id()))?;
    let mut status_sub = dds::subscription::<SupervisorStatus>(&mut node, &ns, topics::STATUS)?;
    let mut jump_sub = dds::subscription::<Jump>(&mut node, &ns, topics::JUMPS)?;
    let mut js_sub = dds::subscription::<JointState>(&mut node, &ns, topics::JOINT_STATES)?;
    let mut cmd_sub = dds::subscription::<TorqueCommand>(&mut node, &ns, topics::TORQUE_COMMAND)?;
    let mut reactor = Reactor::new()?;
    reactor.register(&mut status_sub, 0)?;
    reactor.register(&mut jump_sub, 1)?;
    reactor.register(&mut js_sub, 2)?;
    reactor.register(&mut cmd_sub, 3)?;
    let stop = pendubot_nodes::stop_flag()?;
    let (mut r_status, mut r_js, mut r_cmd) = (Rate::default(), Rate::default(), Rate::default());
    let mut status: Option<SupervisorStatus> = None;
    let mut js: Option<JointState> = None;
    let mut cmd: Option<TorqueCommand> = None;
    let mut jumps: VecDeque<Jump> = VecDeque::new();
    let mut modes: VecDeque<(f64, i8)> = VecDeque::new();
    let t0 = Instant::now();
    let mut last_draw = Instant::now() - Duration::from_secs(1);
    let mut out = std::io::stdout();
    let _ = write!(out, "\x1b[?25l\x1b[2J");
    while !stop.load(Ordering::Relaxed) && a.duration.is_none_or(|d| t0.elapsed().as_secs_f64() < d)
    {
        let now = Instant::now();
        while let Some(s) = dds::take(&status_sub, "status") {
            r_status.tick(now);
            status = Some(s);
        }
        while let Some(j) = dds::take(&jump_sub, "jumps") {
            if j.from_q != j.to_q {
                modes.push_back((j.header.stamp.as_secs_f64(), j.to_q));
                if modes.len() > 12 {
                    modes.pop_front();
                }
            }
            jumps.push_back(j);
            if jumps.len() > 10 {
                jumps.pop_front();
            }
        }
        while let Some(m) = dds::take(&js_sub, "joint_states") {
            r_js.tick(now);
            js = Some(m);
        }
        while let Some(c) = dds::take(&cmd_sub, "torque_command") {
            r_cmd.tick(now);
            cmd = Some(c);
        }
        if now.duration_since(last_draw) >= Duration::from_millis(100) {
            last_draw = now;
            let mut f = String::new();
            let _ = writeln!(
                f,
                "\x1b[H\x1b[1mpendubot watch\x1b[0m  {}  domain {}   (Ctrl-C quits)\x1b[K",
                ns, setup.network.domain_id
            );
            match &status {
                None => {
                    let _ = writeln!(f, "waiting for {ns}/supervisor/status ...\x1b[K");
                }
                Some(s) => {
                    let _ = writeln!(
                        f,
                        "t = {:9.3} s   q = {:>2}  p = {}  tau = {:7.3} s   law {:<11}\x1b[K",
                        s.header.stamp.as_secs_f64(),
                        s.q,
                        s.p,
                        s.tau,
                        s.active_law
                    );
                    let hist: Vec<String> =
                        modes.iter().map(|(t, q)| format!("{q}@{t:.1}")).collect();
                    let _ = writeln!(f, "modes: {}\x1b[K", hist.join(" → "));
                    let _ = writeln!(
                        f,
                        "\x1b[K\nenergies (log scale 1e-4 .. 10 J; | marks a threshold)\x1b[K"
                    );
                    let rows: [(&str, f64, Vec<(f64, &str)>); 4] = [
                        ("W_u ", s.w_u, vec![(th.c_u, "c_u"), (th.c_u_exit, "c̄_u")]),
                        (
                            "W_r ",
                            s.w_r,
                            vec![
                                (th.c_r_to_u, "c_r→u"),
                                (th.c_r, "c_r"),
                                (th.c_r_exit, "c̄_r"),
                            ],
                        ),
                        ("W_ur", s.w_ur, vec![(th.c_ur_to_r, "c_ur→r")]),
                        ("W_ru", s.w_ru, vec![(th.c_ru_to_r, "c_ru→r")]),
                    ];
                    for (name, w, marks) in rows {
                        let names: Vec<String> =
                            marks.iter().map(|(v, n)| format!("{n} {v}")).collect();
                        let _ = writeln!(
                            f,
                            "  {name} {:>9.5} {}  {}\x1b[K",
                            w,
                            bar(w, &marks, 40),
                            names.join(", ")
                        );
                    }
                    let x = s.x_hat;
                    let _ = writeln!(f, "\x1b[K\nestimate: φ1 {:8.3} rad  φ̇1 {:8.3} rad/s   φ2 {:8.3} rad  φ̇2 {:8.3} rad/s\x1b[K", x[0], x[1], x[2], x[3]);
                }
            }
            if let Some(j) = &js {
                let _ = writeln!(f, "encoders: φ1 {:8.3} rad  φ2 {:8.3} rad   applied torque (prev. sample) {:7.3} N·m\x1b[K", j.position.first().unwrap_or(&f64::NAN), j.position.get(1).unwrap_or(&f64::NAN), j.effort.first().unwrap_or(&f64::NAN));
            }
            if let Some(c) = &cmd {
                let _ = writeln!(
                    f,
                    "command:  {:7.3} N·m from {} ({})\x1b[K",
                    c.torque, c.source, c.law
                );
            }
            let _ = writeln!(f, "\x1b[K\nrates: joint_states {} Hz   supervisor/status {} Hz   torque_command {} Hz\x1b[K", r_js.hz(now), r_status.hz(now), r_cmd.hz(now));
            let _ = writeln!(f, "\x1b[K\njumps (newest last)\x1b[K");
            for j in &jumps {
                let what = if j.from_q == j.to_q {
                    format!("p {} -> {}", j.from_p, j.to_p)
                } else {
                    format!("q {:>2} -> {:>2}", j.from_q, j.to_q)
                };
                let _ = writeln!(
                    f,
                    "  t = {:9.4} s  {what}  rule {:>2}: {}\x1b[K",
                    j.header.stamp.as_secs_f64(),
                    j.rule,
                    Rule::describe_number(j.rule)
                );
            }
            let _ = write!(f, "\x1b[J");
            let _ = out.write_all(f.as_bytes());
            let _ = out.flush();
        }
        reactor.wait(Instant::now() + Duration::from_millis(20));
    }
    let _ = write!(out, "\x1b[?25h\n");
    Ok(true)
}
