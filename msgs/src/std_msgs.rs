//! `std_msgs`: the standard header of stamped messages, and `String` (robot_description).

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

/// `std_msgs/msg/String` (what `robot_description` carries: the URDF text).
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct StringMsg {
    pub data: String,
}

ros_message!(
    StringMsg,
    "std_msgs",
    "String",
    "# This was originally provided as an example message.
# It is deprecated as of Foxy
# It is recommended to create your own semantically meaningful message.
# However if you would like to continue using this please use the equivalent in example_msgs.

string data
",
    []
);
