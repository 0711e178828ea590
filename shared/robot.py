"""The robot description: load, validate and convert `robot.toml` (all SI inside).

Every numeric key carries its unit as a suffix (``tape_length_m``). The loader checks
every field against the schema below and raises :class:`DescriptionError` naming the
file, the key and the expected unit, so a typo never becomes a silently wrong robot.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from amoebot.shared.errors import DescriptionError
from amoebot.shared.fileio import read_file

COEFF_NAMES = ("rho_m_x", "rho_m_y", "rho_l_x", "rho_l_y", "rho_q_x", "rho_q_y")
COEFF_UNITS = ("kg/m", "kg/m", "N*s/m^2", "N*s/m^2", "N*s^2/m^3", "N*s^2/m^3")
_COEFF_KEYS = (
    "rho_m_x_kg_per_m",
    "rho_m_y_kg_per_m",
    "rho_l_x_N_s_per_m2",
    "rho_l_y_N_s_per_m2",
    "rho_q_x_N_s2_per_m3",
    "rho_q_y_N_s2_per_m3",
)

# Unit suffixes the description may use, with their printed unit.
UNIT_SUFFIXES = {
    "_m": "m",
    "_rad": "rad",
    "_rad_per_s": "rad/s",
    "_m_per_s": "m/s",
    "_kg": "kg",
    "_kg_m2": "kg*m^2",
    "_kg_per_m": "kg/m",
    "_N_s_per_m2": "N*s/m^2",
    "_N_s2_per_m3": "N*s^2/m^3",
    "_counts": "counts",
    "_us": "us",
}

# (table, key) -> kind. "pos" = positive float, "nonneg" = >= 0 float, "int+" = positive
# int, "int" = int, "dir" = +1/-1, "float" = any finite float.
_SCHEMA: dict[str, dict[str, str]] = {
    "fin": {
        "tape_length_m": "pos",
        "bend_radius_m": "pos",
        "root_x_m": "float",
        "root_y_m": "nonneg",
        "elements": "int+",
    },
    "floats": {
        "semi_axis_x_m": "pos",
        "semi_axis_y_m": "pos",
        "channel_half_width_m": "nonneg",
        "cut_x_m": "pos",
        "elements": "int+",
    },
    "body": {"mass_kg": "nonneg", "yaw_inertia_kg_m2": "nonneg"},
    "shape_limits": {
        "a_min_rad": "float",
        "a_max_rad": "float",
        "D_min_m": "pos",
        "D_max_m": "pos",
    },
    "speed_limits": {"servo_rad_per_s": "pos", "actuator_m_per_s": "pos"},
    "servo.left": {
        "id": "int",
        "counts_per_rev": "int+",
        "zero_counts": "int",
        "direction": "dir",
        "min_counts": "int",
        "max_counts": "int",
    },
    "servo.right": {
        "id": "int",
        "counts_per_rev": "int+",
        "zero_counts": "int",
        "direction": "dir",
        "min_counts": "int",
        "max_counts": "int",
    },
    "actuator": {
        "D_zero_m": "pos",
        "stroke_m": "pos",
        "command_max": "int+",
        "pulse_min_us": "int+",
        "pulse_max_us": "int+",
    },
}


@dataclass(frozen=True)
class Coefficients:
    """The six tape coefficients in SI (kg/m, N s/m^2, N s^2/m^3)."""

    rho_m_x: float = 0.0
    rho_m_y: float = 0.0
    rho_l_x: float = 0.0
    rho_l_y: float = 0.0
    rho_q_x: float = 0.0
    rho_q_y: float = 0.0

    def as_array(self) -> np.ndarray:
        return np.array([getattr(self, n) for n in COEFF_NAMES], dtype=float)

    @classmethod
    def from_array(cls, values: Any) -> Coefficients:
        v = np.asarray(values, dtype=float).reshape(6)
        return cls(*(float(x) for x in v))

    def as_dict(self) -> dict[str, float]:
        return {n: getattr(self, n) for n in COEFF_NAMES}


@dataclass(frozen=True)
class ServoCalibration:
    """counts = zero_counts + direction * a * counts_per_rev / (2 pi)."""

    id: int
    counts_per_rev: int
    zero_counts: int
    direction: int
    min_counts: int
    max_counts: int

    @property
    def counts_per_rad(self) -> float:
        return self.counts_per_rev / (2.0 * math.pi)

    def to_counts(self, a_rad: Any) -> np.ndarray:
        return self.zero_counts + self.direction * np.asarray(a_rad) * self.counts_per_rad

    def to_rad(self, counts: Any) -> np.ndarray:
        return (np.asarray(counts, dtype=float) - self.zero_counts) / (
            self.direction * self.counts_per_rad
        )


@dataclass(frozen=True)
class ActuatorMapping:
    """Linear actuator: command 0..command_max <-> D, and the RC pulse width."""

    D_zero_m: float
    stroke_m: float
    command_max: int
    pulse_min_us: int
    pulse_max_us: int

    def to_command(self, D_m: Any) -> np.ndarray:
        return (np.asarray(D_m) - self.D_zero_m) / self.stroke_m * self.command_max

    def to_D(self, command: Any) -> np.ndarray:
        return self.D_zero_m + np.asarray(command, dtype=float) / self.command_max * self.stroke_m

    def to_pulse_us(self, command: Any) -> np.ndarray:
        span = self.pulse_max_us - self.pulse_min_us
        return self.pulse_min_us + np.asarray(command, dtype=float) / self.command_max * span


@dataclass(frozen=True)
class Robot:
    """The validated robot description, SI throughout."""

    source: str
    name: str
    tape_length_m: float
    bend_radius_m: float
    fin_root_m: tuple[float, float]
    fin_elements: int
    float_semi_axes_m: tuple[float, float]
    float_channel_half_width_m: float
    float_cut_x_m: float
    float_elements: int
    body_mass_kg: float
    body_yaw_inertia_kg_m2: float
    r_min: np.ndarray = field(repr=False)
    r_max: np.ndarray = field(repr=False)
    shape_speed_max: np.ndarray = field(repr=False)
    servo_left: ServoCalibration = field(repr=False)
    servo_right: ServoCalibration = field(repr=False)
    actuator: ActuatorMapping = field(repr=False)
    coefficients: dict[str, Coefficients] = field(repr=False)
    raw: dict[str, Any] = field(repr=False)

    def coeffs(self, model: str = "mass_quadratic") -> Coefficients:
        try:
            return self.coefficients[model]
        except KeyError:
            known = ", ".join(sorted(self.coefficients))
            raise DescriptionError(
                f"{self.source}: no coefficient set [coefficients.{model}] (have: {known})"
            ) from None

    def normalise(self, r: Any) -> np.ndarray:
        """Shape -> normalised shape r_hat in [0, 1]^3 (thesis 4.62)."""
        return (np.asarray(r) - self.r_min) / (self.r_max - self.r_min)

    def denormalise(self, r_hat: Any) -> np.ndarray:
        return self.r_min + np.asarray(r_hat) * (self.r_max - self.r_min)

    def shape_to_commands(self, r: Any) -> np.ndarray:
        """Shape (..., 3) -> (left counts, right counts, actuator command), floats."""
        r = np.asarray(r, dtype=float)
        return np.stack(
            [
                self.servo_left.to_counts(r[..., 0]),
                self.servo_right.to_counts(r[..., 1]),
                self.actuator.to_command(r[..., 2]),
            ],
            axis=-1,
        )

    def commands_to_shape(self, c: Any) -> np.ndarray:
        c = np.asarray(c, dtype=float)
        return np.stack(
            [
                self.servo_left.to_rad(c[..., 0]),
                self.servo_right.to_rad(c[..., 1]),
                self.actuator.to_D(c[..., 2]),
            ],
            axis=-1,
        )


def default_robot_path() -> Path:
    return Path(str(resources.files("amoebot.shared").joinpath("robot.toml")))


def _unit_of(key: str) -> str | None:
    best = None
    for suffix, unit in UNIT_SUFFIXES.items():
        if key.endswith(suffix) and (best is None or len(suffix) > len(best[0])):
            best = (suffix, unit)
    return best[1] if best else None


def _check_value(src: str, path: str, kind: str, value: Any) -> Any:
    unit = _unit_of(path.rsplit(".", 1)[-1])
    unit_txt = f" in {unit}" if unit else ""
    if kind.startswith("int") or kind == "dir":
        if isinstance(value, bool) or not isinstance(value, int):
            raise DescriptionError(
                f"{src}: {path} must be an integer{unit_txt}, got {value!r}"
            )
        if kind == "int+" and value <= 0:
            raise DescriptionError(f"{src}: {path} must be positive, got {value}")
        if kind == "dir" and value not in (1, -1):
            raise DescriptionError(f"{src}: {path} must be +1 or -1, got {value}")
        return value
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise DescriptionError(f"{src}: {path} must be a number{unit_txt}, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise DescriptionError(f"{src}: {path} must be finite{unit_txt}, got {value}")
    if kind == "pos" and value <= 0:
        raise DescriptionError(f"{src}: {path} must be positive{unit_txt}, got {value}")
    if kind == "nonneg" and value < 0:
        raise DescriptionError(f"{src}: {path} must not be negative{unit_txt}, got {value}")
    return value


def _table(src: str, data: dict[str, Any], dotted: str) -> dict[str, Any]:
    node: Any = data
    for part in dotted.split("."):
        if not isinstance(node, dict) or part not in node:
            raise DescriptionError(f"{src}: missing table [{dotted}]")
        node = node[part]
    if not isinstance(node, dict):
        raise DescriptionError(f"{src}: [{dotted}] must be a table")
    return node


def _unknown_key_error(src: str, table: str, key: str, expected: dict[str, str]) -> None:
    stem = key.split("_")[0]
    hint = [k for k in expected if k.split("_")[0] == stem]
    unit = key[len(hint[0].rsplit("_", 1)[0]) :] if hint else ""
    if hint and _unit_of(key) is None:
        raise DescriptionError(
            f"{src}: [{table}] {key}: unit suffix {unit!r} is not accepted; expected "
            f"{table}.{hint[0]} in {_unit_of(hint[0])}"
        )
    raise DescriptionError(f"{src}: [{table}] unknown key {key!r}")


def _validated_tables(src: str, data: dict[str, Any]) -> dict[str, dict[str, Any]]:
    out: dict[str, dict[str, Any]] = {}
    for table, keys in _SCHEMA.items():
        t = _table(src, data, table)
        for key in t:
            if key not in keys and not isinstance(t[key], dict):
                _unknown_key_error(src, table, key, keys)
        vals = {}
        for key, kind in keys.items():
            if key not in t:
                unit = _unit_of(key)
                raise DescriptionError(
                    f"{src}: missing {table}.{key}" + (f" (in {unit})" if unit else "")
                )
            vals[key] = _check_value(src, f"{table}.{key}", kind, t[key])
        out[table] = vals
    return out


def _coefficient_sets(src: str, data: dict[str, Any]) -> dict[str, Coefficients]:
    sets = _table(src, data, "coefficients")
    out: dict[str, Coefficients] = {}
    schema = dict.fromkeys(_COEFF_KEYS, "nonneg")
    for name, t in sets.items():
        if not isinstance(t, dict):
            raise DescriptionError(f"{src}: [coefficients.{name}] must be a table")
        for key in t:
            if key not in schema:
                _unknown_key_error(src, f"coefficients.{name}", key, schema)
        vals = []
        for key in _COEFF_KEYS:
            if key not in t:
                raise DescriptionError(
                    f"{src}: missing coefficients.{name}.{key} (in {_unit_of(key)})"
                )
            vals.append(_check_value(src, f"coefficients.{name}.{key}", "nonneg", t[key]))
        out[name] = Coefficients(*vals)
    for needed in ("mass_quadratic", "linear"):
        if needed not in out:
            raise DescriptionError(f"{src}: missing table [coefficients.{needed}]")
    return out


def _check_consistency(src: str, t: dict[str, dict[str, Any]], robot: Robot) -> None:
    lim = t["shape_limits"]
    if not lim["a_min_rad"] < lim["a_max_rad"]:
        raise DescriptionError(
            f"{src}: shape_limits.a_min_rad ({lim['a_min_rad']}) must be below "
            f"a_max_rad ({lim['a_max_rad']}) (rad)"
        )
    if not lim["D_min_m"] < lim["D_max_m"]:
        raise DescriptionError(
            f"{src}: shape_limits.D_min_m ({lim['D_min_m']}) must be below "
            f"D_max_m ({lim['D_max_m']}) (m)"
        )
    if not (0 < lim["a_min_rad"] and lim["a_max_rad"] < math.pi):
        raise DescriptionError(f"{src}: shape_limits a must lie inside (0, pi) rad")
    if lim["D_max_m"] >= t["fin"]["tape_length_m"]:
        raise DescriptionError(
            f"{src}: shape_limits.D_max_m ({lim['D_max_m']} m) must be shorter than the "
            f"tape, fin.tape_length_m ({t['fin']['tape_length_m']} m)"
        )
    for side in ("left", "right"):
        s = t[f"servo.{side}"]
        if not s["min_counts"] < s["max_counts"]:
            raise DescriptionError(
                f"{src}: servo.{side}.min_counts ({s['min_counts']}) must be below "
                f"max_counts ({s['max_counts']}) (counts)"
            )
        cal: ServoCalibration = getattr(robot, f"servo_{side}")
        ends = cal.to_counts(np.array([lim["a_min_rad"], lim["a_max_rad"]]))
        if ends.min() < s["min_counts"] - 0.5 or ends.max() > s["max_counts"] + 0.5:
            raise DescriptionError(
                f"{src}: shape_limits a = {lim['a_min_rad']}..{lim['a_max_rad']} rad maps to "
                f"{ends.min():.0f}..{ends.max():.0f} counts on the {side} servo, outside "
                f"servo.{side}.min_counts..max_counts = {s['min_counts']}..{s['max_counts']}"
            )
    act = t["actuator"]
    if not act["pulse_min_us"] < act["pulse_max_us"]:
        raise DescriptionError(f"{src}: actuator.pulse_min_us must be below pulse_max_us (us)")
    lo, hi = robot.actuator.to_command(np.array([lim["D_min_m"], lim["D_max_m"]]))
    if lo < -1e-9 or hi > act["command_max"] + 1e-9:
        raise DescriptionError(
            f"{src}: shape_limits.D_min_m..D_max_m = {lim['D_min_m']}..{lim['D_max_m']} m "
            f"is outside the actuator's reach actuator.D_zero_m + [0, stroke_m] = "
            f"{act['D_zero_m']}..{act['D_zero_m'] + act['stroke_m']} m"
        )
    fl = t["floats"]
    if fl["channel_half_width_m"] >= fl["semi_axis_y_m"]:
        raise DescriptionError(
            f"{src}: floats.channel_half_width_m must be below floats.semi_axis_y_m (m)"
        )
    if fl["cut_x_m"] > fl["semi_axis_x_m"]:
        raise DescriptionError(f"{src}: floats.cut_x_m must not exceed floats.semi_axis_x_m (m)")


def load_robot(path: str | Path | None = None) -> Robot:
    """Load and validate a robot description (default: the one shipped in the package)."""
    p = Path(path) if path is not None else default_robot_path()
    src = str(p)
    text = read_file(p, "robot description", DescriptionError)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise DescriptionError(f"{src}: not valid TOML: {exc}") from None
    if data.get("schema") != 1:
        raise DescriptionError(f"{src}: schema must be 1, got {data.get('schema')!r}")
    t = _validated_tables(src, data)
    lim, spd = t["shape_limits"], t["speed_limits"]
    robot = Robot(
        source=src,
        name=str(data.get("name", "AmoeBot")),
        tape_length_m=t["fin"]["tape_length_m"],
        bend_radius_m=t["fin"]["bend_radius_m"],
        fin_root_m=(t["fin"]["root_x_m"], t["fin"]["root_y_m"]),
        fin_elements=t["fin"]["elements"],
        float_semi_axes_m=(t["floats"]["semi_axis_x_m"], t["floats"]["semi_axis_y_m"]),
        float_channel_half_width_m=t["floats"]["channel_half_width_m"],
        float_cut_x_m=t["floats"]["cut_x_m"],
        float_elements=t["floats"]["elements"],
        body_mass_kg=t["body"]["mass_kg"],
        body_yaw_inertia_kg_m2=t["body"]["yaw_inertia_kg_m2"],
        r_min=np.array([lim["a_min_rad"], lim["a_min_rad"], lim["D_min_m"]]),
        r_max=np.array([lim["a_max_rad"], lim["a_max_rad"], lim["D_max_m"]]),
        shape_speed_max=np.array(
            [spd["servo_rad_per_s"], spd["servo_rad_per_s"], spd["actuator_m_per_s"]]
        ),
        servo_left=ServoCalibration(**t["servo.left"]),
        servo_right=ServoCalibration(**t["servo.right"]),
        actuator=ActuatorMapping(**t["actuator"]),
        coefficients=_coefficient_sets(src, data),
        raw=data,
    )
    _check_consistency(src, t, robot)
    return robot


def description_rows(robot: Robot) -> list[tuple[str, str, str]]:
    """(key, value, unit) rows of the whole description, for `amoebot model show`."""
    rows: list[tuple[str, str, str]] = []

    def walk(prefix: str, node: dict[str, Any]) -> None:
        for key, value in node.items():
            path = f"{prefix}.{key}" if prefix else key
            if isinstance(value, dict):
                walk(path, value)
            else:
                rows.append((path, str(value), _unit_of(key) or ""))

    walk("", robot.raw)
    return rows
