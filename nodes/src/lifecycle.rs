//! ROS 2 managed-node lifecycle (`lifecycle_msgs`, types in `pendubot_msgs::lifecycle_msgs`) of
//! the controller nodes and the plant/driver: the `change_state`, `get_state`,
//! `get_available_states` and `get_available_transitions` services and the `transition_event`
//! topic under the node's name, as rclcpp_lifecycle offers them (`ros2 lifecycle get/set`,
//! `pendubot lifecycle get/set`).
//!
//! States: unconfigured (1) → configure → inactive (2) → activate → active (3), back with
//! deactivate / cleanup, shutdown to finalized (4). A controller computes and publishes its
//! torque commands only while active; when it is not, the plant gets no command for the
//! samples of its laws and applies its safe torque (lockstep: after `command_timeout_s`; real
//! time: the watchdog). The driver applies the controllers' commands only while active, the
//! safe torque otherwise (`bringup::DriverGate`). Nodes start unconfigured; the launcher
//! configures and activates them over these services (a process started alone, or restarted,
//! does it itself: `bringup`), each transition announced on `transition_event`.
//!
//! The loop reads the state from one atomic per node (no lock, no allocation).

use ros2_client::service::Server;
use ros2_client::{Node, Publisher};
use std::sync::atomic::{AtomicU8, Ordering};
use std::sync::Arc;
use tracing::{info, warn};

// The lifecycle_msgs types (msgs/lifecycle_msgs, with their type hashes and CDR fixtures).
pub use pendubot_msgs::lifecycle_msgs::{
    state_label, ChangeStateRequest, ChangeStateResponse, Empty, GetAvailableStatesResponse,
    GetAvailableTransitionsResponse, GetStateResponse, State, Transition, TransitionDescription,
    TransitionEvent,
};

/// The transitions from `state`: (id, label, goal).
pub fn transitions(state: u8) -> &'static [(u8, &'static str, u8)] {
    match state {
        State::UNCONFIGURED => &[
            (Transition::CONFIGURE, "configure", State::INACTIVE),
            (Transition::UNCONFIGURED_SHUTDOWN, "shutdown", State::FINALIZED),
        ],
        State::INACTIVE => &[
            (Transition::CLEANUP, "cleanup", State::UNCONFIGURED),
            (Transition::ACTIVATE, "activate", State::ACTIVE),
            (Transition::INACTIVE_SHUTDOWN, "shutdown", State::FINALIZED),
        ],
        State::ACTIVE => &[
            (Transition::DEACTIVATE, "deactivate", State::INACTIVE),
            (Transition::ACTIVE_SHUTDOWN, "shutdown", State::FINALIZED),
        ],
        _ => &[],
    }
}

/// The transition of `state` named by id (non-zero) or label.
pub fn find(state: u8, id: u8, label: &str) -> Option<(u8, &'static str, u8)> {
    transitions(state)
        .iter()
        .copied()
        .find(|(i, l, _)| (id != 0 && *i == id) || (id == 0 && *l == label))
}

/// The lifecycle state of one node, shared with its loop.
#[derive(Debug)]
pub struct Lifecycle(AtomicU8);

impl Lifecycle {
    pub fn new() -> Self {
        Self(AtomicU8::new(State::UNCONFIGURED))
    }
    #[inline]
    pub fn active(&self) -> bool {
        self.0.load(Ordering::Relaxed) == State::ACTIVE
    }
    pub fn state(&self) -> u8 {
        self.0.load(Ordering::Relaxed)
    }
    fn set(&self, s: u8) {
        self.0.store(s, Ordering::Relaxed);
    }
}

impl Default for Lifecycle {
    fn default() -> Self {
        Self::new()
    }
}

/// The lifecycle services and topic of one node.
pub struct Managed {
    fqn: String,
    state: Arc<Lifecycle>,
    change: Server<ChangeStateRequest, ChangeStateResponse>,
    get: Server<Empty, GetStateResponse>,
    available: Server<Empty, GetAvailableTransitionsResponse>,
    states: Server<Empty, GetAvailableStatesResponse>,
    events: Publisher<TransitionEvent>,
    /// The plant/driver (applies torque), not a controller (publishes commands).
    driver: bool,
}

impl Managed {
    /// This managed node is the driver (only the log lines differ).
    pub fn driver(mut self) -> Self {
        self.driver = true;
        self
    }

    pub fn new(node: &mut Node, fqn: &str, state: Arc<Lifecycle>) -> anyhow::Result<Self> {
        let pkg = "lifecycle_msgs";
        let full = format!("{fqn}/transition_event");
        let name = ros2_client::Name::parse(&full)
            .map_err(|e| anyhow::anyhow!("topic name {full}: {e:?}"))?;
        let topic = node
            .create_topic(
                &name,
                ros2_client::MessageTypeName::new(pkg, "TransitionEvent"),
                &crate::dds::QosClass::Diagnostics.profile(),
            )
            .map_err(|e| anyhow::anyhow!("cannot create topic {full}: {e:?}"))?;
        let events = node
            .create_publisher(&topic, None)
            .map_err(|e| anyhow::anyhow!("cannot publish {full}: {e:?}"))?;
        Ok(Self {
            fqn: fqn.into(),
            change: crate::params::server(node, fqn, "change_state", pkg, "ChangeState")?,
            get: crate::params::server(node, fqn, "get_state", pkg, "GetState")?,
            available: crate::params::server(
                node,
                fqn,
                "get_available_transitions",
                pkg,
                "GetAvailableTransitions",
            )?,
            states: crate::params::server(node, fqn, "get_available_states", pkg, "GetAvailableStates")?,
            events,
            state,
            driver: false,
        })
    }

    /// Runs transition `id`/`label`; false if it is not available from the current state.
    pub fn transition(&self, id: u8, label: &str) -> bool {
        let from = self.state.state();
        let Some((tid, tlabel, goal)) = find(from, id, label) else {
            warn!(
                "{}: lifecycle: no transition {} from {}",
                self.fqn,
                if id != 0 { id.to_string() } else { label.to_string() },
                state_label(from)
            );
            return false;
        };
        self.state.set(goal);
        info!(
            "{}: lifecycle: {tlabel}: {} -> {}{}",
            self.fqn,
            state_label(from),
            state_label(goal),
            match (self.driver, goal == State::ACTIVE, from == State::ACTIVE) {
                (false, true, _) => " (computing and publishing torque commands)",
                (false, false, true) => " (no torque commands: the plant applies its safe torque for this node's laws)",
                (true, true, _) => " (applying the controllers' commands from the next sample)",
                (true, false, true) => " (the safe torque from the next sample)",
                _ => "",
            }
        );
        let ev = TransitionEvent {
            timestamp: crate::runner::wall_nanos().max(0) as u64,
            transition: Transition {
                id: tid,
                label: tlabel.into(),
            },
            start_state: State::of(from),
            goal_state: State::of(goal),
        };
        if let Err(e) = self.events.publish(ev) {
            warn!("{}: transition_event: {e:?}", self.fqn);
        }
        true
    }
}

impl crate::params::Extra for Managed {
    fn poll(&mut self) -> bool {
        let mut any = false;
        while let Ok(Some((id, req))) = self.change.receive_request() {
            any = true;
            let ok = self.transition(req.transition.id, &req.transition.label);
            if let Err(e) = self.change.send_response(id, ChangeStateResponse { success: ok }) {
                warn!("{}: change_state reply: {e:?}", self.fqn);
            }
        }
        while let Ok(Some((id, _))) = self.get.receive_request() {
            any = true;
            let r = GetStateResponse {
                current_state: State::of(self.state.state()),
            };
            if let Err(e) = self.get.send_response(id, r) {
                warn!("{}: get_state reply: {e:?}", self.fqn);
            }
        }
        while let Ok(Some((id, _))) = self.available.receive_request() {
            any = true;
            let from = self.state.state();
            let r = GetAvailableTransitionsResponse {
                available_transitions: transitions(from)
                    .iter()
                    .map(|(i, l, g)| TransitionDescription {
                        transition: Transition {
                            id: *i,
                            label: (*l).into(),
                        },
                        start_state: State::of(from),
                        goal_state: State::of(*g),
                    })
                    .collect(),
            };
            if let Err(e) = self.available.send_response(id, r) {
                warn!("{}: get_available_transitions reply: {e:?}", self.fqn);
            }
        }
        while let Ok(Some((id, _))) = self.states.receive_request() {
            any = true;
            let r = GetAvailableStatesResponse {
                available_states: [State::UNCONFIGURED, State::INACTIVE, State::ACTIVE, State::FINALIZED]
                    .into_iter()
                    .map(State::of)
                    .collect(),
            };
            if let Err(e) = self.states.send_response(id, r) {
                warn!("{}: get_available_states reply: {e:?}", self.fqn);
            }
        }
        any
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    use serde::Serialize;

    fn cdr<T: Serialize>(v: &T) -> Vec<u8> {
        let mut out = Vec::new();
        cdr_encoding::to_writer::<T, byteorder::LittleEndian, _>(&mut out, v).unwrap();
        out
    }

    #[test]
    fn the_state_machine_follows_rclcpp_lifecycle() {
        assert_eq!(find(State::UNCONFIGURED, 0, "configure"), Some((1, "configure", 2)));
        assert_eq!(find(State::INACTIVE, 3, ""), Some((3, "activate", 3)));
        assert_eq!(find(State::ACTIVE, 0, "deactivate"), Some((4, "deactivate", 2)));
        assert_eq!(find(State::ACTIVE, 0, "configure"), None);
        assert_eq!(find(State::FINALIZED, 0, "activate"), None);
    }

    #[test]
    fn cdr_layouts_follow_the_msg_field_order() {
        // ChangeState request: Transition {uint8 id, string label}.
        let req = ChangeStateRequest {
            transition: Transition {
                id: 4,
                label: "deactivate".into(),
            },
        };
        let mut want = vec![4u8, 0, 0, 0, 11, 0, 0, 0];
        want.extend_from_slice(b"deactivate\0");
        assert_eq!(cdr(&req), want);
        assert_eq!(cdr(&Empty::default()), vec![0u8]);
        let st = GetStateResponse {
            current_state: State::of(State::ACTIVE),
        };
        let mut want = vec![3u8, 0, 0, 0, 7, 0, 0, 0];
        want.extend_from_slice(b"active\0");
        assert_eq!(cdr(&st), want);
        // TransitionEvent: uint64 timestamp first (8-aligned), then the three structs.
        let ev = TransitionEvent {
            timestamp: 5,
            transition: Transition {
                id: 3,
                label: "activate".into(),
            },
            start_state: State::of(2),
            goal_state: State::of(3),
        };
        let bytes = cdr(&ev);
        assert_eq!(&bytes[..9], &[5, 0, 0, 0, 0, 0, 0, 0, 3]);
    }
}
