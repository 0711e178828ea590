"""Motion primitives for the rig: a small TOML file of shape waypoints and trial timing.

File (units are the key suffixes, as in robot.toml)::

    format = "amoebot-primitive"
    version = 1
    name = "thesis_a_sweep"
    trial_s = 5.0                 # recorded length of one trial, s
    start_s = 1.0                 # the motion starts this long into the trial, s
    rest_s = 1.0                  # rest between trials, s (the tare is taken at its end)
    tare_s = 0.2                  # length of the at-rest tare average, s
    trials_per_direction = 20
    directions = ["forward", "reverse"]   # reverse = the same path run backwards
    sample_rate_hz = 1000         # rate of planning/simulation (a real sensor sets its own)
    [[waypoint]]                  # forward path; exactly one of a_rad / a_deg, and D_m
    t_s = 0.0
    a_deg = 90.0
    D_m = 0.1143
    [[waypoint]]
    t_s = 0.8
    a_deg = 30.0
    D_m = 0.1143

Between waypoints the shape follows a quintic (minimum-jerk) blend, so velocity and
acceleration are continuous and zero at every waypoint: the regressor needs r, rdot and
rddot (4.41) and a step in acceleration would ring the cantilever for nothing. The rig fin
is the left fin, so shapes are returned as (a_L, a_R, D) with a_R = a_L (ignored by the
one-fin model).
"""

from __future__ import annotations

import hashlib
import math
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from amoebot.shared.errors import AmoebotError
from amoebot.shared.fileio import read_file
from amoebot.shared.robot import Robot

FORMAT = "amoebot-primitive"
DIRECTIONS = ("forward", "reverse")


class PrimitiveError(AmoebotError):
    """A motion-primitive file with a missing, mistyped or infeasible field."""


@dataclass(frozen=True)
class ShapePath:
    """Waypoint path of (a, D): times (K,), a (K,) rad, D (K,) m; quintic blends."""

    t: np.ndarray
    a: np.ndarray
    D: np.ndarray

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])

    def reversed(self) -> ShapePath:
        T = self.t[-1]
        return ShapePath(T - self.t[::-1], self.a[::-1].copy(), self.D[::-1].copy())

    def evaluate(self, t: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(r, rdot, rddot), each (n, 3) = (a_L, a_R, D) and derivatives; held at the ends."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        tc = np.clip(t, self.t[0], self.t[-1])
        k = np.clip(np.searchsorted(self.t, tc, side="right") - 1, 0, len(self.t) - 2)
        h = self.t[k + 1] - self.t[k]
        s = (tc - self.t[k]) / h
        # quintic smoothstep and its derivatives in s
        p = s**3 * (10 - 15 * s + 6 * s**2)
        dp = 30 * s**2 * (1 - s) ** 2 / h
        ddp = 60 * s * (1 - s) * (1 - 2 * s) / h**2
        outside = (t < self.t[0]) | (t > self.t[-1])
        dp = np.where(outside, 0.0, dp)
        ddp = np.where(outside, 0.0, ddp)
        out = []
        for q in (self.a, self.D):
            dq = q[k + 1] - q[k]
            out.append((q[k] + dq * p, dq * dp, dq * ddp))
        (a, da, dda), (D, dD, ddD) = out
        r = np.stack([a, a, D], -1)
        rd = np.stack([da, da, dD], -1)
        rdd = np.stack([dda, dda, ddD], -1)
        return r, rd, rdd


@dataclass(frozen=True)
class Primitive:
    name: str
    path: ShapePath
    trial_s: float
    start_s: float
    rest_s: float
    tare_s: float
    trials_per_direction: int
    directions: tuple[str, ...]
    sample_rate_hz: float
    source: str
    text: str

    @property
    def sha256(self) -> str:
        return hashlib.sha256(self.text.encode()).hexdigest()

    def direction_path(self, direction: str) -> ShapePath:
        return self.path if direction == "forward" else self.path.reversed()

    def trial_shape(self, direction: str, t: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Shape at trial-local times t (s from the trial's start): rest, motion, hold."""
        return self.direction_path(direction).evaluate(np.asarray(t, dtype=float) - self.start_s)

    def start_shape(self, direction: str) -> np.ndarray:
        return self.trial_shape(direction, [0.0])[0][0]

    def end_shape(self, direction: str) -> np.ndarray:
        return self.trial_shape(direction, [self.trial_s])[0][0]

    def schedule(self, trials_per_direction: int | None = None) -> list[str]:
        """Trial order: directions alternate, so each trial starts where the last ended."""
        n = trials_per_direction or self.trials_per_direction
        return [d for _ in range(n) for d in self.directions]

    def sample_times(self) -> np.ndarray:
        return np.arange(int(round(self.trial_s * self.sample_rate_hz))) / self.sample_rate_hz

    def as_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "source": self.source,
            "sha256": self.sha256,
            "trial_s": self.trial_s,
            "start_s": self.start_s,
            "rest_s": self.rest_s,
            "tare_s": self.tare_s,
            "trials_per_direction": self.trials_per_direction,
            "directions": list(self.directions),
            "sample_rate_hz": self.sample_rate_hz,
            "waypoints": {"t_s": self.path.t.tolist(), "a_rad": self.path.a.tolist(),
                          "D_m": self.path.D.tolist()},
            "text": self.text,
        }


def _num(src: str, field: str, v: Any, unit: str, *, positive: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise PrimitiveError(f"{src}: {field} must be a finite number in {unit}, got {v!r}")
    if positive and v <= 0:
        raise PrimitiveError(f"{src}: {field} must be positive ({unit}), got {v}")
    return float(v)


def parse_primitive(text: str, source: str = "<primitive>") -> Primitive:
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise PrimitiveError(f"{source}: not valid TOML: {exc}") from None
    if doc.get("format") != FORMAT:
        raise PrimitiveError(f"{source}: format must be {FORMAT!r}, got {doc.get('format')!r}")
    if doc.get("version") != 1:
        raise PrimitiveError(f"{source}: version must be 1, got {doc.get('version')!r}")
    vals = {}
    for key, unit in (("trial_s", "s"), ("start_s", "s"), ("rest_s", "s"), ("tare_s", "s"),
                      ("sample_rate_hz", "Hz")):
        if key not in doc:
            raise PrimitiveError(f"{source}: missing field {key} (in {unit})")
        vals[key] = _num(source, key, doc[key], unit, positive=key != "start_s")
    n = doc.get("trials_per_direction")
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise PrimitiveError(f"{source}: trials_per_direction must be a positive integer")
    dirs = doc.get("directions", ["forward", "reverse"])
    if not isinstance(dirs, list) or not dirs or any(d not in DIRECTIONS for d in dirs):
        raise PrimitiveError(f"{source}: directions must be a list of {DIRECTIONS}, got {dirs!r}")
    wps = doc.get("waypoint")
    if not isinstance(wps, list) or len(wps) < 2:
        raise PrimitiveError(f"{source}: needs at least two [[waypoint]] tables")
    t, a, D = [], [], []
    for i, wp in enumerate(wps):
        f = f"waypoint[{i}]"
        if "t_s" not in wp:
            raise PrimitiveError(f"{source}: missing field {f}.t_s (in s)")
        t.append(_num(source, f"{f}.t_s", wp["t_s"], "s"))
        if ("a_rad" in wp) == ("a_deg" in wp):
            raise PrimitiveError(f"{source}: {f} needs exactly one of a_rad (rad) or a_deg (deg)")
        a.append(
            _num(source, f"{f}.a_rad", wp["a_rad"], "rad")
            if "a_rad" in wp
            else math.radians(_num(source, f"{f}.a_deg", wp["a_deg"], "deg"))
        )
        if "D_m" not in wp:
            raise PrimitiveError(f"{source}: missing field {f}.D_m (in m)")
        D.append(_num(source, f"{f}.D_m", wp["D_m"], "m", positive=True))
        unknown = set(wp) - {"t_s", "a_rad", "a_deg", "D_m"}
        if unknown:
            raise PrimitiveError(f"{source}: {f}: unknown keys {sorted(unknown)} (units: t_s, "
                                 "a_rad or a_deg, D_m)")
    t_arr = np.array(t)
    if t_arr[0] != 0.0 or np.any(np.diff(t_arr) <= 0):
        raise PrimitiveError(f"{source}: waypoint t_s must start at 0 and increase strictly (s)")
    path = ShapePath(t_arr, np.array(a), np.array(D))
    if vals["start_s"] + path.duration > vals["trial_s"]:
        raise PrimitiveError(
            f"{source}: start_s + motion ({vals['start_s'] + path.duration:g} s) is longer "
            f"than trial_s ({vals['trial_s']:g} s)"
        )
    if vals["tare_s"] > vals["rest_s"]:
        raise PrimitiveError(f"{source}: tare_s must not exceed rest_s (s)")
    return Primitive(
        name=str(doc.get("name", Path(source).stem)),
        path=path,
        trials_per_direction=n,
        directions=tuple(dirs),
        source=source,
        text=text,
        **vals,
    )


def load_primitive(path: str | Path) -> Primitive:
    return parse_primitive(read_file(path, "primitive file", PrimitiveError), str(path))


def example_primitive_path(name: str = "thesis_a_sweep") -> Path:
    """A primitive shipped with the package (thesis_a_sweep, d_sweep, combined, ...)."""
    return Path(str(resources.files("amoebot.sysid_rig").joinpath(f"primitives/{name}.toml")))


def check_feasible(prim: Primitive, robot: Robot, model: Any) -> None:
    """Every planned shape must be a solvable fin and within the actuators' speed limits."""
    t = prim.sample_times()
    for d in prim.directions:
        r, rd, _ = prim.trial_shape(d, t)
        ok = np.asarray(model.feasible(r))
        if not ok.all():
            i = int(np.flatnonzero(~ok)[0])
            raise PrimitiveError(
                f"{prim.source}: direction {d}: shape a = {r[i, 0]:.4f} rad, D = {r[i, 2]:.4f} m "
                f"at t = {t[i]:.3f} s is not a feasible fin (tape {robot.tape_length_m} m)"
            )
        vmax = np.abs(rd[:, [0, 2]]).max(axis=0)
        lim = robot.shape_speed_max[[0, 2]]
        for q, v, lm, unit in zip(("a", "D"), vmax, lim, ("rad/s", "m/s"), strict=True):
            if v > lm * (1 + 1e-9):
                raise PrimitiveError(
                    f"{prim.source}: peak {q} speed {v:.4g} {unit} exceeds the robot's limit "
                    f"{lm:.4g} {unit}: lengthen the waypoint times"
                )
