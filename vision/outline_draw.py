"""The robot's outline in the body frame for drawing (m), via the model's
`amoebot.shared.outline.robot_outline`. An infeasible shape (which a corrupt log could
hold) draws the floats only rather than stopping a picture.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from amoebot.shared.errors import AmoebotError
from amoebot.shared.outline import float_outline, robot_outline
from amoebot.shared.robot import Robot


def outline(robot: Robot, r: Any) -> dict[str, Any]:
    """{"left_fin": (N,2), "right_fin": (N,2), "floats": [(M,2), (M,2)]}, body frame, m."""
    r = np.asarray(r, dtype=float).reshape(3)
    try:
        out = robot_outline(robot, r)
    except AmoebotError:
        empty = np.zeros((0, 2))
        return {"left_fin": empty, "right_fin": empty, "floats": float_outline(robot)}
    return {"left_fin": np.asarray(out["left_fin"]), "right_fin": np.asarray(out["right_fin"]),
            "floats": [np.asarray(f) for f in out["floats"]]}


def to_world(points: np.ndarray, pose: Any) -> np.ndarray:
    """Body-frame (N, 2) points -> tank frame for pose (x, y, theta) (m, m, rad)."""
    x, y, th = (float(v) for v in pose)
    c, s = np.cos(th), np.sin(th)
    return points @ np.array([[c, s], [-s, c]]) + np.array([x, y])
