"""The robot's outline from above, for pictures and synthetic video (body frame, m)."""

from __future__ import annotations

import numpy as np

from amoebot.shared.errors import InfeasibleShapeError
from amoebot.shared.geometry import fin_points, solve_fin
from amoebot.shared.robot import Robot


def float_outline(robot: Robot, n_arc: int = 60) -> list[np.ndarray]:
    """Closed polygons (M, 2) of the left (+y) and right float halves."""
    A, B = robot.float_semi_axes_m
    w, xc = robot.float_channel_half_width_m, robot.float_cut_x_m
    xw = min(xc, A * np.sqrt(1.0 - (w / B) ** 2))
    y_corner = B * np.sqrt(max(0.0, 1.0 - (xw / A) ** 2))
    t0 = np.arcsin(xw / A)
    t = np.linspace(t0, -t0, n_arc)
    left = np.concatenate(
        [
            [[-xw, w], [xw, w]],
            [[xw, y_corner]] if y_corner > w else np.zeros((0, 2)),
            np.stack([A * np.sin(t), B * np.cos(t)], -1),
            [[-xw, w]],
        ]
    )
    return [left, left * np.array([1.0, -1.0])]


def fin_polylines(robot: Robot, r, n: int = 80) -> tuple[np.ndarray, np.ndarray]:
    """Points (n, 2) along the left and right tape fins at shape r = (a_L, a_R, D)."""
    r = np.asarray(r, dtype=float)
    C, d = robot.tape_length_m, robot.bend_radius_m
    x0, y0 = robot.fin_root_m
    s = np.linspace(0.0, C, n)
    out = []
    for col, side in ((0, 1.0), (1, -1.0)):
        sol = solve_fin(r[col], r[2], C, d)
        if not bool(sol.feasible):
            raise InfeasibleShapeError(
                f"shape a = {r[col]:.6g} rad, D = {r[2]:.6g} m has no tape-fin solution"
            )
        uv = fin_points(sol, s, C, d).pos
        out.append(np.stack([x0 - uv[..., 0], side * (y0 + uv[..., 1])], -1))
    return out[0], out[1]


def robot_outline(robot: Robot, r) -> dict[str, object]:
    """{"left_fin": (N, 2), "right_fin": (N, 2), "floats": [(M, 2), (M, 2)]} in the body frame.

    Also "spine": the two connection points of each fin, (2, 2, 2) = fin × (front, rear).
    """
    left, right = fin_polylines(robot, r)
    return {
        "left_fin": left,
        "right_fin": right,
        "floats": float_outline(robot),
        "spine": np.stack([left[[0, -1]], right[[0, -1]]]),
    }


def to_world(points: np.ndarray, pose) -> np.ndarray:
    """Body-frame points (..., 2) to the world frame at pose (x, y, theta)."""
    x, y, th = pose
    c, s = np.cos(th), np.sin(th)
    p = np.asarray(points)
    return np.stack([x + c * p[..., 0] - s * p[..., 1], y + s * p[..., 0] + c * p[..., 1]], -1)
