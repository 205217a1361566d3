"""An independent Foxglove WebSocket client for tests/foxglove.rs (and the cost measurement).

Speaks the Foxglove WebSocket protocol (subprotocol foxglove.sdk.v1: the foxglove.websocket.v1 protocol under the name the Foxglove SDK servers accept) with the `websockets`
package: waits for the server, collects the advertised channels, subscribes to the channels whose
topic ends with one of --subscribe (or every channel with --all), and decodes every message with
`rosbags` from the channel's own ros2msg schema. Runs until the server closes the connection (the
launch ends) or --timeout; prints one JSON document:

    {"channels": [{topic, encoding, schemaName, schemaEncoding, metadata, schema}],
     "messages": {topic: [{"log_time": ns, "msg": {...decoded...}}]},
     "binary_frames": n}
"""

import argparse
import asyncio
import json
import struct
import sys
import time

import websockets
from rosbags.typesys import Stores, get_typestore, get_types_from_msg

DELIM = "=" * 80


def register_schema(store, name, schema):
    """Registers a ros2msg schema (root text, then `====\\nMSG: pkg/Type` blocks)."""
    types = {}
    blocks = schema.split("\n" + DELIM + "\n")
    types.update(get_types_from_msg(blocks[0], name))
    for b in blocks[1:]:
        head, _, text = b.partition("\n")
        assert head.startswith("MSG: "), head
        pkg, t = head[5:].strip().split("/")
        types.update(get_types_from_msg(text, f"{pkg}/msg/{t}"))
    store.register(types)


def to_plain(m):
    if hasattr(m, "__dataclass_fields__"):
        return {k: to_plain(getattr(m, k)) for k in m.__dataclass_fields__ if k != "__msgtype__"}
    if isinstance(m, (list, tuple)):
        return [to_plain(x) for x in m]
    if hasattr(m, "tolist"):
        return m.tolist()
    return m


async def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("url")
    ap.add_argument("--subscribe", nargs="*", default=[])
    ap.add_argument("--all", action="store_true")
    ap.add_argument("--wait-for", nargs="*", default=[], help="topics that must be advertised before subscribing")
    ap.add_argument("--timeout", type=float, default=120.0)
    ap.add_argument("--connect-timeout", type=float, default=30.0)
    ap.add_argument("--count-only", action="store_true", help="do not decode (load test)")
    a = ap.parse_args()

    t0 = time.monotonic()
    ws = None
    while ws is None:
        try:
            ws = await websockets.connect(a.url, subprotocols=["foxglove.sdk.v1"], max_size=None)
        except OSError:
            if time.monotonic() - t0 > a.connect_timeout:
                raise
            await asyncio.sleep(0.2)
    store = get_typestore(Stores.EMPTY)
    channels = {}
    subs = {}
    out = {"server": None, "channels": [], "messages": {}, "binary_frames": 0, "decode_errors": []}
    subscribed = set()
    next_sub = 1
    deadline = time.monotonic() + a.timeout

    advertised_at = {}

    async def maybe_subscribe():
        nonlocal next_sub
        advertised = {c["topic"] for c in channels.values()}
        if not all(any(t.endswith(w) for t in advertised) for w in a.wait_for):
            return
        new = []
        now = time.monotonic()
        for cid, c in channels.items():
            # Subscribing in the same instant as the advertisement arrives can race the
            # server's own bookkeeping (foxglove SDK 0.30: "attempted to subscribe to unknown
            # channel"); a viewer subscribes later anyway.
            if cid in subscribed or now - advertised_at[cid] < 0.3:
                continue
            if a.all or any(c["topic"].endswith(s) for s in a.subscribe):
                subscribed.add(cid)
                subs[next_sub] = c
                new.append({"id": next_sub, "channelId": cid})
                next_sub += 1
        if new:
            await ws.send(json.dumps({"op": "subscribe", "subscriptions": new}))

    last_check = time.monotonic()
    try:
        while time.monotonic() < deadline:
            try:
                frame = await asyncio.wait_for(ws.recv(), timeout=0.1)
            except asyncio.TimeoutError:
                await maybe_subscribe()
                continue
            if time.monotonic() - last_check > 0.1:
                last_check = time.monotonic()
                await maybe_subscribe()
            if isinstance(frame, str):
                m = json.loads(frame)
                if m["op"] == "serverInfo":
                    out["server"] = m
                elif m["op"] == "advertise":
                    for c in m["channels"]:
                        channels[c["id"]] = c
                        advertised_at[c["id"]] = time.monotonic()
                        out["channels"].append(c)
                        if not a.count_only and c.get("schemaEncoding") == "ros2msg":
                            try:
                                register_schema(store, c["schemaName"], c["schema"])
                            except Exception as e:  # reported, asserted on by the test
                                out["decode_errors"].append(f"schema {c['topic']}: {e}")
                    await maybe_subscribe()
                elif m["op"] == "unadvertise":
                    pass
                continue
            out["binary_frames"] += 1
            if frame[0] != 1:
                continue
            sub_id, log_time = struct.unpack_from("<IQ", frame, 1)
            c = subs.get(sub_id)
            if c is None:
                continue
            lst = out["messages"].setdefault(c["topic"], [])
            if a.count_only:
                lst.append({"log_time": log_time})
                continue
            try:
                if c["encoding"] == "json":
                    lst.append({"log_time": log_time, "msg": json.loads(bytes(frame[13:]))})
                    continue
                msg = store.deserialize_cdr(bytes(frame[13:]), c["schemaName"])
                lst.append({"log_time": log_time, "msg": to_plain(msg)})
            except Exception as e:
                out["decode_errors"].append(f"{c['topic']}: {e}")
    except websockets.ConnectionClosed:
        pass
    finally:
        await ws.close()
    json.dump(out, sys.stdout)


asyncio.run(main())
