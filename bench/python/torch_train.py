"""PyTorch side of `mpf-bench training`: the same MLP from mpf's initial weights, the same data,
Adam (lr 1e-3, betas 0.9/0.999, eps 1e-8), softmax cross-entropy (plus, for a sequence head,
`weight` x the mean squared error of the last `regressed` outputs, as mpf's joint loss),
mini-batches reshuffled every epoch, every epoch run; one thread. Prints {"seconds",
"accuracy", "mse"} as JSON."""

import argparse
import json
import time

import numpy as np
import torch


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--data", required=True)
    p.add_argument("--widths", required=True)
    p.add_argument("--train", type=int, required=True)
    p.add_argument("--test", type=int, required=True)
    p.add_argument("--epochs", type=int, required=True)
    p.add_argument("--batch-size", type=int, required=True)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--regressed", type=int, default=0)
    p.add_argument("--weight", type=float, default=0.0)
    a = p.parse_args()
    torch.set_num_threads(a.threads)
    torch.manual_seed(1)
    widths = [int(w) for w in a.widths.split(",")]
    raw = np.fromfile(a.data, dtype="<f4")
    at = 0
    layers = []
    for i, o in zip(widths[:-1], widths[1:]):
        lin = torch.nn.Linear(i, o)
        with torch.no_grad():
            lin.weight.copy_(torch.from_numpy(raw[at : at + o * i].reshape(o, i).copy()))
            at += o * i
            lin.bias.copy_(torch.from_numpy(raw[at : at + o].copy()))
            at += o
        layers += [lin, torch.nn.ReLU()]
    net = torch.nn.Sequential(*layers[:-1])
    d = widths[0]
    train_x = torch.from_numpy(raw[at : at + a.train * d].reshape(a.train, d).copy())
    at += a.train * d
    test_x = torch.from_numpy(raw[at : at + a.test * d].reshape(a.test, d).copy())
    at += a.test * d
    train_y = torch.from_numpy(raw[at : at + a.train].astype(np.int64))
    at += a.train
    test_y = torch.from_numpy(raw[at : at + a.test].astype(np.int64))
    at += a.test
    r = a.regressed
    train_t = torch.from_numpy(raw[at : at + a.train * r].reshape(a.train, r).copy())
    at += a.train * r
    test_t = torch.from_numpy(raw[at : at + a.test * r].reshape(a.test, r).copy())
    classes = widths[-1] - r
    optimiser = torch.optim.Adam(net.parameters(), lr=1e-3, betas=(0.9, 0.999), eps=1e-8)
    loss_fn = torch.nn.CrossEntropyLoss()
    started = time.perf_counter()
    for _ in range(a.epochs):
        order = torch.randperm(a.train)
        for s in range(0, a.train, a.batch_size):
            idx = order[s : s + a.batch_size]
            optimiser.zero_grad(set_to_none=True)
            out = net(train_x[idx])
            loss = loss_fn(out[:, :classes], train_y[idx])
            if r:
                loss = loss + a.weight * torch.mean((out[:, classes:] - train_t[idx]) ** 2)
            loss.backward()
            optimiser.step()
    seconds = time.perf_counter() - started
    with torch.no_grad():
        out = net(test_x)
        accuracy = float((out[:, :classes].argmax(dim=1) == test_y).float().mean())
        mse = float(torch.mean((out[:, classes:] - test_t) ** 2)) if r else None
    print(json.dumps({"seconds": seconds, "accuracy": accuracy, "mse": mse, "torch": torch.__version__}))


if __name__ == "__main__":
    main()
