"""`mpf.read_recording` alone, for a side-by-side run (bench/side-by-side.sh): the median of
REPEATS reads of REC and the frames/s of its `/rig/mocap` table. Run with the package to time on
PYTHONPATH (a directory holding `mpf/` with its `_mpf` extension):

    PYTHONPATH=DIR python3 bench/python/read_recording.py REC.mcap [REPEATS]
"""
import statistics, sys, time
import mpf
path, repeats = sys.argv[1], int(sys.argv[2]) if len(sys.argv) > 2 else 5
times = []
frames = 0
for _ in range(repeats):
    t = time.perf_counter()
    rec = mpf.read_recording(path)
    times.append(time.perf_counter() - t)
    frames = len(rec["/rig/mocap"])
m = statistics.median(times)
print(f"{frames} frames, median {m:.3f} s, {frames / m:.0f} frames/s, runs {[round(x, 3) for x in times]}")
