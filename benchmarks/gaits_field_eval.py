"""Benchmark: control-field evaluation rate (goal >= 1e5 shapes/s) on the shipped library."""

from __future__ import annotations

import time

import numpy as np

from amoebot.shared.gaits.library import load_library


def main() -> None:
    lib = load_library()
    f = lib.field("forward")
    rng = np.random.default_rng(0)
    print(f"field evaluation, grid {f.grid.shape[:-1]} ({lib.meta['build']['method']} library)")
    for n in (1, 10, 1_000, 100_000, 1_000_000):
        r = lib.r_min + rng.uniform(0, 1, (n, 3)) * (lib.r_max - lib.r_min)
        reps = max(1, 200_000 // n)
        f.evaluate(r)
        t0 = time.perf_counter()
        for _ in range(reps):
            f.evaluate(r)
        dt = (time.perf_counter() - t0) / reps
        print(f"  batch {n:>9,}: {dt * 1e6:10.1f} us/call  {n / dt:14,.0f} shapes/s")
    print("  goal: >= 100,000 shapes/s (batched)")


if __name__ == "__main__":
    main()
