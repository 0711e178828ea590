"""Small CSV tables with units: `# ` comment lines on top, one header row, numeric columns.

Readers name the file, the column and the row of anything wrong; writers go through a
temporary file and ``os.replace`` so a crash never leaves half a file behind. Files open
directly in pandas (``pd.read_csv(path, comment="#")``) and MATLAB (``readtable``).
"""

from __future__ import annotations

import csv
import io
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from amoebot.shared.errors import FileFormatError
from amoebot.shared.fileio import atomic_write_text, read_file


def read_table(
    path: str | Path, required: Sequence[str], *, allow_nan: bool = False
) -> tuple[dict[str, np.ndarray], list[str]]:
    """Columns of a numeric CSV as float arrays, and its comment lines (without '# ')."""
    p = Path(path)
    text = read_file(p, "CSV table")
    comments, body = [], []
    for line in text.splitlines():
        if line.startswith("#"):
            comments.append(line[1:].strip())
        elif line.strip():
            body.append(line)
    if not body:
        raise FileFormatError(f"{p}: no header row (expected columns {', '.join(required)})")
    header = [h.strip() for h in next(csv.reader([body[0]]))]
    missing = [c for c in required if c not in header]
    if missing:
        raise FileFormatError(
            f"{p}: missing column(s) {', '.join(missing)} (have: {', '.join(header)})"
        )
    if len(body) < 2:
        raise FileFormatError(f"{p}: header but no data rows")
    try:  # fast path; the slow one below only runs to say exactly what is wrong
        arr = np.loadtxt(io.StringIO("\n".join(body[1:])), delimiter=",", ndmin=2)
        if arr.shape[1] != len(header):
            raise ValueError
    except ValueError:
        arr = _diagnose(p, header, body[1:])
    cols = {name: arr[:, j] for j, name in enumerate(header)}
    if not allow_nan:
        for name in required:
            bad = np.flatnonzero(~np.isfinite(cols[name]))
            if len(bad):
                raise FileFormatError(
                    f"{p}: column {name} has a missing, NaN or infinite value at row "
                    f"{bad[0] + 2}"
                )
    return cols, comments


def _diagnose(p: Path, header: list[str], lines: list[str]) -> np.ndarray:
    """Parse row by row: empty cells become NaN, anything else wrong is reported."""
    arr = np.empty((len(lines), len(header)))
    for i, row in enumerate(csv.reader(lines)):
        if len(row) != len(header):
            raise FileFormatError(
                f"{p}: row {i + 2} has {len(row)} fields, the header has {len(header)}"
            )
        for j, cell in enumerate(row):
            cell = cell.strip()
            try:
                arr[i, j] = float(cell) if cell else np.nan
            except ValueError:
                raise FileFormatError(
                    f"{p}: row {i + 2}, column {header[j]}: {cell!r} is not a number"
                ) from None
    return arr


def write_table(
    path: str | Path,
    columns: Mapping[str, np.ndarray],
    units: Mapping[str, str],
    comments: Sequence[str] = (),
    fmt: str = "%.9g",
) -> Path:
    """Write columns atomically with a `# units:` line and the given comment lines."""
    p = Path(path)
    names = list(columns)
    arr = np.column_stack([np.asarray(columns[n], dtype=float) for n in names])
    head = [f"# {c}" for c in comments]
    head.append("# units: " + ", ".join(f"{n} {units.get(n, '1')}" for n in names))
    buf = io.StringIO()
    buf.write("\n".join(head) + "\n")
    buf.write(",".join(names) + "\n")
    np.savetxt(buf, arr, delimiter=",", fmt=fmt)
    return atomic_write_text(p, buf.getvalue())


class ColumnTable(dict):
    """Columns of a read file by name (float arrays), with its ``path`` and header facts
    (``meta``). Pose columns, where present, are x, y (m) and theta (rad)."""

    def __init__(self, path: str, columns: dict[str, np.ndarray], meta: dict[str, str]):
        super().__init__(columns)
        self.path = path
        self.meta = meta

    @property
    def n(self) -> int:
        return int(self["t"].shape[0])

    @property
    def pose(self) -> np.ndarray:
        """(n, 3) x, y, theta (m, m, rad)."""
        return np.stack([self[k] for k in ("x", "y", "theta")], axis=-1)
