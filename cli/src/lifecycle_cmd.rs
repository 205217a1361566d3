//! `pendubot lifecycle get|set|list NODE [TRANSITION]`: `ros2 lifecycle` over the
//! `lifecycle_msgs` services of any managed ROS 2 node (ours: the controllers).

use crate::param_cmd::Remote;
use anyhow::Result;
use clap::{Args, Subcommand};
use pendubot_nodes::lifecycle::{
    ChangeStateRequest, ChangeStateResponse, Empty, GetAvailableTransitionsResponse,
    GetStateResponse, Transition,
};
use std::path::PathBuf;

#[derive(Args)]
pub struct LifecycleArgs {
    #[command(subcommand)]
    pub cmd: LifecycleCmd,
    /// Launch config of the running graph (namespace, domain, localhost-only).
    #[arg(long, global = true, default_value = "launch-configs/default.yaml")]
    pub config: PathBuf,
    /// How long to wait for the node's answer [s].
    #[arg(long, global = true, default_value_t = 10.0)]
    pub timeout: f64,
}

#[derive(Subcommand)]
pub enum LifecycleCmd {
    /// The node's current state (`active [3]`).
    Get { node: String },
    /// Run a transition: configure, cleanup, activate, deactivate, shutdown (or its id).
    Set { node: String, transition: String },
    /// The transitions available from the current state.
    List { node: String },
}

pub fn run(a: LifecycleArgs) -> Result<bool> {
    let node = match &a.cmd {
        LifecycleCmd::Get { node } | LifecycleCmd::Set { node, .. } | LifecycleCmd::List { node } => node.clone(),
    };
    let mut r = Remote::connect(&a.config, &node, a.timeout)?;
    match a.cmd {
        LifecycleCmd::Get { .. } => {
            let s: GetStateResponse = r.call("get_state", "lifecycle_msgs", "GetState", Empty::default())?;
            println!("{} [{}]", s.current_state.label, s.current_state.id);
            Ok(true)
        }
        LifecycleCmd::List { .. } => {
            let t: GetAvailableTransitionsResponse =
                r.call("get_available_transitions", "lifecycle_msgs", "GetAvailableTransitions", Empty::default())?;
            for d in t.available_transitions {
                println!("- {} [{}]\n\tStart: {}\n\tGoal: {}", d.transition.label, d.transition.id, d.start_state.label, d.goal_state.label);
            }
            Ok(true)
        }
        LifecycleCmd::Set { transition, .. } => {
            let (id, label) = match transition.parse::<u8>() {
                Ok(id) => (id, String::new()),
                Err(_) => (0, transition.clone()),
            };
            let resp: ChangeStateResponse = r.call(
                "change_state",
                "lifecycle_msgs",
                "ChangeState",
                ChangeStateRequest { transition: Transition { id, label } },
            )?;
            if resp.success {
                println!("Transitioning successful");
                Ok(true)
            } else {
                println!("Transitioning failed");
                Ok(false)
            }
        }
    }
}
