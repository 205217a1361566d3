//! Byte-level CDR fixtures: each expected vector is derived by hand from the XCDR1 rules that
//! rosidl's typesupport (Fast-CDR / Cyclone) applies, and compared with what RustDDS 0.15 puts
//! on the wire for ros2-client 0.12 publishers:
//! `no_key::DataWriterCdr<D>` = `CDRSerializerAdapter<D, LittleEndian>`, whose `to_bytes` is
//! `cdr_encoding::to_writer::<D, LittleEndian, _>`, and `SerializedPayload` prefixes the
//! representation identifier CDR_LE (00 01) and zero options (00 00).
//!
//! CDR rules used below (offsets count from the first byte after the 4-byte encapsulation):
//! * primitives are little-endian and aligned to their size (1, 2, 4, 8; float64/uint64 to 8);
//!   padding bytes are zero;
//! * string = uint32 length including the NUL terminator, the bytes, then NUL;
//! * `T[]` = uint32 element count, then the elements (each aligned as its type);
//! * `T[N]` = the N elements only, no count;
//! * bool, uint8/byte, int8 = 1 byte;
//! * nested messages are inlined with no alignment or padding of their own.

use byteorder::LittleEndian;
use pendubot_msgs::builtin_interfaces::{Duration, Time};
use pendubot_msgs::diagnostic_msgs::{DiagnosticArray, DiagnosticStatus, KeyValue};
use pendubot_msgs::pendubot_msgs::*;
use pendubot_msgs::rcl_interfaces::Log;
use pendubot_msgs::rosgraph_msgs::Clock;
use pendubot_msgs::sensor_msgs::JointState;
use pendubot_msgs::std_msgs::Header;
use serde::{de::DeserializeOwned, Serialize};
use std::fmt::Debug;

/// What RustDDS sends: encapsulation header, then the payload serialized from offset 0.
fn wire<T: Serialize>(msg: &T) -> Vec<u8> {
    let mut payload = Vec::new();
    cdr_encoding::to_writer::<T, LittleEndian, _>(&mut payload, msg).unwrap();
    let mut out = vec![0x00, 0x01, 0x00, 0x00];
    out.extend_from_slice(&payload);
    out
}

/// What a RustDDS subscription decodes (same crate, `CdrDeserializer<LittleEndian>`).
fn decode<T: DeserializeOwned>(bytes: &[u8]) -> T {
    assert_eq!(&bytes[..4], &ENCAP, "encapsulation");
    let (msg, used) = cdr_encoding::from_bytes::<T, LittleEndian>(&bytes[4..]).unwrap();
    assert_eq!(
        used,
        bytes.len() - 4,
        "decoder must consume the whole payload"
    );
    msg
}

/// Serialization equals the fixture, and decoding the fixture gives the message back.
fn check<T: Serialize + DeserializeOwned + PartialEq + Debug>(msg: &T, expected: &[&[u8]]) {
    let expected = expected.concat();
    let got = wire(msg);
    assert_eq!(got, expected, "\n got {got:02x?}\nwant {expected:02x?}");
    assert_eq!(&decode::<T>(&expected), msg);
}

/// Encapsulation: representation identifier CDR_LE = 00 01, options 00 00.
const ENCAP: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

// float64 values with short IEEE-754 patterns, little-endian.
const F_1: [u8; 8] = [0, 0, 0, 0, 0, 0, 0xf0, 0x3f]; // 1.0 = 0x3ff0_0000_0000_0000
const F_M1: [u8; 8] = [0, 0, 0, 0, 0, 0, 0xf0, 0xbf]; // -1.0
const F_05: [u8; 8] = [0, 0, 0, 0, 0, 0, 0xe0, 0x3f]; // 0.5
const F_025: [u8; 8] = [0, 0, 0, 0, 0, 0, 0xd0, 0x3f]; // 0.25
const F_15: [u8; 8] = [0, 0, 0, 0, 0, 0, 0xf8, 0x3f]; // 1.5
const F_M15: [u8; 8] = [0, 0, 0, 0, 0, 0, 0xf8, 0xbf]; // -1.5
const F_2: [u8; 8] = [0, 0, 0, 0, 0, 0, 0x00, 0x40]; // 2.0
const F_0: [u8; 8] = [0; 8]; // 0.0
const F_NAN: [u8; 8] = [0, 0, 0, 0, 0, 0, 0xf8, 0x7f]; // f64::NAN = 0x7ff8_0000_0000_0000

/// 1.5 s.
fn stamp_1_5() -> Time {
    Time {
        sec: 1,
        nanosec: 500_000_000,
    }
}

/// Bytes 0..13 of every message starting with `Header { stamp: 1.5 s, frame_id: "" }`.
const HEADER_1_5: [u8; 13] = [
    0x01, 0x00, 0x00, 0x00, // @0  stamp.sec int32 = 1 (aligned 4)
    0x00, 0x65, 0xcd, 0x1d, // @4  stamp.nanosec uint32 = 500_000_000 = 0x1dcd6500
    0x01, 0x00, 0x00, 0x00, // @8  frame_id length = 1 (empty string + NUL)
    0x00, //                   @12 frame_id NUL terminator
];

#[test]
fn time() {
    check(
        &Time {
            sec: -2,
            nanosec: 300_000_000,
        }, // -1.7 s in ROS form
        &[
            &ENCAP,
            &[0xfe, 0xff, 0xff, 0xff], // @0 sec int32 = -2 (two's complement, LE)
            &[0x00, 0xa3, 0xe1, 0x11], // @4 nanosec uint32 = 300_000_000 = 0x11e1a300
        ],
    );
}

#[test]
fn duration() {
    check(
        &Duration {
            sec: 1,
            nanosec: 700_000_000,
        },
        &[
            &ENCAP,
            &[0x01, 0x00, 0x00, 0x00], // @0 sec int32 = 1
            &[0x00, 0x27, 0xb9, 0x29], // @4 nanosec uint32 = 700_000_000 = 0x29b92700
        ],
    );
}

#[test]
fn header() {
    check(
        &Header {
            stamp: stamp_1_5(),
            frame_id: "map".into(),
        },
        &[
            &ENCAP,
            &HEADER_1_5[..8], // @0 stamp (sec, nanosec): nested struct inlined
            &[0x04, 0x00, 0x00, 0x00], // @8 frame_id length = 3 chars + NUL
            b"map\0",         // @12 bytes and NUL -> ends @16
        ],
    );
}

#[test]
fn clock() {
    check(
        &Clock {
            clock: Time {
                sec: 3,
                nanosec: 250_000_000,
            },
        },
        &[
            &ENCAP,
            &[0x03, 0x00, 0x00, 0x00], // @0 clock.sec = 3
            &[0x80, 0xb2, 0xe6, 0x0e], // @4 clock.nanosec = 250_000_000 = 0x0ee6b280
        ],
    );
}

#[test]
fn joint_state() {
    check(
        &JointState {
            header: Header {
                stamp: stamp_1_5(),
                frame_id: String::new(),
            },
            name: vec!["j1".into(), "j2".into()],
            position: vec![1.0, -1.0],
            velocity: vec![0.5],
            effort: vec![],
        },
        &[
            &ENCAP,
            &HEADER_1_5,               // @0..13 header
            &[0, 0, 0],                // @13 pad to 4 for the uint32 count
            &[0x02, 0x00, 0x00, 0x00], // @16 name: string[] count = 2
            &[0x03, 0x00, 0x00, 0x00], // @20 name[0] length = 2 + NUL
            b"j1\0",                   // @24 -> ends @27
            &[0],                      // @27 pad to 4 for the next length
            &[0x03, 0x00, 0x00, 0x00], // @28 name[1] length = 3
            b"j2\0",                   // @32 -> ends @35
            &[0],                      // @35 pad to 4
            &[0x02, 0x00, 0x00, 0x00], // @36 position: float64[] count = 2
            &F_1,                      // @40 position[0] = 1.0 (already 8-aligned)
            &F_M1,                     // @48 position[1] = -1.0
            &[0x01, 0x00, 0x00, 0x00], // @56 velocity count = 1
            &[0, 0, 0, 0],             // @60 pad to 8 for float64
            &F_05,                     // @64 velocity[0] = 0.5
            &[0x00, 0x00, 0x00, 0x00], // @72 effort count = 0 (no elements, no padding)
        ],
    );
}

#[test]
fn key_value() {
    check(
        &KeyValue {
            key: "k".into(),
            value: "v1".into(),
        },
        &[
            &ENCAP,
            &[0x02, 0x00, 0x00, 0x00], // @0 key length = 1 + NUL
            b"k\0",                    // @4 -> ends @6
            &[0, 0],                   // @6 pad to 4
            &[0x03, 0x00, 0x00, 0x00], // @8 value length = 2 + NUL
            b"v1\0",                   // @12 -> ends @15
        ],
    );
}

#[test]
fn diagnostic_status() {
    check(
        &DiagnosticStatus {
            level: DiagnosticStatus::WARN,
            name: "n".into(),
            message: String::new(),
            hardware_id: "hw".into(),
            values: vec![KeyValue {
                key: "a".into(),
                value: "b".into(),
            }],
        },
        &[
            &ENCAP,
            &[0x01],                   // @0 level: byte (octet) = WARN = 1, no alignment
            &[0, 0, 0],                // @1 pad to 4
            &[0x02, 0x00, 0x00, 0x00], // @4 name length = 2
            b"n\0",                    // @8 -> ends @10
            &[0, 0],                   // @10 pad to 4
            &[0x01, 0x00, 0x00, 0x00], // @12 message length = 1 (empty)
            b"\0",                     // @16 -> ends @17
            &[0, 0, 0],                // @17 pad to 4
            &[0x03, 0x00, 0x00, 0x00], // @20 hardware_id length = 3
            b"hw\0",                   // @24 -> ends @27
            &[0],                      // @27 pad to 4
            &[0x01, 0x00, 0x00, 0x00], // @28 values: KeyValue[] count = 1
            &[0x02, 0x00, 0x00, 0x00], // @32 values[0].key length = 2
            b"a\0",                    // @36 -> ends @38
            &[0, 0],                   // @38 pad to 4
            &[0x02, 0x00, 0x00, 0x00], // @40 values[0].value length = 2
            b"b\0",                    // @44 -> ends @46
        ],
    );
}

#[test]
fn diagnostic_array() {
    check(
        &DiagnosticArray {
            header: Header {
                stamp: stamp_1_5(),
                frame_id: String::new(),
            },
            status: vec![DiagnosticStatus {
                level: DiagnosticStatus::ERROR,
                ..Default::default()
            }],
        },
        &[
            &ENCAP,
            &HEADER_1_5,               // @0..13 header
            &[0, 0, 0],                // @13 pad to 4
            &[0x01, 0x00, 0x00, 0x00], // @16 status: DiagnosticStatus[] count = 1
            &[0x02],                   // @20 status[0].level = ERROR = 2
            &[0, 0, 0],                // @21 pad to 4
            &[0x01, 0x00, 0x00, 0x00], // @24 name length = 1 (empty)
            b"\0",                     // @28
            &[0, 0, 0],                // @29 pad to 4
            &[0x01, 0x00, 0x00, 0x00], // @32 message length = 1
            b"\0",                     // @36
            &[0, 0, 0],                // @37 pad to 4
            &[0x01, 0x00, 0x00, 0x00], // @40 hardware_id length = 1
            b"\0",                     // @44
            &[0, 0, 0],                // @45 pad to 4
            &[0x00, 0x00, 0x00, 0x00], // @48 values count = 0 -> ends @52
        ],
    );
}

#[test]
fn jump() {
    check(
        &Jump {
            header: Header {
                stamp: stamp_1_5(),
                frame_id: String::new(),
            },
            sample: 3000,
            from_q: -2,
            to_q: 2,
            from_p: 1,
            to_p: 1,
            rule: 3,
            reason: "up".into(),
        },
        &[
            &ENCAP,
            &HEADER_1_5,                     // @0..13 header
            &[0, 0, 0],                      // @13 pad to 8 for uint64
            &[0xb8, 0x0b, 0, 0, 0, 0, 0, 0], // @16 sample uint64 = 3000 = 0x0bb8
            &[0xfe, 0x02, 0x01, 0x01, 0x03], // @24 from_q -2, to_q 2, from_p 1, to_p 1, rule 3 (1 byte each)
            &[0, 0, 0],                      // @29 pad to 4 for the string length
            &[0x03, 0, 0, 0],                // @32 reason length = 2 + NUL
            b"up\0",                         // @36
        ],
    );
}

#[test]
fn state_estimate() {
    check(
        &StateEstimate {
            header: Header {
                stamp: stamp_1_5(),
                frame_id: String::new(),
            },
            sample: 7,
            observer: "fd".into(),
            x_hat: [1.0, -1.0, 0.5, 2.0],
        },
        &[
            &ENCAP,
            &HEADER_1_5,                      // @0..13 header
            &[0, 0, 0],                       // @13 pad to 8 for uint64
            &[0x07, 0, 0, 0, 0, 0, 0, 0],     // @16 sample uint64 = 7
            &[0x03, 0x00, 0x00, 0x00],        // @24 observer length = 2 + NUL
            b"fd\0",                          // @28 -> ends @31
            &[0],                             // @31 pad to 8 for float64
            &[F_1, F_M1, F_05, F_2].concat(), // @32 x_hat float64[4]: no count
        ],
    );
}

#[test]
fn supervisor_status() {
    check(
        &SupervisorStatus {
            header: Header {
                stamp: Time {
                    sec: 1,
                    nanosec: 750_000_000,
                },
                frame_id: String::new(),
            },
            sample: 3500,
            x_hat: [1.0, -1.0, 0.5, 2.0],
            q: SupervisorStatus::Q_CATCH_UPRIGHT,
            p: SupervisorStatus::P_FROM_RU,
            tau: 0.25,
            steps_in_mode: 500,
            active_law: "kappa_u".into(),
            law_entered: false,
            w_u: 0.5,
            w_r: 1.0,
            w_ur: 2.0,
            w_ru: 1.5,
            last_jump_time: 1.5,
            last_jump_from: SupervisorStatus::Q_RECOVERY,
            last_jump_to: SupervisorStatus::Q_CATCH_UPRIGHT,
            last_jump_rule: 4,
            jumped: false,
            angle_offsets: [0.25, -1.0],
            rezeroed: false,
        },
        &[
            &ENCAP,
            &[0x01, 0x00, 0x00, 0x00],        // @0 header.stamp.sec = 1
            &[0x80, 0x17, 0xb4, 0x2c],        // @4 header.stamp.nanosec = 750_000_000
            &[0x01, 0x00, 0x00, 0x00, 0x00],  // @8 frame_id "" (length 1, NUL) -> @13
            &[0, 0, 0],                       // @13 pad to 8
            &[0xac, 0x0d, 0, 0, 0, 0, 0, 0],  // @16 sample uint64 = 3500 = 0xdac
            &[F_1, F_M1, F_05, F_2].concat(), // @24 x_hat float64[4] (24 is 8-aligned)
            &[0xfd],                          // @56 q int8 = -3
            &[0x02],                          // @57 p uint8 = 2
            &[0, 0, 0, 0, 0, 0],              // @58 pad to 8
            &F_025,                           // @64 tau = 0.25
            &[0xf4, 0x01, 0, 0, 0, 0, 0, 0],  // @72 steps_in_mode uint64 = 500
            &[0x08, 0x00, 0x00, 0x00],        // @80 active_law length = 7 + NUL
            b"kappa_u\0",                     // @84 -> ends @92
            &[0x00],                          // @92 law_entered bool = false
            &[0, 0, 0],                       // @93 pad to 8
            &F_05,                            // @96 w_u = 0.5
            &F_1,                             // @104 w_r = 1.0
            &F_2,                             // @112 w_ur = 2.0
            &F_15,                            // @120 w_ru = 1.5
            &F_15,                            // @128 last_jump_time = 1.5
            &[0x00],                          // @136 last_jump_from int8 = 0
            &[0xfd],                          // @137 last_jump_to int8 = -3
            &[0x04],                          // @138 last_jump_rule uint8 = 4
            &[0x00],                          // @139 jumped bool = false
            &[0, 0, 0, 0],                    // @140 pad to 8
            &[F_025, F_M1].concat(),          // @144 angle_offsets float64[2]: no count
            &[0x00],                          // @160 rezeroed bool = false -> ends @161
        ],
    );
}

#[test]
fn torque_command() {
    let cmd = TorqueCommand {
        header: Header {
            stamp: stamp_1_5(),
            frame_id: String::new(),
        },
        sample: 3000,
        torque: -1.5,
        source: "ctl".into(),
        law: "kappa_u".into(),
        horizon: vec![0.25, -1.0],
    };
    check(
        &cmd,
        &[
            &ENCAP,
            &HEADER_1_5,                     // @0..13 header
            &[0, 0, 0],                      // @13 pad to 8
            &[0xb8, 0x0b, 0, 0, 0, 0, 0, 0], // @16 sample uint64 = 3000 = 0xbb8
            &F_M15,                          // @24 torque = -1.5 N*m
            &[0x04, 0x00, 0x00, 0x00],       // @32 source length = 3 + NUL
            b"ctl\0",                        // @36 -> ends @40 (already 4-aligned)
            &[0x08, 0x00, 0x00, 0x00],       // @40 law length = 7 + NUL
            b"kappa_u\0",                    // @44 -> ends @52
            &[0x02, 0x00, 0x00, 0x00],       // @52 horizon count = 2
            &[F_025, F_M1].concat(),         // @56 (8-aligned, no pad) horizon float64[]: 0.25, -1.0 -> ends @72
        ],
    );

    // "No command": NaN travels as the quiet-NaN pattern (PartialEq cannot compare it).
    let none = TorqueCommand::none(cmd.header.clone(), 3000, "ctl".into());
    let bytes = wire(&none);
    assert_eq!(&bytes[4 + 24..4 + 32], &F_NAN);
    let back: TorqueCommand = decode(&bytes);
    assert!(!back.is_command() && back.torque.is_nan() && back.law.is_empty());
}

#[test]
fn disturbance_request() {
    check(
        &DisturbanceRequest {
            header: Header {
                stamp: stamp_1_5(),
                frame_id: String::new(),
            },
            id: 42,
            kind: DisturbanceRequest::VELOCITY_KICK,
            joint: 2,
            value: 2.0,
            duration: 0.0,
            at: -1.0,
        },
        &[
            &ENCAP,
            &HEADER_1_5,               // @0..13 header
            &[0, 0, 0],                // @13 pad to 4 for uint32
            &[0x2a, 0x00, 0x00, 0x00], // @16 id uint32 = 42
            &[0x01],                   // @20 kind uint8 = VELOCITY_KICK
            &[0x02],                   // @21 joint uint8 = 2
            &[0, 0],                   // @22 pad to 8
            &F_2,                      // @24 value = 2.0 rad/s
            &F_0,                      // @32 duration = 0.0
            &F_M1,                     // @40 at = -1.0 (as soon as possible) -> ends @48
        ],
    );
}

#[test]
fn disturbance_ack() {
    check(
        &DisturbanceAck {
            header: Header {
                stamp: stamp_1_5(),
                frame_id: String::new(),
            },
            id: 42,
            applied: true,
            applied_at: 1.5,
            reason: String::new(),
        },
        &[
            &ENCAP,
            &HEADER_1_5,               // @0..13 header
            &[0, 0, 0],                // @13 pad to 4
            &[0x2a, 0x00, 0x00, 0x00], // @16 id uint32 = 42
            &[0x01],                   // @20 applied bool = true (one octet, 1)
            &[0, 0, 0],                // @21 pad to 8
            &F_15,                     // @24 applied_at = 1.5
            &[0x01, 0x00, 0x00, 0x00], // @32 reason length = 1 (empty)
            b"\0",                     // @36 -> ends @37
        ],
    );
}

#[test]
fn rosout_log() {
    check(
        &Log {
            stamp: stamp_1_5(),
            level: Log::WARN,
            name: "a.b".into(),
            msg: "hi".into(),
            file: "f.rs".into(),
            function: "m".into(),
            line: 42,
        },
        &[
            &ENCAP,
            &HEADER_1_5[..8], // @0 stamp (sec 1, nanosec 500_000_000), inlined
            &[0x1e],          // @8 level uint8 = WARN = 30
            &[0, 0, 0],       // @9 pad to 4
            &[0x04, 0x00, 0x00, 0x00], // @12 name length = 3 + NUL
            b"a.b\0",         // @16 -> ends @20
            &[0x03, 0x00, 0x00, 0x00], // @20 msg length = 2 + NUL
            b"hi\0",          // @24 -> ends @27
            &[0],             // @27 pad to 4
            &[0x05, 0x00, 0x00, 0x00], // @28 file length = 4 + NUL
            b"f.rs\0",        // @32 -> ends @37
            &[0, 0, 0],       // @37 pad to 4
            &[0x02, 0x00, 0x00, 0x00], // @40 function length = 1 + NUL
            b"m\0",           // @44 -> ends @46
            &[0, 0],          // @46 pad to 4
            &[0x2a, 0x00, 0x00, 0x00], // @48 line uint32 = 42 -> ends @52
        ],
    );
}

#[test]
fn setpoint() {
    check(
        &Setpoint {
            header: Header {
                stamp: stamp_1_5(),
                frame_id: String::new(),
            },
            name: "up_up".into(),
            phi1: 0.5,
            phi2: -0.5,
        },
        &[
            &ENCAP,
            &HEADER_1_5,                     // @0..13 header
            &[0, 0, 0],                      // @13 pad to 4 for the string length
            &[0x06, 0x00, 0x00, 0x00],       // @16 name length = 6 ("up_up" + NUL)
            b"up_up\0",                      // @20..26
            &[0, 0, 0, 0, 0, 0],             // @26 pad to 8
            &F_05,                           // @32 phi1 = 0.5
            &[0, 0, 0, 0, 0, 0, 0xe0, 0xbf], // @40 phi2 = -0.5 -> ends @48
        ],
    );
}

/// Round trip of richer values (non-ASCII strings, long sequences, extreme numbers).
#[test]
fn round_trips() {
    fn rt<T: Serialize + DeserializeOwned + PartialEq + Debug>(m: T) {
        assert_eq!(decode::<T>(&wire(&m)), m);
    }
    let h = Header {
        stamp: Time {
            sec: i32::MIN,
            nanosec: 999_999_999,
        },
        frame_id: "wörld".into(),
    };
    rt(Time {
        sec: i32::MAX,
        nanosec: 1,
    });
    rt(Duration {
        sec: -1,
        nanosec: 5,
    });
    rt(h.clone());
    rt(Clock { clock: h.stamp });
    rt(JointState {
        header: h.clone(),
        name: vec!["shoulder".into(), "elbow".into(), String::new()],
        position: (0..40).map(|i| i as f64 * 0.1).collect(),
        velocity: vec![f64::MAX, f64::MIN_POSITIVE, -0.0],
        effort: vec![1e-300],
    });
    rt(DiagnosticArray {
        header: h.clone(),
        status: vec![
            DiagnosticStatus {
                level: DiagnosticStatus::STALE,
                name: "observer".into(),
                message: "late".into(),
                hardware_id: "sim".into(),
                values: vec![
                    KeyValue {
                        key: "misses".into(),
                        value: "3".into()
                    };
                    3
                ],
            },
            DiagnosticStatus::default(),
        ],
    });
    rt(StateEstimate {
        header: h.clone(),
        sample: u64::MAX,
        observer: "ekf".into(),
        x_hat: [-3.0, 4.0, 1e9, -1e-9],
    });
    rt(SupervisorStatus {
        header: h.clone(),
        sample: 1,
        q: SupervisorStatus::Q_RESET,
        p: 1,
        active_law: "kappa_0".into(),
        law_entered: true,
        jumped: true,
        last_jump_rule: 10,
        angle_offsets: [6.3, -0.001],
        rezeroed: true,
        ..Default::default()
    });
    rt(TorqueCommand {
        header: h.clone(),
        sample: 2,
        torque: 10.0,
        source: "lqr".into(),
        law: "kappa_r".into(),
        horizon: vec![9.5, f64::MAX, -0.0],
    });
    rt(DisturbanceRequest {
        header: h.clone(),
        id: u32::MAX,
        kind: 3,
        joint: 1,
        value: 0.01,
        duration: 2.0,
        at: 5.0,
    });
    rt(DisturbanceAck {
        header: h,
        id: 7,
        applied: false,
        applied_at: f64::INFINITY,
        reason: "joint must be 1 or 2".into(),
    });
    rt(Log {
        stamp: Time {
            sec: i32::MAX,
            nanosec: 999_999_999,
        },
        level: Log::FATAL,
        name: "pendubot.plant".into(),
        msg: "λ ≠ 0\n2nd line".into(),
        file: String::new(),
        function: "pendubot_nodes::plant_node".into(),
        line: u32::MAX,
    });
}

/// lifecycle_msgs: the messages of `transition_event` and the service payloads of
/// `change_state`, `get_state`, `get_available_states`, `get_available_transitions`.
#[test]
fn lifecycle_msgs() {
    use pendubot_msgs::lifecycle_msgs::*;
    let st = |id: u8| State::of(id);
    let deactivate = || Transition {
        id: 4,
        label: "deactivate".into(),
    };
    // State / Transition: uint8 id @0, pad to 4, string length @4, text + NUL @8.
    check(&st(3), &[&ENCAP, &[3, 0, 0, 0], &[7, 0, 0, 0], b"active\0"]);
    check(
        &deactivate(),
        &[&ENCAP, &[4, 0, 0, 0], &[11, 0, 0, 0], b"deactivate\0"],
    );
    // TransitionDescription: the three structs back to back (alignment from the payload start).
    let td = TransitionDescription {
        transition: deactivate(),
        start_state: st(3),
        goal_state: st(2),
    };
    check(
        &td,
        &[
            &ENCAP,
            &[4, 0, 0, 0],   // @0 transition.id, pad
            &[11, 0, 0, 0],  // @4 label length
            b"deactivate\0", // @8..19
            &[3],            // @19 start_state.id
            &[7, 0, 0, 0],   // @20 label length
            b"active\0",     // @24..31
            &[2],            // @31 goal_state.id
            &[9, 0, 0, 0],   // @32
            b"inactive\0",   // @36..45
        ],
    );
    // TransitionEvent: uint64 timestamp first.
    check(
        &TransitionEvent {
            timestamp: 5,
            transition: Transition {
                id: 3,
                label: "activate".into(),
            },
            start_state: st(2),
            goal_state: st(3),
        },
        &[
            &ENCAP,
            &[5, 0, 0, 0, 0, 0, 0, 0], // @0 timestamp
            &[3, 0, 0, 0],             // @8 transition.id, pad
            &[9, 0, 0, 0],             // @12
            b"activate\0",             // @16..25
            &[2, 0, 0],                // @25 start_state.id, pad
            &[9, 0, 0, 0],             // @28
            b"inactive\0",             // @32..41
            &[3, 0, 0],                // @41 goal_state.id, pad
            &[7, 0, 0, 0],             // @44
            b"active\0",               // @48..55
        ],
    );
    // Services.
    check(
        &ChangeStateRequest {
            transition: deactivate(),
        },
        &[&ENCAP, &[4, 0, 0, 0], &[11, 0, 0, 0], b"deactivate\0"],
    );
    check(&ChangeStateResponse { success: true }, &[&ENCAP, &[1]]);
    check(&Empty::default(), &[&ENCAP, &[0]]);
    check(
        &GetStateResponse { current_state: st(3) },
        &[&ENCAP, &[3, 0, 0, 0], &[7, 0, 0, 0], b"active\0"],
    );
    check(
        &GetAvailableStatesResponse {
            available_states: vec![st(1), st(4)],
        },
        &[
            &ENCAP,
            &[2, 0, 0, 0],       // @0 sequence length
            &[1, 0, 0, 0],       // @4 id, pad
            &[13, 0, 0, 0],      // @8
            b"unconfigured\0",   // @12..25
            &[4, 0, 0],          // @25 id, pad
            &[10, 0, 0, 0],      // @28
            b"finalized\0",      // @32..42
        ],
    );
    check(
        &GetAvailableTransitionsResponse {
            available_transitions: vec![td],
        },
        &[
            &ENCAP,
            &[1, 0, 0, 0],   // @0 sequence length
            &[4, 0, 0, 0],   // @4 transition.id, pad
            &[11, 0, 0, 0],  // @8
            b"deactivate\0", // @12..23
            &[3],            // @23
            &[7, 0, 0, 0],   // @24
            b"active\0",     // @28..35
            &[2],            // @35
            &[9, 0, 0, 0],   // @36
            b"inactive\0",   // @40..49
        ],
    );
}
