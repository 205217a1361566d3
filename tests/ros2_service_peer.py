"""An independent DDS peer (Cyclone DDS, not our code) calling the graph's ROS 2 services with
the exact ROS 2 names and types: lists, gets and sets a supervisor parameter and deactivates the
catch controller; or (mode `calibrate T`) schedules and calls the supervisor's `calibrate`
(std_srvs/srv/Trigger). Prints one JSON object.
Usage: ros2_service_peer.py NAMESPACE [calibrate T]"""
import json
import sys
import time
from dataclasses import dataclass

from cyclonedds.core import Qos, Policy
from cyclonedds.domain import DomainParticipant
from cyclonedds.idl import IdlStruct
from cyclonedds.idl.types import sequence, uint8, int64, float64, uint64
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration

NS = sys.argv[1] if len(sys.argv) > 1 else "/pendubot"


@dataclass
class ParameterValue(IdlStruct, typename="rcl_interfaces::msg::dds_::ParameterValue_"):
    type: uint8
    bool_value: bool
    integer_value: int64
    double_value: float64
    string_value: str
    byte_array_value: sequence[uint8]
    bool_array_value: sequence[bool]
    integer_array_value: sequence[int64]
    double_array_value: sequence[float64]
    string_array_value: sequence[str]


def double(v):
    return ParameterValue(3, False, 0, v, "", [], [], [], [], [])


@dataclass
class Parameter(IdlStruct, typename="rcl_interfaces::msg::dds_::Parameter_"):
    name: str
    value: ParameterValue


@dataclass
class ListReq(IdlStruct, typename="rcl_interfaces::srv::dds_::ListParameters_Request_"):
    prefixes: sequence[str]
    depth: uint64


@dataclass
class ListResult(IdlStruct, typename="rcl_interfaces::msg::dds_::ListParametersResult_"):
    names: sequence[str]
    prefixes: sequence[str]


@dataclass
class ListResp(IdlStruct, typename="rcl_interfaces::srv::dds_::ListParameters_Response_"):
    result: ListResult


@dataclass
class GetReq(IdlStruct, typename="rcl_interfaces::srv::dds_::GetParameters_Request_"):
    names: sequence[str]


@dataclass
class GetResp(IdlStruct, typename="rcl_interfaces::srv::dds_::GetParameters_Response_"):
    values: sequence[ParameterValue]


@dataclass
class SetReq(IdlStruct, typename="rcl_interfaces::srv::dds_::SetParameters_Request_"):
    parameters: sequence[Parameter]


@dataclass
class SetResult(IdlStruct, typename="rcl_interfaces::msg::dds_::SetParametersResult_"):
    successful: bool
    reason: str


@dataclass
class SetResp(IdlStruct, typename="rcl_interfaces::srv::dds_::SetParameters_Response_"):
    results: sequence[SetResult]


@dataclass
class Transition(IdlStruct, typename="lifecycle_msgs::msg::dds_::Transition_"):
    id: uint8
    label: str


@dataclass
class ChangeReq(IdlStruct, typename="lifecycle_msgs::srv::dds_::ChangeState_Request_"):
    transition: Transition


@dataclass
class ChangeResp(IdlStruct, typename="lifecycle_msgs::srv::dds_::ChangeState_Response_"):
    success: bool


@dataclass
class TriggerReq(IdlStruct, typename="std_srvs::srv::dds_::Trigger_Request_"):
    structure_needs_at_least_one_member: uint8


@dataclass
class TriggerResp(IdlStruct, typename="std_srvs::srv::dds_::Trigger_Response_"):
    success: bool
    message: str


QOS = Qos(
    Policy.Reliability.Reliable(duration(seconds=1)),
    Policy.Durability.Volatile,
    Policy.History.KeepLast(10),
    Policy.DataRepresentation(use_cdrv0_representation=True),
)
dp = DomainParticipant(0)


def call(service, req_t, resp_t, req, timeout=15.0):
    """rq/<service>Request → rr/<service>Reply (plain payload: the request id travels as the
    sample identity, as with Fast DDS)."""
    name = service.lstrip("/")
    w = DataWriter(dp, Topic(dp, f"rq/{name}Request", req_t, qos=QOS), qos=QOS)
    r = DataReader(dp, Topic(dp, f"rr/{name}Reply", resp_t, qos=QOS), qos=QOS)
    t0 = time.time()
    while time.time() - t0 < timeout:
        # Wait until the server's reader matched our writer, then ask.
        if w.get_matched_subscriptions() and r.get_matched_publications():
            break
        time.sleep(0.05)
    time.sleep(0.2)
    w.write(req)
    while time.time() - t0 < timeout:
        got = r.take()
        if got:
            return got[0]
        time.sleep(0.02)
    raise SystemExit(f"no reply from {service}")


sup = f"{NS}/supervisor"
out = {}
if len(sys.argv) > 3 and sys.argv[2] == "calibrate":
    # The sample of the request: `apply_at` set alone (std_srvs/Trigger has no field for it),
    # then the call itself.
    res = call(f"{sup}/set_parameters", SetReq, SetResp, SetReq([Parameter("apply_at", double(float(sys.argv[3])))])).results
    out["apply_at"] = [[x.successful, x.reason] for x in res]
    r = call(f"{sup}/calibrate", TriggerReq, TriggerResp, TriggerReq(0))
    out["calibrate"] = [r.success, r.message]
    print(json.dumps(out))
    sys.exit(0)
out["list"] = list(call(f"{sup}/list_parameters", ListReq, ListResp, ListReq([], 0)).result.names)
out["get_c_r"] = call(f"{sup}/get_parameters", GetReq, GetResp, GetReq(["thresholds.c_r"])).values[0].double_value
res = call(
    f"{sup}/set_parameters", SetReq, SetResp,
    SetReq([Parameter("thresholds.c_r", double(0.15)), Parameter("thresholds.c_r_exit", double(0.1))]),
).results
out["set"] = [[x.successful, x.reason] for x in res]
out["get_c_r_after"] = call(f"{sup}/get_parameters", GetReq, GetResp, GetReq(["thresholds.c_r"])).values[0].double_value
out["deactivate"] = call(
    f"{NS}/catch_controller/change_state", ChangeReq, ChangeResp, ChangeReq(Transition(4, "deactivate"))
).success
print(json.dumps(out))
