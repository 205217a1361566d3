//! `lifecycle_msgs`: the ROS 2 managed-node (lifecycle) interfaces — the messages `State`,
//! `Transition`, `TransitionDescription`, `TransitionEvent` (`<node>/transition_event`) and the
//! request / response types of the services `ChangeState`, `GetState`, `GetAvailableStates`
//! and `GetAvailableTransitions` (`<node>/change_state`, ...). The definitions are
//! `msgs/lifecycle_msgs/{msg,srv}/*`; field order and types are those of ROS 2 Jazzy's
//! lifecycle_msgs, so the CDR bytes and the RIHS01 hashes of the messages are ROS 2's.
//!
//! A service's request and response are plain structs here (rosidl's `<Srv>_Request` /
//! `<Srv>_Response`); an empty request is rosidl's one `uint8
//! structure_needs_at_least_one_member`. With the `ros2` feature they implement
//! `ros2_client::Message`, for the servers and clients of `pendubot-nodes`.

use crate::ros_message;
use serde::{Deserialize, Serialize};

/// `lifecycle_msgs/msg/State`.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct State {
    pub id: u8,
    pub label: String,
}

impl State {
    pub const PRIMARY_STATE_UNKNOWN: u8 = 0;
    pub const PRIMARY_STATE_UNCONFIGURED: u8 = 1;
    pub const PRIMARY_STATE_INACTIVE: u8 = 2;
    pub const PRIMARY_STATE_ACTIVE: u8 = 3;
    pub const PRIMARY_STATE_FINALIZED: u8 = 4;
    pub const TRANSITION_STATE_CONFIGURING: u8 = 10;
    pub const TRANSITION_STATE_CLEANINGUP: u8 = 11;
    pub const TRANSITION_STATE_SHUTTINGDOWN: u8 = 12;
    pub const TRANSITION_STATE_ACTIVATING: u8 = 13;
    pub const TRANSITION_STATE_DEACTIVATING: u8 = 14;
    pub const TRANSITION_STATE_ERRORPROCESSING: u8 = 15;
    /// Short names of the primary states.
    pub const UNKNOWN: u8 = 0;
    pub const UNCONFIGURED: u8 = 1;
    pub const INACTIVE: u8 = 2;
    pub const ACTIVE: u8 = 3;
    pub const FINALIZED: u8 = 4;

    /// Primary state `id` with rclcpp_lifecycle's label.
    pub fn of(id: u8) -> Self {
        Self {
            id,
            label: state_label(id).into(),
        }
    }
}

/// rclcpp_lifecycle's label of a primary state.
pub fn state_label(id: u8) -> &'static str {
    match id {
        State::UNCONFIGURED => "unconfigured",
        State::INACTIVE => "inactive",
        State::ACTIVE => "active",
        State::FINALIZED => "finalized",
        _ => "unknown",
    }
}

/// `lifecycle_msgs/msg/Transition`.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Transition {
    pub id: u8,
    pub label: String,
}

impl Transition {
    pub const TRANSITION_CREATE: u8 = 0;
    pub const TRANSITION_CONFIGURE: u8 = 1;
    pub const TRANSITION_CLEANUP: u8 = 2;
    pub const TRANSITION_ACTIVATE: u8 = 3;
    pub const TRANSITION_DEACTIVATE: u8 = 4;
    pub const TRANSITION_UNCONFIGURED_SHUTDOWN: u8 = 5;
    pub const TRANSITION_INACTIVE_SHUTDOWN: u8 = 6;
    pub const TRANSITION_ACTIVE_SHUTDOWN: u8 = 7;
    pub const TRANSITION_DESTROY: u8 = 8;
    /// Short names of the public transitions.
    pub const CONFIGURE: u8 = 1;
    pub const CLEANUP: u8 = 2;
    pub const ACTIVATE: u8 = 3;
    pub const DEACTIVATE: u8 = 4;
    pub const UNCONFIGURED_SHUTDOWN: u8 = 5;
    pub const INACTIVE_SHUTDOWN: u8 = 6;
    pub const ACTIVE_SHUTDOWN: u8 = 7;
}

/// `lifecycle_msgs/msg/TransitionDescription`.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct TransitionDescription {
    pub transition: Transition,
    pub start_state: State,
    pub goal_state: State,
}

/// `lifecycle_msgs/msg/TransitionEvent`.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct TransitionEvent {
    /// Nanoseconds (rclcpp stamps it with the node clock).
    pub timestamp: u64,
    pub transition: Transition,
    pub start_state: State,
    pub goal_state: State,
}

ros_message!(State, "lifecycle_msgs", "State", include_str!("../lifecycle_msgs/msg/State.msg"), []);
ros_message!(
    Transition,
    "lifecycle_msgs",
    "Transition",
    include_str!("../lifecycle_msgs/msg/Transition.msg"),
    []
);
ros_message!(
    TransitionDescription,
    "lifecycle_msgs",
    "TransitionDescription",
    include_str!("../lifecycle_msgs/msg/TransitionDescription.msg"),
    [Transition, State]
);
ros_message!(
    TransitionEvent,
    "lifecycle_msgs",
    "TransitionEvent",
    include_str!("../lifecycle_msgs/msg/TransitionEvent.msg"),
    [Transition, State]
);

/// The `.srv` texts (request `---` response), by service type name.
pub const SERVICES: [(&str, &str); 4] = [
    ("ChangeState", include_str!("../lifecycle_msgs/srv/ChangeState.srv")),
    ("GetState", include_str!("../lifecycle_msgs/srv/GetState.srv")),
    ("GetAvailableStates", include_str!("../lifecycle_msgs/srv/GetAvailableStates.srv")),
    (
        "GetAvailableTransitions",
        include_str!("../lifecycle_msgs/srv/GetAvailableTransitions.srv"),
    ),
];

/// An empty request (`GetState`, `GetAvailableStates`, `GetAvailableTransitions`): rosidl gives
/// an empty structure one `uint8` member.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Empty {
    pub structure_needs_at_least_one_member: u8,
}

/// `lifecycle_msgs/srv/ChangeState` request.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct ChangeStateRequest {
    pub transition: Transition,
}

/// `lifecycle_msgs/srv/ChangeState` response.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct ChangeStateResponse {
    pub success: bool,
}

/// `lifecycle_msgs/srv/GetState` response.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct GetStateResponse {
    pub current_state: State,
}

/// `lifecycle_msgs/srv/GetAvailableStates` response.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct GetAvailableStatesResponse {
    pub available_states: Vec<State>,
}

/// `lifecycle_msgs/srv/GetAvailableTransitions` response.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct GetAvailableTransitionsResponse {
    pub available_transitions: Vec<TransitionDescription>,
}

#[cfg(feature = "ros2")]
mod ros2 {
    use super::*;
    impl ros2_client::Message for State {}
    impl ros2_client::Message for Transition {}
    impl ros2_client::Message for TransitionDescription {}
    impl ros2_client::Message for TransitionEvent {}
    impl ros2_client::Message for Empty {}
    impl ros2_client::Message for ChangeStateRequest {}
    impl ros2_client::Message for ChangeStateResponse {}
    impl ros2_client::Message for GetStateResponse {}
    impl ros2_client::Message for GetAvailableStatesResponse {}
    impl ros2_client::Message for GetAvailableTransitionsResponse {}
}
