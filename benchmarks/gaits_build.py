"""Benchmark: gait library build time per stage (goal: full build < 120 s).

    python3 benchmarks/gaits_build.py            # full build (thesis coefficients)
    python3 benchmarks/gaits_build.py --quick    # the --quick build used by demos / CI

Prints seconds per stage and the machine's load average (the figures scale with it).
"""

from __future__ import annotations

import os
import sys
import time

from amoebot.shared.gaits.build import BuildOptions, build_library
from amoebot.shared.robot import load_robot


def main() -> None:
    quick = "--quick" in sys.argv
    robot = load_robot()
    opt = BuildOptions.quick_options() if quick else BuildOptions()
    load0 = os.getloadavg()[0]
    t0 = time.perf_counter()
    lib = build_library(robot, opt=opt)
    total = time.perf_counter() - t0
    print(f"gaits build ({'quick' if quick else 'full'}, resolution {opt.resolution}, "
          f"{os.cpu_count()} CPUs, load average {load0:.1f} -> {os.getloadavg()[0]:.1f})")
    cpu = lib.meta["build"]["stage_cpu_seconds"]
    print(f"  {'stage':<10} {'wall s':>8} {'cpu s':>8}")
    for stage, secs in lib.meta["build"]["stage_seconds"].items():
        print(f"  {stage:<10} {secs:8.1f} {cpu[stage]:8.1f}")
    print(f"  {'total':<10} {total:8.1f} {sum(cpu.values()):8.1f}   (goal < 120 s, full build)")


if __name__ == "__main__":
    main()
