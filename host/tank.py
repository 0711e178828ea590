"""The rectangular test tank: walls and contact. Units: m, rad, m/s.

Tank frame: origin at one corner, x along the width W, y along the height H (as in the
truth log). The robot's hull is its float outline (two half-ellipses cut square at
|x| = float_cut_x_m, from the robot description), sampled as points in the body frame.

Contact (thesis §4.3.5: the robot bumped walls and recovered): after each physics step,
any hull point beyond a wall pushes the robot back inside along the wall's normal, and the
velocity component into that wall is removed (a perfectly inelastic, frictionless contact).
Motion along and away from the wall is untouched, so the robot can swim off again.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from amoebot.shared.errors import AmoebotError
from amoebot.shared.robot import Robot


class TankError(AmoebotError):
    """A tank size or start pose that cannot hold the robot."""


def hull_points(robot: Robot, n: int = 48) -> np.ndarray:
    """(n, 2) body-frame points (m) on the floats' outer outline."""
    A, B = robot.float_semi_axes_m
    cut = robot.float_cut_x_m
    phi = np.linspace(0.0, 2.0 * math.pi, n, endpoint=False)
    x = np.clip(A * np.cos(phi), -cut, cut)   # square cut at |x| = cut
    y = B * np.sin(phi)
    return np.column_stack([x, y])


def parse_tank(text: str) -> tuple[float, float]:
    """'W,H' in m -> (W, H); raises TankError with the expected form."""
    try:
        w, h = (float(v) for v in str(text).split(","))
    except ValueError:
        raise TankError(f"--tank must be W,H in m (e.g. 3,2), got {text!r}") from None
    if not (w > 0 and h > 0 and math.isfinite(w) and math.isfinite(h)):
        raise TankError(f"--tank W,H must be positive sizes in m, got {text!r}")
    return w, h


@dataclass
class Contact:
    walls: tuple[str, ...]     # which walls are touched: "x0", "x1", "y0", "y1"

    @property
    def any(self) -> bool:
        return bool(self.walls)


class Tank:
    def __init__(self, robot: Robot, size_m: tuple[float, float]) -> None:
        self.W, self.H = (float(v) for v in size_m)
        self.hull = hull_points(robot)
        self.radius = float(np.max(np.hypot(self.hull[:, 0], self.hull[:, 1])))
        half_min = float(np.min(np.abs(self.hull).max(axis=0)))
        if min(self.W, self.H) < 2.0 * self.radius + 1e-3:
            raise TankError(
                f"tank {self.W:g} x {self.H:g} m is too small for the robot (it needs at least "
                f"{2 * self.radius:.2f} m each way to turn; floats {2 * half_min:.2f} m wide)"
            )

    def centre(self) -> np.ndarray:
        return np.array([self.W / 2, self.H / 2, 0.0])

    def check_inside(self, g: np.ndarray) -> None:
        pts = self.world_hull(g)
        if pts[:, 0].min() < 0 or pts[:, 1].min() < 0 or pts[:, 0].max() > self.W \
                or pts[:, 1].max() > self.H:
            raise TankError(
                f"start pose x={g[0]:.3f} m, y={g[1]:.3f} m, theta={g[2]:.3f} rad puts the "
                f"robot outside the {self.W:g} x {self.H:g} m tank"
            )

    def world_hull(self, g: np.ndarray) -> np.ndarray:
        c, s = math.cos(g[2]), math.sin(g[2])
        return np.column_stack([g[0] + c * self.hull[:, 0] - s * self.hull[:, 1],
                                g[1] + s * self.hull[:, 0] + c * self.hull[:, 1]])

    def resolve(self, g: np.ndarray, v_world: np.ndarray) -> tuple[np.ndarray, np.ndarray,
                                                                     Contact]:
        """Push the pose g = (x, y, theta) back inside and cancel the linear world velocity
        v_world = (vx, vy) into any touched wall. Returns (g, v_world, contact)."""
        g = np.array(g, dtype=float)
        v = np.array(v_world, dtype=float)
        # Quick exit: far from every wall (the hull fits in its bounding circle).
        if self.radius <= g[0] <= self.W - self.radius and \
                self.radius <= g[1] <= self.H - self.radius:
            return g, v, Contact(())
        pts = self.world_hull(g)
        walls = []
        for k, (axis, size) in enumerate((("x", self.W), ("y", self.H))):
            lo, hi = pts[:, k].min(), pts[:, k].max()
            if lo <= 0.0:  # push back inside; keep only the velocity away from the wall
                g[k] -= lo
                v[k] = max(v[k], 0.0)
                walls.append(f"{axis}0")
            elif hi >= size:
                g[k] -= hi - size
                v[k] = min(v[k], 0.0)
                walls.append(f"{axis}1")
        return g, v, Contact(tuple(walls))
