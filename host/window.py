"""The window sequencer: integrate the active gait's control field into the next window.

Units: shapes (a_L rad, a_R rad, D m), rates (rad/s, rad/s, m/s), times s on the robot
clock. Every 100 ms the pilot sends `points` setpoints `period` apart (default 30 x 10 ms:
a 300 ms horizon, so one or two lost datagrams do not stall the fins).

Seamless switching: the next window starts on the previous window's time grid, from the
previous window's own setpoint at that time, whatever gait is active, so a gait switch never
jumps the setpoints. The estimate is corrected by telemetry: when the robot reports a
commanded shape that the plan did not predict (it held in failsafe, rejected a window, or
slew-limited), the plan restarts from what the robot actually commands.

The integration is explicit Euler over the control field (thesis §4.3.4, as the lab's
`runAmoeBotControl.m` did), clipped to the shape limits. A single shape is evaluated with a
scalar trilinear lookup of the library's grid: the library's vectorised evaluator costs
~0.5 ms per call, too slow for 30 sequential steps inside a 2 ms budget.
"""

from __future__ import annotations

import collections
import math
from dataclasses import dataclass

import numpy as np


class PointField:
    """Fast single-point trilinear evaluation of a gait library ControlField (same
    clamping to the grid box as the library's evaluator; zero gait -> zeros). Pure Python
    on floats over the grid as a list of 3-tuples: a numpy call per 3-vector costs more
    than the arithmetic."""

    def __init__(self, field) -> None:
        self.zero = field.grid is None
        self.lo = [float(v) for v in field.r_min]
        hi = [float(v) for v in field.r_max]
        if self.zero:
            return
        g = np.asarray(field.grid, dtype=float)
        self.res = [int(n) for n in g.shape[:3]]
        self.scale = [(n - 1) / (h - lo) for n, h, lo in zip(self.res, hi, self.lo, strict=True)]
        self.rows = [tuple(r) for r in g.reshape(-1, 3).tolist()]
        self.s1, self.s2 = self.res[1] * self.res[2], self.res[2]

    def value(self, r0: float, r1: float, r2: float) -> tuple[float, float, float]:
        if self.zero:
            return 0.0, 0.0, 0.0
        ii, ff = [0, 0, 0], [0.0, 0.0, 0.0]
        for k, v in enumerate((r0, r1, r2)):
            u = (v - self.lo[k]) * self.scale[k]
            top = self.res[k] - 1
            u = 0.0 if u < 0.0 else (top if u > top else u)
            i = min(int(u), top - 1)
            ii[k] = i
            ff[k] = u - i
        fa, fb, fc = ff
        base = ii[0] * self.s1 + ii[1] * self.s2 + ii[2]
        rows, s1, s2 = self.rows, self.s1, self.s2
        out = [0.0, 0.0, 0.0]
        for da, wa in ((0, 1.0 - fa), (1, fa)):
            for db, wb in ((0, 1.0 - fb), (1, fb)):
                k = base + da * s1 + db * s2
                w0, w1 = wa * wb * (1.0 - fc), wa * wb * fc
                r_lo, r_hi = rows[k], rows[k + 1]
                out[0] += w0 * r_lo[0] + w1 * r_hi[0]
                out[1] += w0 * r_lo[1] + w1 * r_hi[1]
                out[2] += w0 * r_lo[2] + w1 * r_hi[2]
        return out[0], out[1], out[2]

    def __call__(self, r) -> np.ndarray:
        return np.array(self.value(float(r[0]), float(r[1]), float(r[2])))


@dataclass
class Plan:
    start: float          # robot clock of shapes[0] (s)
    period: float         # s
    shapes: np.ndarray    # (n, 3)
    seq: int = 0

    def at(self, t_robot: float) -> np.ndarray | None:
        """The planned setpoint at t (linear between points), None outside the window."""
        u = (t_robot - self.start) / self.period
        n = len(self.shapes)
        if u < 0 or u > n - 1:
            return None
        i = min(int(u), n - 2) if n > 1 else 0
        f = u - i
        if n == 1:
            return self.shapes[0].copy()
        return self.shapes[i] * (1 - f) + self.shapes[i + 1] * f


class WindowPlanner:
    def __init__(self, library, robot, points: int = 30, period: float = 0.01,
                 resync_rad: float = 0.05, resync_m: float = 0.002) -> None:
        self.robot = robot
        self.points = int(points)
        self.period = float(period)
        self.lo = np.asarray(robot.r_min, dtype=float)
        self.hi = np.asarray(robot.r_max, dtype=float)
        self.fields = {n: PointField(library.field(n)) for n in library.names}
        self.tol = np.array([resync_rad, resync_rad, resync_m])
        self.plan: Plan | None = None
        self.history: collections.deque[Plan] = collections.deque(maxlen=8)
        self.resyncs = 0

    def reset(self) -> None:
        self.plan = None
        self.history.clear()

    def predicted(self, t_robot: float) -> np.ndarray | None:
        """What the robot should command at t if it got our windows: the newest plan that
        had started by t (the firmware plays the newest started window)."""
        for p in reversed(self.history):
            if p.start <= t_robot:
                return p.at(t_robot)
        return None

    def start_state(self, t_start: float, telemetry_cmd: np.ndarray | None,
                    telemetry_t: float | None) -> tuple[float, np.ndarray]:
        """(start time on the plan's grid, starting shape) for a window at >= t_start."""
        p = self.plan
        if p is not None:
            m = max(0, math.ceil((t_start - p.start) / p.period - 1e-9))
            t0 = p.start + m * p.period
            inside = m < len(p.shapes)
            if inside and telemetry_cmd is not None and telemetry_t is not None:
                predicted = self.predicted(telemetry_t)
                if predicted is not None and np.any(np.abs(predicted - telemetry_cmd)
                                                    > self.tol):
                    self.resyncs += 1
                    return t0, np.clip(telemetry_cmd, self.lo, self.hi)
            if inside:
                return t0, p.shapes[m].copy()
            if telemetry_cmd is not None:
                return t0, np.clip(telemetry_cmd, self.lo, self.hi)
            return t0, p.shapes[-1].copy()
        if telemetry_cmd is None:
            raise RuntimeError("no plan and no telemetry yet: cannot start a window")
        return t_start, np.clip(np.asarray(telemetry_cmd, dtype=float), self.lo, self.hi)

    def integrate(self, gait: str, r0: np.ndarray) -> np.ndarray:
        """(points, 3) setpoints: r0 then Euler steps of the gait's field (limits kept)."""
        f = self.fields[gait]
        lo, hi = self.lo.tolist(), self.hi.tolist()
        r = np.clip(np.asarray(r0, dtype=float), self.lo, self.hi).tolist()
        dt = self.period
        rows = []
        for _ in range(self.points):   # sequential by nature (each step needs the last)
            rows.append(tuple(r))
            c = f.value(r[0], r[1], r[2])
            r = [min(max(r[k] + dt * c[k], lo[k]), hi[k]) for k in range(3)]
        out = np.array(rows)
        return out

    def next_window(self, gait: str, t_start: float, telemetry_cmd: np.ndarray | None = None,
                    telemetry_t: float | None = None) -> Plan:
        t0, r0 = self.start_state(t_start, telemetry_cmd, telemetry_t)
        self.plan = Plan(t0, self.period, self.integrate(gait, r0))
        self.history.append(self.plan)
        return self.plan
