//! ROS 2 service types: `std_srvs/srv/Trigger` and `std_srvs/srv/SetBool` (as ROS 2's
//! std_srvs defines them) and ours in `pendubot_msgs/srv/` (`msgs/srv/*.srv`).
//!
//! A service `pkg/srv/Name` is two messages on the wire, `pkg::srv::dds_::Name_Request_` and
//! `pkg::srv::dds_::Name_Response_` (the `.srv` text before and after `---`), serialized as
//! messages are (CDR, positional; an empty part has rosidl's one member
//! `uint8 structure_needs_at_least_one_member`). Its RIHS01 type hash (REP 2011) is the hash
//! of the description `pkg/srv/Name` with the fields `request_message`, `response_message`
//! and `event_message` (types `Name_Request`, `Name_Response`, `Name_Event`), where the
//! synthesized `Name_Event` is `service_msgs/ServiceEventInfo info`, `Name_Request[<=1]
//! request`, `Name_Response[<=1] response` — as `rosidl_generator_type_description` makes it.

use crate::builtin_interfaces::Time;
use crate::type_hash::{
    field_type, Field, FieldType, IndividualTypeDescription, TypeDescription, TypeHashError,
};
use crate::{MsgDef, RosMessage};
use serde::{de::DeserializeOwned, Deserialize, Serialize};
use std::collections::BTreeMap;

/// Static description of one service type.
#[derive(Debug, PartialEq, Eq)]
pub struct SrvDef {
    /// ROS package, e.g. `std_srvs`.
    pub package: &'static str,
    /// Service name, e.g. `Trigger`.
    pub name: &'static str,
    /// The `.srv` text before the `---` line (with its trailing newline; may be empty).
    pub request: &'static str,
    /// The `.srv` text after the `---` line.
    pub response: &'static str,
    /// Message types its fields use directly.
    pub deps: &'static [&'static MsgDef],
}

/// The part of a service a DDS topic carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Part {
    Request,
    Response,
    Event,
}

impl Part {
    pub fn suffix(self) -> &'static str {
        match self {
            Part::Request => "_Request",
            Part::Response => "_Response",
            Part::Event => "_Event",
        }
    }
}

/// `service_msgs/msg/ServiceEventInfo` (Jazzy), the fixed part of every service event.
const SERVICE_EVENT_INFO: &str = "service_msgs/msg/ServiceEventInfo";
const SERVICE_EVENT_INFO_TEXT: &str =
    "uint8 event_type\nbuiltin_interfaces/Time stamp\nchar[16] client_gid\nint64 sequence_number\n";

impl SrvDef {
    /// `pkg/srv/Name`: the name `ros2 service` prints and `ros2 service call` takes.
    pub fn full_name(&self) -> String {
        format!("{}/srv/{}", self.package, self.name)
    }

    /// The `.srv` text: request, `---`, response.
    pub fn text(&self) -> String {
        format!("{}---\n{}", self.request, self.response)
    }

    /// `pkg/srv/Name_Request` etc.
    pub fn part_name(&self, part: Part) -> String {
        format!("{}{}", self.full_name(), part.suffix())
    }

    /// `pkg::srv::dds_::Name_Request_` etc.: the DDS type names of the request and reply
    /// topics (`rq/<service>Request`, `rr/<service>Reply`).
    pub fn dds_type_name(&self, part: Part) -> String {
        format!("{}::srv::dds_::{}{}_", self.package, self.name, part.suffix())
    }

    /// Every individual description the service refers to, by name.
    fn known(&self) -> Result<BTreeMap<String, IndividualTypeDescription>, TypeHashError> {
        let mut known = BTreeMap::new();
        let mut add = |d: IndividualTypeDescription| {
            known.insert(d.type_name.clone(), d);
        };
        add(IndividualTypeDescription::from_text(
            &self.part_name(Part::Request),
            self.package,
            self.request,
        )?);
        add(IndividualTypeDescription::from_text(
            &self.part_name(Part::Response),
            self.package,
            self.response,
        )?);
        let nested = |type_id: u8, capacity: u64, name: String| FieldType {
            type_id,
            capacity,
            string_capacity: 0,
            nested_type_name: name,
        };
        let bounded = field_type::NESTED_TYPE + field_type::BOUNDED_SEQUENCE_OFFSET;
        add(IndividualTypeDescription {
            type_name: self.part_name(Part::Event),
            fields: vec![
                Field {
                    name: "info".into(),
                    field_type: nested(field_type::NESTED_TYPE, 0, SERVICE_EVENT_INFO.into()),
                },
                Field {
                    name: "request".into(),
                    field_type: nested(bounded, 1, self.part_name(Part::Request)),
                },
                Field {
                    name: "response".into(),
                    field_type: nested(bounded, 1, self.part_name(Part::Response)),
                },
            ],
        });
        add(IndividualTypeDescription::from_text(
            SERVICE_EVENT_INFO,
            "service_msgs",
            SERVICE_EVENT_INFO_TEXT,
        )?);
        let mut defs: Vec<&MsgDef> = vec![Time::DEF];
        for d in self.deps {
            defs.push(d);
            defs.extend(d.dependencies());
        }
        for d in defs {
            add(IndividualTypeDescription::from_msg(d.package, d.name, d.text)?);
        }
        let top = IndividualTypeDescription {
            type_name: self.full_name(),
            fields: [
                ("request_message", Part::Request),
                ("response_message", Part::Response),
                ("event_message", Part::Event),
            ]
            .into_iter()
            .map(|(n, p)| Field {
                name: n.into(),
                field_type: nested(field_type::NESTED_TYPE, 0, self.part_name(p)),
            })
            .collect(),
        };
        add(top);
        Ok(known)
    }

    /// The full description of the service (`None`) or of one of its parts.
    pub fn type_description(&self, part: Option<Part>) -> Result<TypeDescription, TypeHashError> {
        let name = part.map_or_else(|| self.full_name(), |p| self.part_name(p));
        TypeDescription::assemble(&name, &self.known()?)
    }

    /// RIHS01 hash of the service (`None`) or of one of its parts, as Jazzy announces them.
    pub fn type_hash(&self, part: Option<Part>) -> Result<String, TypeHashError> {
        Ok(self.type_description(part)?.rihs01())
    }
}

/// A service type: its definition and its request and response structs.
pub trait RosService {
    const DEF: &'static SrvDef;
    type Request: Serialize + DeserializeOwned + Clone + std::fmt::Debug + Default;
    type Response: Serialize + DeserializeOwned + Clone + std::fmt::Debug + Default;
}

macro_rules! ros_service {
    ($srv:ident, $req:ty, $resp:ty, $pkg:literal, $name:literal, $request:expr, $response:expr, [$($dep:ty),* $(,)?]) => {
        /// The service type (see [`RosService`]).
        #[derive(Debug, Clone, Copy, PartialEq, Eq)]
        pub struct $srv;
        impl RosService for $srv {
            const DEF: &'static SrvDef = &SrvDef {
                package: $pkg,
                name: $name,
                request: $request,
                response: $response,
                deps: &[$(<$dep as RosMessage>::DEF),*],
            };
            type Request = $req;
            type Response = $resp;
        }
    };
}

/// Splits a `.srv` file at its `---` line, at compile time: (request, response).
const fn split_srv(text: &'static str) -> (&'static str, &'static str) {
    let b = text.as_bytes();
    let mut i = 0;
    // The first line that is exactly "---".
    while i + 3 <= b.len() {
        let at_line_start = i == 0 || b[i - 1] == b'\n';
        if at_line_start && b[i] == b'-' && b[i + 1] == b'-' && b[i + 2] == b'-' && (i + 3 == b.len() || b[i + 3] == b'\n') {
            let (req, rest) = b.split_at(i);
            let resp = if rest.len() > 4 { rest.split_at(4).1 } else { rest.split_at(rest.len()).1 };
            // Safety of the conversion: split at ASCII bytes of a str.
            return match (std::str::from_utf8(req), std::str::from_utf8(resp)) {
                (Ok(a), Ok(b)) => (a, b),
                _ => panic!("not UTF-8"),
            };
        }
        i += 1;
    }
    panic!("a .srv file needs a --- line")
}

pub mod std_srvs {
    //! `std_srvs` (ROS 2 Jazzy): the generic operator service types.
    use super::*;

    const TRIGGER: (&str, &str) = (
        "",
        "bool success   # indicate successful run of triggered service\nstring message # informational, e.g. for error messages\n",
    );
    const SET_BOOL: (&str, &str) = (
        "bool data # e.g. for hardware enabling / disabling\n",
        "bool success   # indicate successful run of triggered service\nstring message # informational, e.g. for error messages\n",
    );

    /// `std_srvs/srv/Trigger` request: empty (rosidl's one member).
    #[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
    pub struct TriggerRequest {
        pub structure_needs_at_least_one_member: u8,
    }
    /// `std_srvs/srv/Trigger` response.
    #[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
    pub struct TriggerResponse {
        pub success: bool,
        pub message: String,
    }
    /// `std_srvs/srv/SetBool` request.
    #[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
    pub struct SetBoolRequest {
        pub data: bool,
    }
    /// `std_srvs/srv/SetBool` response.
    #[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
    pub struct SetBoolResponse {
        pub success: bool,
        pub message: String,
    }
    ros_service!(Trigger, TriggerRequest, TriggerResponse, "std_srvs", "Trigger", TRIGGER.0, TRIGGER.1, []);
    ros_service!(SetBool, SetBoolRequest, SetBoolResponse, "std_srvs", "SetBool", SET_BOOL.0, SET_BOOL.1, []);
}

pub mod pendubot_srvs {
    //! `pendubot_msgs/srv/*` (msgs/srv/*.srv).
    use super::*;

    const SET_SETPOINT: (&str, &str) = split_srv(include_str!("../srv/SetSetpoint.srv"));

    /// `pendubot_msgs/srv/SetSetpoint` request.
    #[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
    pub struct SetSetpointRequest {
        pub name: String,
        pub phi1: f64,
        pub phi2: f64,
        pub apply_at: f64,
    }
    /// `pendubot_msgs/srv/SetSetpoint` response.
    #[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
    pub struct SetSetpointResponse {
        pub success: bool,
        pub message: String,
        pub phi1: f64,
        pub phi2: f64,
        pub u_ref: f64,
    }
    ros_service!(SetSetpoint, SetSetpointRequest, SetSetpointResponse, "pendubot_msgs", "SetSetpoint", SET_SETPOINT.0, SET_SETPOINT.1, []);
}

/// Every service type of this crate.
pub fn all_services() -> &'static [&'static SrvDef] {
    &[
        <std_srvs::Trigger as RosService>::DEF,
        <std_srvs::SetBool as RosService>::DEF,
        <pendubot_srvs::SetSetpoint as RosService>::DEF,
    ]
}

/// The service type `pkg/srv/Name` of this crate, if known.
pub fn service(full_name: &str) -> Option<&'static SrvDef> {
    all_services().iter().copied().find(|d| d.full_name() == full_name)
}
