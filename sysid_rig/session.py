"""Rig session directory: a metadata file plus one CSV per trial, crash-safe.

Layout::

    SESSION/session.json                  metadata, rewritten atomically after every trial
    SESSION/trial_000_forward.csv         a complete trial (closed atomically by os.replace)
    SESSION/trial_001_reverse.part.csv    the trial in flight (appended and flushed as recorded)
    SESSION/trial_001_reverse.incomplete.csv   a trial that was interrupted (kept, marked)

Trial file (CSV; '#' lines are comments)::

    # amoebot rig trial v1
    # units: t s (host clock from the trial's start), t_sensor s (sensor clock from the first
    #   sample), seq/ft_seq/status/flag integers, Fx Fy Fz N, Tx Ty Tz N*m (raw sensor axes,
    #   tare NOT subtracted), a_cmd a_meas rad, D_cmd D_meas m
    # meta: {"index": 0, "direction": "forward", "tare": [...6], ...}
    t,t_sensor,seq,ft_seq,status,flag,Fx,Fy,Fz,Tx,Ty,Tz,a_cmd,D_cmd,a_meas,D_meas
    ...
    # end: {"status": "complete", "samples": 5000, "lost": 0, "out_of_order": 0}

``flag`` is 0 for a good sample, 1 when records were lost just before it, 2 when it
arrived out of order (kept, so nothing is hidden; the fit sorts by ``ft_seq``).
``session.json`` (format ``amoebot-rig-session`` v1) holds the rig geometry, the sensor's
settings, the calibration (tare) policy, units, software version, the primitive (with its
text) and one entry per trial.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from amoebot import __version__
from amoebot.shared.errors import FileFormatError
from amoebot.shared.fileio import (
    jsonable,
    read_file,
    read_json_object,
    write_json,
)
from amoebot.sysid_rig.geometry import RigGeometry

SESSION_FORMAT = "amoebot-rig-session"
TRIAL_MAGIC = "# amoebot rig trial v1"
COLUMNS = (
    "t", "t_sensor", "seq", "ft_seq", "status", "flag",
    "Fx", "Fy", "Fz", "Tx", "Ty", "Tz",
    "a_cmd", "D_cmd", "a_meas", "D_meas",
)  # fmt: skip
UNITS = {
    "t": "s", "t_sensor": "s", "seq": "1", "ft_seq": "1", "status": "1", "flag": "1",
    "Fx": "N", "Fy": "N", "Fz": "N", "Tx": "N*m", "Ty": "N*m", "Tz": "N*m",
    "a_cmd": "rad", "D_cmd": "m", "a_meas": "rad", "D_meas": "m",
}  # fmt: skip
_UNITS_LINE = (
    "# units: t s (host clock from the trial's start), t_sensor s (sensor clock from its "
    "first sample), seq ft_seq status flag 1, Fx Fy Fz N, Tx Ty Tz N*m (raw sensor axes, "
    "tare not subtracted), a_cmd a_meas rad, D_cmd D_meas m"
)
_FMT = ["%.6f", "%.6f", "%d", "%d", "%d", "%d"] + ["%.9g"] * 10


def now_iso() -> str:
    return datetime.now(UTC).isoformat(timespec="milliseconds")


def trial_name(index: int, direction: str, state: str = "") -> str:
    suffix = {"": ".csv", "part": ".part.csv", "incomplete": ".incomplete.csv"}[state]
    return f"trial_{index:03d}_{direction}{suffix}"


class TrialWriter:
    """Append rows to ``.part.csv`` as they arrive; ``close`` renames it atomically."""

    def __init__(self, directory: Path, index: int, direction: str, meta: dict[str, Any]) -> None:
        self.dir, self.index, self.direction = Path(directory), index, direction
        self.part = self.dir / trial_name(index, direction, "part")
        self.samples = 0
        self._f = open(self.part, "w", encoding="utf-8")
        head = {"index": index, "direction": direction, "started": now_iso(), **meta}
        self._f.write(f"{TRIAL_MAGIC}\n{_UNITS_LINE}\n# meta: {json.dumps(jsonable(head))}\n")
        self._f.write(",".join(COLUMNS) + "\n")
        self._f.flush()

    def append(self, rows: np.ndarray) -> None:
        """rows: (n, 16) in COLUMNS order. Flushed at once: a crash loses only the tail."""
        if len(rows) == 0:
            return
        np.savetxt(self._f, rows, fmt=_FMT, delimiter=",")
        self._f.flush()
        self.samples += len(rows)

    def close(self, status: str = "complete", **info: Any) -> Path:
        end = {"status": status, "samples": self.samples, "ended": now_iso(), **info}
        self._f.write(f"# end: {json.dumps(jsonable(end))}\n")
        self._f.flush()
        os.fsync(self._f.fileno())
        self._f.close()
        final = self.dir / trial_name(self.index, self.direction, "" if status == "complete"
                                      else "incomplete")
        os.replace(self.part, final)
        return final


@dataclass
class Trial:
    index: int
    direction: str
    file: Path
    status: str  # complete | incomplete
    meta: dict[str, Any]
    end: dict[str, Any] | None
    data: dict[str, np.ndarray] = field(repr=False)

    @property
    def tare(self) -> np.ndarray:
        t = self.meta.get("tare")
        return np.zeros(6) if t is None else np.nan_to_num(np.asarray(t, dtype=float))

    def __len__(self) -> int:
        return len(self.data["t"])


def read_trial(path: str | Path) -> Trial:
    """Parse one trial file; FileFormatError names the file and the field/line."""
    p = Path(path)
    text = read_file(p, "trial")
    lines = text.split("\n")
    if not lines or lines[0].strip() != TRIAL_MAGIC:
        raise FileFormatError(
            f"{p}: not an amoebot rig trial (first line must be {TRIAL_MAGIC!r})"
        )
    meta: dict[str, Any] | None = None
    end: dict[str, Any] | None = None
    header: list[str] | None = None
    body: list[str] = []
    for i, line in enumerate(lines[1:], start=2):
        if line.startswith("# meta: "):
            try:
                meta = json.loads(line[8:])
            except json.JSONDecodeError:
                raise FileFormatError(f"{p}: line {i}: meta is not valid JSON") from None
        elif line.startswith("# end: "):
            try:
                end = json.loads(line[7:])
            except json.JSONDecodeError:
                end = None
        elif line.startswith("#") or not line.strip():
            continue
        elif header is None:
            header = line.strip().split(",")
        else:
            body.append(line)
    if meta is None:
        raise FileFormatError(f"{p}: missing '# meta:' line (trial index, direction, tare)")
    if header is None:
        raise FileFormatError(f"{p}: missing the column header line")
    missing = [c for c in COLUMNS if c not in header]
    if missing:
        units = [UNITS[c] for c in missing]
        raise FileFormatError(f"{p}: missing column(s) {missing} (units: {units})")
    complete = end is not None and end.get("status") == "complete"
    ncol = len(header)
    if body and body[-1].count(",") != ncol - 1 and not complete:
        body = body[:-1]  # the row in flight when the recorder died
    if body:
        try:
            arr = np.loadtxt(body, delimiter=",", ndmin=2)
        except ValueError as exc:
            raise FileFormatError(f"{p}: malformed row ({exc})") from None
        if arr.shape[1] != ncol:
            raise FileFormatError(f"{p}: rows have {arr.shape[1]} fields, header has {ncol}")
    else:
        arr = np.zeros((0, ncol))
    data = {c: arr[:, header.index(c)] for c in COLUMNS}
    if complete and end.get("samples") not in (None, len(arr)):
        raise FileFormatError(
            f"{p}: truncated: footer says {end.get('samples')} samples, file has {len(arr)}"
        )
    status = "complete" if complete and not p.name.endswith((".part.csv", ".incomplete.csv")) \
        else "incomplete"
    for key in ("index", "direction"):
        if key not in meta:
            raise FileFormatError(f"{p}: meta is missing field {key!r}")
    return Trial(int(meta["index"]), str(meta["direction"]), p, status, meta, end, data)


@dataclass
class Session:
    path: Path
    meta: dict[str, Any]
    trials: list[Trial]  # complete trials, in index order
    incomplete: list[Trial]

    @property
    def geometry(self) -> RigGeometry:
        return RigGeometry.from_dict(self.meta.get("rig"), str(self.path / "session.json"))

    def sha256(self) -> str:
        """Hash of the metadata and of every complete trial file, in index order."""
        h = hashlib.sha256()
        h.update((self.path / "session.json").read_bytes())
        for t in self.trials:
            h.update(t.file.name.encode())
            h.update(t.file.read_bytes())
        return h.hexdigest()


_REQUIRED = ("format", "version", "software", "units", "rig", "sensor", "created")


def new_session_meta(
    *, rig: RigGeometry, sensor: dict[str, Any], primitive: dict[str, Any] | None,
    robot: dict[str, Any], calibration: dict[str, Any], source: str,
) -> dict[str, Any]:
    return {
        "format": SESSION_FORMAT,
        "version": 1,
        "software": f"amoebot {__version__}",
        "created": now_iso(),
        "updated": now_iso(),
        "source": source,
        "units": dict(UNITS),
        "rig": rig.as_dict(),
        "sensor": sensor,
        "calibration": calibration,
        "robot": robot,
        "primitive": primitive,
        "trials": [],
    }


def write_session_meta(directory: str | Path, meta: dict[str, Any]) -> None:
    d = Path(directory)
    meta["updated"] = now_iso()
    write_json(d / "session.json", meta, indent=2)


def read_session_meta(directory: str | Path) -> dict[str, Any]:
    d = Path(directory)
    p = d / "session.json"
    if not d.is_dir():
        raise FileFormatError(f"{d}: session directory does not exist")
    meta = read_json_object(p, "session metadata")
    if meta.get("format") != SESSION_FORMAT:
        raise FileFormatError(
            f"{p}: format must be {SESSION_FORMAT!r}, got {meta.get('format')!r}"
        )
    if meta.get("version") != 1:
        raise FileFormatError(f"{p}: version {meta.get('version')!r} not supported (1)")
    for key in _REQUIRED:
        if key not in meta:
            raise FileFormatError(f"{p}: missing field {key!r}")
    units = meta["units"]
    for col, unit in UNITS.items():
        if not isinstance(units, dict) or units.get(col) != unit:
            got = units.get(col) if isinstance(units, dict) else None
            raise FileFormatError(f"{p}: units.{col} must be {unit!r}, got {got!r}")
    RigGeometry.from_dict(meta["rig"], str(p))
    return meta


def read_session(directory: str | Path) -> Session:
    """All trials of a session; interrupted ones are listed in ``incomplete``, not fitted."""
    d = Path(directory)
    meta = read_session_meta(d)
    trials, incomplete = [], []
    for f in sorted(d.glob("trial_*.csv")):
        t = read_trial(f)
        (trials if t.status == "complete" else incomplete).append(t)
    trials.sort(key=lambda t: t.index)
    return Session(d, meta, trials, incomplete)
