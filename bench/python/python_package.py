"""The `mpf` Python package's speed, for BENCHMARKS.md (issue 29). Run with an interpreter
that has the package (a release wheel), numpy, mcap and, for the PyTorch column, torch and
safetensors:

    python3 bench/python/python_package.py --recording REC.mcap [--model M] [--repeats 5]

Prints one JSON object:
- read_recording: `mpf.read_recording` (every mpf channel as structured arrays) beside Python's
  `mcap` reader with `json.loads` of the same messages, on the same file; medians of --repeats.
- predict: `Model.predict` on one object's network, a batch of poses and single-pose calls,
  beside PyTorch's forward pass of the same weights (its network only: no pose encoding, no
  softmax, no wrist lookup, which `predict` includes), one thread each.
"""

import argparse
import json
import os
import statistics
import time

import numpy as np

import mpf


def median_time(f, repeats):
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        f()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def read_with_mcap(path):
    from mcap.reader import make_reader

    n = 0
    with open(path, "rb") as f:
        for schema, _channel, message in make_reader(f).iter_messages():
            if schema is not None and schema.name.startswith("mpf.") and message.data[:1] == b"{":
                json.loads(message.data)
                n += 1
    return n


def bench_reading(path, repeats):
    rec = mpf.read_recording(path)
    mpf_messages = sum(len(rec[t]) for t in rec)
    frames = len(rec["/rig/mocap"]) if "/rig/mocap" in rec else len(rec[next(iter(rec))])
    ours = median_time(lambda: mpf.read_recording(path), repeats)
    n = read_with_mcap(path)
    theirs = median_time(lambda: read_with_mcap(path), max(1, repeats // 2))
    return {
        "file_mb": os.path.getsize(path) / 1e6,
        "mpf_messages": mpf_messages,
        "frames": frames,
        "read_recording_s": ours,
        "read_recording_messages_per_s": mpf_messages / ours,
        "read_recording_frames_per_s": frames / ours,
        "mcap_json_messages": n,
        "mcap_json_s": theirs,
        "mcap_json_messages_per_s": n / theirs,
        "speedup": theirs / ours * (mpf_messages / max(n, 1)),
    }


def poses(n, seed=1):
    rng = np.random.default_rng(seed)
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    t = rng.uniform(-0.4, 0.4, size=(n, 3))
    return np.hstack([t, q])


def bench_predict(model_path, repeats, batch=4096, singles=2000):
    model = mpf.Model.load(model_path)
    object_id = model.objects[0][0]
    x = poses(batch)
    model.predict(x[:64], object_id)
    batch_s = median_time(lambda: model.predict(x, object_id), repeats)
    one = [x[i : i + 1] for i in range(singles)]
    single = []
    for row in one:
        t = time.perf_counter()
        model.predict(row, object_id)
        single.append((time.perf_counter() - t) * 1e6)
    out = {"batch": batch, "predict_poses_per_s": batch / batch_s, "predict_single_us_p50": statistics.median(single)}
    try:
        import torch
        from safetensors.numpy import load_file

        from torch_mpfnet import build
    except ImportError as e:
        out["torch"] = f"not installed ({e})"
        return out
    torch.set_num_threads(1)
    net = build(load_file(model_path), object_id)
    dims = net[0].in_features
    xt = torch.from_numpy(np.random.default_rng(2).normal(size=(batch, dims)).astype(np.float32))
    with torch.no_grad():
        net(xt[:64])
        torch_s = median_time(lambda: net(xt), repeats)
        single = []
        for i in range(singles):
            xi = xt[i : i + 1]
            t = time.perf_counter()
            net(xi)
            single.append((time.perf_counter() - t) * 1e6)
    out.update({
        "torch": torch.__version__,
        "torch_forward_points_per_s": batch / torch_s,
        "torch_single_us_p50": statistics.median(single),
    })
    return out


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--recording", required=True)
    p.add_argument("--model", default="models/mpfnet-7d-k100.safetensors")
    p.add_argument("--repeats", type=int, default=5)
    a = p.parse_args()
    print(json.dumps({"read": bench_reading(a.recording, a.repeats), "predict": bench_predict(a.model, a.repeats)}, indent=1))


if __name__ == "__main__":
    main()
