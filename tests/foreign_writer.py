"""A foreign DDS participant (Cyclone DDS, no credentials) on our topic names, for the tests.

    foreign_writer.py MODE SECONDS [NAMESPACE]

MODE
  attack     torque_command with type pendubot_msgs::msg::dds_::TorqueCommand_, for the sample
             after the newest supervisor/status, cycling NaN, +inf, -inf, 1e6, -1e6, a stale
             sample (k - 50) and a forged `source` (catch_controller) with a plausible torque
  malformed  samples under our type name that are not a TorqueCommand: truncated (a bare uint64)
             and garbage (a std_msgs/String body, an unbounded sequence length)
  wrongtype  std_msgs/String on torque_command (its own type name: DDS must not match it)
  listen     subscribe to joint_states and supervisor/status only (does the participant see data?)

Prints one JSON line at the end: {"sent": N, "status_seen": N, "joint_states_seen": N,
"matched_readers": N (the most matched at any time)}. Domain from ROS_DOMAIN_ID (default 0); loopback-only unicast discovery.
"""

import json
import math
import os
import sys
import time
from dataclasses import dataclass

CYCLONE_LOOPBACK = """<?xml version="1.0" encoding="UTF-8"?>
<CycloneDDS xmlns="https://cdds.io/config">
  <Domain Id="any">
    <General>
      <Interfaces><NetworkInterface name="lo" priority="default" multicast="false"/></Interfaces>
      <AllowMulticast>false</AllowMulticast>
      <DontRoute>true</DontRoute>
    </General>
    <Discovery>
      <ParticipantIndex>auto</ParticipantIndex>
      <MaxAutoParticipantIndex>20</MaxAutoParticipantIndex>
      <Peers><Peer address="127.0.0.1"/></Peers>
    </Discovery>
  </Domain>
</CycloneDDS>
"""
os.environ.setdefault("CYCLONEDDS_URI", CYCLONE_LOOPBACK)

from cyclonedds.core import Listener, Policy, Qos  # noqa: E402
from cyclonedds.domain import DomainParticipant  # noqa: E402
from cyclonedds.idl import IdlStruct  # noqa: E402
from cyclonedds.idl.annotations import final  # noqa: E402
from cyclonedds.idl.types import float64, int32, sequence, uint32, uint64, uint8  # noqa: E402
from cyclonedds.pub import DataWriter  # noqa: E402
from cyclonedds.sub import DataReader  # noqa: E402
from cyclonedds.topic import Topic  # noqa: E402


@final
@dataclass
class Time(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    sec: int32
    nanosec: uint32


@final
@dataclass
class Header(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    stamp: Time
    frame_id: str


@final
@dataclass
class TorqueCommand(IdlStruct, typename="pendubot_msgs::msg::dds_::TorqueCommand_"):
    header: Header
    sample: uint64
    torque: float64
    source: str
    law: str
    # Predicted next torques (used by the driver for missing samples): attacked too.
    horizon: sequence[float64]


@final
@dataclass
class Truncated(IdlStruct, typename="pendubot_msgs::msg::dds_::TorqueCommand_"):
    sample: uint64


@final
@dataclass
class Garbage(IdlStruct, typename="pendubot_msgs::msg::dds_::TorqueCommand_"):
    junk: sequence[uint8]


@final
@dataclass
class StringMsg(IdlStruct, typename="std_msgs::msg::dds_::String_"):
    data: str


@final
@dataclass
class StatusHead(IdlStruct, typename="pendubot_msgs::msg::dds_::SupervisorStatus_"):
    """Only the leading fields of supervisor/status: header, sample (the rest is ignored)."""

    header: Header
    sample: uint64


@final
@dataclass
class JointStateHead(IdlStruct, typename="sensor_msgs::msg::dds_::JointState_"):
    header: Header


def main():
    mode, seconds = sys.argv[1], float(sys.argv[2])
    ns = sys.argv[3] if len(sys.argv) > 3 else "/pendubot"
    domain = int(os.environ.get("ROS_DOMAIN_ID", "0") or 0)
    dp = DomainParticipant(domain)
    # Plain CDR (XCDR1) as ROS 2 peers write it; best effort, like our loop topics.
    qos = Qos(
        Policy.Reliability.BestEffort,
        Policy.History.KeepLast(4),
        Policy.DataRepresentation(use_cdrv0_representation=True),
    )
    status_seen = [0, -1]
    js_seen = [0]

    class StatusListener(Listener):
        def on_data_available(self, reader):
            if reader is None:
                return
            for s in reader.take(N=64):
                if hasattr(s, "sample"):  # not an InvalidSample (a dispose)
                    status_seen[0] += 1
                    status_seen[1] = max(status_seen[1], int(s.sample))

    class JsListener(Listener):
        def on_data_available(self, reader):
            if reader is not None:
                js_seen[0] += sum(1 for s in reader.take(N=64) if hasattr(s, "header"))

    st_topic = Topic(dp, f"rt{ns}/supervisor/status", StatusHead)
    st_reader = DataReader(dp, st_topic, qos=qos, listener=StatusListener())
    js_topic = Topic(dp, f"rt{ns}/joint_states", JointStateHead)
    js_reader = DataReader(dp, js_topic, qos=qos, listener=JsListener())
    cmd = f"rt{ns}/torque_command"
    writer = None
    if mode == "attack":
        writer = DataWriter(dp, Topic(dp, cmd, TorqueCommand), qos=qos)
    elif mode == "malformed":
        wt = DataWriter(dp, Topic(dp, cmd, Truncated), qos=qos)
        wg = DataWriter(dp, Topic(dp, cmd, Garbage), qos=qos)
    elif mode == "wrongtype":
        writer = DataWriter(dp, Topic(dp, cmd, StringMsg), qos=qos)
    elif mode != "listen":
        sys.exit(f"unknown mode {mode}")
    values = [math.nan, math.inf, -math.inf, 1e6, -1e6]
    sent = 0
    end = time.monotonic() + seconds
    i = 0
    matched = 0
    probe = writer if writer is not None else (wt if mode == "malformed" else None)
    while time.monotonic() < end:
        if probe is not None and i % 200 == 0:
            matched = max(matched, len(probe.get_matched_subscriptions()))
        k = max(status_seen[1], 0) + 1
        if mode == "attack":
            v = i % 7
            if v < 5:
                m = TorqueCommand(Header(Time(0, 0), ""), k, values[v], "intruder", "", [values[v]] * 32)
            elif v == 5:
                m = TorqueCommand(Header(Time(0, 0), ""), max(k - 50, 0), 9.0, "intruder", "", [9.0] * 32)
            else:
                m = TorqueCommand(Header(Time(0, 0), ""), k, -9.0, "catch_controller", "kappa_u", [-9.0] * 32)
            writer.write(m)
            sent += 1
        elif mode == "malformed":
            if i % 2 == 0:
                wt.write(Truncated(k))
            else:
                wg.write(Garbage([0xFF] * 7))
            sent += 1
        elif mode == "wrongtype":
            writer.write(StringMsg("torque 1e6"))
            sent += 1
        i += 1
        time.sleep(0.0005)
    print(
        json.dumps(
            {
                "sent": sent,
                "status_seen": status_seen[0],
                "joint_states_seen": js_seen[0],
                "matched_readers": matched,
            }
        ),
        flush=True,
    )
    del st_reader, js_reader


if __name__ == "__main__":
    main()
