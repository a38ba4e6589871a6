#!/usr/bin/env bash
# Runs every benchmark on this machine and rewrites their tables in BENCHMARKS.md.
#   bench/run-all.sh            # sets up PyTorch in a venv first (pip, about 3 GB with CUDA libs)
#   MPF_BENCH_PYTHON=/path/to/python-with-torch bench/run-all.sh
# The training benchmark needs recordings/full.mcap (mpf synth --out recordings/full.mcap --no-views).
# PyTorch and the dora-rs peer are installed here, never by the tests or .ci/run.
set -euo pipefail
cd "$(dirname "$0")/.."
if [ -z "${MPF_BENCH_PYTHON:-}" ]; then
    venv="${MPF_BENCH_VENV:-/tmp/mpf-bench-venv}"
    if [ ! -x "$venv/bin/python" ]; then
        python3 -m venv "$venv"
        "$venv/bin/pip" install -q -r bench/python/requirements.txt
    fi
    export MPF_BENCH_PYTHON="$venv/bin/python"
fi
cargo build --release --workspace
bench=target/release/mpf-bench
update() { python3 bench/update_benchmarks.py "$@"; }

"$bench" transport --seconds 60 | update transport "target/release/mpf-bench transport --seconds 60"
"$bench" demo --seconds 30 --lockstep-trials 20 | update demo "target/release/mpf-bench demo --seconds 30 --lockstep-trials 20"
"$bench" inference | update inference "MPF_BENCH_PYTHON=... target/release/mpf-bench inference"
if [ -f recordings/full.mcap ]; then
    "$bench" training --data recordings/full.mcap --epochs 10 | update training "MPF_BENCH_PYTHON=... target/release/mpf-bench training --data recordings/full.mcap --epochs 10"
else
    echo "recordings/full.mcap missing (target/release/mpf synth --out recordings/full.mcap --no-views): training benchmark skipped" >&2
fi
"$bench" recording --seconds 20 | update recording "target/release/mpf-bench recording --seconds 20"
# The peer: dora-rs's CLI from PyPI (in its own venv) and bench/dora's Rust nodes on
# dora-node-api from crates.io, never in the tests or .ci/run.
dora_venv="${MPF_BENCH_DORA_VENV:-/tmp/mpf-bench-dora-venv}"
if [ ! -x "$dora_venv/bin/dora" ]; then
    python3 -m venv "$dora_venv"
    "$dora_venv/bin/pip" install -q "dora-rs-cli==1.1.0"
fi
(cd bench/dora && cargo build --release)
MPF_BENCH_DORA="$dora_venv/bin/dora" "$bench" peer --seconds 60 | update peer "target/release/mpf-bench peer --seconds 60"
if [ "$(id -u)" = 0 ]; then
    "$bench" hosts --seconds 60 | update hosts "target/release/mpf-bench hosts --seconds 60"
else
    echo "not root: the two-host benchmark (network namespaces) skipped" >&2
fi
