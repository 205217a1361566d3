//! The ROS 2 graph of the Pendubot stack over DDS (ros2-client on RustDDS, no ROS installation):
//! each node is a thin adapter — subscribe, call its core stage, publish — around the same
//! `pendubot-core` code the offline simulator runs.
//!
//! Nodes: `plant` (driver + safety layer + simulated rig), `observer`, `supervisor`, and
//! controller nodes that each compute a set of laws. [`launch`] starts them as processes.

pub mod bagging;
pub mod command_gaps;
pub mod config;
pub mod convert;
pub mod dds;
pub mod driver;
pub mod files;
pub mod graph;
pub mod inject;
pub mod launch;
pub mod logging;
mod loop_nodes;
pub mod mpc_worker;
pub mod pingpong;
mod plant_node;
pub mod stats;
pub mod topic_tools;
pub mod types;

use anyhow::{Context, Result};
use config::NodeKind;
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

/// Runs node `name` of the launch config at `config` until it finishes (the plant, at the end of
/// the scenario) or is stopped. Returns whether it completed its job.
pub fn run_node(config: &Path, name: &str) -> Result<bool> {
    let setup = graph::Setup::load(config)?;
    let spec = setup.launch.config.node(name)?.clone();
    let stop = stop_flag()?;
    if let Some(prio) = setup.launch.config.realtime_priority {
        set_fifo(prio);
    }
    match spec.kind {
        NodeKind::Plant => plant_node::run(&setup, name, &stop),
        NodeKind::Observer => loop_nodes::observer(&setup, name, &stop),
        NodeKind::Supervisor => loop_nodes::supervisor(&setup, name, &stop),
        NodeKind::Controller => loop_nodes::controller(&setup, name, &spec.laws, &stop),
    }
}

/// SCHED_FIFO for this process (threads created afterwards inherit it).
fn set_fifo(priority: u8) {
    let param = libc::sched_param {
        sched_priority: priority as i32,
    };
    // SAFETY: plain syscall on the calling process with a valid parameter struct.
    let rc = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
    if rc != 0 {
        tracing::warn!(
            "cannot set SCHED_FIFO priority {priority}: {} (running with the default scheduler)",
            std::io::Error::last_os_error()
        );
    }
}
