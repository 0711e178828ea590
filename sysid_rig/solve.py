"""Bounded least squares for the tape coefficients, with linear inequality constraints.

The stacked observations O~ = R~ rho (4.43) are solved with rho >= 0 (the thesis used
MATLAB ``lsqlin``; here ``scipy.optimize.lsq_linear``) over the FREE coefficients, the
others held at fixed values. Linear constraints between coefficients, written the way a
person writes them (``"4*m_x <= m_y"``, ``"rho_q_x <= 0.5*rho_q_y"``, ``"m_y >= 3"``), turn
the problem into a small quadratic programme on the Gram matrix, solved by SLSQP. Columns
are scaled to unit norm first so that kg/m and N*s^2/m^3 live on one footing.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np
from scipy.optimize import lsq_linear, minimize

from amoebot.shared.errors import AmoebotError
from amoebot.shared.robot import COEFF_NAMES


class FitError(AmoebotError):
    """A fit that cannot be set up as asked (bad constraint, nothing free, no data)."""


MODEL_FREE = {
    "mass_quadratic": ("rho_m_x", "rho_m_y", "rho_q_x", "rho_q_y"),
    "linear": ("rho_l_x", "rho_l_y"),
    "all": COEFF_NAMES,
}


def coeff_name(token: str) -> str:
    """'m_x', 'rho_m_x', 'rho_mx' -> 'rho_m_x'."""
    t = token.strip().lower()
    t = t[4:] if t.startswith("rho_") else t
    t = t.replace("_", "")
    for n in COEFF_NAMES:
        if n[4:].replace("_", "") == t:
            return n
    raise FitError(f"unknown coefficient {token!r}: use one of {', '.join(COEFF_NAMES)} "
                   "(or the short forms m_x, l_y, q_y, ...)")


@dataclass(frozen=True)
class Constraint:
    """a . rho <= b over all six coefficients (SI)."""

    a: np.ndarray
    b: float
    text: str


_TERM = re.compile(
    r"\s*([+-]?)\s*([0-9.]+(?:[eE][+-]?\d+)?)?\s*\*?\s*([A-Za-z_][A-Za-z_0-9]*)?\s*"
)


def _linear(expr: str, text: str) -> tuple[np.ndarray, float]:
    """Parse 'c1*name1 + c2*name2 - 3' -> (coefficients (6,), constant)."""
    a = np.zeros(len(COEFF_NAMES))
    const = 0.0
    pos = 0
    expr = expr.strip()
    if not expr:
        raise FitError(f"constraint {text!r}: empty side")
    while pos < len(expr):
        m = _TERM.match(expr, pos)
        if not m or m.end() == pos or (m.group(2) is None and m.group(3) is None):
            raise FitError(f"constraint {text!r}: cannot read {expr[pos:]!r}")
        sign = -1.0 if m.group(1) == "-" else 1.0
        if pos > 0 and not m.group(1):
            raise FitError(f"constraint {text!r}: expected + or - before {expr[pos:]!r}")
        c = float(m.group(2)) if m.group(2) else 1.0
        if m.group(3):
            a[COEFF_NAMES.index(coeff_name(m.group(3)))] += sign * c
        else:
            const += sign * c
        pos = m.end()
    return a, const


def parse_constraint(text: str) -> Constraint:
    for op in ("<=", ">="):
        if op in text:
            lhs, rhs = text.split(op, 1)
            al, cl = _linear(lhs, text)
            ar, cr = _linear(rhs, text)
            a, b = al - ar, cr - cl  # lhs <= rhs  <=>  (al - ar) rho <= cr - cl
            if op == ">=":
                a, b = -a, -b
            if not np.any(a):
                raise FitError(f"constraint {text!r} names no coefficient")
            return Constraint(a, float(b), text.strip())
    raise FitError(f"constraint {text!r}: needs <= or >= (e.g. '4*m_x <= m_y')")


@dataclass
class Problem:
    """min |R rho - O|^2 over the free coefficients; R given as its Gram form per block."""

    free: tuple[str, ...]
    fixed: np.ndarray  # (6,) values of the coefficients that are not free (SI)
    constraints: tuple[Constraint, ...] = ()

    def __post_init__(self) -> None:
        if not self.free:
            raise FitError("no free coefficient to fit")
        self.idx = np.array([COEFF_NAMES.index(n) for n in self.free])
        self.fixed_idx = np.array([i for i in range(6) if i not in self.idx], dtype=int)

    def reduce(self, R: np.ndarray, O: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Free columns, and the observation minus the fixed coefficients' force."""
        O = O - R[:, self.fixed_idx] @ self.fixed[self.fixed_idx]
        return R[:, self.idx], O

    def solve_gram(self, H: np.ndarray, g: np.ndarray, scale: np.ndarray) -> np.ndarray:
        """Solve with H = A^T A, g = A^T O of the free, unscaled columns; -> rho (6,)."""
        return self.solve_augmented(H, g, scale, 0)[0]

    def solve_augmented(self, H: np.ndarray, g: np.ndarray, scale: np.ndarray,
                        n_extra: int) -> tuple[np.ndarray, np.ndarray]:
        """As solve_gram, with ``n_extra`` unbounded, unconstrained variables after the free
        coefficients (a linearised nuisance step); -> (rho (6,), extra (n_extra,))."""
        Hs = H / np.outer(scale, scale)
        gs = g / scale
        n = len(gs)
        nf = n - n_extra
        ridge = 1e-12 * max(np.trace(Hs), 1e-30) / n
        L = np.linalg.cholesky(Hs + ridge * np.eye(n))
        A = L.T
        y = np.linalg.solve(L, gs)
        lower = np.r_[np.zeros(nf), np.full(n_extra, -np.inf)]
        x = lsq_linear(A, y, bounds=(lower, np.inf), method="bvls").x
        cons = self._reduced_constraints(scale[:nf])
        if cons:
            pad = np.zeros(n_extra)
            res = minimize(
                lambda x: 0.5 * np.sum((A @ x - y) ** 2),
                np.maximum(x, lower),
                jac=lambda x: A.T @ (A @ x - y),
                bounds=[(0.0, None)] * nf + [(None, None)] * n_extra,
                constraints=[{"type": "ineq", "fun": (lambda x, c=c: c[1] - c[0] @ x[:nf]),
                              "jac": (lambda x, c=c: -np.r_[c[0], pad])} for c in cons],
                method="SLSQP",
                options={"ftol": 1e-14, "maxiter": 500},
            )
            x = res.x
        x = x / scale
        rho = self.fixed.copy()
        rho[self.idx] = np.maximum(x[:nf], 0.0)
        return rho, x[nf:]

    def _reduced_constraints(self, scale: np.ndarray) -> list[tuple[np.ndarray, float]]:
        out = []
        for c in self.constraints:
            b = c.b - c.a[self.fixed_idx] @ self.fixed[self.fixed_idx]
            a = c.a[self.idx] / scale
            if not np.any(a):
                if b < -1e-12:
                    raise FitError(
                        f"constraint {c.text!r} cannot hold with the fixed coefficients"
                    )
                continue
            out.append((a, b))
        return out


def gram_blocks(
    blocks: list[tuple[np.ndarray, ...]], prob: Problem
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per-block (H_k, g_k, c_k = |O_k|^2) of the reduced problem and the column scale.

    A block is (R, O) or (R, O, J): J holds extra columns (a nuisance linearisation) that
    follow the free coefficients' in H and g.
    """
    Hs, gs, cs = [], [], []
    for R, O, *J in blocks:
        A, y = prob.reduce(R, O)
        if J:
            A = np.hstack([A, J[0]])
        Hs.append(A.T @ A)
        gs.append(A.T @ y)
        cs.append(y @ y)
    H = np.array(Hs)
    scale = np.sqrt(np.maximum(np.diag(H.sum(0)), 1e-300))
    return H, np.array(gs), np.array(cs), scale
