"""The robot's outline in the body frame for drawing (m).

Uses the model's `amoebot.shared.outline.robot_outline` when it is installed; until then a
clearly temporary stand-in draws the floats exactly (they are rigid) and the fins as a
rough bulge from the description's roots. The stand-in is only for pictures: nothing
measured depends on it (the tracker follows the deck marker, not the outline).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from amoebot.shared.robot import Robot


def _float_halves(robot: Robot, n: int = 40) -> list[np.ndarray]:
    A, B = robot.float_semi_axes_m
    c, cut = robot.float_channel_half_width_m, robot.float_cut_x_m
    x = np.linspace(-cut, cut, n)
    y = B * np.sqrt(np.clip(1 - (x / A) ** 2, 0.0, None))
    top = np.column_stack([x, y])
    inner = np.array([[cut, c], [-cut, c]])
    upper = np.vstack([top[::-1], inner[::-1]])[::-1]
    return [upper, upper * np.array([1.0, -1.0])]


def _temporary_fin(robot: Robot, a: float, D: float, side: float, n: int = 24) -> np.ndarray:
    """TEMPORARY (until shared/outline.py lands): a quadratic curve from the front root
    leaving at angle a from the spine, ending at the rear connection D behind it."""
    xr, yr = robot.fin_root_m
    p0 = np.array([xr, side * yr])
    p2 = np.array([xr - D, side * yr])
    reach = 0.5 * robot.tape_length_m
    p1 = p0 + reach * np.array([-np.cos(a), side * np.sin(a)])
    s = np.linspace(0.0, 1.0, n)[:, None]
    return (1 - s) ** 2 * p0 + 2 * (1 - s) * s * p1 + s ** 2 * p2


def outline(robot: Robot, r: Any) -> dict[str, Any]:
    """{"left_fin": (N,2), "right_fin": (N,2), "floats": [(M,2), (M,2)]}, body frame, m."""
    r = np.asarray(r, dtype=float).reshape(3)
    try:
        from amoebot.shared.outline import robot_outline
    except ImportError:
        robot_outline = None
    if robot_outline is not None:
        try:
            out = robot_outline(robot, r)
            return {"left_fin": np.asarray(out["left_fin"]),
                    "right_fin": np.asarray(out["right_fin"]),
                    "floats": [np.asarray(f) for f in out["floats"]]}
        except Exception:
            pass
    return {"left_fin": _temporary_fin(robot, r[0], r[2], +1.0),
            "right_fin": _temporary_fin(robot, r[1], r[2], -1.0),
            "floats": _float_halves(robot)}


def to_world(points: np.ndarray, pose: Any) -> np.ndarray:
    """Body-frame (N, 2) points -> tank frame for pose (x, y, theta) (m, m, rad)."""
    x, y, th = (float(v) for v in pose)
    c, s = np.cos(th), np.sin(th)
    return points @ np.array([[c, s], [-s, c]]) + np.array([x, y])
