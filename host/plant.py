"""Actuator plant of the emulated robot: two XL430 position servos and the L12 actuator.

Units: shape r = (a_L rad, a_R rad, D m), rates rad/s and m/s, time s, battery V.

Servos: position mode with a small first-order lag (`servo_lag_s`) toward the goal, rate
limited by the XL430's speed (robot.shape_speed_max[0:2]). Linear actuator: moves toward
its goal at up to the L12's speed (shape_speed_max[2]) with a shorter lag, no feedback to
the board (the firmware only knows what it commanded). All limits come from the robot
description. Faults: a servo that stops answering (it freezes where it is and reports
nothing), and a brown-out (the motor rail sags: every motor goes limp until power returns).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from amoebot.shared.robot import Robot


@dataclass
class PlantState:
    r: np.ndarray       # (3,) shape
    rdot: np.ndarray    # (3,) shape velocity
    rddot: np.ndarray   # (3,) shape acceleration


class ActuatorPlant:
    def __init__(self, robot: Robot, r0: np.ndarray | None = None, servo_lag_s: float = 0.03,
                 actuator_lag_s: float = 0.01) -> None:
        self.robot = robot
        self.vmax = np.asarray(robot.shape_speed_max, dtype=float)
        self.lo = np.asarray(robot.r_min, dtype=float)
        self.hi = np.asarray(robot.r_max, dtype=float)
        self._vmax, self._lo, self._hi = self.vmax.tolist(), self.lo.tolist(), self.hi.tolist()
        if r0 is None:
            # servos mid-range (they report their position); the actuator where the
            # firmware assumes it is at boot, fully retracted: it has no feedback, and a
            # plant starting elsewhere made telemetry D wrong by up to 5 cm
            r0 = 0.5 * (self.lo + self.hi)
            r0[2] = float(robot.actuator.to_D(0))
        r0 = np.asarray(r0, dtype=float)
        self.r = np.clip(r0, self.lo, self.hi).astype(float)
        self.goal = self.r.copy()
        self.rdot = np.zeros(3)
        self.rddot = np.zeros(3)
        self.tau = (servo_lag_s, servo_lag_s, actuator_lag_s)
        self.torque = True
        self.servo_alive = np.array([True, True])   # left, right answer on the bus
        self.powered = True

    def set_goal(self, goal: np.ndarray) -> None:
        self.goal = np.clip(np.asarray(goal, dtype=float), self.lo, self.hi)

    def step(self, dt: float) -> PlantState:
        """Advance dt (s). Exact for the lag when unsaturated, then the rate limit.
        Scalar arithmetic on the three axes: numpy costs more than the maths here."""
        alive = (bool(self.servo_alive[0]), bool(self.servo_alive[1]), True)
        on = self.torque and self.powered
        r, goal, rdot_old = self.r.tolist(), self.goal.tolist(), self.rdot.tolist()
        r_new, v_new, a_new = [0.0] * 3, [0.0] * 3, [0.0] * 3
        for k in range(3):
            v = 0.0
            if on and alive[k]:
                # velocity of a first-order lag, capped by the motor's speed
                v = (goal[k] - r[k]) * (1.0 - math.exp(-dt / self.tau[k])) / dt
                v = min(max(v, -self._vmax[k]), self._vmax[k])
            x = min(max(r[k] + v * dt, self._lo[k]), self._hi[k])
            v_new[k] = (x - r[k]) / dt
            a_new[k] = (v_new[k] - rdot_old[k]) / dt
            r_new[k] = x
        self.r, self.rdot, self.rddot = np.array(r_new), np.array(v_new), np.array(a_new)
        return PlantState(self.r.copy(), self.rdot.copy(), self.rddot.copy())

    def measured(self) -> np.ndarray:
        """What the board can read back: servo positions (NaN for a dead servo); the
        actuator has no feedback, so its entry is NaN (the firmware reports the command)."""
        m = self.r.copy()
        m[0:2] = np.where(self.servo_alive & self.powered, m[0:2], np.nan)
        m[2] = np.nan
        return m


class Battery:
    """3S LiPo under load: a slow sag with use, a dip proportional to actuator activity,
    and the brown-out fault forcing a low voltage. Only the console/telemetry read it."""

    def __init__(self, v_full: float = 12.4, sag_per_hour: float = 0.8) -> None:
        self.v_full = v_full
        self.sag_per_s = sag_per_hour / 3600.0
        self.brownout = False

    def voltage(self, t: float, rdot: np.ndarray, vmax: np.ndarray) -> float:
        if self.brownout:
            return 5.2
        load = float(np.sum(np.abs(rdot) / vmax))
        return self.v_full - self.sag_per_s * t - 0.15 * load
