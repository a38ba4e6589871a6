#!/usr/bin/env bash
# Runs every benchmark on this machine and rewrites their tables in BENCHMARKS.md.
#   bench/run-all.sh                      # needs recordings/full.mcap for the training benchmark
#   MPF_BENCH_PYTHON=/tmp/torchenv/bin/python bench/run-all.sh   # with the PyTorch baselines
# PyTorch is installed by bench/python/README.md, never by the tests or .ci/run.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --workspace
bench=target/release/mpf-bench
update() { python3 bench/update_benchmarks.py "$@"; }

"$bench" transport --seconds 60 | update transport "target/release/mpf-bench transport --seconds 60"
"$bench" demo --seconds 30 --lockstep-trials 20 | update demo "target/release/mpf-bench demo --seconds 30 --lockstep-trials 20"
"$bench" inference | update inference "target/release/mpf-bench inference"
if [ -f recordings/full.mcap ]; then
    "$bench" training --data recordings/full.mcap --epochs 10 | update training "target/release/mpf-bench training --data recordings/full.mcap --epochs 10"
else
    echo "recordings/full.mcap missing (target/release/mpf synth --out recordings/full.mcap --no-views): training benchmark skipped" >&2
fi
"$bench" recording --seconds 20 | update recording "target/release/mpf-bench recording --seconds 20"
