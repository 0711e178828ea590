"""The fit's shared nuisance parameters, estimated jointly with the coefficients.

Every trial of a session shares the clock lag between load cell and shape and the mount's
ring (f0, zeta, gain; mount.py). The fit's model of the kept rows is

    O = P(H_theta(R(shape(t - lag)))) rho + noise

with P the fit's zero-phase low-pass, then decimation, window and each trial's detrend (all
linear, see Sampling), and H the mount. It is
linear in rho and smooth in theta, so Gauss-Newton on (rho, theta) converges in a few
steps. At (rho_i, theta_i) the model is A rho + J dtheta, A = P(H R), and

- d/dlag = -d/dt P(H R rho): the regressor is a function of the instantaneous shape and
  both filters are time-invariant, so moving the shape in time moves the prediction;
- d/dgain = P(G F - F), F = R rho: exact, H is affine in the gain;
- d/df0, d/dzeta by central differences of the mount filter applied to F (F has one column
  per kept row, not six).

The regressor is computed at one reference lag; a lag away from it enters as the first-
order shift A + (lag - lag_ref) dA/dlag (the caller keeps the reference within a fraction of
a millisecond of the answer, where the second-order term is far below the noise).

The same linearisation serves the bootstrap: each replicate solves for (rho, dtheta) on its
resampled trials, so the interval carries the uncertainty of what every trial shares. A
bootstrap of rho at a fixed theta cannot see it: an error of 0.3 % in f0 moves rho_m_y by
more than its whole fixed-theta interval. Units: s, Hz, 1, 1.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from amoebot.sysid_rig.mount import Mount
from amoebot.sysid_rig.solve import Problem, gram_blocks

# below this gain the ring's frequency and damping are not identifiable from the data
MIN_GAIN = 0.02


@dataclass(frozen=True)
class Nuisance:
    lag_s: float
    ring: Mount | None = None  # None: the mount is not modelled
    fit_lag: bool = True  # False: the lag was given and is held

    def names(self) -> tuple[str, ...]:
        out: tuple[str, ...] = ("lag_s",) if self.fit_lag else ()
        if self.ring is not None:
            out += ("gain", "f0_hz", "zeta") if self.ring.gain >= MIN_GAIN else ("gain",)
        return out

    def values(self) -> dict[str, float]:
        v = {"lag_s": self.lag_s}
        if self.ring is not None:
            v.update(gain=self.ring.gain, f0_hz=self.ring.f0_hz, zeta=self.ring.zeta)
        return v

    def step(self, names: tuple[str, ...], d: np.ndarray) -> Nuisance:
        """This + d, kept physical (gain in [0, 1], f0 and zeta positive, bounded steps)."""
        v = self.values()
        for n, x in zip(names, d, strict=True):
            if n == "lag_s":
                v[n] += float(np.clip(x, -2e-3, 2e-3))
            elif n == "gain":
                v[n] = float(np.clip(v[n] + x, 0.0, 1.0))
            elif n == "f0_hz":
                v[n] *= float(np.clip(1 + x / v[n], 0.95, 1.05))
            else:
                v[n] *= float(np.clip(1 + x / v[n], 0.5, 1.5))
        ring = self.ring
        if ring is not None:
            ring = Mount(v["f0_hz"], v["zeta"], v["gain"], ring.fit_r2)
        return Nuisance(v["lag_s"], ring, self.fit_lag)


@dataclass
class Linearised:
    """The fit at one theta: per-trial fit rows A (m*nr, 6), J (m*nr, p), O (m*nr,)."""

    theta: Nuisance
    names: tuple[str, ...]
    A: list[np.ndarray]
    J: list[np.ndarray]
    O: list[np.ndarray]
    rho: np.ndarray  # (6,) the coefficients at this theta (theta held)
    iterations: int = 0

    def blocks(self) -> list[tuple[np.ndarray, ...]]:
        return [(A, O, J) for A, O, J in zip(self.A, self.O, self.J, strict=True)]


Smooth = Callable[[np.ndarray], np.ndarray]  # full rate -> full rate low-passed (axis 0)


@dataclass
class Sampling:
    """How a full-rate signal (n, nr, ...) becomes a trial's fit rows (m * nr, ...): the
    fit's low-pass, the kept instants, and (``detrend``) each trial's own offset and slope
    projected out of every column alike. A strain gauge drifts between its tare and the
    end of a trial, and the drift of neighbouring trials is alike, which a bootstrap over
    trials would otherwise count as independent."""

    smooth: Smooth
    pick: np.ndarray  # (m,) indices into the full-rate grid
    fs: float
    detrend: bool = True

    def __post_init__(self) -> None:
        t = self.pick / self.fs
        self.Q = np.linalg.qr(np.column_stack([np.ones_like(t), t - t.mean()]))[0]

    def rows(self, lowpassed: np.ndarray) -> np.ndarray:
        return self.project(lowpassed[self.pick])

    def project(self, y: np.ndarray) -> np.ndarray:
        """Picked samples (m, nr, ...) -> fit rows (m * nr, ...), detrended."""
        if self.detrend:
            flat = y.reshape(len(y), -1)
            y = (flat - self.Q @ (self.Q.T @ flat)).reshape(y.shape)
        return y.reshape(-1, *y.shape[2:])

    def __call__(self, x: np.ndarray) -> np.ndarray:
        return self.rows(self.smooth(x))


def _columns(theta: Nuisance, Rs: list[np.ndarray], sm: Sampling, lag_ref: float
             ) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """A = P(H R) at theta's lag (first order from lag_ref), and dA/dlag, per trial."""
    dlag = theta.lag_s - lag_ref
    A, dA = [], []
    for R in Rs:
        HR = theta.ring.filter(R, sm.fs) if theta.ring is not None else R
        lp = sm.smooth(HR)
        d = sm.rows(-np.gradient(lp, 1.0 / sm.fs, axis=0))
        A.append(sm.rows(lp) + dlag * d)
        dA.append(d)
    return A, dA


def _jacobian(theta: Nuisance, names: tuple[str, ...], Rs: list[np.ndarray],
              dA: list[np.ndarray], rho: np.ndarray, sm: Sampling) -> list[np.ndarray]:
    out = []
    ring = theta.ring
    for R, dAk in zip(Rs, dA, strict=True):
        F = R @ rho  # (n, nr): the modelled force before the mount
        cols = []
        for n in names:
            if n == "lag_s":
                cols.append(dAk @ rho)
                continue
            assert ring is not None
            if n == "gain":
                d = Mount(ring.f0_hz, ring.zeta, 1.0).filter(F, sm.fs) - F
            else:
                h = 1e-3 * (ring.f0_hz if n == "f0_hz" else ring.zeta)
                lo, hi = (Mount(ring.f0_hz - h, ring.zeta, ring.gain),
                          Mount(ring.f0_hz + h, ring.zeta, ring.gain)) if n == "f0_hz" else (
                          Mount(ring.f0_hz, ring.zeta - h, ring.gain),
                          Mount(ring.f0_hz, ring.zeta + h, ring.gain))
                d = (hi.filter(F, sm.fs) - lo.filter(F, sm.fs)) / (2 * h)
            cols.append(sm(d).reshape(-1))
        out.append(np.column_stack(cols) if cols else np.zeros((len(dAk), 0)))
    return out


def _solve_rho(prob: Problem, A: list[np.ndarray], O: list[np.ndarray]) -> np.ndarray:
    H, g, _, scale = gram_blocks(list(zip(A, O, strict=True)), prob)
    return prob.solve_gram(H.sum(0), g.sum(0), scale)


def fit_rows(Os: list[np.ndarray], sm: Sampling) -> list[np.ndarray]:
    """Observations (n, nr) per trial -> their fit rows (m * nr,): they do not depend on
    theta, so a caller makes them once."""
    return [sm(o).reshape(-1) for o in Os]


def linearise(theta: Nuisance, Rs: list[np.ndarray], O: list[np.ndarray], sm: Sampling,
              lag_ref: float, prob: Problem) -> Linearised:
    """The coefficients at theta and the linearisation around them (O: fit rows)."""
    A, dA = _columns(theta, Rs, sm, lag_ref)
    rho = _solve_rho(prob, A, O)
    names = theta.names()
    J = _jacobian(theta, names, Rs, dA, rho, sm)
    return Linearised(theta, names, A, J, O, rho)


def refine(theta: Nuisance, Rs: list[np.ndarray], Os: list[np.ndarray], sm: Sampling,
           lag_ref: float, prob: Problem, max_iter: int = 12) -> Linearised:
    """Gauss-Newton on (rho, theta) from theta; -> the linearisation at the answer.

    Rs: per-trial full-rate regressor (n, nr, 6) at lag_ref; Os: observations (n, nr).
    """
    O = fit_rows(Os, sm)
    lin = linearise(theta, Rs, O, sm, lag_ref, prob)
    for it in range(1, max_iter + 1):
        if not lin.names:
            return lin
        names = lin.names
        H, g, _, scale = gram_blocks(lin.blocks(), prob)
        _, d = prob.solve_augmented(H.sum(0), g.sum(0), scale, len(names))
        new = lin.theta.step(names, d)
        lin = linearise(new, Rs, O, sm, lag_ref, prob)
        lin.iterations = it
        if _converged(names, d, new):
            break
    return lin


def _converged(names: tuple[str, ...], d: np.ndarray, theta: Nuisance) -> bool:
    tol = {"lag_s": 2e-7, "gain": 1e-4}
    if theta.ring is not None:
        tol.update(f0_hz=1e-4 * theta.ring.f0_hz, zeta=1e-3 * theta.ring.zeta)
    return all(abs(x) <= tol[n] for n, x in zip(names, d, strict=True))


def initial_ring(still: Mount | None, Rs: list[np.ndarray], Os: list[np.ndarray],
                 sm: Sampling, lag_ref: float, prob: Problem, f_lo: float = 2.0,
                 f_hi: float = 100.0, min_removed: float = 0.01) -> Mount | None:
    """The mount ring to start Gauss-Newton from: the still-phase fit of mount.py or the
    best of a grid, whichever explains more of the residual of a fit without a ring.

    That residual is about g P((G - 1) F), F = R rho: for each (f0, zeta) the best g is
    linear. The still-phase fit needs the ring to stand out after the motion, and a slow
    servo's tail hides it there (the fit then came back with rho_m_x +89 %). None when no
    candidate removes ``min_removed`` of the residual.
    """
    lin = linearise(Nuisance(lag_ref, None, fit_lag=False), Rs, fit_rows(Os, sm), sm,
                    lag_ref, prob)
    e = np.concatenate([O - A @ lin.rho for O, A in zip(lin.O, lin.A, strict=True)])
    ee = float(e @ e)
    # The low-pass commutes with the mount's filter, so the candidates filter the low-passed
    # force at the fit's rate, their frequency pre-warped so that the bilinear map puts the
    # resonance where the full-rate filter has it.
    step = int(sm.pick[1] - sm.pick[0]) if len(sm.pick) > 1 else 1
    uniform = len(sm.pick) > 1 and np.all(np.diff(sm.pick) == step)
    fs_scan = sm.fs / step if uniform else sm.fs
    F = [sm.smooth(R @ lin.rho) for R in Rs]
    F = [Fk[sm.pick] for Fk in F] if uniform else F

    def removal(f0: float, zeta: float) -> tuple[float, float]:
        f_digital = sm.fs / np.pi * np.arctan(np.pi * f0 / sm.fs)
        unit = Mount(float(fs_scan / np.pi * np.tan(np.pi * f_digital / fs_scan)), zeta, 1.0)
        y = np.concatenate([(sm.project(unit.filter(Fk, fs_scan) - Fk) if uniform
                             else sm.rows(unit.filter(Fk, fs_scan) - Fk)).reshape(-1)
                            for Fk in F])
        yy, ye = float(y @ y), float(y @ e)
        return (ye * ye / yy, ye / yy) if yy > 0 and ye > 0 else (0.0, 0.0)

    f_top = min(f_hi, 0.4 * fs_scan)
    grid = [(float(f), z) for f in f_lo * 1.02 ** np.arange(int(np.log(f_top / f_lo)
                                                              / np.log(1.02)) + 1)
            for z in (0.03, 0.1)]
    if still is not None:
        grid.append((still.f0_hz, still.zeta))
    scored = [(*removal(f, z), f, z) for f, z in grid]
    if not scored:  # a fit rate too low to hold any candidate ring
        return None
    removed, gain, f0, zeta = max(scored)
    if ee <= 0 or removed < min_removed * ee:
        return None
    fit_r2 = still.fit_r2 if still is not None and (f0, zeta) == (still.f0_hz, still.zeta) \
        else 0.0
    return Mount(f0, zeta, min(gain, 1.0), fit_r2)
