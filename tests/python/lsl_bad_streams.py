"""Streams that misbehave, for the lsl-inlet tests: one that vanishes and comes back in another
format, and one that floods.

    python3 lsl_bad_streams.py NAME

1. `NAME` (8 float32 channels) pushes 200 samples once a consumer is there, then closes.
2. `NAME` again, now 3 int32 channels (another format), pushes 200 samples, then closes.
3. `NAME-flood` (64 float32 channels, nominal 1 kHz) pushes 100 000 samples as fast as it can.
Prints a JSON line of what was pushed."""

import json
import sys
import time

import pylsl


def outlet(name, channels, fmt, rate, source):
    info = pylsl.StreamInfo(name, "EMG", channels, rate, fmt, source)
    o = pylsl.StreamOutlet(info, chunk_size=32)
    if not o.wait_for_consumers(60.0):
        sys.exit(f"{name}: no consumer came within 60 s")
    return o


def main():
    name = sys.argv[1]
    first = outlet(name, 8, pylsl.cf_float32, 500.0, f"{name}-a")
    for i in range(200):
        first.push_sample([float(i)] * 8)
        time.sleep(0.002)
    time.sleep(0.5)
    del first
    second = outlet(name, 3, pylsl.cf_int32, 500.0, f"{name}-b")
    for i in range(200):
        second.push_sample([i, -i, 7])
        time.sleep(0.002)
    time.sleep(0.5)
    del second
    flood = outlet(f"{name}-flood", 64, pylsl.cf_float32, 1000.0, f"{name}-flood")
    row = [0.5] * 64
    for i in range(100_000):
        flood.push_sample(row)
    time.sleep(2.0)
    print(json.dumps({"first": 200, "second": 200, "flood": 100_000}), flush=True)


if __name__ == "__main__":
    main()
