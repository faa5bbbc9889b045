"""Rendering cost per video frame (a script, not a test).

Renders the frames of a `cfmpc walk` log offscreen (as `cfmpc replay --video` does, without
encoding) and prints median / p95 ms per frame for the scene alone and with the plan overlays
(geometry from the log + user geoms + text), and the overlay geometry alone; then encodes the
overlay frames to MP4 and prints ms per frame of the encoder. The first frame (context warm-up)
is left out.

    .venv/bin/cfmpc walk --out out/walk --no-plots
    .venv/bin/python benchmarks/bench_render.py out/walk [--frames 90] [--size 1280x720]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time

import numpy as np

from cfmpc.sim import load_log
from cfmpc.viz.video import LogFrames, VideoOptions, open_writer


def _stats(ms: list[float]) -> str:
    a = np.asarray(ms)
    return f"median {np.median(a):7.2f}  p95 {np.percentile(a, 95):7.2f} ms/frame"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("log", help="run folder or log.npz")
    ap.add_argument("--frames", type=int, default=90)
    ap.add_argument("--size", default="1280x720")
    args = ap.parse_args()
    width, height = VideoOptions.parse_size(args.size)
    log = load_log(args.log)
    frames = LogFrames(log, VideoOptions(width=width, height=height))
    n = min(args.frames, len(frames))
    print(f"{args.log}: {n} of {len(frames)} frames, {width}x{height}, "
          f"MUJOCO_GL={frames.renderer.backend}, load average {os.getloadavg()[0]:.2f}")
    frames.render(0)
    times: dict[str, list[float]] = {"scene": [], "scene + overlays": [], "overlay geometry": []}
    images = []
    for f in range(1, n):
        w0 = time.perf_counter()
        frames.render(f, overlays=False)
        w1 = time.perf_counter()
        images.append(frames.render(f, overlays=True).copy())
        w2 = time.perf_counter()
        frames.overlay.from_log(log, int(frames.ticks[f]))
        w3 = time.perf_counter()
        times["scene"].append(1e3 * (w1 - w0))
        times["scene + overlays"].append(1e3 * (w2 - w1))
        times["overlay geometry"].append(1e3 * (w3 - w2))
    frames.close()
    for name, ms in times.items():
        print(f"  {name:18s} {_stats(ms)}")
    with tempfile.TemporaryDirectory() as tmp:
        writer = open_writer(os.path.join(tmp, "bench.mp4"), width, height, 30.0)
        enc = []
        for img in images:
            w0 = time.perf_counter()
            writer.write(img)
            enc.append(1e3 * (time.perf_counter() - w0))
        w0 = time.perf_counter()
        writer.close()
        flush = 1e3 * (time.perf_counter() - w0)
    print(f"  {'mp4 encode':18s} {_stats(enc)} (+ {flush / len(images):.2f} ms/frame at close)")


if __name__ == "__main__":
    main()
