"""Pilot log (JSON Lines, append-only): writer, reader and MATLAB export.

Units: t s (monotonic, since the log started, host clock), wall s since the unix epoch,
shapes (a_L rad, a_R rad, D m), joystick forward/rotation dimensionless in [-1, 1]
(rotation + = clockwise, thesis Fig. 4.9), battery V, window period s.

Line 1 is the header ``{"type":"header","format":"amoebot-pilot-log","version":1,...}``;
every following line is one record with ``type``, ``t`` and ``wall``:
joystick, gait, window, telemetry, sync, fault, note (briefs/formats.md). Each record is
written with one ``write`` and flushed, so a crash or Ctrl-C leaves every finished record
readable; the reader tolerates a truncated last line and is strict about anything else.
"""

from __future__ import annotations

import functools
import hashlib
import json
import math
import os
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from amoebot.shared.errors import FileFormatError
from amoebot.shared.fileio import atomic_file, read_file

FORMAT = "amoebot-pilot-log"
VERSION = 1
UNITS = {"t": "s", "wall": "s since epoch", "shape": "rad,rad,m", "forward": "1",
         "rotation": "1"}
RECORD_TYPES = ("joystick", "gait", "window", "telemetry", "sync", "fault", "note")

# Required fields per record type and their kinds ("num", "str", "list", "dict").
_REQUIRED: dict[str, dict[str, str]] = {
    "joystick": {"forward": "num", "rotation": "num"},
    "gait": {"gait": "str"},
    "window": {"seq": "num", "t_robot_start": "num", "period": "num", "shapes": "list"},
    "telemetry": {"t_robot": "num", "shape_measured": "list", "shape_commanded": "list",
                  "battery_V": "num", "flags": "list", "counters": "dict"},
    "sync": {"pattern": "str"},
    "fault": {"what": "str"},
    "note": {"text": "str"},
}


def file_sha256(path: str | Path) -> str | None:
    """Hex SHA-256 of a file, or None when it cannot be read."""
    try:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except OSError:
        return None


def _clean(v: Any) -> Any:
    """numpy scalars/arrays -> plain JSON values, floats rounded to 7 decimal places: 0.1 µs,
    0.1 µrad, 0.1 µm, below the wire's LSB, and a 1.8e9 s wall stamp keeps its microsecond
    (significant digits would not)."""
    if isinstance(v, np.ndarray):
        if v.dtype.kind == "f":   # whole arrays at once: rounding per element is slow
            a = np.round(v.astype(float), 7)   # 0.1 µrad, 0.1 µm: below the wire LSB
            return a.tolist() if np.all(np.isfinite(a)) else _clean(a.tolist())
        return _clean(v.tolist())
    if isinstance(v, list | tuple):
        return [_clean(x) for x in v]
    if isinstance(v, dict):
        return {str(k): _clean(x) for k, x in v.items()}
    if isinstance(v, np.integer | bool):
        return int(v) if not isinstance(v, bool) else v
    if isinstance(v, float | np.floating):
        f = float(v)
        return round(f, 7) if math.isfinite(f) else None
    return v


class PilotLogWriter:
    """Append-only pilot log. Thread-safe: the pilot loop, the link's receive thread and the
    console may all log. `clock` gives the monotonic time (s); the log's t is relative to
    the first reading, so an emulator in virtual time can pass its own clock."""

    def __init__(self, path: str | Path, *, robot: str | None = None, gaits: str | None = None,
                 clock: Callable[[], float] = time.monotonic,
                 wall: Callable[[], float] = time.time, extra: dict[str, Any] | None = None
                 ) -> None:
        self.path = str(path)
        self._clock = clock
        self._wall = wall
        self._t0 = clock()
        self._lock = threading.Lock()
        Path(self.path).parent.mkdir(parents=True, exist_ok=True)
        # O_APPEND + one write per record: records never interleave, a crash cuts at most
        # the record in flight.
        self._fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_APPEND,
                           0o644)
        header = {"type": "header", "format": FORMAT, "version": VERSION, "units": UNITS,
                  "robot": robot, "gaits": gaits,
                  "gaits_sha256": file_sha256(gaits) if gaits else None,
                  "started_wall": wall()}
        header.update(extra or {})
        self._write_line(header)
        self.records = 0

    @property
    def t(self) -> float:
        return self._clock() - self._t0

    def _write_line(self, obj: dict[str, Any]) -> None:
        data = (json.dumps(_clean(obj), separators=(",", ":")) + "\n").encode()
        with self._lock:
            if self._fd < 0:
                return  # closed: late records from a stopping thread are dropped
            os.write(self._fd, data)

    def record(self, type_: str, **fields: Any) -> None:
        rec = {"type": type_, "t": self.t, "wall": self._wall()}
        rec.update(fields)
        self._write_line(rec)
        self.records += 1

    def joystick(self, forward: float, rotation: float) -> None:
        self.record("joystick", forward=forward, rotation=rotation)

    def gait(self, name: str) -> None:
        self.record("gait", gait=name)

    def window(self, seq: int, t_robot_start: float, period: float, shapes: Any) -> None:
        self.record("window", seq=int(seq), t_robot_start=t_robot_start, period=period,
                    shapes=np.asarray(shapes, dtype=float))

    def telemetry(self, t_robot: float, shape_measured: Any, shape_commanded: Any,
                  battery_V: float, flags: list[str], counters: dict[str, Any]) -> None:
        self.record("telemetry", t_robot=t_robot, shape_measured=shape_measured,
                    shape_commanded=shape_commanded, battery_V=battery_V, flags=list(flags),
                    counters=counters)

    def sync(self, pattern: str = "led_sync") -> None:
        self.record("sync", pattern=pattern)

    def fault(self, what: str) -> None:
        self.record("fault", what=what)

    def note(self, text: str) -> None:
        self.record("note", text=text)

    def close(self) -> None:
        with self._lock:
            if self._fd >= 0:
                os.fsync(self._fd)
                os.close(self._fd)
                self._fd = -1

    def __enter__(self) -> PilotLogWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


@dataclass
class PilotLog:
    """A read pilot log. `header` is line 1; `records` every record in order; the typed
    attributes hold numpy arrays (t, wall and the numeric fields) per record type."""

    path: str
    header: dict[str, Any]
    records: list[dict[str, Any]] = field(repr=False)
    truncated: bool = False

    def of(self, type_: str) -> list[dict[str, Any]]:
        return [r for r in self.records if r["type"] == type_]

    def _arr(self, type_: str, key: str) -> np.ndarray:
        return np.array([r[key] for r in self.of(type_)], dtype=float)

    @property
    def joystick(self) -> dict[str, np.ndarray]:
        return {k: self._arr("joystick", k) for k in ("t", "wall", "forward", "rotation")}

    @property
    def gait(self) -> dict[str, Any]:
        return {"t": self._arr("gait", "t"), "wall": self._arr("gait", "wall"),
                "gait": [r["gait"] for r in self.of("gait")]}

    # window and telemetry are scanned once (a long log has ~10^5 of them; sync, validate
    # and the plots ask several times); the records of a read log do not change
    @functools.cached_property
    def window(self) -> dict[str, Any]:
        recs = self.of("window")
        shapes = [np.asarray(r["shapes"], dtype=float).reshape(-1, 3) for r in recs]
        out: dict[str, Any] = {k: self._arr("window", k)
                               for k in ("t", "wall", "seq", "t_robot_start", "period")}
        out["seq"] = out["seq"].astype(int)
        out["shapes"] = shapes
        n = {s.shape[0] for s in shapes}
        # Uniform windows stack into (n, rows, 3); ragged ones stay a list.
        out["shapes_array"] = np.stack(shapes) if len(n) == 1 else None
        return out

    @functools.cached_property
    def telemetry(self) -> dict[str, Any]:
        recs = self.of("telemetry")
        out: dict[str, Any] = {k: self._arr("telemetry", k)
                               for k in ("t", "wall", "t_robot", "battery_V")}
        for k in ("shape_measured", "shape_commanded"):
            out[k] = np.array([r[k] for r in recs], dtype=float).reshape(-1, 3)
        out["flags"] = [list(r["flags"]) for r in recs]
        out["counters"] = [dict(r["counters"]) for r in recs]
        return out

    @property
    def sync(self) -> dict[str, np.ndarray]:
        return {k: self._arr("sync", k) for k in ("t", "wall")}

    @property
    def fault(self) -> dict[str, Any]:
        return {"t": self._arr("fault", "t"), "what": [r["what"] for r in self.of("fault")]}

    @property
    def note(self) -> dict[str, Any]:
        return {"t": self._arr("note", "t"), "text": [r["text"] for r in self.of("note")]}

    def to_mat_dict(self) -> dict[str, Any]:
        """Plain arrays/structs for scipy.io.savemat (MATLAB): one struct per record type."""
        j, g, w, tel = self.joystick, self.gait, self.window, self.telemetry
        win_rows = max((s.shape[0] for s in w["shapes"]), default=0)
        shapes = np.full((len(w["shapes"]), win_rows, 3), np.nan)
        for i, s in enumerate(w["shapes"]):  # ragged -> NaN-padded (windows are short)
            shapes[i, : s.shape[0]] = s
        header = {k: ("" if v is None else v) for k, v in self.header.items()
                  if not isinstance(v, dict)}
        header["units"] = "; ".join(f"{k}: {v}" for k, v in UNITS.items())
        return {
            "header": header,
            "joystick": j,
            "gait": {"t": g["t"], "wall": g["wall"], "gait": np.array(g["gait"], dtype=object)},
            "window": {"t": w["t"], "wall": w["wall"], "seq": w["seq"],
                       "t_robot_start": w["t_robot_start"], "period": w["period"],
                       "shapes": shapes},
            "telemetry": {"t": tel["t"], "wall": tel["wall"], "t_robot": tel["t_robot"],
                          "battery_V": tel["battery_V"],
                          "shape_measured": tel["shape_measured"],
                          "shape_commanded": tel["shape_commanded"],
                          "flags": np.array([",".join(f) for f in tel["flags"]], dtype=object)},
            "sync": self.sync,
            "fault": {"t": self.fault["t"], "what": np.array(self.fault["what"], dtype=object)},
            "note": {"t": self.note["t"], "text": np.array(self.note["text"], dtype=object)},
        }


def _check_record(src: str, lineno: int, rec: Any) -> None:
    if not isinstance(rec, dict) or not isinstance(rec.get("type"), str):
        raise FileFormatError(f"{src}: line {lineno}: a record must be an object with 'type'")
    for key in ("t", "wall"):
        v = rec.get(key)
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise FileFormatError(
                f"{src}: line {lineno} ({rec['type']}): field {key!r} must be a number "
                f"in {UNITS[key]}"
            )
    for key, kind in _REQUIRED.get(rec["type"], {}).items():
        v = rec.get(key)
        ok = {
            "num": isinstance(v, int | float) and not isinstance(v, bool),
            "str": isinstance(v, str),
            "list": isinstance(v, list),
            "dict": isinstance(v, dict),
        }[kind]
        if not ok:
            raise FileFormatError(
                f"{src}: line {lineno} ({rec['type']}): field {key!r} missing or not a {kind}"
            )
    if rec["type"] == "window":
        try:
            np.asarray(rec["shapes"], dtype=float).reshape(-1, 3)
        except ValueError:
            raise FileFormatError(
                f"{src}: line {lineno} (window): shapes must be rows of [a_L rad, a_R rad, D m]"
            ) from None


def read_pilot_log(path: str | Path) -> PilotLog:
    """Read a pilot log; tolerant of a truncated last line (crash), strict otherwise."""
    src = str(path)
    raw = read_file(path, "pilot log", binary=True)
    text = raw.decode("utf-8", errors="replace")
    lines = text.split("\n")
    complete = text.endswith("\n")
    if lines and lines[-1] == "":
        lines.pop()
    if not lines:
        raise FileFormatError(f"{src}: empty file, not an {FORMAT} log")
    truncated = False
    records: list[dict[str, Any]] = []
    header: dict[str, Any] | None = None
    for n, ln in enumerate(lines, start=1):
        last = n == len(lines)
        try:
            obj = json.loads(ln)
        except json.JSONDecodeError:
            if last and not complete and n > 1:
                truncated = True  # the record being written when the process died
                break
            raise FileFormatError(f"{src}: line {n} is not valid JSON") from None
        if n == 1:
            if not (isinstance(obj, dict) and obj.get("type") == "header"
                    and obj.get("format") == FORMAT):
                raise FileFormatError(
                    f"{src}: line 1 must be the header with format {FORMAT!r}"
                )
            if obj.get("version") != VERSION:
                raise FileFormatError(
                    f"{src}: header version {obj.get('version')!r} not supported "
                    f"(this reader reads version {VERSION})"
                )
            header = obj
            continue
        _check_record(src, n, obj)
        records.append(obj)
    assert header is not None
    return PilotLog(path=src, header=header, records=records, truncated=truncated)


def export_mat(log_path: str | Path, out_path: str | Path) -> str:
    """Write the pilot log as a MATLAB .mat (v5) file, atomically. Returns the path."""
    from scipy.io import savemat

    log = read_pilot_log(log_path)
    out = str(out_path)
    with atomic_file(out, "wb") as f:
        savemat(f, log.to_mat_dict(), do_compression=True)
    return out
