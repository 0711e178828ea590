"""Joystick map: one control point per gait on the joystick plane, Voronoi selection.

The plane's axes are (rotation, forward), each in [-1, 1]; positive rotation is
CLOCKWISE (thesis Fig. 4.9: the inverted right-hand rule makes piloting intuitive), while
every predicted turn rate elsewhere in the library is counter-clockwise positive.
Control points are the lab's (PHYSICS.md §8). Diagonally opposite points are time
reversals of each other. The zero gait sits at the centre and, in addition to its own
Voronoi cell, owns a dead zone of radius ``dead_zone`` around it.
"""

from __future__ import annotations

import numpy as np

GAIT_NAMES = (
    "forward", "backward", "half_forward", "half_backward",
    "turn_ccw", "turn_cw", "half_turn_ccw", "half_turn_cw",
    "steer_forward_left", "steer_forward_right", "steer_backward_left",
    "steer_backward_right", "zero",
)

_D = float(np.sqrt(0.5))  # diagonal at radius 1 (the lab's 0.71)

# name -> (rotation, forward); rotation + = clockwise = right.
CONTROL_POINTS: dict[str, tuple[float, float]] = {
    "forward": (0.0, 1.0),
    "backward": (0.0, -1.0),
    "half_forward": (0.0, 0.5),
    "half_backward": (0.0, -0.5),
    "turn_cw": (1.0, 0.0),
    "turn_ccw": (-1.0, 0.0),
    "half_turn_cw": (0.5, 0.0),
    "half_turn_ccw": (-0.5, 0.0),
    "steer_forward_right": (_D, _D),
    "steer_forward_left": (-_D, _D),
    "steer_backward_right": (_D, -_D),
    "steer_backward_left": (-_D, -_D),
    "zero": (0.0, 0.0),
}

DEFAULT_DEAD_ZONE = 0.15


def select(
    names: list[str] | tuple[str, ...],
    points: np.ndarray,
    forward: float | np.ndarray,
    rotation: float | np.ndarray,
    dead_zone: float = DEFAULT_DEAD_ZONE,
    zero_name: str = "zero",
) -> str | np.ndarray:
    """Gait whose control point is nearest to the joystick (forward, rotation).

    points (n, 2) are (rotation, forward) per name. Inputs are clipped to [-1, 1]; inside
    the dead zone, or for a non-finite input (a disconnected pad), the zero gait.
    Scalars give a name, arrays an array of names.
    """
    f = np.asarray(forward, dtype=float)
    w = np.asarray(rotation, dtype=float)
    f, w = np.broadcast_arrays(f, w)
    bad = ~(np.isfinite(f) & np.isfinite(w))
    q = np.stack([np.clip(np.where(bad, 0.0, w), -1, 1),
                  np.clip(np.where(bad, 0.0, f), -1, 1)], axis=-1)
    d2 = np.sum((q[..., None, :] - np.asarray(points, float)) ** 2, axis=-1)
    idx = np.argmin(d2, axis=-1)
    out = np.asarray(names, dtype=object)[idx]
    out = np.where(bad | (np.hypot(q[..., 0], q[..., 1]) < dead_zone), zero_name, out)
    return str(out) if out.ndim == 0 else out.astype(str)
