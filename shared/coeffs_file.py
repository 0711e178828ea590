"""The coefficients file: fitted tape coefficients, their uncertainty and the fit's quality.

Written by ``amoebot rig fit``, read by ``amoebot gaits build --coeffs FILE``. JSON, readable
without this package (see docs/rig.md and /work/briefs/formats.md)::

    {"format": "amoebot-coefficients", "version": 1, "model": "mass_quadratic" | "linear",
     "coefficients": {"rho_m_x": {"value": v, "unit": "kg/m", "std": s, "ci95": [lo, hi]},
                      ... all six names of COEFF_NAMES ...},
     "quality": {...}, "session_sha256": "...", "software": "amoebot x.y.z", "created": "..."}

Units (SI, exact strings): rho_m_* in ``kg/m``, rho_l_* in ``N*s/m^2``, rho_q_* in
``N*s^2/m^3``. A wrong unit, a missing field, a non-finite or negative value is a
:class:`FileFormatError` naming the file and the field.
"""

from __future__ import annotations

import math
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from amoebot import __version__
from amoebot.shared.errors import FileFormatError
from amoebot.shared.fileio import read_json_object, write_json
from amoebot.shared.robot import COEFF_NAMES, COEFF_UNITS, Coefficients

FORMAT = "amoebot-coefficients"
VERSION = 1
MODELS = ("mass_quadratic", "linear")
UNITS: dict[str, str] = dict(zip(COEFF_NAMES, COEFF_UNITS, strict=True))


def _per_name(src: Any, what: str) -> dict[str, Any]:
    """Accept a dict keyed by coefficient name or a sequence in COEFF_NAMES order."""
    if src is None:
        return {}
    if isinstance(src, dict):
        unknown = set(src) - set(COEFF_NAMES)
        if unknown:
            raise ValueError(f"{what}: unknown coefficient names {sorted(unknown)}")
        return dict(src)
    arr = np.asarray(src, dtype=float)
    if arr.shape[0] != len(COEFF_NAMES):
        raise ValueError(f"{what}: expected {len(COEFF_NAMES)} entries, got {arr.shape}")
    return {n: arr[i].tolist() for i, n in enumerate(COEFF_NAMES)}


def write_coefficients(
    path: str | Path, coeffs: Coefficients, meta: dict[str, Any] | None = None
) -> Path:
    """Write a coefficients file atomically (temp file + os.replace).

    ``meta`` may hold: ``model`` ("mass_quadratic" default, or "linear"), ``std`` and
    ``ci95`` (dict by name or arrays in COEFF_NAMES order, SI), ``quality`` (dict),
    ``session_sha256``, ``created`` (ISO 8601; default now) and any further JSON-able keys,
    which are stored as they are.
    """
    meta = dict(meta or {})
    model = meta.pop("model", "mass_quadratic")
    if model not in MODELS:
        raise FileFormatError(f"{path}: model must be one of {MODELS}, got {model!r}")
    std = _per_name(meta.pop("std", None), "std")
    ci95 = _per_name(meta.pop("ci95", None), "ci95")
    values = coeffs.as_dict()
    entries = {}
    for name in COEFF_NAMES:
        v = float(values[name])
        if not math.isfinite(v) or v < 0:
            raise FileFormatError(
                f"{path}: coefficients.{name} must be finite and >= 0 {UNITS[name]}, got {v}"
            )
        entries[name] = {
            "value": v,
            "unit": UNITS[name],
            "std": std.get(name),
            "ci95": ci95.get(name),
        }
    doc = {
        "format": FORMAT,
        "version": VERSION,
        "model": model,
        "coefficients": entries,
        "quality": meta.pop("quality", {}),
        "session_sha256": meta.pop("session_sha256", None),
        "software": meta.pop("software", f"amoebot {__version__}"),
        "created": meta.pop("created", datetime.now(UTC).isoformat(timespec="seconds")),
    }
    doc.update(meta)
    return write_json(path, doc, indent=2)


def _number(src: str, field: str, x: Any, unit: str, *, allow_none: bool = False) -> Any:
    if x is None and allow_none:
        return None
    if isinstance(x, bool) or not isinstance(x, int | float) or not math.isfinite(x):
        raise FileFormatError(f"{src}: {field} must be a finite number in {unit}, got {x!r}")
    return float(x)


def read_coefficients(path: str | Path) -> tuple[Coefficients, dict[str, Any]]:
    """Read and validate a coefficients file -> (Coefficients in SI, meta).

    ``meta`` has ``model``, ``std`` and ``ci95`` (dicts by name, None where absent),
    ``quality``, ``session_sha256``, ``software``, ``created`` and any extra keys.
    """
    src = str(path)
    doc = read_json_object(path, "coefficients file")
    if doc.get("format") != FORMAT:
        raise FileFormatError(f"{src}: format must be {FORMAT!r}, got {doc.get('format')!r}")
    if doc.get("version") != VERSION:
        raise FileFormatError(
            f"{src}: version {doc.get('version')!r} is not supported (this reader: {VERSION})"
        )
    model = doc.get("model")
    if model not in MODELS:
        raise FileFormatError(f"{src}: model must be one of {list(MODELS)}, got {model!r}")
    table = doc.get("coefficients")
    if not isinstance(table, dict):
        raise FileFormatError(f"{src}: missing field 'coefficients' (an object)")
    unknown = sorted(set(table) - set(COEFF_NAMES))
    if unknown:
        raise FileFormatError(f"{src}: coefficients: unknown names {unknown}")
    values, std, ci95 = [], {}, {}
    for name in COEFF_NAMES:
        field = f"coefficients.{name}"
        entry = table.get(name)
        if not isinstance(entry, dict):
            raise FileFormatError(f"{src}: missing field {field} (in {UNITS[name]})")
        if "value" not in entry:
            raise FileFormatError(f"{src}: missing field {field}.value (in {UNITS[name]})")
        if entry.get("unit") != UNITS[name]:
            raise FileFormatError(
                f"{src}: {field}.unit must be {UNITS[name]!r}, got {entry.get('unit')!r}"
            )
        v = _number(src, f"{field}.value", entry["value"], UNITS[name])
        if v < 0:
            raise FileFormatError(f"{src}: {field}.value must be >= 0 {UNITS[name]}, got {v}")
        values.append(v)
        std[name] = _number(src, f"{field}.std", entry.get("std"), UNITS[name], allow_none=True)
        ci = entry.get("ci95")
        if ci is not None:
            if not isinstance(ci, list) or len(ci) != 2:
                raise FileFormatError(f"{src}: {field}.ci95 must be [lo, hi] in {UNITS[name]}")
            ci = [_number(src, f"{field}.ci95", c, UNITS[name]) for c in ci]
        ci95[name] = ci
    meta = {k: v for k, v in doc.items() if k not in ("format", "version", "coefficients")}
    meta["std"] = std
    meta["ci95"] = ci95
    meta.setdefault("quality", {})
    return Coefficients(*values), meta
