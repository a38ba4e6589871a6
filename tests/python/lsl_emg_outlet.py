"""An EMG-like LSL outlet for the lsl-inlet tests: 8 float32 channels at 1 kHz, pushed with
explicit timestamps. Channel 0 of sample i is i (so a gap shows), channel c is i * c.

    python3 lsl_emg_outlet.py NAME SECONDS

Waits (up to 60 s) for a consumer before the first sample, so nothing is pushed into the void;
prints one JSON line {"t0": first timestamp, "rate": 1000, "samples": n} when done, after
giving the consumer a second to drain."""

import json
import sys
import time

import pylsl


def main():
    name, seconds = sys.argv[1], float(sys.argv[2])
    rate, channels = 1000.0, 8
    info = pylsl.StreamInfo(name, "EMG", channels, rate, pylsl.cf_float32, f"test-{name}")
    chans = info.desc().append_child("channels")
    for c in range(channels):
        ch = chans.append_child("channel")
        ch.append_child_value("label", f"emg{c}")
        ch.append_child_value("unit", "microvolts")
    outlet = pylsl.StreamOutlet(info, chunk_size=10)
    if not outlet.wait_for_consumers(60.0):
        sys.exit("no consumer came within 60 s")
    n = int(seconds * rate)
    t0 = pylsl.local_clock() + 0.05
    i = 0
    while i < n:
        # Paced in real time, ten samples at a time, each with its own timestamp.
        due = t0 + i / rate
        wait = due - pylsl.local_clock()
        if wait > 0:
            time.sleep(wait)
        for _ in range(min(10, n - i)):
            outlet.push_sample([float(i * c) if c else float(i) for c in range(channels)], t0 + i / rate)
            i += 1
    time.sleep(1.0)
    print(json.dumps({"t0": t0, "rate": rate, "samples": n}), flush=True)


if __name__ == "__main__":
    main()
