//! `sensor_msgs`: joint states (the driver's measurement topic).

use crate::ros_message;
use crate::std_msgs::Header;
use serde::{Deserialize, Serialize};

/// `sensor_msgs/msg/JointState`. All arrays have one entry per joint, or are empty.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct JointState {
    pub header: Header,
    pub name: Vec<String>,
    /// rad (revolute).
    pub position: Vec<f64>,
    /// rad/s.
    pub velocity: Vec<f64>,
    /// N*m.
    pub effort: Vec<f64>,
}

ros_message!(
    JointState,
    "sensor_msgs",
    "JointState",
    "# This is a message that holds data to describe the state of a set of torque controlled joints.
#
# The state of each joint (revolute or prismatic) is defined by:
#  * the position of the joint (rad or m),
#  * the velocity of the joint (rad/s or m/s) and
#  * the effort that is applied in the joint (Nm or N).
#
# All arrays in this message should have the same size, or be empty.

std_msgs/Header header

string[] name
float64[] position
float64[] velocity
float64[] effort
",
    [Header]
);
