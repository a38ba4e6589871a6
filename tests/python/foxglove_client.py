"""A Foxglove WebSocket client, as the Foxglove app connects to mpf's live view.

Subscribes to every channel the server advertises (also those advertised later), decodes each
message with its channel's schema (JSON for mpf's own topics, protobuf from the advertised
FileDescriptorSet for the Foxglove views) and prints a JSON report: per topic the encoding, the
messages received and decoded; and, from mpf's own samples, capture-to-client latency.

Usage: foxglove_client.py ws://127.0.0.1:8765 [--seconds 5] [--require TOPIC ...]
Exit status 1 if a subscribed channel got nothing decodable, a message failed to decode, or a
required topic was never advertised.
"""

import argparse
import base64
import json
import struct
import sys
import time

from websockets.sync.client import connect

from foxglove_proto import message_class

MESSAGE_DATA = 0x01


def percentile(values, q):
    if not values:
        return None
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(q * len(ordered)))]


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("url")
    parser.add_argument("--seconds", type=float, default=5.0)
    parser.add_argument("--require", nargs="*", default=[])
    args = parser.parse_args()

    channels = {}  # channel id -> advertised channel
    decoders = {}  # channel id -> bytes -> decoded
    subscriptions = {}  # subscription id -> channel id
    report = {}
    latencies_us = []
    failures = []
    with connect(args.url, subprotocols=["foxglove.sdk.v1"], open_timeout=10, max_size=None) as ws:
        deadline = time.monotonic() + args.seconds
        while time.monotonic() < deadline:
            try:
                frame = ws.recv(timeout=max(0.01, deadline - time.monotonic()))
            except TimeoutError:
                break
            if isinstance(frame, str):
                message = json.loads(frame)
                if message.get("op") != "advertise":
                    continue
                new = []
                for channel in message["channels"]:
                    channels[channel["id"]] = channel
                    if channel["encoding"] == "json":
                        decoders[channel["id"]] = lambda data: json.loads(data)
                    elif channel["encoding"] == "protobuf":
                        schema = base64.b64decode(channel["schema"])
                        decoders[channel["id"]] = message_class(channel["schemaName"], schema).FromString
                    else:
                        failures.append(f"{channel['topic']}: unexpected encoding {channel['encoding']}")
                        continue
                    subscription = len(subscriptions) + 1
                    subscriptions[subscription] = channel["id"]
                    new.append({"id": subscription, "channelId": channel["id"]})
                    report[channel["topic"]] = {
                        "encoding": channel["encoding"],
                        "schema": channel["schemaName"],
                        "received": 0,
                        "decoded": 0,
                    }
                if new:
                    ws.send(json.dumps({"op": "subscribe", "subscriptions": new}))
                continue
            received_ns = time.time_ns()
            if not frame or frame[0] != MESSAGE_DATA:
                continue
            subscription, _log_time = struct.unpack_from("<IQ", frame, 1)
            channel = channels[subscriptions[subscription]]
            entry = report[channel["topic"]]
            entry["received"] += 1
            try:
                decoded = decoders[channel["id"]](frame[13:])
            except Exception as e:  # noqa: BLE001 - any decode failure is the finding
                failures.append(f"{channel['topic']}: does not decode: {e}")
                continue
            entry["decoded"] += 1
            if channel["encoding"] == "json" and channel["topic"].endswith("/prediction"):
                latencies_us.append((received_ns - decoded["trace"]["capture_ns"]) / 1000.0)
    for topic, entry in report.items():
        if entry["decoded"] == 0:
            failures.append(f"{topic}: advertised, subscribed, nothing decodable received")
    for topic in args.require:
        if topic not in report:
            failures.append(f"{topic}: never advertised")
    print(json.dumps({
        "topics": report,
        "prediction_latency_us": {
            "count": len(latencies_us),
            "p50": percentile(latencies_us, 0.5),
            "p99": percentile(latencies_us, 0.99),
        },
        "failures": failures,
    }, indent=1))
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
