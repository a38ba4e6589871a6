#!/usr/bin/env bash
# The recording path side by side (BENCHMARKS.md, "The house: the recording path"): a baseline
# build's binaries and this checkout's release binaries, alternated for ROUNDS rounds on the
# same 400-trial session: a user's `mpf run` at speed 0 timed start to exit, `mpf-bench
# recording` (the logger, the replay read), and `mpf.read_recording` (each side's extension).
#
#   BASELINE=/path/to/old/target/release bench/side-by-side.sh [ROUNDS] [WORK]
#
# BASELINE holds the other build's `mpf`, its node binaries, `mpf-bench` and `lib_mpf.so`
# (build the baseline commit with `cargo build --release --workspace` in its own checkout).
# Results: WORK/results.txt (one line a measure), WORK/recording-<side>-<round>.txt.
set -u
cd "$(dirname "$0")/.."
: "${BASELINE:?set BASELINE to the baseline build's target/release}"
ROUNDS=${1:-3}
WORK=${2:-/tmp/mpf-bench/side-by-side}
NOW=$PWD/target/release
mkdir -p "$WORK"
S=$WORK/session-400.mcap
[ -f "$S" ] || "$NOW/mpf" synth --trials 400 --seed 6 --out "$S" > /dev/null
for side in baseline now; do
    bin=$BASELINE; [ $side = now ] && bin=$NOW
    mkdir -p "$WORK/py-$side/mpf"
    cp python/mpf/*.py "$WORK/py-$side/mpf/"
    cp "$bin/lib_mpf.so" "$WORK/py-$side/mpf/_mpf.abi3.so"
done
out=$WORK/results.txt
: > "$out"
for round in $(seq "$ROUNDS"); do
    for side in baseline now; do
        bin=$BASELINE; [ $side = now ] && bin=$NOW
        rm -rf "$WORK/run"; mkdir -p "$WORK/run"
        t0=$(date +%s.%N)
        MPF_RUN_DIR=$WORK/run/runs "$bin/mpf" run pipelines/replay.toml --set "source.config.file=$S" \
            --set source.config.speed=0 --set "logger.config.file=$WORK/run/out.mcap" > "$WORK/run-$side-$round.log" 2>&1
        t1=$(date +%s.%N)
        echo "round $round $side user-run rc=$? wall $(python3 -c "print(round($t1 - $t0, 2))") s" >> "$out"
        "$bin/mpf-bench" recording --seconds 400 --session "$S" --work-dir "$WORK/rec-$side" \
            > "$WORK/recording-$side-$round.txt" 2>&1
        PYTHONPATH=$WORK/py-$side python3 bench/python/read_recording.py "$S" 5 | sed "s/^/round $round $side python /" >> "$out"
    done
done
cat "$out"
