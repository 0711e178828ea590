"""Online coefficient estimation (thesis 4.45–4.48) and a residual monitor for sudden changes.

Each observation row ``f = R rho`` (4.45) is a hyperplane in coefficient space. The thesis'
iterative estimator projects the estimate onto it,

    rho_{k+1} = rho_k - (R rho_k - f) / |R|^2 R^T                      (4.46, 4.47)

then clamps negative coefficients to zero and re-projects using only the positive ones
(4.48). :func:`project` is exactly that. :class:`OnlineEstimator` is the same step with a
"notion of sensor variance": a Kalman filter whose state is rho (random walk, process
noise ``q`` per update), whose measurement is the row block, and whose update with P = I,
R -> 0 reduces to the projection. The clamp is the same active-set re-projection on the
free set. The normalised innovation squared (NIS, chi^2 with m dof for m rows) feeds a
residual monitor: its mean over a sliding window above the chi^2 quantile raises an
alarm (a collision, a broken fin, a changed coefficient); on an alarm the covariance is
re-inflated so the estimate re-converges instead of trailing.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np
from scipy import stats


def project(rho: np.ndarray, R: np.ndarray, f: float, free: np.ndarray | None = None
            ) -> np.ndarray:
    """One hyperplane projection with the non-negativity clamp (4.46–4.48).

    ``rho`` (n,), ``R`` (n,) one observation row, ``f`` the observed force; ``free`` a mask
    of coefficients allowed to move (default all). Returns the new estimate.
    """
    rho = np.asarray(rho, dtype=float).copy()
    R = np.asarray(R, dtype=float)
    act = np.ones(len(rho), bool) if free is None else np.asarray(free, bool).copy()
    base = rho.copy()
    for _ in range(len(rho) + 1):
        Ra = np.where(act, R, 0.0)
        nrm2 = float(Ra @ Ra)
        if nrm2 == 0.0:
            return rho
        # project the ORIGINAL estimate onto the plane within the active set (4.48)
        fixed_part = float(np.where(act, 0.0, R) @ rho)
        cand = base.copy()
        cand[act] = base[act] - (Ra @ base - (f - fixed_part)) / nrm2 * Ra[act]
        neg = act & (cand < 0)
        if not neg.any():
            return cand
        rho = np.where(neg, 0.0, rho)
        base = np.where(neg, 0.0, base)
        act &= ~neg
    return rho


@dataclass
class Alarm:
    index: int  # update count at which the monitor fired
    nis_mean: float
    threshold: float


@dataclass
class OnlineEstimator:
    """Kalman filter over the coefficients with a non-negativity clamp and a NIS monitor.

    ``rho0`` (6,) start (SI), ``free`` names' mask (6,) bool, ``P0`` (6,) prior variances,
    ``q`` (6,) process-noise variance per update, ``r`` measurement variance (N^2),
    ``window`` updates in the monitor's mean, ``p_false`` its false-alarm probability,
    ``arm_after`` updates during which it stays quiet (the estimate is still converging).
    """

    rho0: np.ndarray
    free: np.ndarray
    P0: np.ndarray
    q: np.ndarray
    r: float
    window: int = 10
    p_false: float = 1e-6
    arm_after: int = 0  # updates before the monitor may fire (the estimate converging)
    rho: np.ndarray = field(init=False)
    P: np.ndarray = field(init=False)
    alarms: list[Alarm] = field(default_factory=list, init=False)
    count: int = field(default=0, init=False)

    def __post_init__(self) -> None:
        self.rho = np.asarray(self.rho0, dtype=float).copy()
        self.free = np.asarray(self.free, bool)
        self.P = np.diag(np.where(self.free, np.asarray(self.P0, float), 0.0))
        self._nis: deque[tuple[float, int]] = deque(maxlen=self.window)
        self._cool = 0

    def update(self, H: np.ndarray, f: np.ndarray) -> float:
        """One block of observation rows H (m, 6), forces f (m,) -> its NIS."""
        H = np.atleast_2d(np.asarray(H, dtype=float))
        f = np.atleast_1d(np.asarray(f, dtype=float))
        m = len(f)
        self.count += 1
        self.P = self.P + np.diag(np.where(self.free, self.q, 0.0))
        nu = f - H @ self.rho
        S = H @ self.P @ H.T + self.r * np.eye(m)
        Sinv = np.linalg.inv(S)
        nis = float(nu @ Sinv @ nu)
        K = self.P @ H.T @ Sinv
        rho = self.rho + K @ nu
        P = self.P - K @ H @ self.P
        neg = self.free & (rho < 0)
        if neg.any():
            # clamp (4.48): hold the negative ones at zero and redo the update on the rest
            act = self.free & ~neg
            Pa = self.P * np.outer(act, act)
            base = np.where(neg, 0.0, self.rho)
            Sa = H @ Pa @ H.T + self.r * np.eye(m)
            Ka = Pa @ H.T @ np.linalg.inv(Sa)
            rho = base + Ka @ (f - H @ base)
            rho = np.where(self.free, np.maximum(rho, 0.0), rho)
            # the clamped ones keep their prior uncertainty: the data did not inform them
            P = Pa - Ka @ H @ Pa + np.diag(np.where(neg, np.diag(self.P), 0.0))
        self.rho, self.P = rho, 0.5 * (P + P.T)
        self._monitor(nis, m)
        return nis

    def _monitor(self, nis: float, m: int) -> None:
        self._nis.append((nis, m))
        if self._cool > 0:
            self._cool -= 1
            return
        if self.count <= self.arm_after:
            return
        if len(self._nis) < self._nis.maxlen:
            return
        total = sum(x for x, _ in self._nis)
        dof = sum(k for _, k in self._nis)
        thr = float(stats.chi2.ppf(1 - self.p_false, dof))
        if total > thr:
            self.alarms.append(Alarm(self.count, total / len(self._nis), thr / len(self._nis)))
            # re-inflate so the estimate follows the change, and let the window refill
            self.P = self.P + np.diag(np.where(self.free, np.asarray(self.P0, float), 0.0))
            self._nis.clear()
            self._cool = self.window
