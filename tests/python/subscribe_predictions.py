"""A Python subscriber on a running mpf pipeline: reads grasp predictions over iceoryx2.

Usage: subscribe_predictions.py BUS_PREFIX BUS_ROOT TOPIC COUNT [TIMEOUT_S]
Prints one JSON line per sample (origin_seq, object, pre-shape, probability, flags) and exits 0
once COUNT samples were read, 1 on timeout.
"""

import json
import sys
import time

import iceoryx2 as iox2

from bus_types import GraspPrediction, prediction_summary


def main() -> int:
    prefix, root, topic, count = sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4])
    timeout = float(sys.argv[5]) if len(sys.argv) > 5 else 10.0
    iox2.set_log_level_from_env_or(iox2.LogLevel.Warn)
    config = iox2.config.default()
    config.global_cfg.prefix = iox2.FileName.new(prefix)
    config.global_cfg.root_path = iox2.Path.new(root if root.endswith("/") else root + "/")
    node = iox2.NodeBuilder.new().config(config).create(iox2.ServiceType.Ipc)
    service = node.service_builder(iox2.ServiceName.new("mpf/" + topic)).publish_subscribe(GraspPrediction).open()
    subscriber = service.subscriber_builder().create()
    deadline = time.monotonic() + timeout
    read = 0
    while read < count:
        if time.monotonic() > deadline:
            print(f"timed out after {read} samples", file=sys.stderr)
            return 1
        sample = subscriber.receive()
        if sample is None:
            node.wait(iox2.Duration.from_millis(5))
            continue
        p = sample.payload().contents
        print(json.dumps(prediction_summary(p)))
        read += 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
