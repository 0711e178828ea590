"""Fast stand-in for the linear-drag model during the kinematic optimisation.

The AmoeBot's linear drag matrix is separable: the left fin depends only on (a_L, D), the
right fin only on (a_R, D), the floats on nothing (hydro.py: D = Σ_i J_iᵀ d_L,i J_i over
each part's elements). So we sample each fin's 6x6 matrix from the real model
(``AmoebotModel(parts=("left_fin",))`` etc.) on an (a, D) grid once and interpolate it
by bicubic convolution; the motility map A = -D_gg⁻¹ D_gr and the drag metric
G = [A; I]ᵀ D [A; I] (PHYSICS.md §6) then cost a few vectorised 3x3 solves instead of the
element pullback. tests/gaits check it against the model directly; the build re-evaluates
every optimised gait with the model itself.

Units: shapes (rad, rad, m); D entries in N s/m, N s, N s m (SI pullback units).
"""

from __future__ import annotations

import numpy as np

from amoebot.shared.hydro import AmoebotModel
from amoebot.shared.robot import Coefficients, Robot


def _catmull_rom(t: np.ndarray) -> np.ndarray:
    """Cubic-convolution weights (Keys, a = -1/2) of the 4 nodes around t in [0, 1): (N, 4)."""
    t2, t3 = t * t, t * t * t
    return 0.5 * np.stack([-t3 + 2 * t2 - t, 3 * t3 - 5 * t2 + 2, -3 * t3 + 4 * t2 + t,
                           t3 - t2], axis=-1)


class LinearDragSurrogate:
    """Interpolated linear drag matrix D(r), motility map A(r) and metric G(r).

    Each fin's upper-triangle entries are sampled on an n x n grid over (a, D) and
    interpolated by C¹ bicubic convolution, all entries in one vectorised gather.
    """

    def __init__(self, robot: Robot, coeffs: Coefficients | None = None, n: int = 61) -> None:
        coeffs = coeffs if coeffs is not None else robot.coeffs("linear")
        self.r_min, self.r_max = robot.r_min.copy(), robot.r_max.copy()
        self.n = int(n)
        a = np.linspace(robot.r_min[0], robot.r_max[0], n)
        D = np.linspace(robot.r_min[2], robot.r_max[2], n)
        A, DD = np.meshgrid(a, D, indexing="ij")
        mid = 0.5 * (robot.r_min[1] + robot.r_max[1])
        iu, ju = np.triu_indices(6)
        self._iu, self._ju = iu, ju
        self._tables = []
        for col, part in ((0, "left_fin"), (1, "right_fin")):
            r = np.stack([A, A, DD], axis=-1)
            r[..., 1 - col] = mid  # the other servo does not affect this fin
            Dm = AmoebotModel(robot, coeffs, parts=(part,)).linear_drag_matrix(r)
            V = Dm[..., iu, ju]                                      # (n, n, 21)
            # one node of linear extrapolation on each side for the 4-point stencil
            V = np.concatenate([2 * V[:1] - V[1:2], V, 2 * V[-1:] - V[-2:-1]], axis=0)
            V = np.concatenate([2 * V[:, :1] - V[:, 1:2], V, 2 * V[:, -1:] - V[:, -2:-1]],
                               axis=1)
            self._tables.append(V)
        zero = np.zeros((1, 3)) + 0.5 * (robot.r_min + robot.r_max)
        self._floats = AmoebotModel(robot, coeffs, parts=("floats",)).linear_drag_matrix(zero)[0]

    def _interp(self, V: np.ndarray, a: np.ndarray, D: np.ndarray) -> np.ndarray:
        n = self.n
        u = (a - self.r_min[0]) / (self.r_max[0] - self.r_min[0]) * (n - 1)
        w = (D - self.r_min[2]) / (self.r_max[2] - self.r_min[2]) * (n - 1)
        iu = np.clip(np.floor(u).astype(np.int64), 0, n - 2)
        iw = np.clip(np.floor(w).astype(np.int64), 0, n - 2)
        wu, ww = _catmull_rom(u - iu), _catmull_rom(w - iw)
        # padded index of node i-1 is i, so the stencil i-1..i+2 is iu + 0..3
        k = np.arange(4)
        block = V[(iu[:, None] + k)[:, :, None], (iw[:, None] + k)[:, None, :]]   # (N,4,4,21)
        wgt = (wu[:, :, None] * ww[:, None, :]).reshape(-1, 1, 16)
        return (wgt @ block.reshape(-1, 16, block.shape[-1]))[:, 0]

    def linear_drag_matrix(self, r: np.ndarray) -> np.ndarray:
        r = np.clip(np.asarray(r, float), self.r_min, self.r_max)
        lead = r.shape[:-1]
        flat = r.reshape(-1, 3)
        upper = sum(self._interp(V, flat[:, col], flat[:, 2])
                    for col, V in enumerate(self._tables))
        out = np.empty((flat.shape[0], 6, 6))
        out[:, self._iu, self._ju] = upper
        out[:, self._ju, self._iu] = upper
        return (out + self._floats).reshape(*lead, 6, 6)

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
