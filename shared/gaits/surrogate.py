"""Fast stand-in for the linear-drag model during the kinematic optimisation.

The AmoeBot's linear drag matrix is separable: the left fin depends only on (a_L, D), the
right fin only on (a_R, D), the floats on nothing (hydro.py: D = Σ_i J_iᵀ d_L,i J_i over
each part's elements). So we sample each fin's 6x6 matrix from the real model
(``AmoebotModel(parts=("left_fin",))`` etc.) on an (a, D) grid once and interpolate it
with bicubic splines; the motility map A = -D_gg⁻¹ D_gr and the drag metric
G = [A; I]ᵀ D [A; I] (PHYSICS.md §6) then cost a few vectorised 3x3 solves instead of the
element pullback. tests/gaits check it against the model directly; the build re-evaluates
every optimised gait with the model itself.

Units: shapes (rad, rad, m); D entries in N s/m, N s, N s m (SI pullback units).
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import RectBivariateSpline

from amoebot.shared.hydro import AmoebotModel
from amoebot.shared.robot import Coefficients, Robot


class LinearDragSurrogate:
    """Interpolated linear drag matrix D(r), motility map A(r) and metric G(r)."""

    def __init__(self, robot: Robot, coeffs: Coefficients | None = None, n: int = 41) -> None:
        coeffs = coeffs if coeffs is not None else robot.coeffs("linear")
        self.r_min, self.r_max = robot.r_min.copy(), robot.r_max.copy()
        a = np.linspace(robot.r_min[0], robot.r_max[0], n)
        D = np.linspace(robot.r_min[2], robot.r_max[2], n)
        A, DD = np.meshgrid(a, D, indexing="ij")
        mid = 0.5 * (robot.r_min[1] + robot.r_max[1])
        self._splines: list[list[tuple[int, int, RectBivariateSpline]]] = []
        for col, part in ((0, "left_fin"), (1, "right_fin")):
            r = np.stack([A, A, DD], axis=-1)
            r[..., 1 - col] = mid  # the other servo does not affect this fin
            Dm = AmoebotModel(robot, coeffs, parts=(part,)).linear_drag_matrix(r)
            entries = []
            for i in range(6):
                for j in range(i, 6):  # D is symmetric: interpolate the upper triangle
                    vals = Dm[..., i, j]
                    if np.max(np.abs(vals)) > 0:
                        entries.append((i, j, RectBivariateSpline(a, D, vals, kx=3, ky=3)))
            self._splines.append(entries)
        zero = np.zeros((1, 3)) + 0.5 * (robot.r_min + robot.r_max)
        self._floats = AmoebotModel(robot, coeffs, parts=("floats",)).linear_drag_matrix(zero)[0]

    def linear_drag_matrix(self, r: np.ndarray) -> np.ndarray:
        r = np.clip(np.asarray(r, float), self.r_min, self.r_max)
        lead = r.shape[:-1]
        flat = r.reshape(-1, 3)
        out = np.broadcast_to(self._floats, (flat.shape[0], 6, 6)).copy()
        for col, entries in enumerate(self._splines):
            for i, j, sp in entries:
                val = sp.ev(flat[:, col], flat[:, 2])
                out[:, i, j] += val
                if i != j:
                    out[:, j, i] += val
        return out.reshape(*lead, 6, 6)

    def motility_and_metric(self, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(A (..., 3, 3), G (..., 3, 3)) at shapes r (..., 3)."""
        Dm = self.linear_drag_matrix(r)
        A = -np.linalg.solve(Dm[..., :3, :3], Dm[..., :3, 3:])
        T = np.concatenate([A, np.broadcast_to(np.eye(3), A.shape)], axis=-2)
        return A, np.swapaxes(T, -1, -2) @ Dm @ T


def model_motility(model: AmoebotModel):
    """The same interface straight from the model (slow, exact): r -> (A, G)."""

    def fn(r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        J = model.jacobians(r)
        return model.motility_map(r, J=J), model.drag_metric(r, J=J)

    return fn
