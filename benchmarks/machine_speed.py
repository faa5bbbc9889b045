"""A speed index of the machine, to put timings taken on a shared machine in context (a
script, not a test).

Prints, every --every seconds, the wall time (s) that 20000 products of two 60 x 60 float64
matrices take on one core (numpy, single-threaded BLAS; measured on 5000 and scaled). On the
2-vCPU development machine it reads 0.30-0.32 s when quiet and up to ~0.7 s when the host is
busy; a benchmark taken while it reads high is slow by about that ratio.

    OPENBLAS_NUM_THREADS=1 python benchmarks/machine_speed.py [--every 20] [--count 0]
"""

from __future__ import annotations

import argparse
import datetime
import time

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--every", type=float, default=20.0, help="seconds between samples")
    ap.add_argument("--count", type=int, default=0, help="samples (0: until interrupted)")
    args = ap.parse_args()
    a = np.random.default_rng(0).random((60, 60))
    k = 0
    while args.count == 0 or k < args.count:
        t0 = time.perf_counter()
        for _ in range(5000):
            a @ a
        index = (time.perf_counter() - t0) * 4.0
        print(datetime.datetime.now().strftime("%H:%M:%S"), f"{index:.3f}", flush=True)
        k += 1
        if args.count == 0 or k < args.count:
            time.sleep(args.every)


if __name__ == "__main__":
    main()
