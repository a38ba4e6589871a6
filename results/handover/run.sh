#!/usr/bin/env bash
# Regenerates results/handover/runs.md: hand-over sessions the models never saw, replayed
# through pipelines/handover.toml, and table sessions through pipelines/replay.toml, each scored
# by the graph's online-eval node (`mpf eval --online`). About 25 minutes on two cores.
#   results/handover/run.sh [WORK_DIR]   (default /tmp/mpf-handover; sessions are ~80 MB each)
set -euo pipefail
cd "$(dirname "$0")/../.."
work=${1:-/tmp/mpf-handover}
mkdir -p "$work"
mpf=target/release/mpf
synth() { [ -f "$work/$1.mcap" ] || $mpf synth --no-views --out "$work/$1.mcap" "${@:2}" >/dev/null; }

# Unseen hand-over sessions (seed 41 chose fusion.object_motion_s; 43 and 44 were run after).
for seed in 41 43 44; do synth "handover-$seed" --scene handover --trials 600 --seed "$seed"; done
synth table-2 --trials 1000 --seed 2
# A model trained on seed 1's table session and seed 1's hand-overs (not shipped).
mixed="$work/table-handover.safetensors"
if [ ! -f "$mixed" ]; then
    synth table-1 --seed 1
    synth handover-1 --scene handover --seed 1
    $mpf train --data "$work/table-1.mcap,$work/handover-1.mcap" --out "$mixed" --hidden 128,128,128,128 --epochs 30 --sequence
fi

run() { # name session [mpf eval arguments...]
    local name=$1 session=$2
    shift 2
    $mpf eval --online "$work/$session.mcap" --out-dir "$work/$name" "$@" >"$work/$name.log" 2>&1
    python3 - "$work/$name/online.json" "$name" <<'PY'
import json, statistics, sys
c = json.load(open(sys.argv[1]))["commit"]
n = c["trials"]
print(f"| {sys.argv[2]} | {n} | {100*c['committed']/n:.1f} % | {100*c['final_right']/n:.1f} % | "
      f"{100*c['first_right']/n:.1f} % | {100*statistics.median(c['commit_at']):.0f} % | {c['flips']/n:.2f} |", flush=True)
PY
}
H=(--pipeline pipelines/handover.toml)
echo "| run | reaches | committed | committed right | first commit right | median first commit | flips per reach |"
echo "|---|---|---|---|---|---|---|"
for seed in 41 43 44; do
    run "s$seed-shipped" "handover-$seed" "${H[@]}"
    run "s$seed-no-motion" "handover-$seed" "${H[@]}" --set infer.config.reach.fusion.object_motion_s=0
    run "s$seed-mixed" "handover-$seed" "${H[@]}" --model "$mixed"
done
run s43-blind handover-43 "${H[@]}" --set infer.config.reach.onset.object_moving_speed=1e9
run t2-estimated table-2
run t2-estimated-mixed table-2 --model "$mixed"
run t2-passthrough table-2 --set stub.config.mode=passthrough
run t2-passthrough-mixed table-2 --set stub.config.mode=passthrough --model "$mixed"
