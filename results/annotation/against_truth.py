"""mpf annotate against the synthetic rig's truth, on sessions it never saw.

For each seed: `mpf synth` writes the session twice (with the rig's true trial annotations, and
without them plus its protocol), `mpf annotate` finds and labels the trials of the second, and
this compares them with the first, trial by trial: found, within 50 ms (reach start and
contact), more than 100 ms off, and whether each of those is flagged in the review report.

    python3 results/annotation/against_truth.py --seeds 21-40 [--mpf target/release/mpf] [--scene handover]

Needs the `mpf` Python package (`pip install ./python`) for reading the recordings.
"""

import argparse
import re
import subprocess
import tempfile
from pathlib import Path

import mpf


def annotations(path):
    rec = mpf.read_recording(path)
    for topic in rec:
        arr = rec[topic]
        if arr.dtype.names and "contact_ns" in arr.dtype.names:
            return {int(a["trial"]): a for a in arr}
    return {}


def flagged(review):
    """Planned trial -> its flags, from the review report's table."""
    out = {}
    for line in Path(review).read_text().splitlines():
        m = re.match(r"\| (\d+) \| (\d+|-) \|", line)
        if m and m.group(2) != "-":
            out[int(m.group(2))] = line.split("|")[8].strip()
    return out


def seeds(text):
    lo, _, hi = text.partition("-")
    return range(int(lo), int(hi or lo) + 1)


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seeds", type=seeds, required=True, help="a range, e.g. 21-40")
    p.add_argument("--trials", type=int, default=60)
    p.add_argument("--mpf", default="target/release/mpf")
    p.add_argument("--scene", default="table", choices=["table", "handover"], help="mpf synth --scene")
    a = p.parse_args()
    total = dict(planned=0, found=0, within_50=0, over_100=0, over_100_flagged=0, right_flagged=0)
    missed = []
    with tempfile.TemporaryDirectory() as tmp:
        for s in a.seeds:
            d = Path(tmp)
            truth, raw, plan, out = d / f"t{s}.mcap", d / f"r{s}.mcap", d / f"p{s}.toml", d / f"a{s}.mcap"
            common = [a.mpf, "synth", "--seed", str(s), "--trials", str(a.trials), "--no-views", "--scene", a.scene]
            subprocess.run(common + ["--out", truth], check=True, capture_output=True)
            subprocess.run(common + ["--no-annotations", "--protocol-out", plan, "--out", raw], check=True, capture_output=True)
            subprocess.run([a.mpf, "annotate", raw, "--protocol", plan, "--out", out], check=True, capture_output=True)
            t, f, flags = annotations(truth), annotations(out), flagged(d / f"a{s}.review.md")
            for trial, x in t.items():
                total["planned"] += 1
                y = f.get(trial)
                if y is None:
                    continue
                total["found"] += 1
                ds = (int(y["reach_start_ns"]) - int(x["reach_start_ns"])) / 1e6
                dc = (int(y["contact_ns"]) - int(x["contact_ns"])) / 1e6
                if abs(ds) <= 50 and abs(dc) <= 50:
                    total["within_50"] += 1
                if abs(ds) > 100 or abs(dc) > 100:
                    total["over_100"] += 1
                    total["over_100_flagged"] += trial in flags
                    if trial not in flags:
                        missed.append(f"seed {s} trial {trial} (start {ds:+.0f} ms, contact {dc:+.0f} ms)")
                elif trial in flags:
                    total["right_flagged"] += 1
    print("| seeds | planned | found | within 50 ms | > 100 ms off | of those flagged | right but flagged |")
    print("|---|---|---|---|---|---|---|")
    print(
        f"| {a.seeds.start}-{a.seeds.stop - 1} | {total['planned']} | {total['found']} | {total['within_50']} | "
        f"{total['over_100']} | {total['over_100_flagged']} | {total['right_flagged']} |"
    )
    for m in missed:
        print(f"- not flagged: {m}")


if __name__ == "__main__":
    main()
