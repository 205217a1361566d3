//! `pendubot` — one command for the Pendubot throw-and-catch stack.

mod bag_cmd;
mod bench;
mod bench_loop;
mod bench_mpc;
mod bench_observers;
mod bench_robustness;
mod bench_swingup;
mod design_cmd;
mod foxglove_cmd;
mod inject_cmd;
mod lifecycle_cmd;
mod monte_carlo;
mod param_cmd;
mod plot;
mod plot_cmd;
mod security_cmd;
mod service_cmd;
mod setpoint_cmd;
mod sim_cmd;
mod sim_output;
mod topic_cmd;
mod urdf;
mod watch_cmd;

use anyhow::Result;
use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(name = "pendubot", version, about = "Pendubot hybrid throw-and-catch supervisor: design, simulate, benchmark", long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
    /// Level of the log records shown (and, in node processes, published on /rosout): off,
    /// error, warn, info (default), debug, trace. Wins over RUST_LOG, which takes a full
    /// tracing filter (e.g. `RUST_LOG=pendubot=debug,rustdds=warn`); `pendubot launch` hands
    /// the level to its nodes.
    #[arg(long, global = true, value_name = "LEVEL", value_parser = clap::builder::PossibleValuesParser::new(pendubot_nodes::logging::LEVELS))]
    log_level: Option<String>,
}

#[derive(Subcommand)]
enum Command {
    /// Compute LQR gains, throw schedules, catch thresholds and timers for a plant.
    ///
    /// CONFIG is a plant file (keys: ts, plant, controller) or a scenario. The result is the
    /// design file the supervisor loads (`controller.design` in a scenario).
    Design(design_cmd::DesignArgs),
    /// Run the offline closed loop of a scenario at Ts, or a Monte Carlo campaign.
    Sim(sim_output::SimArgs),
    /// Bring up the whole ROS 2 graph of a launch config, each node its own process.
    ///
    /// Log lines are prefixed with the node name; SIGINT and SIGTERM stop every node (SIGKILL
    /// after the config's shutdown_timeout_s); exits non-zero when a node fails.
    Launch {
        /// Launch config (YAML). Default: launch-configs/default.yaml.
        config: Option<PathBuf>,
        /// Record a bag into this directory (overrides `record.path` of the config, keeps its
        /// `record.topics`; all topics otherwise); the plant starts once the recorder matched.
        #[arg(long)]
        record: Option<PathBuf>,
    },
    /// Inject a disturbance into the running graph's plant (acknowledged with the time it
    /// takes effect; exit 0 applied, 1 rejected, 2 no answer or bad arguments).
    Inject(inject_cmd::InjectArgs),
    /// New target of the NMPC of a running graph in unified mode (seed 004): a named
    /// equilibrium or --phi1/--phi2, published on the setpoint topic.
    Setpoint(setpoint_cmd::SetpointArgs),
    /// Figures of a run or a bag: angles and mode vs time, the (φ1, φ2) plane by mode,
    /// energies against thresholds (SVG).
    Plot(plot_cmd::PlotArgs),
    /// rosbag2 MCAP bags: record topics, show info, play back with the original timing.
    Bag(bag_cmd::BagArgs),
    /// Live terminal dashboard of a running graph (mode, energies vs thresholds, angles,
    /// torque, topic rates, jump log).
    Watch(watch_cmd::WatchArgs),
    /// Topics of any ROS 2 graph on the domain: list, info (QoS), echo, hz.
    Topic(topic_cmd::TopicArgs),
    /// Parameters of any ROS 2 node on the domain, as `ros2 param`: list, get, set
    /// (live, `--at T` for a deterministic sample), describe, dump, load.
    Param(param_cmd::ParamArgs),
    /// Lifecycle of managed ROS 2 nodes (the controllers), as `ros2 lifecycle`: get, set
    /// TRANSITION, list.
    Lifecycle(lifecycle_cmd::LifecycleArgs),
    /// Services of any ROS 2 graph on the domain, as `ros2 service`: list (with types), type,
    /// call NAME TYPE 'YAML' (the operator services: calibrate, hold, redesign, set_setpoint).
    Service(service_cmd::ServiceArgs),
    /// Run one container of a launch config (`containers:` or a `layout:`'s: several nodes in
    /// one process, in-process passing between them).
    Container {
        /// Container name as in the launch config (`control`, `graph` for the shipped layouts).
        name: String,
        /// Launch config (YAML).
        #[arg(long)]
        config: PathBuf,
    },
    /// Run one node of a launch config alone in this process (so nodes can run on different
    /// machines).
    Node {
        /// Node name as in the launch config's `nodes` (plant, observer, supervisor, ...).
        name: String,
        /// Launch config (YAML).
        #[arg(long)]
        config: PathBuf,
    },
    /// Live bridge to Foxglove / Lichtblick (Foxglove WebSocket protocol, ros2msg schemas):
    /// every decodable topic of the domain, lazily subscribed, loop topics down-sampled per
    /// client; publishes robot_description (URDF) and /tf. Localhost by default.
    Foxglove(foxglove_cmd::FoxgloveArgs),
    /// Print the URDF of a plant (from its physical parameters, or θ with nominal lengths).
    Urdf(urdf::UrdfArgs),
    /// Benchmarks.
    Bench(bench::BenchArgs),
    /// DDS Security keystores (SROS2 layout): create-keystore, create-enclave,
    /// create-permission, generate-artifacts (docs/security.md).
    Security(security_cmd::SecurityArgs),
}

fn main() -> ExitCode {
    pendubot_nodes::alloc_probe::set_installed();
    let cli = Cli::parse();
    let node = match &cli.command {
        Command::Node { name, .. } | Command::Container { name, .. } => Some(name.as_str()),
        _ => None,
    };
    if let Err(e) = pendubot_nodes::logging::init(cli.log_level.as_deref(), node) {
        eprintln!("error: {e:#}");
        return ExitCode::from(2);
    }
    let result: Result<bool> = match cli.command {
        Command::Design(a) => design_cmd::run(a),
        Command::Sim(a) => sim_cmd::run(a),
        Command::Bench(a) => bench::run(a),
        Command::Launch { config, record } => launch(
            config.unwrap_or_else(|| PathBuf::from("launch-configs/default.yaml")),
            record,
        ),
        Command::Node { name, config } => pendubot_nodes::run_node(&config, &name),
        Command::Container { name, config } => pendubot_nodes::run_container(&config, &name),
        Command::Inject(a) => inject_cmd::run(a),
        Command::Setpoint(a) => setpoint_cmd::run(a),
        Command::Topic(a) => topic_cmd::run(a),
        Command::Param(a) => param_cmd::run(a),
        Command::Lifecycle(a) => lifecycle_cmd::run(a),
        Command::Service(a) => service_cmd::run(a),
        Command::Plot(a) => plot_cmd::run(a),
        Command::Watch(a) => watch_cmd::run(a),
        Command::Bag(a) => bag_cmd::run(a),
        Command::Foxglove(a) => foxglove_cmd::run(a),
        Command::Urdf(a) => urdf::run(a),
        Command::Security(a) => security_cmd::run(a),
    };
    match result {
        Ok(true) => ExitCode::SUCCESS,
        Ok(false) => ExitCode::from(1),
        Err(e) => {
            tracing::error!("{e:#}");
            ExitCode::from(2)
        }
    }
}

fn launch(config: PathBuf, record: Option<PathBuf>) -> Result<bool> {
    let exe = std::env::current_exe()?;
    let outcome =
        pendubot_nodes::launch::launch_recording(&config, &exe, record.as_deref(), &mut |line| {
            println!("{line}")
        })?;
    for (name, why) in &outcome.failures {
        tracing::error!("launch: node {name} failed: {why}");
    }
    Ok(outcome.success())
}

/// Default locations inside the repository (the binary may run from anywhere: paths are
/// relative to the current directory, as users pass them).
pub fn default_scenario() -> PathBuf {
    PathBuf::from("launch-configs/scenarios/swing-up-from-rest.yaml")
}
