"""A Python subscriber on a graph that crosses hosts: reads grasp predictions over Zenoh, from
the link of the host that makes them, without iceoryx2 or shared memory on this machine.

Usage: zenoh_subscribe_predictions.py ENDPOINT TOPIC COUNT [TIMEOUT_S]
  ENDPOINT  the Zenoh endpoint of a host's link, as in the pipeline's [hosts] (tcp/10.0.0.2:7447)
  TOPIC     an mpf topic that host writes and sends to another (infer.prediction)
Prints one JSON line per sample (origin_seq, object, pre-shape, probability, flags) and exits 0
once COUNT samples were read, 1 on timeout.

The link (iceoryx2's Zenoh carrier) puts each sample's bytes, exactly as they lie in shared
memory, on `iox2/v1/channel/<service hash>/<types fingerprint>`; the service hash is the SHA-1
(hex) of "0" (publish-subscribe) + the service name `mpf/<topic>`. `bus_types.py` mirrors the
layout, checked against the Rust one by the tests.
"""

import ctypes
import hashlib
import json
import queue
import sys
import time

import zenoh

from bus_types import GraspPrediction, prediction_summary


def channel_key(topic: str) -> str:
    service_hash = hashlib.sha1(("0" + "mpf/" + topic).encode()).hexdigest()
    return f"iox2/v1/channel/{service_hash}/*"


def main() -> int:
    endpoint, topic, count = sys.argv[1], sys.argv[2], int(sys.argv[3])
    timeout = float(sys.argv[4]) if len(sys.argv) > 4 else 20.0
    config = zenoh.Config()
    config.insert_json5("mode", json.dumps("peer"))
    config.insert_json5("scouting/multicast/enabled", "false")
    config.insert_json5("connect/endpoints", json.dumps([endpoint]))
    samples = queue.Queue()
    with zenoh.open(config) as session:
        session.declare_subscriber(channel_key(topic), lambda sample: samples.put(bytes(sample.payload.to_bytes())))
        deadline = time.monotonic() + timeout
        read = 0
        while read < count:
            try:
                data = samples.get(timeout=max(0.01, deadline - time.monotonic()))
            except queue.Empty:
                print(f"timed out after {read} samples on {channel_key(topic)}", file=sys.stderr)
                return 1
            if len(data) != ctypes.sizeof(GraspPrediction):
                print(f"a {len(data)}-byte sample, not a {ctypes.sizeof(GraspPrediction)}-byte GraspPrediction", file=sys.stderr)
                return 1
            p = GraspPrediction.from_buffer_copy(data)
            print(json.dumps(prediction_summary(p)))
            read += 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
