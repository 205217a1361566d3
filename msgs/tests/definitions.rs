//! Names, schema texts and the agreement between `.msg` texts and the Rust types.

use pendubot_msgs::builtin_interfaces::{Duration, Time};
use pendubot_msgs::diagnostic_msgs::{DiagnosticArray, DiagnosticStatus, KeyValue};
use pendubot_msgs::geometry_msgs::{Quaternion, Transform, TransformStamped, Vector3};
use pendubot_msgs::pendubot_msgs::*;
use pendubot_msgs::rcl_interfaces::Log;
use pendubot_msgs::rosgraph_msgs::Clock;
use pendubot_msgs::sensor_msgs::JointState;
use pendubot_msgs::std_msgs::{Header, StringMsg};
use pendubot_msgs::tf2_msgs::TFMessage;
use pendubot_msgs::{all_definitions, MsgDef, RosMessage, SCHEMA_DELIMITER};
use serde_yaml::Value;
use std::collections::BTreeSet;

const PRIMITIVES: [&str; 14] = [
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32",
    "uint32", "int64", "uint64", "string",
];

/// One non-comment line of a `.msg` text: `type name` or `type NAME=value`.
#[derive(Debug)]
struct Line<'a> {
    ty: &'a str,
    name: &'a str,
    constant: Option<&'a str>,
}

fn parse(text: &str) -> Vec<Line<'_>> {
    text.lines()
        .map(|l| l.split('#').next().unwrap().trim())
        .filter(|l| !l.is_empty())
        .map(|l| {
            let (ty, rest) = l
                .split_once(char::is_whitespace)
                .unwrap_or_else(|| panic!("bad line {l:?}"));
            let rest = rest.trim();
            match rest.split_once('=') {
                Some((n, v)) => Line {
                    ty,
                    name: n.trim(),
                    constant: Some(v.trim()),
                },
                None => {
                    // `TYPE NAME [DEFAULT]`: only geometry_msgs/Quaternion (`float64 w 1`)
                    // has default values; they are not part of the Rust type.
                    let mut words = rest.split_whitespace();
                    let name = words.next().unwrap_or_else(|| panic!("bad line {l:?}"));
                    assert!(
                        words.next().is_none() || ty.starts_with("float64"),
                        "default values only on the standard Quaternion: {l:?}"
                    );
                    Line {
                        ty,
                        name,
                        constant: None,
                    }
                }
            }
        })
        .collect()
}

/// `(base type, array length)`: `float64[4]` -> ("float64", Some(Some(4))), `T[]` -> Some(None).
fn split_array(ty: &str) -> (&str, Option<Option<usize>>) {
    match ty.split_once('[') {
        None => (ty, None),
        Some((base, n)) => {
            let n = n.trim_end_matches(']');
            (
                base,
                Some(if n.is_empty() {
                    None
                } else {
                    Some(n.parse().unwrap())
                }),
            )
        }
    }
}

/// Message types a text uses, qualified as rosbag2 does (`pkg/Type`).
fn referenced_types(def: &MsgDef) -> BTreeSet<String> {
    parse(def.text)
        .iter()
        .map(|l| split_array(l.ty).0)
        .filter(|t| !PRIMITIVES.contains(t))
        .map(|t| {
            if t.contains('/') {
                t.to_string()
            } else {
                format!("{}/{}", def.package, t)
            }
        })
        .collect()
}

#[test]
fn names() {
    assert_eq!(JointState::full_name(), "sensor_msgs/msg/JointState");
    assert_eq!(
        JointState::dds_type_name(),
        "sensor_msgs::msg::dds_::JointState_"
    );
    assert_eq!(
        (JointState::PACKAGE, JointState::NAME),
        ("sensor_msgs", "JointState")
    );
    assert_eq!(Clock::full_name(), "rosgraph_msgs/msg/Clock");
    assert_eq!(Clock::dds_type_name(), "rosgraph_msgs::msg::dds_::Clock_");
    assert_eq!(Time::full_name(), "builtin_interfaces/msg/Time");
    assert_eq!(
        Duration::dds_type_name(),
        "builtin_interfaces::msg::dds_::Duration_"
    );
    assert_eq!(Header::full_name(), "std_msgs/msg/Header");
    assert_eq!(KeyValue::full_name(), "diagnostic_msgs/msg/KeyValue");
    assert_eq!(
        DiagnosticStatus::full_name(),
        "diagnostic_msgs/msg/DiagnosticStatus"
    );
    assert_eq!(
        DiagnosticArray::dds_type_name(),
        "diagnostic_msgs::msg::dds_::DiagnosticArray_"
    );
    assert_eq!(
        StateEstimate::full_name(),
        "pendubot_msgs/msg/StateEstimate"
    );
    assert_eq!(
        SupervisorStatus::dds_type_name(),
        "pendubot_msgs::msg::dds_::SupervisorStatus_"
    );
    assert_eq!(
        TorqueCommand::full_name(),
        "pendubot_msgs/msg/TorqueCommand"
    );
    assert_eq!(
        DisturbanceRequest::full_name(),
        "pendubot_msgs/msg/DisturbanceRequest"
    );
    assert_eq!(
        DisturbanceAck::dds_type_name(),
        "pendubot_msgs::msg::dds_::DisturbanceAck_"
    );
    assert_eq!(Log::full_name(), "rcl_interfaces/msg/Log");
    assert_eq!(Log::dds_type_name(), "rcl_interfaces::msg::dds_::Log_");
    assert_eq!(Setpoint::full_name(), "pendubot_msgs/msg/Setpoint");
    assert_eq!(
        Setpoint::dds_type_name(),
        "pendubot_msgs::msg::dds_::Setpoint_"
    );
    assert_eq!(StringMsg::full_name(), "std_msgs/msg/String");
    assert_eq!(StringMsg::dds_type_name(), "std_msgs::msg::dds_::String_");
    assert_eq!(
        TFMessage::dds_type_name(),
        "tf2_msgs::msg::dds_::TFMessage_"
    );
    assert_eq!(
        TransformStamped::full_name(),
        "geometry_msgs/msg/TransformStamped"
    );
    let all: BTreeSet<String> = all_definitions().iter().map(|d| d.full_name()).collect();
    assert_eq!(all.len(), all_definitions().len(), "no duplicates");
}

#[test]
fn own_texts_are_the_msg_files() {
    for (def, file) in [
        (StateEstimate::DEF, "StateEstimate"),
        (SupervisorStatus::DEF, "SupervisorStatus"),
        (TorqueCommand::DEF, "TorqueCommand"),
        (DisturbanceRequest::DEF, "DisturbanceRequest"),
        (DisturbanceAck::DEF, "DisturbanceAck"),
        (Setpoint::DEF, "Setpoint"),
    ] {
        let path = format!("{}/msg/{file}.msg", env!("CARGO_MANIFEST_DIR"));
        assert_eq!(def.text, std::fs::read_to_string(&path).unwrap(), "{path}");
        assert!(
            def.text.is_ascii(),
            "{path}: keep .msg files ASCII for rosidl"
        );
    }
}

#[test]
fn lifecycle_msgs_texts_are_the_msg_files() {
    use pendubot_msgs::lifecycle_msgs::*;
    for def in [State::DEF, Transition::DEF, TransitionDescription::DEF, TransitionEvent::DEF] {
        let path = format!("{}/lifecycle_msgs/msg/{}.msg", env!("CARGO_MANIFEST_DIR"), def.name);
        assert_eq!(def.text, std::fs::read_to_string(&path).unwrap(), "{path}");
        assert!(all_definitions().iter().any(|d| d.full_name() == def.full_name()));
    }
    assert_eq!(TransitionEvent::dds_type_name(), "lifecycle_msgs::msg::dds_::TransitionEvent_");
    fields_of(&State::of(State::ACTIVE));
    fields_of(&Transition::default());
    fields_of(&TransitionDescription::default());
    fields_of(&TransitionEvent::default());
    for (name, text) in SERVICES {
        let path = format!("{}/lifecycle_msgs/srv/{name}.srv", env!("CARGO_MANIFEST_DIR"));
        assert_eq!(text, std::fs::read_to_string(&path).unwrap(), "{path}");
        assert_eq!(text.lines().filter(|l| *l == "---").count(), 1, "{path}: request --- response");
    }
}

/// Declared dependencies = the message types the text references (as rosbag2 parses them),
/// and the schema lists every nested type exactly once.
#[test]
fn schema_dependencies() {
    for def in all_definitions() {
        let declared: BTreeSet<String> = def.deps.iter().map(|d| d.short_name()).collect();
        assert_eq!(declared, referenced_types(def), "{}", def.full_name());

        // Expected closure, computed independently of MsgDef::dependencies.
        let mut closure = BTreeSet::new();
        let mut stack: Vec<&MsgDef> = def.deps.to_vec();
        while let Some(d) = stack.pop() {
            if closure.insert(d.short_name()) {
                stack.extend(d.deps.iter().copied());
            }
        }
        let schema = def.schema_text();
        assert!(schema.starts_with(def.text));
        let msg_lines: Vec<&str> = schema
            .lines()
            .filter_map(|l| l.strip_prefix("MSG: "))
            .collect();
        assert_eq!(
            msg_lines.len(),
            closure.len(),
            "{}: each nested type once",
            def.full_name()
        );
        assert_eq!(
            msg_lines
                .iter()
                .map(|s| s.to_string())
                .collect::<BTreeSet<_>>(),
            closure
        );
        assert_eq!(schema.matches(SCHEMA_DELIMITER).count(), closure.len());
        assert_eq!(def.dependencies().len(), closure.len());
        // Each dependency's block is exactly its text.
        for d in def.dependencies() {
            let head = format!("\n{SCHEMA_DELIMITER}\nMSG: {}\n{}", d.short_name(), d.text);
            assert_eq!(
                schema.matches(&head).count(),
                1,
                "{} in {}",
                d.short_name(),
                def.full_name()
            );
        }
    }
}

#[test]
fn schema_layout_matches_rosbag2() {
    // Depth first, siblings sorted by name: DiagnosticStatus (then its KeyValue) before Header.
    let d = "=".repeat(80);
    let expected = format!(
        "{}\n{d}\nMSG: diagnostic_msgs/DiagnosticStatus\n{}\n{d}\nMSG: diagnostic_msgs/KeyValue\n{}\n{d}\nMSG: std_msgs/Header\n{}\n{d}\nMSG: builtin_interfaces/Time\n{}",
        DiagnosticArray::DEF.text,
        DiagnosticStatus::DEF.text,
        KeyValue::DEF.text,
        Header::DEF.text,
        Time::DEF.text,
    );
    assert_eq!(DiagnosticArray::schema_text(), expected);
    assert_eq!(Time::schema_text(), Time::DEF.text);
    let names: Vec<String> = SupervisorStatus::DEF
        .dependencies()
        .iter()
        .map(|d| d.full_name())
        .collect();
    assert_eq!(
        names,
        ["std_msgs/msg/Header", "builtin_interfaces/msg/Time"]
    );
}

/// The Rust field names, order and kinds follow the `.msg` text (serde_yaml keeps field order).
fn check_fields(def: &MsgDef, v: &Value) {
    let Value::Mapping(m) = v else {
        panic!("{} is not a struct", def.full_name())
    };
    let fields: Vec<Line> = parse(def.text)
        .into_iter()
        .filter(|l| l.constant.is_none())
        .collect();
    let keys: Vec<&str> = m.keys().map(|k| k.as_str().unwrap()).collect();
    let names: Vec<&str> = fields.iter().map(|l| l.name).collect();
    assert_eq!(keys, names, "{} field order", def.full_name());
    for (l, val) in fields.iter().zip(m.values()) {
        let (base, arr) = split_array(l.ty);
        let elems: Vec<&Value> = match arr {
            None => vec![val],
            Some(n) => {
                let Value::Sequence(s) = val else {
                    panic!("{}.{} not a sequence", def.name, l.name)
                };
                if let Some(n) = n {
                    assert_eq!(s.len(), n, "{}.{} fixed length", def.name, l.name);
                }
                s.iter().collect()
            }
        };
        for e in elems {
            let ok = match base {
                "bool" => e.is_bool(),
                "string" => e.is_string(),
                "float32" | "float64" => e.is_f64(),
                t if PRIMITIVES.contains(&t) => e.is_i64() || e.is_u64(),
                t => {
                    let short = if t.contains('/') {
                        t.to_string()
                    } else {
                        format!("{}/{}", def.package, t)
                    };
                    let dep = def.deps.iter().find(|d| d.short_name() == short).unwrap();
                    check_fields(dep, e);
                    true
                }
            };
            assert!(ok, "{}.{}: {:?} is not a {}", def.name, l.name, e, l.ty);
        }
    }
}

fn fields_of<T: RosMessage>(m: &T) {
    check_fields(T::DEF, &serde_yaml::to_value(m).unwrap());
}

#[test]
fn rust_fields_follow_msg_text() {
    let h = Header {
        stamp: Time { sec: 1, nanosec: 2 },
        frame_id: "f".into(),
    };
    let kv = KeyValue {
        key: "k".into(),
        value: "v".into(),
    };
    let st = DiagnosticStatus {
        values: vec![kv.clone()],
        ..Default::default()
    };
    fields_of(&Time::default());
    fields_of(&Duration::default());
    fields_of(&h);
    fields_of(&Clock::default());
    fields_of(&JointState {
        header: h.clone(),
        name: vec!["a".into()],
        position: vec![0.0],
        velocity: vec![0.0],
        effort: vec![0.0],
    });
    fields_of(&kv);
    fields_of(&st);
    fields_of(&DiagnosticArray {
        header: h.clone(),
        status: vec![st],
    });
    fields_of(&Jump::default());
    fields_of(&StateEstimate::default());
    fields_of(&SupervisorStatus::default());
    fields_of(&TorqueCommand::none(h.clone(), 0, "c".into()));
    fields_of(&DisturbanceRequest::default());
    fields_of(&DisturbanceAck::default());
    fields_of(&Log::default());
    fields_of(&Setpoint::default());
    fields_of(&StringMsg { data: "u".into() });
    fields_of(&Vector3::default());
    fields_of(&Quaternion::default());
    fields_of(&Transform::default());
    fields_of(&TFMessage {
        transforms: vec![TransformStamped {
            header: h.clone(),
            child_frame_id: "link1".into(),
            transform: Transform::default(),
        }],
    });
}

#[test]
fn constants_match() {
    fn consts(def: &MsgDef) -> Vec<(String, i64)> {
        parse(def.text)
            .iter()
            .filter_map(|l| l.constant.map(|v| (l.name.to_string(), v.parse().unwrap())))
            .collect()
    }
    type S = SupervisorStatus;
    type D = DisturbanceRequest;
    type G = DiagnosticStatus;
    type L = Log;
    let s = |pairs: &[(&str, i64)]| {
        pairs
            .iter()
            .map(|(n, v)| (n.to_string(), *v))
            .collect::<Vec<_>>()
    };
    assert_eq!(
        consts(S::DEF),
        s(&[
            ("Q_CATCH_UPRIGHT", S::Q_CATCH_UPRIGHT.into()),
            ("Q_CATCH_REST", S::Q_CATCH_REST.into()),
            ("Q_RECOVERY", S::Q_RECOVERY.into()),
            ("Q_THROW_DOWN", S::Q_THROW_DOWN.into()),
            ("Q_THROW_UP", S::Q_THROW_UP.into()),
            ("Q_RESET", S::Q_RESET.into()),
            ("P_FROM_UR", S::P_FROM_UR.into()),
            ("P_FROM_RU", S::P_FROM_RU.into()),
        ])
    );
    assert_eq!(
        consts(D::DEF),
        s(&[
            ("TORQUE_PULSE", D::TORQUE_PULSE.into()),
            ("VELOCITY_KICK", D::VELOCITY_KICK.into()),
            ("ENCODER_OFFSET", D::ENCODER_OFFSET.into()),
            ("SENSOR_NOISE", D::SENSOR_NOISE.into()),
        ])
    );
    assert_eq!(
        consts(G::DEF),
        s(&[
            ("OK", G::OK.into()),
            ("WARN", G::WARN.into()),
            ("ERROR", G::ERROR.into()),
            ("STALE", G::STALE.into())
        ])
    );
    assert_eq!(
        consts(L::DEF),
        s(&[
            ("DEBUG", L::DEBUG.into()),
            ("INFO", L::INFO.into()),
            ("WARN", L::WARN.into()),
            ("ERROR", L::ERROR.into()),
            ("FATAL", L::FATAL.into()),
        ])
    );
}

#[test]
fn time_conversions() {
    assert_eq!(
        Time::from_secs_f64(-1.7),
        Time {
            sec: -2,
            nanosec: 300_000_000
        }
    );
    assert_eq!(
        Time::from_secs_f64(1.7),
        Time {
            sec: 1,
            nanosec: 700_000_000
        }
    );
    assert_eq!(Time::from_nanos(1_500_000_000).as_secs_f64(), 1.5);
    assert_eq!(Time::from_nanos(-1).to_nanos(), -1);
    assert_eq!(
        Time::from_nanos(i64::MAX),
        Time {
            sec: i32::MAX,
            nanosec: 999_999_999
        }
    );
    // k * Ts stamps are exact to the nanosecond.
    assert_eq!(
        Time::from_secs_f64(3500.0 * 0.0005),
        Time {
            sec: 1,
            nanosec: 750_000_000
        }
    );
}
