//! Service types: names, `.srv` texts, RIHS01 hashes (std_srvs/SetBool against the hashes
//! ROS 2 Jazzy generates) and byte-level CDR fixtures of every request and response (XCDR1
//! rules as in cdr_fixtures.rs: a layout change fails here).

use byteorder::LittleEndian;
use pendubot_msgs::srv::pendubot_srvs::*;
use pendubot_msgs::srv::std_srvs::*;
use pendubot_msgs::srv::{all_services, service, Part, RosService};
use serde::{de::DeserializeOwned, Serialize};
use std::fmt::Debug;

const ENCAP: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

fn check<T: Serialize + DeserializeOwned + PartialEq + Debug>(msg: &T, expected: &[&[u8]]) {
    let expected = expected.concat();
    let mut payload = Vec::new();
    cdr_encoding::to_writer::<T, LittleEndian, _>(&mut payload, msg).unwrap();
    let mut got = ENCAP.to_vec();
    got.extend_from_slice(&payload);
    assert_eq!(got, expected, "\n got {got:02x?}\nwant {expected:02x?}");
    let (back, used) = cdr_encoding::from_bytes::<T, LittleEndian>(&expected[4..]).unwrap();
    assert_eq!(used, expected.len() - 4);
    assert_eq!(&back, msg);
}

const ONE: [u8; 8] = [0, 0, 0, 0, 0, 0, 0xf0, 0x3f];
const HALF: [u8; 8] = [0, 0, 0, 0, 0, 0, 0xe0, 0x3f];
const TWO: [u8; 8] = [0, 0, 0, 0, 0, 0, 0, 0x40];
const MINUS_ONE: [u8; 8] = [0, 0, 0, 0, 0, 0, 0xf0, 0xbf];

#[test]
fn names_and_dds_types() {
    let t = Trigger::DEF;
    assert_eq!(t.full_name(), "std_srvs/srv/Trigger");
    assert_eq!(t.dds_type_name(Part::Request), "std_srvs::srv::dds_::Trigger_Request_");
    assert_eq!(t.dds_type_name(Part::Response), "std_srvs::srv::dds_::Trigger_Response_");
    assert_eq!(SetBool::DEF.full_name(), "std_srvs/srv/SetBool");
    assert_eq!(SetSetpoint::DEF.full_name(), "pendubot_msgs/srv/SetSetpoint");
    assert_eq!(
        SetSetpoint::DEF.dds_type_name(Part::Request),
        "pendubot_msgs::srv::dds_::SetSetpoint_Request_"
    );
    assert_eq!(service("std_srvs/srv/SetBool"), Some(SetBool::DEF));
    assert_eq!(service("std_srvs/srv/Empty"), None);
    assert_eq!(all_services().len(), 3);
}

#[test]
fn srv_texts() {
    let path = format!("{}/srv/SetSetpoint.srv", env!("CARGO_MANIFEST_DIR"));
    let file = std::fs::read_to_string(&path).unwrap();
    assert_eq!(SetSetpoint::DEF.text(), file, "{path}");
    assert!(file.is_ascii());
    assert!(SetSetpoint::DEF.request.contains("float64 apply_at"));
    assert!(SetSetpoint::DEF.response.starts_with("# Whether"));
    assert_eq!(Trigger::DEF.request, "");
    assert!(Trigger::DEF.text().starts_with("---\nbool success"));
}

/// The hashes `rosidl_generator_type_description` gives std_srvs/srv/SetBool in Jazzy.
#[test]
fn set_bool_hashes_are_jazzys() {
    let d = SetBool::DEF;
    assert_eq!(d.type_hash(None).unwrap(), "RIHS01_abe9e4bb6b41b40e6789712c00ec8871923e089af3f667a79992a428cff2da0a");
    assert_eq!(d.type_hash(Some(Part::Request)).unwrap(), "RIHS01_c62fbb99d94e1b25e8ef9e109f9581956bb1b3361a45a4e5810c36a90d29932e");
    assert_eq!(d.type_hash(Some(Part::Response)).unwrap(), "RIHS01_d0814e7f7b4880ab77e9c57426c7aa1562ab69f11eef8e2e968812f9cbd0b059");
    assert_eq!(d.type_hash(Some(Part::Event)).unwrap(), "RIHS01_3c4c20015afb4303eafd347b1d6a786f171a89c814726961a9593ef10df878cf");
    // The full description refers to Time, ServiceEventInfo and the three parts, sorted.
    let names: Vec<String> = d
        .type_description(None)
        .unwrap()
        .referenced_type_descriptions
        .iter()
        .map(|t| t.type_name.clone())
        .collect();
    assert_eq!(
        names,
        [
            "builtin_interfaces/msg/Time",
            "service_msgs/msg/ServiceEventInfo",
            "std_srvs/srv/SetBool_Event",
            "std_srvs/srv/SetBool_Request",
            "std_srvs/srv/SetBool_Response",
        ]
    );
    for s in all_services() {
        for part in [None, Some(Part::Request), Some(Part::Response), Some(Part::Event)] {
            assert!(pendubot_msgs::type_hash::is_rihs01(&s.type_hash(part).unwrap()));
        }
    }
    // An empty request is rosidl's one-member structure.
    let req = Trigger::DEF.type_description(Some(Part::Request)).unwrap();
    assert_eq!(req.type_description.fields[0].name, "structure_needs_at_least_one_member");
}

#[test]
fn trigger_bytes() {
    check(&TriggerRequest::default(), &[&ENCAP, &[0x00]]);
    check(
        &TriggerResponse { success: true, message: "ok".into() },
        &[&ENCAP, &[0x01, 0, 0, 0], &[3, 0, 0, 0], b"ok\0"],
    );
}

#[test]
fn set_bool_bytes() {
    check(&SetBoolRequest { data: true }, &[&ENCAP, &[0x01]]);
    check(&SetBoolRequest { data: false }, &[&ENCAP, &[0x00]]);
    check(
        &SetBoolResponse { success: false, message: "no".into() },
        &[&ENCAP, &[0x00, 0, 0, 0], &[3, 0, 0, 0], b"no\0"],
    );
}

#[test]
fn set_setpoint_bytes() {
    // string at 0 (4 + 6 bytes), float64s aligned to 8: padding 10..16.
    check(
        &SetSetpointRequest { name: "up_up".into(), phi1: 1.0, phi2: 0.5, apply_at: -1.0 },
        &[&ENCAP, &[6, 0, 0, 0], b"up_up\0", &[0; 6], &ONE, &HALF, &MINUS_ONE],
    );
    // bool at 0, padding to 4, string "" (4 + 1), padding 9..16, three float64s.
    check(
        &SetSetpointResponse { success: true, message: String::new(), phi1: 0.5, phi2: 1.0, u_ref: 2.0 },
        &[&ENCAP, &[1, 0, 0, 0], &[1, 0, 0, 0], &[0], &[0; 7], &HALF, &ONE, &TWO],
    );
}
