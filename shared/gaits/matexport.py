"""MATLAB export of a gait library (struct array in the lab pilot's layout).

``gaits(k).controlLocation`` is [rotation forward] on the joystick plane (rotation +
clockwise); ``a`` the grid shapes (N^3 x 3, rad, rad, m; a_L fastest-varying is NOT
assumed: rows follow numpy C order over (a_L, a_R, D) and ``gridAxes`` gives the axes);
``da`` the control velocity at each row (rad/s, rad/s, m/s). The zero gait has da = 0.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from scipy.io import savemat

from amoebot.shared.fileio import atomic_file
from amoebot.shared.gaits.library import GaitLibrary


def export_mat(lib: GaitLibrary, path: str | os.PathLike) -> None:
    res = lib.meta.get("field", {}).get("resolution") or [25] * lib.r_min.size
    axes = [np.linspace(lo, hi, int(n)) for lo, hi, n in zip(lib.r_min, lib.r_max, res,
                                                               strict=True)]
    first = next((f.grid for f in lib.fields.values() if f.grid is not None), None)
    if first is not None:
        axes = [np.linspace(lo, hi, n) for lo, hi, n in zip(lib.r_min, lib.r_max,
                                                            first.shape[:-1], strict=True)]
    mesh = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, lib.r_min.size)
    dtype = [(k, object) for k in ("name", "controlLocation", "a", "da", "gridAxes",
                                   "fourier", "pacing", "predicted")]
    arr = np.empty((1, len(lib.names)), dtype=dtype)
    for k, name in enumerate(lib.names):
        g, f = lib.gait(name), lib.field(name)
        da = np.zeros_like(mesh) if f.grid is None else f.grid.reshape(-1, mesh.shape[1])
        arr[0, k] = (name, np.array([g.control_point], float), mesh, np.asarray(da, float),
                     np.array(axes, dtype=object),
                     np.zeros((0, 0)) if g.fourier is None else g.fourier,
                     np.zeros((0, 0)) if g.pacing is None else g.pacing[None],
                     {k2: float(v) for k2, v in lib.predicted(name).items()})
    units = {"controlLocation": "[rotation (+ clockwise) forward], joystick units",
             "a": "rad, rad, m (a_L, a_R, D)", "da": "rad/s, rad/s, m/s",
             "fourier": "r_hat = (r - r_min)/(r_max - r_min); rows a_L, a_R, D; "
                        "columns a0 a1 b1 ... a4 b4 over tau in [0, 2pi)",
             "pacing": "v(s_hat) coefficients a0 a1 b1 ..., clipped to [0.2, 1]"}
    path = Path(path)
    with atomic_file(path, "wb") as fh:
        savemat(fh, {"gaits": arr, "units": units, "r_min": lib.r_min, "r_max": lib.r_max,
                     "speed_max": lib.speed_max}, do_compression=True)
