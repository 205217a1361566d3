//! `pendubot_msgs`: our own topics (definitions in `msgs/msg/*.msg`, embedded verbatim).
//!
//! Field order and types mirror the `.msg` files exactly; CDR is positional.

use crate::ros_message;
use crate::std_msgs::Header;
use serde::{Deserialize, Serialize};

/// `pendubot_msgs/msg/StateEstimate`: the observer's x̂ at one sample.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct StateEstimate {
    /// stamp = sample time of the measurement.
    pub header: Header,
    /// Loop sample index k.
    pub sample: u64,
    /// Observer name.
    pub observer: String,
    /// `[φ1 rad, φ̇1 rad/s, φ2 rad, φ̇2 rad/s]`.
    pub x_hat: [f64; 4],
}

/// `pendubot_msgs/msg/SupervisorStatus`: ξ = (x̂, q, p, τ) and the law to run, per sample.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct SupervisorStatus {
    pub header: Header,
    pub sample: u64,
    /// Estimate the jumps were evaluated on.
    pub x_hat: [f64; 4],
    /// Logic mode (`Q_*`).
    pub q: i8,
    /// Path (`P_*`).
    pub p: u8,
    /// Time in mode (s).
    pub tau: f64,
    pub steps_in_mode: u64,
    /// `Law::name()` of pendubot-core, e.g. "kappa_u".
    pub active_law: String,
    /// The law (re)started at this sample.
    pub law_entered: bool,
    pub w_u: f64,
    pub w_r: f64,
    pub w_ur: f64,
    pub w_ru: f64,
    /// Sample time of the last jump (s).
    pub last_jump_time: f64,
    pub last_jump_from: i8,
    pub last_jump_to: i8,
    /// SPEC §4 rule number, 0 = no jump yet.
    pub last_jump_rule: u8,
    /// A jump happened at this sample.
    pub jumped: bool,
    /// Cumulative calibration offsets `[φ1, φ2]` (rad).
    pub angle_offsets: [f64; 2],
    /// Offsets re-zeroed at this sample.
    pub rezeroed: bool,
}

impl SupervisorStatus {
    pub const Q_CATCH_UPRIGHT: i8 = -3;
    pub const Q_CATCH_REST: i8 = -2;
    pub const Q_RECOVERY: i8 = 0;
    pub const Q_THROW_DOWN: i8 = 1;
    pub const Q_THROW_UP: i8 = 2;
    pub const Q_RESET: i8 = 4;
    pub const P_FROM_UR: u8 = 1;
    pub const P_FROM_RU: u8 = 2;
}

/// `pendubot_msgs/msg/TorqueCommand`: a controller's answer to one sample.
///
/// No `Default`: a defaulted torque of 0 would read as a real command; use [`Self::none`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TorqueCommand {
    /// stamp = stamp of the sample answered.
    pub header: Header,
    /// Sample index answered.
    pub sample: u64,
    /// Shoulder torque (N·m); NaN = no command.
    pub torque: f64,
    /// Controller node name.
    pub source: String,
    /// Law that computed it.
    pub law: String,
    /// Real time: predicted torques of the next samples (sample + 1, ...); NaN ends it; empty
    /// when the sender has none.
    pub horizon: Vec<f64>,
}

impl TorqueCommand {
    /// "No command" for `sample` (torque NaN): the sender yields this sample.
    pub fn none(header: Header, sample: u64, source: String) -> Self {
        Self {
            header,
            sample,
            torque: f64::NAN,
            source,
            law: String::new(),
            horizon: Vec::new(),
        }
    }

    /// False for the NaN "no command" marker.
    pub fn is_command(&self) -> bool {
        !self.torque.is_nan()
    }
}

/// `pendubot_msgs/msg/DisturbanceRequest`: ask the sim plant to inject a disturbance.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct DisturbanceRequest {
    pub header: Header,
    /// Echoed in the ack.
    pub id: u32,
    /// `TORQUE_PULSE`, `VELOCITY_KICK`, `ENCODER_OFFSET` or `SENSOR_NOISE`.
    pub kind: u8,
    /// 1 or 2.
    pub joint: u8,
    /// N·m / rad/s / counts / rad (std), by kind.
    pub value: f64,
    /// Duration (s), pulse and noise kinds only.
    pub duration: f64,
    /// Sim time to apply (s); negative = as soon as possible.
    pub at: f64,
}

impl DisturbanceRequest {
    pub const TORQUE_PULSE: u8 = 0;
    pub const VELOCITY_KICK: u8 = 1;
    pub const ENCODER_OFFSET: u8 = 2;
    pub const SENSOR_NOISE: u8 = 3;
}

/// `pendubot_msgs/msg/Setpoint`: the NMPC's target equilibrium in unified mode.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Setpoint {
    pub header: Header,
    /// A named equilibrium; empty: the explicit angles.
    pub name: String,
    /// rad, from the upward vertical.
    pub phi1: f64,
    /// rad, relative.
    pub phi2: f64,
}

/// `pendubot_msgs/msg/DisturbanceAck`: the plant's answer to a request.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct DisturbanceAck {
    pub header: Header,
    /// Id of the request answered.
    pub id: u32,
    pub applied: bool,
    /// Sim time it took effect (s); NaN if not applied.
    pub applied_at: f64,
    /// Why not applied (empty if applied).
    pub reason: String,
}

/// `pendubot_msgs/msg/Jump`: one jump of the supervisor, with the rule that fired.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Jump {
    pub header: Header,
    pub sample: u64,
    pub from_q: i8,
    pub to_q: i8,
    pub from_p: u8,
    pub to_p: u8,
    pub rule: u8,
    pub reason: String,
}

ros_message!(
    Jump,
    "pendubot_msgs",
    "Jump",
    include_str!("../msg/Jump.msg"),
    [Header]
);
ros_message!(
    StateEstimate,
    "pendubot_msgs",
    "StateEstimate",
    include_str!("../msg/StateEstimate.msg"),
    [Header]
);
ros_message!(
    SupervisorStatus,
    "pendubot_msgs",
    "SupervisorStatus",
    include_str!("../msg/SupervisorStatus.msg"),
    [Header]
);
ros_message!(
    TorqueCommand,
    "pendubot_msgs",
    "TorqueCommand",
    include_str!("../msg/TorqueCommand.msg"),
    [Header]
);
ros_message!(
    DisturbanceRequest,
    "pendubot_msgs",
    "DisturbanceRequest",
    include_str!("../msg/DisturbanceRequest.msg"),
    [Header]
);
ros_message!(
    Setpoint,
    "pendubot_msgs",
    "Setpoint",
    include_str!("../msg/Setpoint.msg"),
    [Header]
);
ros_message!(
    DisturbanceAck,
    "pendubot_msgs",
    "DisturbanceAck",
    include_str!("../msg/DisturbanceAck.msg"),
    [Header]
);
