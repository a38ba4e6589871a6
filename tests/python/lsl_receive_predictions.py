"""Receives an mpf lsl-outlet's predictions with pylsl, as a lab's program would.

    python3 lsl_receive_predictions.py SOURCE_ID_PART QUIET_SECONDS OUT_FILE

Resolves the `Prediction` stream whose source id contains SOURCE_ID_PART (up to 60 s), then
pulls every sample until none has come for QUIET_SECONDS; writes to OUT_FILE a JSON line per
sample {"t": timestamp, "v": [values]} and, first, one with the stream's channel labels (a file,
not stdout: a pipe nobody reads yet would block the receiver)."""

import json
import math
import sys

import pylsl
import pylsl.util


def main():
    part, quiet, out = sys.argv[1], float(sys.argv[2]), open(sys.argv[3], "w")
    streams = []
    for _ in range(60):
        streams = [s for s in pylsl.resolve_byprop("type", "Prediction", 0, 1.0) if part in s.source_id()]
        if streams:
            break
    if not streams:
        sys.exit(f"no Prediction stream with source id containing {part!r}")
    inlet = pylsl.StreamInlet(streams[0], max_buflen=360, recover=False)
    info = inlet.info(10.0)
    labels, ch = [], info.desc().child("channels").child("channel")
    while not ch.empty():
        labels.append(ch.child_value("label"))
        ch = ch.next_sibling()
    print(json.dumps({"labels": labels, "name": info.name()}), file=out, flush=True)
    inlet.open_stream(10.0)
    while True:
        try:
            sample, t = inlet.pull_sample(timeout=quiet)
        except pylsl.util.LostError:  # the run ended and its outlet with it
            break
        if sample is None:
            break
        # NaN (an unknown time to contact) as null: strict JSON.
        print(json.dumps({"t": t, "v": [None if math.isnan(x) else x for x in sample]}), file=out)
    out.close()


if __name__ == "__main__":
    main()
