"""The thirteen gaits from five optimised ones by the AmoeBot's symmetries (thesis §4.3.3).

- time reversal T: τ -> -τ (Fourier b_k and pacing b_k flip sign); diagonally opposite
  joystick points. The net displacement per cycle of a kinematic gait becomes its
  SE(2) inverse.
- bilateral mirror M: swap a_L and a_R (the servo commands); the motion is reflected
  about the body x-axis: (x, y, θ) -> (x, -y, -θ).
"""

from __future__ import annotations

import numpy as np

from amoebot.shared.gaits import fourier, se2

BASE_GAITS = ("forward", "half_forward", "turn_ccw", "half_turn_ccw", "steer_forward_left")
MIRROR = (1, 0, 2)  # coordinate permutation of the bilateral mirror (a_L <-> a_R)

# derived name -> (base name, transforms applied in order)
DERIVED: dict[str, tuple[str, tuple[str, ...]]] = {
    "forward": ("forward", ()),
    "backward": ("forward", ("T",)),
    "half_forward": ("half_forward", ()),
    "half_backward": ("half_forward", ("T",)),
    "turn_ccw": ("turn_ccw", ()),
    "turn_cw": ("turn_ccw", ("T",)),
    "half_turn_ccw": ("half_turn_ccw", ()),
    "half_turn_cw": ("half_turn_ccw", ("T",)),
    "steer_forward_left": ("steer_forward_left", ()),
    "steer_forward_right": ("steer_forward_left", ("M",)),
    "steer_backward_right": ("steer_forward_left", ("T",)),
    "steer_backward_left": ("steer_forward_left", ("M", "T")),
}


def transform_curve(coeffs: np.ndarray, ops: tuple[str, ...],
                    permutation: tuple[int, ...] = MIRROR) -> np.ndarray:
    out = np.asarray(coeffs, float)
    for op in ops:
        out = fourier.time_reversed(out) if op == "T" else fourier.mirrored(out, permutation)
    return out


def transform_pacing(coeffs: np.ndarray, ops: tuple[str, ...]) -> np.ndarray:
    """Pacing follows the shape: reversed gait at ŝ' sits at ŝ = Ŝ - ŝ' of the original."""
    out = np.asarray(coeffs, float)
    for op in ops:
        if op == "T":
            out = fourier.time_reversed(out)
    return out


def transform_displacement(g: np.ndarray, ops: tuple[str, ...]) -> np.ndarray:
    """Expected net displacement per cycle (x, y, θ) of the transformed kinematic gait."""
    out = np.asarray(g, float)
    for op in ops:
        out = se2.inverse(out) if op == "T" else out * np.array([1.0, -1.0, -1.0])
    return out
