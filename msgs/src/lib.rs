//! ROS 2 message layer of the Pendubot stack.
//!
//! Plain serde structs whose field order and types follow the `.msg` definitions exactly, so
//! that CDR (XCDR1, positional) encodes them byte for byte as rosidl-generated code does.
//! RustDDS peers match on topic and type *name* only (no type hash is exchanged), so [`MsgDef`]
//! carries the exact names plus the `.msg` text needed for rosbag2/MCAP schemas (`ros2msg`
//! encoding); [`type_hash`] computes the RIHS01 hashes ROS 2 Jazzy derives from that text.
//!
//! No DDS dependency here: nodes pass `T::PACKAGE` and `T::NAME` to
//! `ros2_client::MessageTypeName::new`.

pub mod builtin_interfaces;
pub mod diagnostic_msgs;
pub mod geometry_msgs;
pub mod lifecycle_msgs;
pub mod pendubot_msgs;
pub mod rcl_interfaces;
pub mod rosgraph_msgs;
pub mod sensor_msgs;
pub mod std_msgs;
pub mod srv;
pub mod tf2_msgs;
pub mod type_hash;

use serde::{de::DeserializeOwned, Serialize};

/// Static description of one message type: its names, its own `.msg` text and the message
/// types its fields use.
#[derive(Debug, PartialEq, Eq)]
pub struct MsgDef {
    /// ROS package, e.g. `sensor_msgs`.
    pub package: &'static str,
    /// Type name, e.g. `JointState`.
    pub name: &'static str,
    /// The type's own `.msg` text (fields and constants, no dependencies).
    pub text: &'static str,
    /// Message types used directly by its fields.
    pub deps: &'static [&'static MsgDef],
}

/// The 80-character delimiter line of the `ros2msg` schema format.
pub const SCHEMA_DELIMITER: &str =
    "================================================================================";

impl MsgDef {
    /// `pkg/msg/Type`: the name ROS tools (`ros2 topic`, rosbag2, MCAP schema names) use.
    pub fn full_name(&self) -> String {
        format!("{}/msg/{}", self.package, self.name)
    }

    /// `pkg/Type`: how `.msg` files (and `MSG:` lines of schemas) refer to the type.
    pub fn short_name(&self) -> String {
        format!("{}/{}", self.package, self.name)
    }

    /// `pkg::msg::dds_::Type_`: the DDS type name the rmw layers put on the wire.
    pub fn dds_type_name(&self) -> String {
        format!("{}::msg::dds_::{}_", self.package, self.name)
    }

    /// All nested types, each once, in the order [`Self::schema_text`] lists them.
    pub fn dependencies(&self) -> Vec<&'static MsgDef> {
        let mut seen = Vec::new();
        self.walk(&mut seen, &mut None);
        seen
    }

    /// Complete definition in the MCAP / rosbag2 `ros2msg` encoding: the root text, then for
    /// each nested type a blank line, 80 `=`, `MSG: pkg/Type` and its text. Order as rosbag2's
    /// `LocalMessageDefinitionSource`: depth first, siblings sorted by name, each type once.
    pub fn schema_text(&self) -> String {
        let mut out = String::new();
        self.walk(&mut Vec::new(), &mut Some(&mut out));
        out
    }

    fn walk(&self, seen: &mut Vec<&'static MsgDef>, out: &mut Option<&mut String>) {
        if let Some(o) = out.as_deref_mut() {
            o.push_str(self.text);
        }
        let mut deps: Vec<&'static MsgDef> = self.deps.to_vec();
        deps.sort_by_key(|d| d.short_name());
        for d in deps {
            if seen
                .iter()
                .any(|s| s.package == d.package && s.name == d.name)
            {
                continue;
            }
            seen.push(d);
            if let Some(o) = out.as_deref_mut() {
                o.push('\n');
                o.push_str(SCHEMA_DELIMITER);
                o.push_str("\nMSG: ");
                o.push_str(&d.short_name());
                o.push('\n');
            }
            d.walk(seen, out);
        }
    }
}

/// A type that can be published / subscribed as a ROS 2 message.
pub trait RosMessage: Serialize + DeserializeOwned {
    /// Names and definition of the type.
    const DEF: &'static MsgDef;
    /// ROS package (first argument of `MessageTypeName::new`).
    const PACKAGE: &'static str = Self::DEF.package;
    /// Type name (second argument of `MessageTypeName::new`).
    const NAME: &'static str = Self::DEF.name;

    /// `pkg/msg/Type`.
    fn full_name() -> String {
        Self::DEF.full_name()
    }
    /// `pkg::msg::dds_::Type_`.
    fn dds_type_name() -> String {
        Self::DEF.dds_type_name()
    }
    /// Schema text in the `ros2msg` encoding (see [`MsgDef::schema_text`]).
    fn schema_text() -> String {
        Self::DEF.schema_text()
    }
    /// RIHS01 type hash (see [`type_hash`]).
    fn type_hash() -> Result<String, type_hash::TypeHashError> {
        Self::DEF.type_hash()
    }
}

/// Implements [`RosMessage`] for `$ty` as `$pkg/msg/$name` with `.msg` text `$text` and the
/// message types of its fields `$dep`.
macro_rules! ros_message {
    ($ty:ty, $pkg:literal, $name:literal, $text:expr, [$($dep:ty),* $(,)?]) => {
        impl $crate::RosMessage for $ty {
            const DEF: &'static $crate::MsgDef = &$crate::MsgDef {
                package: $pkg,
                name: $name,
                text: $text,
                deps: &[$(<$dep as $crate::RosMessage>::DEF),*],
            };
        }
    };
}
pub(crate) use ros_message;

/// Calls `$callback!(T1, T2, ...)` with every message type of this crate: the one list of the
/// types this build knows. [`all_definitions`] and the type-erased registry of the nodes
/// (`pendubot_nodes::types`) are derived from it.
#[macro_export]
macro_rules! for_all_messages {
    ($callback:ident) => {
        $callback! {
            $crate::pendubot_msgs::Jump,
            $crate::builtin_interfaces::Time,
            $crate::builtin_interfaces::Duration,
            $crate::std_msgs::Header,
            $crate::sensor_msgs::JointState,
            $crate::rosgraph_msgs::Clock,
            $crate::diagnostic_msgs::KeyValue,
            $crate::diagnostic_msgs::DiagnosticStatus,
            $crate::diagnostic_msgs::DiagnosticArray,
            $crate::pendubot_msgs::StateEstimate,
            $crate::pendubot_msgs::SupervisorStatus,
            $crate::pendubot_msgs::TorqueCommand,
            $crate::pendubot_msgs::DisturbanceRequest,
            $crate::pendubot_msgs::DisturbanceAck,
            $crate::rcl_interfaces::Log,
            $crate::pendubot_msgs::Setpoint,
            $crate::std_msgs::StringMsg,
            $crate::geometry_msgs::Vector3,
            $crate::geometry_msgs::Quaternion,
            $crate::geometry_msgs::Transform,
            $crate::geometry_msgs::TransformStamped,
            $crate::tf2_msgs::TFMessage,
            $crate::lifecycle_msgs::State,
            $crate::lifecycle_msgs::Transition,
            $crate::lifecycle_msgs::TransitionDescription,
            $crate::lifecycle_msgs::TransitionEvent
        }
    };
}

/// Every message type of this crate, for tools that register schemas up front.
pub fn all_definitions() -> &'static [&'static MsgDef] {
    macro_rules! defs {
        ($($ty:ty),*) => {
            &[$(<$ty as RosMessage>::DEF),*]
        };
    }
    for_all_messages!(defs)
}
