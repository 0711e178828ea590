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
        r0 = 0.5 * (self.lo + self.hi) if r0 is None else np.asarray(r0, dtype=float)
        self.r = np.clip(r0, self.lo, self.hi).astype(float)
        self.goal = self.r.copy()
        self.rdot = np.zeros(3)
        self.rddot = np.zeros(3)
        self.tau = np.array([servo_lag_s, servo_lag_s, actuator_lag_s])
        self.torque = True
        self.servo_alive = np.array([True, True])   # left, right answer on the bus
        self.powered = True

    def set_goal(self, goal: np.ndarray) -> None:
        self.goal = np.clip(np.asarray(goal, dtype=float), self.lo, self.hi)

    def step(self, dt: float) -> PlantState:
        """Advance dt (s). Exact for the lag when unsaturated, then the rate limit."""
        moving = np.array([*(self.servo_alive & self.torque), self.torque]) & self.powered
        # Velocity of a first-order lag, capped by the motor's speed.
        v = (self.goal - self.r) * (1.0 - np.exp(-dt / self.tau)) / dt
        v = np.clip(v, -self.vmax, self.vmax) * moving
        r_new = np.clip(self.r + v * dt, self.lo, self.hi)
        v = (r_new - self.r) / dt
        self.rddot = (v - self.rdot) / dt
        self.rdot = v
        self.r = r_new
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
