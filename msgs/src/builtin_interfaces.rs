//! `builtin_interfaces`: the wire forms of time points and durations.

use crate::ros_message;
use serde::{Deserialize, Serialize};

const NANOS_PER_SEC: i64 = 1_000_000_000;

/// `builtin_interfaces/msg/Time`: seconds and nanoseconds since the clock's epoch
/// (sim time: since the start of the run).
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Default, Serialize, Deserialize,
)]
pub struct Time {
    pub sec: i32,
    /// In [0, 1e9).
    pub nanosec: u32,
}

/// `builtin_interfaces/msg/Duration`: same layout as [`Time`].
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Default, Serialize, Deserialize,
)]
pub struct Duration {
    pub sec: i32,
    /// In [0, 1e9).
    pub nanosec: u32,
}

/// Splits nanoseconds into ROS's (floor seconds, non-negative nanoseconds), saturating at the
/// i32 range of `sec` (so -1.7 s is {sec: -2, nanosec: 3e8}).
fn split(nanos: i64) -> (i32, u32) {
    let sec = nanos.div_euclid(NANOS_PER_SEC);
    let ns = nanos.rem_euclid(NANOS_PER_SEC) as u32;
    if sec > i32::MAX as i64 {
        (i32::MAX, 999_999_999)
    } else if sec < i32::MIN as i64 {
        (i32::MIN, 0)
    } else {
        (sec as i32, ns)
    }
}

macro_rules! time_like {
    ($ty:ident) => {
        impl $ty {
            pub const ZERO: Self = Self { sec: 0, nanosec: 0 };

            /// From nanoseconds (saturating at the `i32` seconds range).
            pub fn from_nanos(nanos: i64) -> Self {
                let (sec, nanosec) = split(nanos);
                Self { sec, nanosec }
            }

            pub fn to_nanos(self) -> i64 {
                self.sec as i64 * NANOS_PER_SEC + self.nanosec as i64
            }

            /// From seconds, rounded to the nearest nanosecond (loop times are `k * Ts` in f64).
            pub fn from_secs_f64(secs: f64) -> Self {
                Self::from_nanos((secs * 1e9).round() as i64)
            }

            pub fn as_secs_f64(self) -> f64 {
                self.sec as f64 + self.nanosec as f64 * 1e-9
            }
        }
    };
}
time_like!(Time);
time_like!(Duration);

ros_message!(
    Time,
    "builtin_interfaces",
    "Time",
    "# This message communicates ROS Time defined here:
# https://design.ros2.org/articles/clock_and_time.html

# The seconds component, valid over all int32 values.
int32 sec

# The nanoseconds component, valid in the range [0, 1e9).
uint32 nanosec
",
    []
);

ros_message!(
    Duration,
    "builtin_interfaces",
    "Duration",
    "# Duration defines a period between two time points.
# Messages of this datatype are of ROS Time following this design:
# https://design.ros2.org/articles/clock_and_time.html

# Seconds component, range is valid over any possible int32 value.
int32 sec

# Nanoseconds component in the range of [0, 1e9).
uint32 nanosec
",
    []
);
