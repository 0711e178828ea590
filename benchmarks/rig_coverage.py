"""Benchmark: how often the rig fit's 95 % bootstrap interval covers the truth.

Simulates N independent sessions of the thesis' sweep on the simulated rig (realistic
sensor: noise, bias, drift, servo lag, the mount's 15 Hz ring), fits each twice — with the
bootstrap replicates re-estimating the lag and the ring (the default) and with them held at
the estimate — and prints, per coefficient, the mean and worst relative error and the
fraction of intervals that contain the true value: the reported interval, and its two parts
(bootstrap percentile, jackknife t). A 95 % interval should cover about 95 %
of the time. Run: python3 benchmarks/rig_coverage.py [--sessions 24] [--trials 10] [--jobs 2]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from amoebot.shared.robot import COEFF_NAMES, load_robot
from amoebot.sysid_rig.fit import FitOptions, fit_session
from amoebot.sysid_rig.primitives import example_primitive_path, load_primitive
from amoebot.sysid_rig.record import simulate_session
from amoebot.sysid_rig.session import read_session
from amoebot.sysid_rig.simrig import SensorModel

KEEP = ("rho_m_x", "rho_m_y", "rho_q_y")  # the thesis' rho_q_x is 0: no relative error


def one(args: tuple[int, int, str]) -> dict[str, np.ndarray]:
    seed, trials, mount = args
    robot = load_robot()
    prim = load_primitive(example_primitive_path("thesis_a_sweep"))
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "session"
        simulate_session(path, prim, robot, robot.coeffs(), SensorModel.preset("realistic"),
                         trials_per_direction=trials, seed=seed)
        s = read_session(path)
        out = {}
        for name, held in (("re-estimated", False), ("held", True)):
            res = fit_session(s, robot, FitOptions(mount=mount, bootstrap_nuisance=not held,
                                                   seed=seed))
            out[name] = (res.coeffs.as_array(), res.ci95.copy())
            if not held:
                for kind, label in (("bootstrap", "bootstrap only"),
                                    ("jackknife_t", "jackknife t only")):
                    iv = res.quality["intervals"][kind]
                    out[label] = (res.coeffs.as_array(), np.array([iv[n] for n in COEFF_NAMES]))
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sessions", type=int, default=24)
    ap.add_argument("--trials", type=int, default=10, help="per direction")
    ap.add_argument("--mount", default="model", choices=["model", "cutoff", "off"])
    ap.add_argument("--jobs", type=int, default=2)
    a = ap.parse_args()
    truth = load_robot().coeffs().as_array()
    t0 = time.perf_counter()
    with ProcessPoolExecutor(a.jobs) as pool:
        runs = list(pool.map(one, [(1000 + k, a.trials, a.mount) for k in range(a.sessions)]))
    print(f"{a.sessions} sessions x {2 * a.trials} trials, mount={a.mount}, "
          f"{time.perf_counter() - t0:.0f} s")
    for name, title in (("re-estimated", "reported interval (lag and ring re-estimated)"),
                        ("bootstrap only", "its bootstrap part"),
                        ("jackknife t only", "its jackknife part"),
                        ("held", "reported interval with the lag and ring held")):
        print(f"{title}:")
        for c in KEEP:
            i = COEFF_NAMES.index(c)
            est = np.array([r[name][0][i] for r in runs])
            ci = np.array([r[name][1][i] for r in runs])
            err = est / truth[i] - 1
            cover = np.mean((ci[:, 0] <= truth[i]) & (truth[i] <= ci[:, 1]))
            half = np.mean(np.diff(ci, axis=1)) / 2 / truth[i]
            print(f"  {c:8s} mean error {100 * err.mean():+6.2f} %, "
                  f"worst {100 * np.abs(err).max():5.2f} %, "
                  f"RMS {100 * np.sqrt(np.mean(err**2)):5.2f} %, "
                  f"95 % interval covers {100 * cover:5.1f} % (half-width {100 * half:.2f} %)")


if __name__ == "__main__":
    main()
