//! The ROS 2 graph of the Pendubot stack over DDS (ros2-client on RustDDS, no ROS installation):
//! each node is a thin adapter — subscribe, call its core stage, publish — around the same
//! `pendubot-core` code the offline simulator runs.
//!
//! Nodes: `plant` (driver + safety layer + simulated rig), `observer`, `supervisor`, and
//! controller nodes that each compute a set of laws, all run by one node runner ([`runner`]).
//! A process runs one node or a container of several (`containers:` / `layout:` in the launch
//! config); [`launch`] starts the processes.

pub mod alloc_probe;
pub mod bagging;
pub mod bringup;
pub mod command_gaps;
pub mod command_watch;
pub mod config;
pub mod convert;
pub mod dds;
pub mod driver;
pub mod files;
pub mod graph;
pub mod inject;
pub mod launch;
pub mod lifecycle;
pub mod logging;
pub mod mpc_worker;
pub mod params;
pub mod pingpong;
mod plant_node;
pub mod rt;
pub mod runner;
pub mod services;
pub mod security;
pub mod stats;
pub mod topic_tools;
pub mod types;
pub mod writer_filter;

use anyhow::{Context, Result};
use std::path::Path;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

/// Flag set by SIGINT or SIGTERM (both mean: stop cleanly).
pub fn stop_flag() -> Result<Arc<AtomicBool>> {
    let flag = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, Arc::clone(&flag))
            .context("installing the signal handler")?;
    }
    Ok(flag)
}

/// Runs node `name` of the launch config at `config` alone in this process (even if the config
/// puts it in a container: e.g. on another machine) until it finishes (the plant, at the end of
/// the scenario) or is stopped. Returns whether it completed its job.
pub fn run_node(config: &Path, name: &str) -> Result<bool> {
    let setup = graph::Setup::load(config)?;
    let cfg = &setup.launch.config;
    let spec = cfg.node(name)?.clone();
    let proc = config::ProcessSpec {
        name: name.to_string(),
        container: false,
        nodes: vec![name.to_string()],
        restart: spec.restart,
        max_restarts: spec.max_restarts,
        realtime_priority: spec.realtime_priority.or(cfg.realtime_priority),
        cpu_affinity: spec.cpu_affinity.clone(),
        lock_memory: spec.lock_memory.unwrap_or(cfg.lock_memory),
    };
    let stop = stop_flag()?;
    runner::run_process(&setup, &proc, &stop)
}

/// Runs container `name` of the launch config at `config` (or a node that runs alone in it).
pub fn run_container(config: &Path, name: &str) -> Result<bool> {
    let setup = graph::Setup::load(config)?;
    let proc = setup.launch.config.process(name)?;
    let stop = stop_flag()?;
    runner::run_process(&setup, &proc, &stop)
}
