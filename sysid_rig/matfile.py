"""The lab's legacy MATLAB session layout (``loadCellTest_boxed.mat``) <-> a rig session.

Layout (ROBOT.md "Rig data"): a cell array ``loadCellData{1..2}`` (the two sweep
directions), each a struct with fields ``Time`` (s from the trial's start), ``Alpha``
(rad), ``BaseLength`` (ft), ``Fx`` (thrust, along the spine) and ``Fy`` (lateral) in the
load cell's force unit (lbf for the thesis data), each a trials x samples matrix (20 x
5000). Import converts to SI (ft -> m, lbf -> N) and writes a normal session: one trial
file per row, direction 1 = "forward", 2 = "reverse", no tare (the lab's data are
already zeroed), both shape columns = Alpha/BaseLength (the lab logged one shape).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import scipy.io

from amoebot.shared.errors import FileFormatError
from amoebot.sysid_rig.geometry import RigGeometry
from amoebot.sysid_rig.session import (
    COLUMNS,
    TrialWriter,
    new_session_meta,
    read_session,
    write_session_meta,
)

FT_M = 0.3048
LBF_N = 4.4482216152605
FORCE_UNITS = {"lbf": LBF_N, "N": 1.0}
FIELDS = ("Time", "Alpha", "BaseLength", "Fx", "Fy")
DIRECTIONS = ("forward", "reverse")


def _field(src: str, s: Any, name: str, d: int) -> np.ndarray:
    names = s.dtype.names or ()
    if name not in names:
        raise FileFormatError(f"{src}: loadCellData{{{d}}} is missing field {name!r} "
                              f"(has {list(names)})")
    v = s[name]
    while isinstance(v, np.ndarray) and v.dtype == object and v.size == 1:
        v = v.item()
    v = np.asarray(v)
    if v.dtype.names:
        raise FileFormatError(f"{src}: loadCellData{{{d}}}.{name} must be a numeric matrix")
    try:
        return np.atleast_2d(v.astype(float))
    except (TypeError, ValueError):
        raise FileFormatError(f"{src}: loadCellData{{{d}}}.{name} is not numeric") from None


def read_legacy_mat(path: str | Path) -> list[dict[str, np.ndarray]]:
    """[{Time, Alpha, BaseLength, Fx, Fy}] per direction, as stored (no unit conversion)."""
    src = str(path)
    try:
        mat = scipy.io.loadmat(src, squeeze_me=False, struct_as_record=True)
    except (OSError, ValueError, NotImplementedError) as exc:
        raise FileFormatError(f"{src}: not a readable MATLAB v5 file ({exc})") from None
    if "loadCellData" not in mat:
        raise FileFormatError(f"{src}: missing variable 'loadCellData' (a 1x2 cell array)")
    cell = np.asarray(mat["loadCellData"]).ravel()
    if cell.dtype != object or len(cell) == 0:
        raise FileFormatError(f"{src}: loadCellData must be a cell array of structs")
    out = []
    for d, s in enumerate(cell, start=1):
        s = np.asarray(s)
        if not s.dtype.names:
            raise FileFormatError(f"{src}: loadCellData{{{d}}} must be a struct")
        s = s.ravel()[0]
        arrs = {f: _field(src, s, f, d) for f in FIELDS}
        shape = arrs["Time"].shape
        for f, a in arrs.items():
            if a.shape != shape:
                raise FileFormatError(f"{src}: loadCellData{{{d}}}.{f} is {a.shape}, Time is "
                                      f"{shape} (trials x samples)")
            bad = ~np.isfinite(a)
            if bad.any():
                tr, k = np.argwhere(bad)[0]
                raise FileFormatError(f"{src}: loadCellData{{{d}}}.{f} has NaN/inf at trial "
                                      f"{tr + 1}, sample {k + 1}")
        out.append(arrs)
    return out


def import_mat(path: str | Path, out: str | Path, force_unit: str = "lbf",
               flip_thrust: bool = False, flip_lateral: bool = False) -> Path:
    """Write the legacy file as a session directory (SI); returns the session path."""
    if force_unit not in FORCE_UNITS:
        raise FileFormatError(f"--force-unit must be one of {sorted(FORCE_UNITS)}")
    data = read_legacy_mat(path)
    out = Path(out)
    if (out / "session.json").exists():
        raise FileFormatError(f"{out}: a session exists already; choose a new directory")
    out.mkdir(parents=True, exist_ok=True)
    geom = RigGeometry(thrust_sign=-1 if flip_thrust else 1,
                       lateral_sign=-1 if flip_lateral else 1)
    meta = new_session_meta(
        rig=geom,
        sensor={"kind": "legacy-mat", "address": str(path), "force_unit_in_file": force_unit,
                "units": {"force": "N", "torque": "N*m"},
                "note": "Fx = thrust, Fy = lateral; other channels absent (NaN)"},
        primitive=None, robot={}, source=f"amoebot rig import-mat {path}",
        calibration={"tare": "none recorded (the lab's data are zeroed); tare = 0"},
    )
    f = FORCE_UNITS[force_unit]
    index = 0
    for d, arrs in enumerate(data):
        direction = DIRECTIONS[d] if d < 2 else f"direction{d + 1}"
        if direction not in DIRECTIONS:
            raise FileFormatError(f"{path}: loadCellData has {len(data)} cells; expected 2")
        n_trials, n = arrs["Time"].shape
        for k in range(n_trials):
            t = arrs["Time"][k]
            a = arrs["Alpha"][k]
            D = arrs["BaseLength"][k] * FT_M
            z = np.zeros(n)
            nan = np.full(n, np.nan)
            rows = np.column_stack([
                t, t - t[0], np.arange(n), np.arange(n), z, z,
                arrs["Fx"][k] * f, arrs["Fy"][k] * f, nan, nan, nan, nan, a, D, a, D,
            ])
            w = TrialWriter(out, index, direction, {"tare": [0.0] * 6, "legacy": {
                "cell": d + 1, "trial": k + 1}})
            w.append(rows)
            final = w.close("complete", lost=0, out_of_order=0, bad_lines=0)
            meta["trials"].append({"index": index, "direction": direction,
                                   "status": "complete", "file": final.name, "samples": n,
                                   "tare": [0.0] * 6})
            index += 1
    write_session_meta(out, meta)
    return out


def export_mat(session_dir: str | Path, out: str | Path, force_unit: str = "lbf") -> Path:
    """The reverse: a session's complete trials in the legacy layout (equal lengths)."""
    if force_unit not in FORCE_UNITS:
        raise FileFormatError(f"--force-unit must be one of {sorted(FORCE_UNITS)}")
    s = read_session(session_dir)
    geom = s.geometry
    f = FORCE_UNITS[force_unit]
    cells = np.empty((1, 2), dtype=object)
    for d, direction in enumerate(DIRECTIONS):
        trials = [t for t in s.trials if t.direction == direction]
        n = min((len(t) for t in trials), default=0)
        st: dict[str, np.ndarray] = {k: np.zeros((len(trials), n)) for k in FIELDS}
        for k, t in enumerate(trials):
            ft = np.column_stack([t.data[c] for c in COLUMNS[6:12]])[:n] - t.tare
            body = geom.sensor_to_body(np.nan_to_num(ft))
            st["Time"][k] = t.data["t"][:n]
            st["Alpha"][k] = t.data["a_meas"][:n]
            st["BaseLength"][k] = t.data["D_meas"][:n] / FT_M
            st["Fx"][k] = body[:, 0] / f
            st["Fy"][k] = body[:, 1] / f
        cells[0, d] = st
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.tmp")
    scipy.io.savemat(tmp, {"loadCellData": cells, "units": f"Time s, Alpha rad, BaseLength ft, "
                                                           f"Fx Fy {force_unit}"})
    tmp.replace(out)
    return out
