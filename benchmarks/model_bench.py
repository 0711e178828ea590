"""Model benchmarks (issue 2): prints figures, asserts nothing.

    python3 benchmarks/model_bench.py

1. fin geometry: solves per second on 10^6 random feasible points, worst residual;
2. mass matrix + drag for one shape, and per shape in a batch of 10^4;
3. free swimming, 60 s of a sinusoidal gait: wall time, ratio to real time, and the
   change of the displacement when the step is halved;
4. element count: convergence of the mass matrix and motility map, and the cost.
"""

from __future__ import annotations

import time
import timeit

import numpy as np

from amoebot.shared.dynamics import ShapeTrajectory, simulate_free
from amoebot.shared.geometry import solve_fin
from amoebot.shared.hydro import AmoebotModel
from amoebot.shared.robot import load_robot


def best(fn, repeat=5, number=1):
    return min(timeit.repeat(fn, repeat=repeat, number=number)) / number


def main() -> None:
    robot = load_robot()
    C, d = robot.tape_length_m, robot.bend_radius_m
    rng = np.random.default_rng(0)
    n = 10**6
    a = rng.uniform(robot.r_min[0], robot.r_max[0], n)
    D = rng.uniform(robot.r_min[2], robot.r_max[2], n)
    t = best(lambda: solve_fin(a, D, C, d), repeat=3)
    s = solve_fin(a, D, C, d)
    h1, h3 = np.hypot(s.L1, d), np.hypot(s.L3, d)
    res = np.abs(h1 * np.cos(a - np.arctan2(d, s.L1)) + h3 * np.cos(s.b - np.arctan2(d, s.L3)) - D)
    print(f"fin geometry: {n / t:,.0f} solves/s (goal >= 1,000,000), "
          f"worst D residual {res.max():.1e} m")

    m = AmoebotModel(robot)
    r1 = robot.denormalise([0.4, 0.6, 0.5])
    q1 = np.array([0.02, 0.0, 0.1, 1.0, -1.0, 0.01])

    def one():
        J = m.jacobians(r1)
        m.mass_matrix(r1, J)
        m.drag_force(r1, q1, J)

    t1 = best(one, repeat=5, number=50)
    R = robot.r_min + rng.uniform(size=(10**4, 3)) * (robot.r_max - robot.r_min)
    Q = np.tile(q1, (10**4, 1))

    def batch():
        J = m.jacobians(R)
        m.mass_matrix(R, J)
        m.drag_force(R, Q, J)

    tb = best(batch, repeat=3)
    E = len(m.ell)
    print(f"mass matrix + drag, {E} elements: one shape {t1 * 1e6:.0f} us (goal < 50 us); "
          f"batch of 10^4: {tb * 1e6 / 1e4:.1f} us per shape")

    mean = robot.denormalise([0.5, 0.5, 0.5])
    amp = 0.4 * (robot.r_max - robot.r_min)
    traj = ShapeTrajectory.sinusoid(mean, amp, 0.4, (0.0, 0.0, np.pi / 2))
    for dt in (0.01, 0.005):
        t0 = time.perf_counter()
        a_ = simulate_free(m, traj, 60.0, dt=dt)
        wall = time.perf_counter() - t0
        b_ = simulate_free(m, traj, 60.0, dt=dt / 2)
        change = np.abs(b_.g[-1, :2] - a_.g[-1, :2]).max() / np.abs(b_.g[-1, :2]).max()
        print(f"free swim 60 s, dt = {dt * 1e3:.1f} ms: wall {wall:.2f} s = {60 / wall:.0f}x real "
              f"time (goal >= 100x); displacement {np.hypot(*a_.g[-1, :2]):.4f} m changes "
              f"{change:.1e} when the step is halved")

    r2 = np.array([[0.9, 1.4, 0.19], [1.5, 0.6, 0.23]])
    for name, coeffs in (("mass matrix", "mass_quadratic"), ("motility map", "linear")):
        def value(k, coeffs=coeffs, name=name):
            mm = AmoebotModel(robot, robot.coeffs(coeffs), n_fin=k, n_float=k)
            return mm.mass_matrix(r2) if name == "mass matrix" else mm.motility_map(r2)

        ref = value(1024)
        errs = ", ".join(
            f"{k}: {np.abs(value(k) - ref).max() / np.abs(ref).max():.1e}"
            for k in (16, 32, 40, 64, 128)
        )
        print(f"{name} relative error by elements per fin/float half: {errs}")
    print(f"default: {robot.fin_elements} per fin, {robot.float_elements} per float half")


if __name__ == "__main__":
    main()
