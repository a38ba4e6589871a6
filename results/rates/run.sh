#!/usr/bin/env bash
# The shipped model (trained at 240 Hz on seed 1) on sessions it never saw, made at other frame
# rates: committed pre-shape right and fused pre-shape from 50 % of the reach, per rate.
#   results/rates/run.sh [TRIALS] [SEEDS...]      (default: 600 trials, seeds 21 22 23)
# Writes results/rates/<rate>-seed<seed>.md (each run's reach.md) and prints the table of results/rates/README.md.
set -euo pipefail
cd "$(dirname "$0")/../.."
trials="${1:-600}"
shift || true

seeds=("$@")
[ ${#seeds[@]} -eq 0 ] && seeds=(21 22 23)
work="${MPF_RATES_DIR:-/tmp/mpf-rates}"
mkdir -p "$work"
mpf=target/release/mpf
model=models/mpfnet-7d-k100.safetensors
echo "| rate Hz | seed | reaches | committed % | committed right % | median commit at | fused pre-shape % from 50 % |"
echo "|---|---|---|---|---|---|---|"
for seed in "${seeds[@]}"; do
    for rate in 100 120 180 240 360; do
        session="$work/rate${rate}-seed${seed}.mcap"
        out="$work/${rate}-seed${seed}"
        [ -f "$session" ] || "$mpf" synth --out "$session" --rate "$rate" --seed "$seed" --trials "$trials" --no-views >/dev/null
        "$mpf" eval --data "$session" --model "$model" --score-every 1 --out-dir "$out" >/dev/null
        # The node's own rule: the commit on the sequence model, and its fused pre-shape.
        commit=$(grep -m1 '^| configured, on the sequence model |' "$out/reach.md" | awk -F'|' '{print $3"|"$4"|"$5"|"$6}')
        fused=$(grep -m1 '^| sequence-fused |' "$out/reach.md" | awk -F'|' '{print $4}')
        cp "$out/reach.md" "results/rates/${rate}-seed${seed}.md"
        echo "| $rate | $seed |$commit|$fused |"
    done
done
