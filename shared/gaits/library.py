"""The gait library file (``gaits.amoebot``) and its in-memory form :class:`GaitLibrary`.

File format ``amoebot-gait-library`` version 1 (docs/gaits.md): an ``.npz`` archive
(zip of ``.npy`` arrays, readable with ``numpy.load(path)`` alone, no pickles) with

- ``meta``: UTF-8 JSON stored as a uint8 array (``bytes(np.load(p)["meta"]).decode()``):
  format, version, software, created, how it was built, robot description text and the
  shape limits / actuator speeds it implies, coefficients, joystick map, and per gait its
  name, control point (rotation + = clockwise, forward), Fourier coefficients of r̂(τ)
  (layout a0, a1, b1, ...), pacing coefficients of v(ŝ), arclength Ŝ, and predicted
  motion; plus the shape, dtype and sha256 of every array (corruption is detected).
- ``field__<gait>``: control field C on the grid, float32 (N, N, N, 3), rad/s, rad/s, m/s;
  axes ``grid_axis_<k>`` (float64, rad, rad, m) span the shape limits.
- ``points__<gait>`` (n, 3) gait points in r̂ equally spaced in arclength, and
  ``s_hat__<gait>`` (n,) their arclength.

The zero gait has no arrays: its field is C = 0.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from amoebot.shared.errors import FileFormatError
from amoebot.shared.fileio import atomic_file, jsonable, read_file
from amoebot.shared.gaits import fourier, joystick
from amoebot.shared.gaits.field import ControlField

FORMAT = "amoebot-gait-library"
VERSION = 1
PREDICTED_KEYS = ("speed_m_per_s", "turn_rate_rad_per_s", "period_s",
                  "dx_per_cycle_m", "dy_per_cycle_m", "dtheta_per_cycle_rad")


@dataclass
class Gait:
    """One gait: a closed curve in r̂ with its pacing, control point and prediction."""

    name: str
    control_point: tuple[float, float]          # (rotation + = clockwise, forward)
    fourier: np.ndarray | None                  # (m, 2K+1), r̂; None for the zero gait
    pacing: np.ndarray | None                   # (2K'+1,); None for the zero gait
    arclength_hat: float = 0.0                  # Ŝ, total r̂ arclength
    predicted: dict[str, float] = field(default_factory=dict)
    info: dict[str, Any] = field(default_factory=dict)   # derived_from, transform, ...
    points_hat: np.ndarray | None = None        # (n, m) equally spaced in arclength
    s_hat: np.ndarray | None = None             # (n,)

    @property
    def is_zero(self) -> bool:
        return self.fourier is None

    def shape_hat(self, tau: np.ndarray) -> np.ndarray:
        """r̂(τ) (n, m); τ in rad of gait phase."""
        if self.fourier is None:
            raise ValueError("the zero gait has no curve")
        return fourier.evaluate(self.fourier, tau)

    def pacing_at(self, s_hat: np.ndarray) -> np.ndarray:
        """v(ŝ), clipped to [0.2, 1] like the control loop clips it."""
        if self.pacing is None:
            return np.zeros_like(np.asarray(s_hat, float))
        return fourier.pacing(self.pacing, s_hat, self.arclength_hat)


@dataclass
class GaitLibrary:
    """The gait library: gaits, their control fields and the joystick map."""

    meta: dict[str, Any]
    gaits: dict[str, Gait]
    fields: dict[str, ControlField]
    r_min: np.ndarray
    r_max: np.ndarray
    speed_max: np.ndarray
    dead_zone: float = joystick.DEFAULT_DEAD_ZONE
    path: str | None = None
    sha256: str | None = None

    @property
    def names(self) -> list[str]:
        return list(self.gaits)

    def gait(self, name: str) -> Gait:
        try:
            return self.gaits[name]
        except KeyError:
            raise KeyError(f"no gait {name!r} in the library (have: {', '.join(self.gaits)})"
                           ) from None

    def field(self, name: str) -> ControlField:
        self.gait(name)
        return self.fields[name]

    def predicted(self, name: str) -> dict[str, float]:
        """Predicted motion with the library's pacing (turn rate counter-clockwise +)."""
        return dict(self.gait(name).predicted)

    @property
    def control_points(self) -> dict[str, tuple[float, float]]:
        """name -> (rotation + = clockwise, forward)."""
        return {n: g.control_point for n, g in self.gaits.items()}

    def select(self, forward: float | np.ndarray, rotation: float | np.ndarray
               ) -> str | np.ndarray:
        """Gait of the Voronoi cell of the joystick (forward, rotation + = clockwise)."""
        names = self.names
        pts = np.array([self.gaits[n].control_point for n in names])
        return joystick.select(names, pts, forward, rotation, self.dead_zone)

    def with_path(self, path: str, sha: str) -> GaitLibrary:
        self.path, self.sha256 = path, sha
        return self


# ---------------------------------------------------------------- writing

def _sha(a: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(a).tobytes()).hexdigest()


def library_arrays(lib: GaitLibrary) -> dict[str, np.ndarray]:
    arrays: dict[str, np.ndarray] = {}
    first = next((f for f in lib.fields.values() if f.grid is not None), None)
    if first is not None:
        m = first.dim
        for k in range(m):
            arrays[f"grid_axis_{k}"] = np.linspace(lib.r_min[k], lib.r_max[k],
                                                   first.grid.shape[k])
    for name, g in lib.gaits.items():
        f = lib.fields[name]
        if f.grid is not None:
            arrays[f"field__{name}"] = np.asarray(f.grid, dtype=np.float32)
        if g.points_hat is not None:
            arrays[f"points__{name}"] = np.asarray(g.points_hat, float)
            arrays[f"s_hat__{name}"] = np.asarray(g.s_hat, float)
    return arrays


def gait_meta(g: Gait) -> dict[str, Any]:
    return {
        "name": g.name,
        "control_point": {"rotation": g.control_point[0], "forward": g.control_point[1]},
        "fourier": None if g.fourier is None else {
            "space": "r_hat (4.62)", "phase": "tau in [0, 2pi)",
            "layout": "per coordinate a0, a1, b1, ..., aK, bK",
            "order": fourier.order_of(g.fourier), "coefficients": g.fourier},
        "pacing": None if g.pacing is None else {
            "variable": "s_hat, normalised arclength (4.63, 4.64)", "clip": [0.2, 1.0],
            "order": fourier.order_of(g.pacing), "coefficients": g.pacing},
        "arclength_hat": g.arclength_hat,
        "predicted": g.predicted,
        "info": g.info,
    }


def save_library(path: str | os.PathLike, lib: GaitLibrary) -> str:
    """Write the library atomically (temp file + os.replace). Returns the file's sha256."""
    arrays = library_arrays(lib)
    meta = dict(lib.meta)
    meta["format"], meta["version"] = FORMAT, VERSION
    meta["shape"] = {**meta.get("shape", {}), "r_min": lib.r_min, "r_max": lib.r_max,
                     "speed_max": lib.speed_max}
    meta["joystick"] = {"axes": ["rotation (+ = clockwise)", "forward"],
                        "dead_zone": lib.dead_zone, "selection": "nearest control point"}
    meta["gaits"] = [gait_meta(g) for g in lib.gaits.values()]
    meta["arrays"] = {k: {"shape": list(a.shape), "dtype": str(a.dtype), "sha256": _sha(a)}
                      for k, a in arrays.items()}
    blob = json.dumps(jsonable(meta), indent=1, allow_nan=False).encode()
    arrays["meta"] = np.frombuffer(blob, dtype=np.uint8)
    path = Path(path)
    with atomic_file(path, "wb") as fh:
        np.savez_compressed(fh, **arrays)
    return hashlib.sha256(path.read_bytes()).hexdigest()


# ---------------------------------------------------------------- reading

def _bad(path: str, what: str) -> FileFormatError:
    return FileFormatError(f"{path}: {what}")


def _req(d: dict[str, Any], key: str, path: str, where: str) -> Any:
    if not isinstance(d, dict) or key not in d:
        raise _bad(path, f"gait library metadata is missing {where}{key}")
    return d[key]


def default_library_path() -> Path:
    from importlib import resources

    return Path(str(resources.files("amoebot.shared").joinpath("data/gaits.amoebot")))


def load_library(path: str | os.PathLike | None = None) -> GaitLibrary:
    """Read and verify a gait library (default: the one shipped with the package).

    Raises FileFormatError naming the file and the field for anything that is not a valid
    library of this version: not a zip/npz, missing or malformed metadata, another format
    version, a missing array or one whose checksum does not match (corruption).
    """
    p = Path(path) if path is not None else default_library_path()
    src = str(p)
    raw = read_file(p, "gait library", binary=True)
    sha = hashlib.sha256(raw).hexdigest()
    try:
        npz = np.load(io.BytesIO(raw), allow_pickle=False)
        files = set(npz.files)
    except (zipfile.BadZipFile, ValueError, OSError, EOFError) as exc:
        raise _bad(src, f"not a gait library (.npz archive expected): {exc}") from None
    if "meta" not in files:
        raise _bad(src, "not a gait library: no 'meta' entry")
    try:
        meta = json.loads(bytes(npz["meta"]).decode("utf-8"))
    except (ValueError, UnicodeDecodeError, zipfile.BadZipFile, OSError) as exc:
        raise _bad(src, f"gait library metadata is not valid JSON: {exc}") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        fmt = meta.get("format") if isinstance(meta, dict) else None
        raise _bad(src, f"format is {fmt!r}, expected {FORMAT!r}")
    if meta.get("version") != VERSION:
        raise _bad(src, f"gait library format version {meta.get('version')!r}; this amoebot "
                        f"reads version {VERSION}: rebuild it with `amoebot gaits build`")
    shape = _req(meta, "shape", src, "")
    try:
        r_min = np.array(_req(shape, "r_min", src, "shape."), dtype=float)
        r_max = np.array(_req(shape, "r_max", src, "shape."), dtype=float)
        speed_max = np.array(_req(shape, "speed_max", src, "shape."), dtype=float)
    except (TypeError, ValueError):
        raise _bad(src, "shape.r_min/r_max/speed_max must be lists of numbers "
                        "(rad, rad, m; rad/s, rad/s, m/s)") from None
    declared = _req(meta, "arrays", src, "")
    arrays: dict[str, np.ndarray] = {}
    for key, info in declared.items():
        if key not in files:
            raise _bad(src, f"array {key!r} listed in the metadata is missing")
        try:
            a = npz[key]
        except (zipfile.BadZipFile, ValueError, OSError, EOFError) as exc:
            raise _bad(src, f"array {key!r} is unreadable (corrupted file?): {exc}") from None
        if list(a.shape) != info.get("shape") or _sha(a) != info.get("sha256"):
            raise _bad(src, f"array {key!r} does not match its checksum (corrupted file)")
        arrays[key] = a
    gaits: dict[str, Gait] = {}
    fields: dict[str, ControlField] = {}
    for i, gm in enumerate(_req(meta, "gaits", src, "")):
        where = f"gaits[{i}]."
        name = _req(gm, "name", src, where)
        cp = _req(gm, "control_point", src, where)
        try:
            point = (float(cp["rotation"]), float(cp["forward"]))
            fo, pa = gm.get("fourier"), gm.get("pacing")
            coeffs = None if fo is None else np.array(fo["coefficients"], dtype=float)
            pacing = None if pa is None else np.array(pa["coefficients"], dtype=float)
            predicted = {k: float(v) if v is not None else float("nan")
                         for k, v in _req(gm, "predicted", src, where).items()}
        except (KeyError, TypeError, ValueError) as exc:
            raise _bad(src, f"{where[:-1]} ({name}) is malformed: {exc}") from None
        for k in PREDICTED_KEYS:
            if k not in predicted:
                raise _bad(src, f"{where}predicted is missing {k}")
        grid = arrays.get(f"field__{name}")
        if coeffs is not None and (grid is None or f"points__{name}" not in arrays):
            raise _bad(src, f"gait {name!r} has no field__{name}/points__{name} array")
        if grid is not None and (grid.ndim != r_min.size + 1 or grid.shape[-1] != r_min.size):
            raise _bad(src, f"field__{name} has shape {grid.shape}, expected "
                            f"(N,)*{r_min.size} + ({r_min.size},)")
        gaits[name] = Gait(
            name=name, control_point=point, fourier=coeffs, pacing=pacing,
            arclength_hat=float(gm.get("arclength_hat") or 0.0), predicted=predicted,
            info=gm.get("info") or {}, points_hat=arrays.get(f"points__{name}"),
            s_hat=arrays.get(f"s_hat__{name}"))
        fields[name] = ControlField(r_min, r_max, grid)
    if not gaits:
        raise _bad(src, "gait library has no gaits")
    dz = float(meta.get("joystick", {}).get("dead_zone", joystick.DEFAULT_DEAD_ZONE))
    return GaitLibrary(meta, gaits, fields, r_min, r_max, speed_max, dz, src, sha)
