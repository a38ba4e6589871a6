"""Lab Streaming Layer end to end, for BENCHMARKS.md (issue 29): the demo graph at 240 Hz with
an lsl-outlet, and a pylsl inlet (pylsl's own liblsl) receiving every prediction.

    python3 bench/python/lsl_latency.py [--seconds 30] [--mpf target/release/mpf]

Needs the `mpf` package (to read the logger's recording), pylsl and numpy. Prints one JSON
object: for every prediction received, the time from the mocap frame's capture to its arrival
at the pylsl inlet, and from mpfnet-infer's send (its trace stamp) to that arrival (the LSL
hop: the outlet node and liblsl), p50/p99/p99.9 in microseconds, and how many arrived of those
the logger recorded. Arrival is read on the host's realtime clock, mpf's clock.
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import threading
import time

import numpy as np
import pylsl

import mpf


def receive(run_id, arrivals, stop):
    streams = []
    while not streams and not stop.is_set():
        streams = [s for s in pylsl.resolve_byprop("type", "Prediction", 0, 1.0) if run_id in s.source_id()]
    inlet = pylsl.StreamInlet(streams[0], max_buflen=360, processing_flags=0)
    inlet.open_stream(10.0)
    while not stop.is_set():
        try:
            sample, _ = inlet.pull_sample(timeout=0.5)
        except Exception:  # noqa: BLE001 - the outlet went away: the run ended
            break
        if sample is not None:
            arrivals.append((int(sample[2]), time.time_ns()))


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--seconds", type=float, default=30.0)
    p.add_argument("--mpf", default="target/release/mpf")
    a = p.parse_args()
    run_id = f"lslbench{os.getpid()}"
    with tempfile.TemporaryDirectory() as d:
        pipeline = os.path.join(d, "demo-lsl.toml")
        with open(pipeline, "w") as f:
            f.write(f'include = ["{os.path.abspath("pipelines/demo.toml")}"]\n'
                    '[nodes.lsl-out]\nkind = "lsl-outlet"\ninputs = { prediction = "infer.prediction" }\n'
                    "[nodes.lsl-out.config]\nwait_for_consumers_s = 30.0\n")
        logged = os.path.join(d, "run.mcap")
        arrivals, stop = [], threading.Event()
        receiver = threading.Thread(target=receive, args=(run_id, arrivals, stop))
        receiver.start()
        cmd = [a.mpf, "run", pipeline, "--run-id", run_id, "--ready-timeout", "40s", "--duration", f"{a.seconds}s",
               "--set", f"logger.config.file={logged}"]
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env={**os.environ, "MPF_RUN_DIR": d})
        time.sleep(1.0)
        stop.set()
        receiver.join()
        pred = mpf.read_recording(logged, topics=["/infer/prediction"])["/infer/prediction"]
    by_seq = {int(s): i for i, s in enumerate(pred["trace"]["origin_seq"])}
    capture = pred["trace"]["capture_ns"].astype(np.int64)
    stamps = pred["trace"]["stamps"]
    names = stamps["node"]
    infer_send = np.array([
        stamps["send_ns"][i][list(names[i]).index(b"infer")] if b"infer" in list(names[i]) else 0 for i in range(len(pred))
    ], dtype=np.int64)
    from_capture, from_infer = [], []
    for seq, arrived in arrivals:
        i = by_seq.get(seq)
        if i is None:
            continue
        from_capture.append((arrived - capture[i]) / 1e3)
        if infer_send[i]:
            from_infer.append((arrived - infer_send[i]) / 1e3)
    pct = lambda v, q: float(np.percentile(v, q)) if len(v) else None  # noqa: E731
    print(json.dumps({
        "seconds": a.seconds,
        "logged": len(pred),
        "received": len(arrivals),
        "capture_to_inlet_us": {"p50": pct(from_capture, 50), "p99": pct(from_capture, 99), "p999": pct(from_capture, 99.9)},
        "infer_to_inlet_us": {"p50": pct(from_infer, 50), "p99": pct(from_infer, 99), "p999": pct(from_infer, 99.9)},
        "pylsl": pylsl.library_version(),
    }, indent=1))


if __name__ == "__main__":
    sys.exit(main())
