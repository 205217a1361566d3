//! `rosgraph_msgs`: the `/clock` topic of sim time.

use crate::builtin_interfaces::Time;
use crate::ros_message;
use serde::{Deserialize, Serialize};

/// `rosgraph_msgs/msg/Clock`, published on `/clock` in sim-time mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Clock {
    pub clock: Time,
}

ros_message!(
    Clock,
    "rosgraph_msgs",
    "Clock",
    "# This message communicates the current time.
#
# For more information, see https://design.ros2.org/articles/clock_and_time.html.
builtin_interfaces/Time clock
",
    [Time]
);
