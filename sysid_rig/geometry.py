"""Rig geometry: how the fin sits on the load cell (recorded in every session, used by the fit).

The model's body frame for the rig is the load cell's mounting frame: origin at the load
cell's centre, x along the fin's spine toward the rear connection's opposite ("front", as
on the robot), y toward the side the (left) fin bulges. The fin's front connection is at
``fin_root_m`` in that frame. Which sensor channel reads the model's thrust (body x),
lateral force (body y) and yaw torque (z), and with which sign, is the mounting:

    sensor[thrust_axis] = thrust_sign * F_x,  sensor[lateral_axis] = lateral_sign * F_y,
    sensor[torque_axis] = torque_sign * tau_z

where (F_x, F_y, tau_z) is the force the base exerts on the fin (``constraint_force``).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from amoebot.shared.errors import FileFormatError

CHANNELS = ("Fx", "Fy", "Fz", "Tx", "Ty", "Tz")
BODY_ROWS = ("thrust", "lateral", "torque")


@dataclass(frozen=True)
class RigGeometry:
    fin: str = "left"
    fin_root_m: tuple[float, float] = (0.0, 0.0)
    thrust_axis: str = "Fx"
    thrust_sign: int = 1
    lateral_axis: str = "Fy"
    lateral_sign: int = 1
    torque_axis: str = "Tz"
    torque_sign: int = 1

    def axes(self) -> list[int]:
        return [CHANNELS.index(getattr(self, f"{row}_axis")) for row in BODY_ROWS]

    def signs(self) -> np.ndarray:
        return np.array([getattr(self, f"{row}_sign") for row in BODY_ROWS], dtype=float)

    def body_to_sensor(self, f_body: np.ndarray) -> np.ndarray:
        """(n, 3) body-frame (F_x, F_y, tau_z) -> (n, 6) sensor channels (others zero)."""
        f_body = np.asarray(f_body, dtype=float)
        out = np.zeros((*f_body.shape[:-1], 6))
        out[..., self.axes()] = f_body * self.signs()
        return out

    def sensor_to_body(self, ft: np.ndarray) -> np.ndarray:
        """(n, 6) sensor channels -> (n, 3) (thrust, lateral, torque) in the model's frame."""
        return np.asarray(ft, dtype=float)[..., self.axes()] * self.signs()

    def as_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["fin_root_m"] = list(self.fin_root_m)
        d["frame"] = (
            "origin at the load cell centre; x toward the fin's front, y toward its bulge; "
            "sensor[axis] = sign * (force the base exerts on the fin)"
        )
        d["units"] = {"fin_root_m": "m", "forces": "N", "torque": "N*m"}
        return d

    @classmethod
    def from_dict(cls, d: Any, src: str = "rig") -> RigGeometry:
        if not isinstance(d, dict):
            raise FileFormatError(f"{src}: rig geometry must be an object")
        kw: dict[str, Any] = {}
        for row in BODY_ROWS:
            for suffix in ("axis", "sign"):
                key = f"{row}_{suffix}"
                if key not in d:
                    raise FileFormatError(f"{src}: missing field rig.{key}")
                kw[key] = d[key]
            if kw[f"{row}_axis"] not in CHANNELS:
                raise FileFormatError(f"{src}: rig.{row}_axis must be one of {CHANNELS}")
            if kw[f"{row}_sign"] not in (1, -1):
                raise FileFormatError(f"{src}: rig.{row}_sign must be +1 or -1")
        root = d.get("fin_root_m")
        if (
            not isinstance(root, list | tuple)
            or len(root) != 2
            or not all(isinstance(v, int | float) and np.isfinite(v) for v in root)
        ):
            raise FileFormatError(f"{src}: rig.fin_root_m must be [x, y] in m, got {root!r}")
        if d.get("fin", "left") != "left":
            raise FileFormatError(f"{src}: rig.fin must be 'left' (the one-fin rig model)")
        return cls(fin="left", fin_root_m=(float(root[0]), float(root[1])), **kw)
