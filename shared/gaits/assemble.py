"""Assemble a GaitLibrary from five base gaits: symmetry, gait points, fields, joystick.

Also builds the PLACEHOLDER library (simple hand-written Fourier curves, no model), used
only until the optimised build exists; its metadata says ``build.method = "placeholder"``.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from amoebot import __version__
from amoebot.shared.gaits import fourier, joystick, symmetry, timing
from amoebot.shared.gaits.field import W_CONVERGENCE, ControlField, compute_field_grid
from amoebot.shared.gaits.library import Gait, GaitLibrary
from amoebot.shared.robot import Robot

N_GAIT_POINTS = 256


def derive_gaits(base: dict[str, dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Thirteen gait records {fourier, pacing, info} from the five base gait records."""
    out: dict[str, dict[str, Any]] = {}
    for name, (src, ops) in symmetry.DERIVED.items():
        b = base[src]
        out[name] = {
            "fourier": symmetry.transform_curve(b["fourier"], ops),
            "pacing": symmetry.transform_pacing(b["pacing"], ops),
            "info": {"derived_from": src, "transforms": list(ops),
                     **({} if ops else b.get("info", {}))},
        }
    out["zero"] = {"fourier": None, "pacing": None,
                   "info": {"note": "hold the last setpoint: C = 0"}}
    return out


def make_gait(name: str, rec: dict[str, Any], robot: Robot, n_points: int = N_GAIT_POINTS
              ) -> Gait:
    cp = joystick.CONTROL_POINTS[name]
    if rec["fourier"] is None:
        zero = dict.fromkeys(("speed_m_per_s", "turn_rate_rad_per_s", "dx_per_cycle_m",
                              "dy_per_cycle_m", "dtheta_per_cycle_rad"), 0.0)
        return Gait(name, cp, None, None, 0.0, {**zero, "period_s": 0.0}, rec["info"])
    pts, s_hat, total = fourier.equal_arclength_points(rec["fourier"], n_points)
    return Gait(name, cp, np.asarray(rec["fourier"], float), np.asarray(rec["pacing"], float),
                total, dict(rec.get("predicted", {})), rec["info"], pts, s_hat)


def fields_for(gaits: dict[str, Gait], robot: Robot, resolution: int,
               progress: Callable[[str], None] | None = None) -> dict[str, ControlField]:
    out = {}
    for name, g in gaits.items():
        if g.is_zero:
            out[name] = ControlField(robot.r_min, robot.r_max, None)
            continue
        v = g.pacing_at(g.s_hat)
        grid = compute_field_grid(g.points_hat, v, robot.r_min, robot.r_max,
                                  robot.shape_speed_max, resolution)
        out[name] = ControlField(robot.r_min, robot.r_max, grid.astype(np.float32))
        if progress:
            progress(name)
    return out


def robot_meta(robot: Robot) -> dict[str, Any]:
    try:
        text = Path(robot.source).read_text(encoding="utf-8")
    except OSError:
        text = None
    return {"source": robot.source, "name": robot.name, "description_toml": text,
            "sha256": hashlib.sha256(text.encode()).hexdigest() if text else None}


def base_meta(robot: Robot, build: dict[str, Any], coefficients: dict[str, Any],
              resolution: int) -> dict[str, Any]:
    return {
        "software": f"amoebot {__version__}",
        "created": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "build": build,
        "robot": robot_meta(robot),
        "coefficients": coefficients,
        "shape": {"names": ["a_L", "a_R", "D"], "units": ["rad", "rad", "m"],
                  "speed_units": ["rad/s", "rad/s", "m/s"],
                  "normalisation": "r_hat = (r - r_min) / (r_max - r_min) (4.62)"},
        "field": {"resolution": [resolution] * len(robot.r_min), "w": W_CONVERGENCE,
                  "units": ["rad/s", "rad/s", "m/s"], "pacing_clip": [0.2, 1.0],
                  "n_gait_points": N_GAIT_POINTS,
                  "grid": "axes grid_axis_k span r_min..r_max, index order (a_L, a_R, D)",
                  "outside": "shapes are clamped onto the grid box"},
        "predicted_units": {"speed_m_per_s": "m/s (body x, mean over a cycle)",
                            "turn_rate_rad_per_s": "rad/s, counter-clockwise +",
                            "period_s": "s", "dx_per_cycle_m": "m, start body frame",
                            "dy_per_cycle_m": "m, start body frame",
                            "dtheta_per_cycle_rad": "rad, counter-clockwise +"},
    }


# ---------------------------------------------------------------- placeholder

def _curve(aL: tuple[float, float, float], aR: tuple[float, float, float],
           D: tuple[float, float, float], order: int = 4) -> np.ndarray:
    """(mean, cos amplitude, sin amplitude) per coordinate -> Fourier coefficients."""
    c = np.zeros((3, fourier.n_coeffs(order)))
    for i, (m, a, b) in enumerate((aL, aR, D)):
        c[i, :3] = (m, a, b)
    return c


def placeholder_base() -> dict[str, dict[str, Any]]:
    """Hand-written first-harmonic curves (NOT optimised) so consumers can integrate."""
    info = {"note": "placeholder curve, not optimised"}
    pace = fourier.constant_pacing(1.0)
    return {
        "forward": {"fourier": _curve((.5, .4, 0), (.5, .4, 0), (.5, 0, .4)), "pacing": pace,
                    "info": info},
        "half_forward": {"fourier": _curve((.5, .28, 0), (.5, .28, 0), (.5, 0, .28)),
                         "pacing": pace, "info": info},
        "turn_ccw": {"fourier": _curve((.5, .4, 0), (.5, -.4, 0), (.5, 0, .4)), "pacing": pace,
                     "info": info},
        "half_turn_ccw": {"fourier": _curve((.5, .28, 0), (.5, -.28, 0), (.5, 0, .28)),
                          "pacing": pace, "info": info},
        "steer_forward_left": {"fourier": _curve((.5, 0, 0), (.5, .4, 0), (.5, 0, .4)),
                               "pacing": pace, "info": info},
    }


def placeholder_library(robot: Robot, resolution: int = 25) -> GaitLibrary:
    recs = derive_gaits(placeholder_base())
    gaits = {n: make_gait(n, recs[n], robot) for n in joystick.GAIT_NAMES}
    span = robot.r_max - robot.r_min
    for g in gaits.values():
        if g.is_zero:
            continue
        T = float(timing.period(g.fourier, g.pacing, span, robot.shape_speed_max))
        rot, fwd = g.control_point
        # Made-up motion proportional to the control point, so integrators have numbers.
        dx, dth = 0.01 * fwd, -0.1 * rot
        g.predicted = {"speed_m_per_s": dx / T, "turn_rate_rad_per_s": dth / T,
                       "period_s": T, "dx_per_cycle_m": dx, "dy_per_cycle_m": 0.0,
                       "dtheta_per_cycle_rad": dth}
    fields = fields_for(gaits, robot, resolution)
    build = {"method": "placeholder",
             "note": "PLACEHOLDER: hand-written Fourier curves, constant pacing, made-up "
                     "predicted motion; not optimised. Rebuild with `amoebot gaits build`.",
             "resolution": resolution}
    meta = base_meta(robot, build, {"source": "none (placeholder)"}, resolution)
    return GaitLibrary(meta, gaits, fields, robot.r_min.copy(), robot.r_max.copy(),
                       robot.shape_speed_max.copy())
