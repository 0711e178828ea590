"""Ground-truth pose log of the emulated robot (CSV), writer and reader.

Units: t s, x m, y m, theta rad, a_L rad, a_R rad, D m, led 0/1. Tank frame: origin at one
corner of the tank, x along its width W, y along its height H (both m).

Format (contract in briefs/formats.md, v1)::

    # amoebot truth log v1
    # units: t s, x m, y m, theta rad, a_L rad, a_R rad, D m, led 0/1
    # tank: W,H m
    t,x,y,theta,a_L,a_R,D,led
    0.000000,0.750000,...

The writer appends rows and flushes after each block, so a crash loses at most the rows in
flight; the file is readable with any CSV tool (comment lines start with ``#``).
"""

from __future__ import annotations

import io
import math
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from amoebot.shared.csvio import ColumnTable
from amoebot.shared.errors import FileFormatError
from amoebot.shared.fileio import read_file

MAGIC = "# amoebot truth log v1"
UNITS_LINE = "# units: t s, x m, y m, theta rad, a_L rad, a_R rad, D m, led 0/1"
COLUMNS = ("t", "x", "y", "theta", "a_L", "a_R", "D", "led")
UNITS = {"t": "s", "x": "m", "y": "m", "theta": "rad", "a_L": "rad", "a_R": "rad", "D": "m",
         "led": "0/1"}


class TruthLog(ColumnTable):
    """A read truth log: a dict of one float array per column (``log["x"]``, m) plus the
    header facts as attributes: ``path``, ``tank_m`` (W, H in m) and ``meta`` (header
    lines as key -> text)."""

    def __init__(self, path: str, tank_m: tuple[float, float], columns: dict[str, np.ndarray],
                 meta: dict[str, str]) -> None:
        super().__init__(path, columns, meta)
        self.tank_m = tank_m

    @property
    def shape(self) -> np.ndarray:
        """(n, 3) a_L, a_R, D (rad, rad, m)."""
        return np.stack([self[k] for k in ("a_L", "a_R", "D")], axis=-1)


class TruthLogWriter:
    """Append-only writer. Use as a context manager; `write(t, pose, shape, led)` takes
    scalars or arrays of rows (vectorised formatting), units as in the module header."""

    def __init__(self, path: str | Path, tank_m: tuple[float, float],
                 extra_meta: dict[str, str] | None = None) -> None:
        w, h = (float(v) for v in tank_m)
        if not (w > 0 and h > 0 and math.isfinite(w) and math.isfinite(h)):
            raise FileFormatError(f"{path}: tank size must be positive W,H in m, got {tank_m}")
        self.path = str(path)
        self._f: TextIO = open(path, "w", encoding="utf-8", newline="\n")
        lines = [MAGIC, UNITS_LINE, f"# tank: {w:.6g},{h:.6g} m"]
        for k, v in (extra_meta or {}).items():
            lines.append(f"# {k}: {v}")
        lines.append(",".join(COLUMNS))
        self._f.write("\n".join(lines) + "\n")
        self._f.flush()
        self.rows = 0

    def write(self, t: Any, pose: Any, shape: Any, led: Any) -> None:
        t = np.atleast_1d(np.asarray(t, dtype=float))
        pose = np.asarray(pose, dtype=float).reshape(-1, 3)
        shape = np.asarray(shape, dtype=float).reshape(-1, 3)
        led = np.atleast_1d(np.asarray(led)).astype(int).reshape(-1)
        n = t.shape[0]
        if not (pose.shape[0] == shape.shape[0] == led.shape[0] == n):
            raise ValueError("truth log: t, pose, shape and led must have the same length")
        table = np.column_stack([t, pose, shape])
        buf = io.StringIO()
        np.savetxt(buf, table, fmt="%.6f", delimiter=",")
        body = buf.getvalue().splitlines()
        self._f.write("".join(f"{row},{int(b)}\n" for row, b in zip(body, led, strict=True)))
        self._f.flush()
        self.rows += n

    def close(self) -> None:
        if not self._f.closed:
            self._f.close()

    def __enter__(self) -> TruthLogWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _parse_tank(path: str, line: str) -> tuple[float, float]:
    text = line.split(":", 1)[1].strip()
    if text.endswith("m"):
        text = text[:-1].strip()
    try:
        w, h = (float(v) for v in text.split(","))
    except ValueError:
        raise FileFormatError(
            f"{path}: tank line must read '# tank: W,H m', got {line!r}"
        ) from None
    if not (w > 0 and h > 0):
        raise FileFormatError(f"{path}: tank size must be positive (m), got {w},{h}")
    return w, h


def _diagnose(src: str, rows: list[str], ncol: int, first_line: int) -> None:
    for j, ln in enumerate(rows):
        parts = ln.split(",")
        if len(parts) != ncol:
            raise FileFormatError(
                f"{src}: line {first_line + j} has {len(parts)} fields, expected {ncol}"
            )
        try:
            [float(p) for p in parts]
        except ValueError:
            raise FileFormatError(
                f"{src}: line {first_line + j} holds a non-number: {ln!r}"
            ) from None


def read_truth(path: str | Path) -> TruthLog:
    """Read a truth log. Raises FileFormatError naming the file, line and column on a missing
    header, a missing column, a non-number, a NaN or time going backwards. A truncated last
    row (the writer was killed mid-line) is dropped."""
    src = str(path)
    text = read_file(path, "truth log")
    lines = text.split("\n")
    truncated_tail = not text.endswith("\n")
    if not lines or lines[0].strip() != MAGIC:
        raise FileFormatError(f"{src}: not an amoebot truth log (first line must be {MAGIC!r})")
    meta: dict[str, str] = {}
    tank = None
    i = 0
    while i < len(lines) and lines[i].startswith("#"):
        if ":" in lines[i]:
            k, v = lines[i][1:].split(":", 1)
            meta[k.strip()] = v.strip()
            if k.strip() == "tank":
                tank = _parse_tank(src, lines[i])
        i += 1
    if tank is None:
        raise FileFormatError(f"{src}: missing '# tank: W,H m' header line")
    if i >= len(lines) or not lines[i].strip():
        raise FileFormatError(f"{src}: missing the column header row {','.join(COLUMNS)}")
    header = [c.strip() for c in lines[i].split(",")]
    missing = [c for c in COLUMNS if c not in header]
    if missing:
        raise FileFormatError(
            f"{src}: missing column(s) {', '.join(missing)} "
            f"(units: {', '.join(f'{c} {UNITS[c]}' for c in missing)})"
        )
    rows = lines[i + 1:]
    if rows and rows[-1] == "":
        rows = rows[:-1]
    if truncated_tail and rows:
        rows = rows[:-1]  # the row being written when the writer stopped
    ncol = len(header)
    try:  # fast vectorised parse; on failure, find the offending line for the message
        data = np.loadtxt(io.StringIO("\n".join(rows)), delimiter=",", ndmin=2)
        if rows and data.shape[1] != ncol:
            raise ValueError
    except ValueError:
        _diagnose(src, rows, ncol, i + 2)
        raise FileFormatError(f"{src}: malformed data rows") from None
    data = data.reshape(len(rows), ncol)
    cols = {c: data[:, header.index(c)] for c in header}
    for c in COLUMNS:
        bad = ~np.isfinite(cols[c])
        if bad.any():
            j = int(np.argmax(bad))
            raise FileFormatError(
                f"{src}: column {c} ({UNITS[c]}) is NaN/inf at line {i + 2 + j}"
            )
    if len(rows) > 1 and np.any(np.diff(cols["t"]) < 0):
        j = int(np.argmax(np.diff(cols["t"]) < 0)) + 1
        raise FileFormatError(f"{src}: column t (s) goes backwards at line {i + 2 + j}")
    cols["led"] = cols["led"].astype(int)
    return TruthLog(path=src, tank_m=tank, columns=cols, meta=meta)
