"""Benchmark: gait library load time (goal < 0.2 s), shipped library, median of 10."""

from __future__ import annotations

import statistics
import time

from amoebot.shared.gaits.library import default_library_path, load_library


def main() -> None:
    p = default_library_path()
    times = []
    for _ in range(10):
        t0 = time.perf_counter()
        load_library(p)
        times.append(time.perf_counter() - t0)
    print(f"load_library({p.name}, {p.stat().st_size / 1e6:.2f} MB): median "
          f"{statistics.median(times) * 1e3:.1f} ms, max {max(times) * 1e3:.1f} ms "
          "(goal < 200 ms; includes sha256 checks of every array)")


if __name__ == "__main__":
    main()
