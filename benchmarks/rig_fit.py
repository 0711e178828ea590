"""Benchmark: fit a lab-sized rig session (40 trials x 5000 samples) end to end.

Simulates the session once (virtual time, realistic sensor) into a temporary directory,
then times reading it and fitting it, printing the time of every stage. Goal: < 5 s on
the 2-core CI machine. Run: python3 benchmarks/rig_fit.py [--trials 20] [--mount model]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from amoebot.shared.robot import load_robot
from amoebot.sysid_rig.fit import FitOptions, fit_session
from amoebot.sysid_rig.primitives import example_primitive_path, load_primitive
from amoebot.sysid_rig.record import simulate_session
from amoebot.sysid_rig.session import read_session
from amoebot.sysid_rig.simrig import SensorModel


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--trials", type=int, default=20, help="per direction (x2 in total)")
    ap.add_argument("--mount", default="model", choices=["model", "cutoff", "off"])
    ap.add_argument("--bootstrap", type=int, default=200)
    args = ap.parse_args()
    robot = load_robot()
    prim = load_primitive(example_primitive_path("thesis_a_sweep"))
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "session"
        t0 = time.perf_counter()
        simulate_session(out, prim, robot, robot.coeffs(), SensorModel.preset("realistic"),
                         trials_per_direction=args.trials, seed=1)
        t_sim = time.perf_counter() - t0
        t0 = time.perf_counter()
        s = read_session(out)
        t_read = time.perf_counter() - t0
        n = sum(len(t) for t in s.trials)
        stages: dict[str, float] = {}
        t0 = time.perf_counter()
        res = fit_session(s, robot, FitOptions(mount=args.mount, bootstrap=args.bootstrap),
                          timings=stages)
        t_fit = time.perf_counter() - t0
    print(f"session: {len(s.trials)} trials, {n} samples ({n // len(s.trials)} per trial); "
          f"simulated in {t_sim:.1f} s (not part of the fit)")
    print(f"  read session         {t_read:6.2f} s")
    for k, v in stages.items():
        print(f"  {k:20s} {v:6.2f} s")
    print(f"  fit total            {t_fit:6.2f} s")
    print(f"end to end (read + fit): {t_read + t_fit:.2f} s  (goal < 5 s, mount={args.mount})")
    c, tr = res.coeffs.as_array(), robot.coeffs().as_array()
    print("coefficients / truth:", ", ".join(f"{n_}={c[i]:.4g}/{tr[i]:.4g}" for i, n_ in
                                              enumerate(("m_x", "m_y", "l_x", "l_y", "q_x",
                                                         "q_y"))))


if __name__ == "__main__":
    main()
