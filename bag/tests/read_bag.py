#!/usr/bin/env python3
"""Independent check of a bag written by pendubot-bag, with the Python readers ROS users use.

Usage: read_bag.py BAG_DIR EXPECTED_JSON

* `mcap` + `mcap-ros2-support` (Foxglove): header profile, Statistics record, schemas, channels,
  the `rosbag2` metadata record, and every message decoded with the embedded `ros2msg` schema
  (which also validates the schema texts).
* `rosbags` (Ternaris): `rosbags.rosbag2.Reader` accepts metadata.yaml; `AnyReader` builds its
  types from the schema texts in the MCAP file and deserializes the CDR.

Exit status 0: all checks passed; 77: a module is missing (the Rust test reports a skip);
anything else: a check failed.
"""

import json
import sys
from pathlib import Path

# RIHS01 hash ROS 2 Jazzy publishes for sensor_msgs/msg/JointState (`ros2 topic info --verbose`).
JAZZY_JOINT_STATE_HASH = "RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e"

try:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.highlevel import AnyReader
    from rosbags.interfaces import QosDurability, QosHistory, QosReliability
    from rosbags.rosbag2 import Reader as Rosbag2Reader
    from ruamel.yaml import YAML
except ImportError as exc:  # pragma: no cover - environment dependent
    print(f"SKIP: python modules missing ({exc}); pip install mcap mcap-ros2-support rosbags")
    sys.exit(77)


def check(cond, what):
    if not cond:
        raise AssertionError(what)


def eq(got, want, what):
    if got != want:
        raise AssertionError(f"{what}: got {got!r}, want {want!r}")


def as_list(values):
    return [float(v) for v in values]


def check_fields(decoded, want, topic_type, what):
    """Compares decoded fields (either library's objects) with the values Rust wrote."""
    eq(int(decoded.header.stamp.sec), want["stamp_sec"], f"{what} header.stamp.sec")
    eq(int(decoded.header.stamp.nanosec), want["stamp_nanosec"], f"{what} header.stamp.nanosec")
    if topic_type == "sensor_msgs/msg/JointState":
        eq(list(decoded.name), want["name"], f"{what} name")
        eq(as_list(decoded.position), want["position"], f"{what} position")
        eq(as_list(decoded.velocity), want["velocity"], f"{what} velocity")
        eq(as_list(decoded.effort), want["effort"], f"{what} effort")
    elif topic_type == "pendubot_msgs/msg/SupervisorStatus":
        eq(int(decoded.sample), want["sample"], f"{what} sample")
        eq(int(decoded.q), want["q"], f"{what} q")
        eq(int(decoded.p), want["p"], f"{what} p")
        eq(float(decoded.tau), want["tau"], f"{what} tau")
        eq(as_list(decoded.x_hat), want["x_hat"], f"{what} x_hat")
        eq(str(decoded.active_law), want["active_law"], f"{what} active_law")
        eq(bool(decoded.law_entered), want["law_entered"], f"{what} law_entered")
        eq(int(decoded.last_jump_from), want["last_jump_from"], f"{what} last_jump_from")
        eq(as_list(decoded.angle_offsets), want["angle_offsets"], f"{what} angle_offsets")
    elif topic_type == "pendubot_msgs/msg/Jump":
        eq(int(decoded.from_q), want["from_q"], f"{what} from_q")
        eq(int(decoded.to_q), want["to_q"], f"{what} to_q")
        eq(int(decoded.rule), want["rule"], f"{what} rule")
        eq(str(decoded.reason), want["reason"], f"{what} reason")
    else:
        raise AssertionError(f"{what}: unexpected type {topic_type}")


def main():
    bag = Path(sys.argv[1])
    expected = json.loads(Path(sys.argv[2]).read_text())
    want_topics = {t["name"]: t for t in expected["topics"]}
    want_total = sum(t["count"] for t in expected["topics"])

    # ---- metadata.yaml as a YAML document -------------------------------------------------
    meta_doc = YAML(typ="safe").load((bag / "metadata.yaml").read_text())
    info = meta_doc["rosbag2_bagfile_information"]
    eq(info["version"], 8, "metadata version")
    eq(info["storage_identifier"], "mcap", "storage_identifier")
    eq(info["message_count"], want_total, "metadata message_count")
    eq(info["compression_format"], "", "compression_format")
    eq(info["compression_mode"], "", "compression_mode")
    eq(info["starting_time"]["nanoseconds_since_epoch"], expected["start_ns"], "starting_time")
    eq(info["duration"]["nanoseconds"], expected["end_ns"] - expected["start_ns"], "duration")
    eq(info["relative_file_paths"], [expected["file"]], "relative_file_paths")
    eq(len(info["files"]), 1, "files")
    eq(info["files"][0]["path"], expected["file"], "files[0].path")
    eq(info["files"][0]["message_count"], want_total, "files[0].message_count")
    eq(info["ros_distro"], expected["ros_distro"], "ros_distro")
    for key, value in expected["custom_data"].items():
        eq(info["custom_data"][key], value, f"custom_data[{key}]")
    meta_topics = {t["topic_metadata"]["name"]: t for t in info["topics_with_message_count"]}
    eq(sorted(meta_topics), sorted(want_topics), "metadata topics")
    for name, t in meta_topics.items():
        tm = t["topic_metadata"]
        eq(tm["type"], want_topics[name]["type"], f"{name} type")
        eq(tm["serialization_format"], "cdr", f"{name} serialization_format")
        eq(t["message_count"], want_topics[name]["count"], f"{name} metadata count")
        check(isinstance(tm["offered_qos_profiles"], str), f"{name}: v8 QoS is a string")
        eq(tm["type_description_hash"], want_topics[name]["type_hash"],
           f"{name}: type_description_hash")
        if tm["type"] == "sensor_msgs/msg/JointState":
            eq(tm["type_description_hash"], JAZZY_JOINT_STATE_HASH, f"{name}: Jazzy's hash")
        qos = YAML(typ="safe").load(tm["offered_qos_profiles"])
        eq(len(qos), 1, f"{name} QoS profiles")
        check(isinstance(qos[0]["reliability"], int), f"{name}: v8 QoS enums are integers")

    # ---- mcap + mcap-ros2-support ---------------------------------------------------------
    decoded_count = {name: 0 for name in want_topics}
    with open(bag / expected["file"], "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        header = reader.get_header()
        eq(header.profile, "ros2", "MCAP header profile")
        check(header.library.startswith("pendubot-bag/"), f"library {header.library!r}")
        summary = reader.get_summary()
        check(summary is not None, "MCAP summary present")
        stats = summary.statistics
        check(stats is not None, "Statistics record present")
        eq(stats.message_count, want_total, "Statistics.message_count")
        eq(stats.message_start_time, expected["start_ns"], "Statistics.message_start_time")
        eq(stats.message_end_time, expected["end_ns"], "Statistics.message_end_time")
        check(stats.chunk_count >= expected["min_chunks"], f"chunk_count {stats.chunk_count}")
        eq(stats.chunk_count, len(summary.chunk_indexes), "chunk indexes")
        for cid, channel in summary.channels.items():
            name = channel.topic
            check(name in want_topics, f"unexpected channel {name}")
            eq(channel.message_encoding, "cdr", f"{name} message_encoding")
            check("offered_qos_profiles" in channel.metadata, f"{name} channel QoS metadata")
            eq(channel.metadata.get("topic_type_hash"), want_topics[name]["type_hash"],
               f"{name} channel topic_type_hash")
            eq(
                YAML(typ="safe").load(channel.metadata["offered_qos_profiles"]),
                YAML(typ="safe").load(meta_topics[name]["topic_metadata"]["offered_qos_profiles"]),
                f"{name} channel QoS == metadata.yaml QoS",
            )
            schema = summary.schemas[channel.schema_id]
            eq(schema.name, want_topics[name]["type"], f"{name} schema name")
            eq(schema.encoding, "ros2msg", f"{name} schema encoding")
            eq(schema.data.decode(), want_topics[name]["schema"], f"{name} schema text")
            eq(
                stats.channel_message_counts.get(cid, 0),
                want_topics[name]["count"],
                f"{name} Statistics.channel_message_counts",
            )
            eq(
                stats.channel_message_counts.get(cid, 0),
                meta_topics[name]["message_count"],
                f"{name} Statistics count == metadata.yaml count",
            )
        records = [m for m in reader.iter_metadata() if m.name == "rosbag2"]
        eq(len(records), 1, "rosbag2 metadata records")
        embedded = YAML(typ="safe").load(records[0].metadata["serialized_metadata"])
        eq(embedded, info, "serialized_metadata == metadata.yaml mapping")

        expected_msgs = {name: t["messages"] for name, t in want_topics.items()}
        for item in reader.iter_decoded_messages(log_time_order=False):
            name = item.channel.topic
            k = decoded_count[name]
            want = expected_msgs[name][k]
            what = f"mcap {name}[{k}]"
            eq(item.message.log_time, want["log_time"], f"{what} log_time")
            eq(item.message.publish_time, want["publish_time"], f"{what} publish_time")
            eq(item.message.data.hex(), want["cdr_hex"], f"{what} bytes")
            check_fields(item.decoded_message, want["fields"], want_topics[name]["type"], what)
            decoded_count[name] += 1
    for name, n in decoded_count.items():
        eq(n, want_topics[name]["count"], f"mcap decoded count of {name}")

    # ---- rosbags ---------------------------------------------------------------------------
    with Rosbag2Reader(bag) as r2:
        # A directory is read through metadata.yaml (rosbags' DirectoryReader).
        eq(type(r2.storage).__name__, "DirectoryReader", "rosbags storage reader")
        eq(r2.message_count, want_total, "rosbags message_count")
        eq(r2.start_time, expected["start_ns"], "rosbags start_time")
        # rosbags reports end as last + 1 ns.
        eq(r2.end_time, expected["end_ns"] + 1, "rosbags end_time")
        conns = {c.topic: c for c in r2.connections}
        eq(sorted(conns), sorted(want_topics), "rosbags topics")
        for name, c in conns.items():
            want = want_topics[name]
            eq(c.msgtype, want["type"], f"rosbags {name} type")
            eq(c.msgcount, want["count"], f"rosbags {name} count")
            eq(c.msgdef.data, want["schema"], f"rosbags {name} msgdef from the MCAP schema")
            eq(c.digest, want["type_hash"], f"rosbags {name} type_description_hash")
            qos = c.ext.offered_qos_profiles
            eq(len(qos), 1, f"rosbags {name} QoS")
            eq(qos[0].reliability, QosReliability[want["qos"]["reliability"].upper()],
               f"rosbags {name} reliability")
            eq(qos[0].durability, QosDurability[want["qos"]["durability"].upper()],
               f"rosbags {name} durability")
            eq(qos[0].history, QosHistory.KEEP_LAST, f"rosbags {name} history")
            eq(qos[0].depth, want["qos"]["depth"], f"rosbags {name} depth")
        eq(r2.ros_distro, expected["ros_distro"], "rosbags ros_distro")
        for key, value in expected["custom_data"].items():
            eq(r2.storage.metadata.custom[key], value, f"rosbags custom_data[{key}]")

    rosbags_count = {name: 0 for name in want_topics}
    with AnyReader([bag]) as reader:
        # AnyReader compares each connection's hash with its own hash_rihs01 of the schema
        # (and refuses the bag on a mismatch); say so explicitly too.
        for conn in reader.connections:
            eq(conn.digest, want_topics[conn.topic]["type_hash"], f"rosbags {conn.topic} digest")
            if conn.digest:
                eq(reader.typestore.hash_rihs01(conn.msgtype), conn.digest,
                   f"rosbags hash_rihs01 of the {conn.topic} schema")
        for conn, timestamp, rawdata in reader.messages():
            name = conn.topic
            k = rosbags_count[name]
            want = want_topics[name]["messages"][k]
            what = f"rosbags {name}[{k}]"
            eq(timestamp, want["log_time"], f"{what} timestamp")
            msg = reader.deserialize(rawdata, conn.msgtype)
            check_fields(msg, want["fields"], conn.msgtype, what)
            rosbags_count[name] += 1
    for name, n in rosbags_count.items():
        eq(n, want_topics[name]["count"], f"rosbags decoded count of {name}")

    print(
        f"python readers OK: {want_total} messages on {len(want_topics)} topics decoded by "
        f"mcap-ros2-support and rosbags; metadata.yaml, Statistics and serialized_metadata agree; "
        f"type hashes equal rosbags' hash_rihs01"
    )


if __name__ == "__main__":
    main()
