//! `std_msgs`: the standard header of stamped messages.

use crate::builtin_interfaces::Time;
use crate::ros_message;
use serde::{Deserialize, Serialize};

/// `std_msgs/msg/Header`.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Header {
    /// Time of the data (for our topics: the control sample's time).
    pub stamp: Time,
    /// Coordinate frame; empty where no frame applies.
    pub frame_id: String,
}

impl Header {
    /// Header with `stamp` and no frame.
    pub fn at(stamp: Time) -> Self {
        Self {
            stamp,
            frame_id: String::new(),
        }
    }
}

ros_message!(
    Header,
    "std_msgs",
    "Header",
    "# Standard metadata for higher-level stamped data types.
# This is generally used to communicate timestamped data
# in a particular coordinate frame.

# Two-integer timestamp that is expressed as seconds and nanoseconds.
builtin_interfaces/Time stamp

# Transform frame with which this data is associated.
string frame_id
",
    [Time]
);
