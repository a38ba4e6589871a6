"""PyTorch side of `mpf-bench inference`: the same MPFNet weights (read from mpf's safetensors
model file), the same inputs, outputs compared with mpf's, single-sample and batch timings.
Prints one JSON object on stdout."""

import argparse
import json
import time

import numpy as np
import torch
from safetensors.numpy import load_file


def build(tensors, obj):
    layers = []
    l = 0
    while f"obj{obj}.layer{l}.weight" in tensors:
        w = torch.from_numpy(tensors[f"obj{obj}.layer{l}.weight"].copy())  # [out, in], like nn.Linear
        b = torch.from_numpy(tensors[f"obj{obj}.layer{l}.bias"].copy())
        lin = torch.nn.Linear(w.shape[1], w.shape[0])
        with torch.no_grad():
            lin.weight.copy_(w)
            lin.bias.copy_(b)
        layers.append(lin)
        layers.append(torch.nn.ReLU())
        l += 1
    return torch.nn.Sequential(*layers[:-1]).eval()  # no ReLU after the last layer


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--model", required=True)
    p.add_argument("--object", type=int, required=True)
    p.add_argument("--samples", type=int, required=True)
    p.add_argument("--dims", type=int, required=True)
    p.add_argument("--classes", type=int, required=True)
    p.add_argument("--batch", type=int, default=1024)
    p.add_argument("--io", required=True)
    p.add_argument("--threads", type=int, default=1)
    a = p.parse_args()
    torch.set_num_threads(a.threads)
    net = build(load_file(a.model), a.object)
    raw = np.fromfile(a.io, dtype="<f4")
    n_in = a.samples * a.dims
    x = torch.from_numpy(raw[:n_in].reshape(a.samples, a.dims).copy())
    expected = raw[n_in:].reshape(a.samples, a.classes)
    with torch.no_grad():
        got = net(x).numpy()
        diff = float(np.max(np.abs(got - expected)))
        # float32 sums in another order differ in the last bits: relative to the logits' scale,
        # and on the softmax probabilities the network's users see.
        rel = diff / float(np.max(np.abs(expected)))
        def softmax(z):
            e = np.exp(z - z.max(axis=1, keepdims=True))
            return e / e.sum(axis=1, keepdims=True)
        prob_diff = float(np.max(np.abs(softmax(got.astype(np.float64)) - softmax(expected.astype(np.float64)))))
        same_argmax = float(np.mean(got.argmax(axis=1) == expected.argmax(axis=1)))
        for i in range(200):
            net(x[i : i + 1])
        single = []
        for i in range(a.samples):
            xi = x[i : i + 1]
            t = time.perf_counter()
            net(xi)
            single.append((time.perf_counter() - t) * 1e6)
        xb = x[: a.batch]
        rates = []
        for _ in range(30):
            t = time.perf_counter()
            net(xb)
            rates.append(a.batch / (time.perf_counter() - t))
    print(json.dumps({
        "torch": torch.__version__,
        "max_abs_diff": diff,
        "max_rel_diff": rel,
        "max_prob_diff": prob_diff,
        "same_argmax": same_argmax,
        "logit_scale": float(np.max(np.abs(expected))),
        "single_us_p50": float(np.median(single)),
        "batch_points_per_s": float(np.median(rates)),
    }))


if __name__ == "__main__":
    main()
