"""Track file (CSV): the tracked pose of the robot, one row per video frame.

Units (also in the file's header): t s (video time, from the file's timestamps), x m,
y m, theta rad (tank frame; theta continuous, i.e. unwrapped), vx m/s, vy m/s, omega rad/s
(tank-frame velocities), var_* in m^2 / rad^2, cov_xy m^2. The first four columns are the
smoothed pose; then the frame index, the raw detection (empty when none), the filtered and
smoothed pose, the smoothed velocities, the smoothed covariance and a quality flag:
detected | predicted (no detection) | gated (detection rejected as an outlier) | reset.

Layout::

    # amoebot track v1
    # units: t s, x m, y m, theta rad, ...
    # source: clip.avi
    # <key>: <value>            (any number of further header facts)
    t,x,y,theta,frame,det_x,...,quality
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any

import numpy as np

from amoebot.shared.csvio import ColumnTable
from amoebot.shared.errors import FileFormatError
from amoebot.shared.fileio import atomic_file, atomic_write_text, read_file

MAGIC = "# amoebot track v1"
COLUMNS = ("t", "x", "y", "theta", "frame", "det_x", "det_y", "det_theta",
           "filt_x", "filt_y", "filt_theta", "smooth_x", "smooth_y", "smooth_theta",
           "vx", "vy", "omega", "var_x", "var_y", "var_theta", "cov_xy", "quality")
UNITS = {"t": "s", "x": "m", "y": "m", "theta": "rad", "frame": "1", "det_x": "m",
         "det_y": "m", "det_theta": "rad", "filt_x": "m", "filt_y": "m", "filt_theta": "rad",
         "smooth_x": "m", "smooth_y": "m", "smooth_theta": "rad", "vx": "m/s", "vy": "m/s",
         "omega": "rad/s", "var_x": "m^2", "var_y": "m^2", "var_theta": "rad^2",
         "cov_xy": "m^2", "quality": "flag"}
QUALITY = ("detected", "predicted", "gated", "reset")
_NUMERIC = COLUMNS[:-1]


class Track(ColumnTable):
    """Columns as numpy arrays (``quality`` as a str array), plus ``meta`` (header facts)
    and ``path``."""


def write_track(path: str | Path, columns: dict[str, Any], meta: dict[str, str]) -> None:
    """Write atomically (temp file + os.replace). NaN numbers are written as empty cells."""
    n = len(columns["t"])
    num = np.column_stack([np.asarray(columns[c], dtype=float).reshape(n) for c in _NUMERIC])
    buf = io.StringIO()
    np.savetxt(buf, num, fmt="%.9g", delimiter=",")
    rows = buf.getvalue().replace("nan", "").splitlines()
    q = [str(v) for v in columns["quality"]]
    lines = [MAGIC, "# units: " + ", ".join(f"{c} {UNITS[c]}" for c in COLUMNS)]
    lines += [f"# {k}: {v}" for k, v in meta.items()]
    lines.append(",".join(COLUMNS))
    lines += [f"{r},{qq}" for r, qq in zip(rows, q, strict=True)]

    atomic_write_text(path, "\n".join(lines) + "\n")


def read_track(path: str | Path) -> Track:
    """Read a track file; FileFormatError naming file, line and column on anything bad."""
    src = str(path)
    text = read_file(path, "track file")
    lines = text.splitlines()
    if not lines or lines[0].strip() != MAGIC:
        raise FileFormatError(f"{src}: not an amoebot track file (first line must be "
                              f"{MAGIC!r}; make one with `amoebot vision track`)")
    meta: dict[str, str] = {}
    i = 0
    while i < len(lines) and lines[i].startswith("#"):
        if ":" in lines[i]:
            k, v = lines[i][1:].split(":", 1)
            meta[k.strip()] = v.strip()
        i += 1
    if i >= len(lines):
        raise FileFormatError(f"{src}: missing the column header row")
    header = [c.strip() for c in lines[i].split(",")]
    missing = [c for c in COLUMNS if c not in header]
    if missing:
        raise FileFormatError(f"{src}: missing column(s) " + ", ".join(
            f"{c} ({UNITS[c]})" for c in missing))
    rows = [ln for ln in lines[i + 1:] if ln.strip()]
    cells = [ln.split(",") for ln in rows]
    for j, c in enumerate(cells):
        if len(c) != len(header):
            raise FileFormatError(f"{src}: line {i + 2 + j} has {len(c)} fields, "
                                  f"expected {len(header)}")
    arr = np.array(cells, dtype=object).reshape(len(rows), len(header))
    cols: dict[str, np.ndarray] = {}
    for c in COLUMNS:
        raw = arr[:, header.index(c)]
        if c == "quality":
            bad = [v for v in raw if v not in QUALITY]
            if bad:
                raise FileFormatError(f"{src}: column quality has unknown flag {bad[0]!r} "
                                      f"(allowed: {', '.join(QUALITY)})")
            cols[c] = raw.astype(str)
            continue
        try:
            vals = np.array([float(v) if v != "" else np.nan for v in raw])
        except ValueError:
            raise FileFormatError(f"{src}: column {c} ({UNITS[c]}) holds a non-number") \
                from None
        if c in ("t", "x", "y", "theta") and not np.all(np.isfinite(vals)):
            j = int(np.argmax(~np.isfinite(vals)))
            raise FileFormatError(f"{src}: column {c} ({UNITS[c]}) is empty/NaN at line "
                                  f"{i + 2 + j}")
        cols[c] = vals
    if len(rows) > 1 and np.any(np.diff(cols["t"]) <= 0):
        raise FileFormatError(f"{src}: column t (s) must increase")
    return Track(src, cols, meta)


def export_track_mat(track: Track, out_path: str | Path) -> str:
    """The track as a MATLAB .mat (v5): one variable `track` (struct of column vectors,
    `quality` as a char matrix) and `units`, written atomically."""
    from scipy.io import savemat

    data: dict[str, Any] = {c: track[c] for c in _NUMERIC}
    data["quality"] = np.array(track["quality"], dtype=object)
    units = {c: UNITS[c] for c in COLUMNS}
    out = str(out_path)
    with atomic_file(out, "wb") as f:
        savemat(f, {"track": data, "units": units, "meta": dict(track.meta)},
                do_compression=True)
    return out
