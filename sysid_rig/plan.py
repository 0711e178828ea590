"""Observability of the coefficients for a planned motion, before any experiment (§4.2.2).

The regression matrix R~ of a planned primitive is "a geometric statement on the possible
states of the locomotor" (thesis §4.2.2): simulate the primitive's shapes, stack the
regressor rows of the observed channels over time and directions, and ask whether the
chosen coefficients' columns are independent:

- rank and condition number of R~ with unit-norm columns (units differ per coefficient);
- per coefficient: the expected standard deviation for the given sensor noise and number
  of trials, relative to a reference value (or, for a zero reference, to the value whose
  force would be 10 % of the recorded force), and the variance inflation factor
  VIF = [(A^T A)^-1]_ii of the unit-norm columns (1 = independent of the others);
- weak: a zero column, or a relative std above ``weak_rel``; confounded: VIF above
  ``vif_max`` and a relative std above ``weak_rel / 5`` (a large column survives a high VIF),
  named with the coefficient it is most correlated with; unobservable combinations:
  singular vectors whose singular value is below ``rank_tol`` of the largest.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from amoebot.shared.robot import COEFF_NAMES, Coefficients, Robot
from amoebot.sysid_rig.fit import regressor_chunked, rig_model
from amoebot.sysid_rig.geometry import BODY_ROWS, RigGeometry
from amoebot.sysid_rig.primitives import Primitive, check_feasible
from amoebot.sysid_rig.solve import MODEL_FREE


@dataclass
class PlanReport:
    model: str
    free: tuple[str, ...]
    rank: int
    condition_number: float
    rows: tuple[str, ...]
    per_coeff: list[dict[str, Any]]
    null_combinations: list[str]
    samples: int

    @property
    def observable(self) -> bool:
        return self.rank == len(self.free) and not any(
            c["weak"] or c["confounded_with"] for c in self.per_coeff)

    def as_dict(self) -> dict[str, Any]:
        return {"model": self.model, "free": list(self.free), "rank": self.rank,
                "condition_number": self.condition_number, "rows": list(self.rows),
                "samples": self.samples, "observable": self.observable,
                "coefficients": self.per_coeff, "unobservable_combinations":
                self.null_combinations}


def plan_matrix(robot: Robot, prim: Primitive, geometry: RigGeometry,
                rows: tuple[str, ...] = ("thrust", "lateral"), rate_hz: float | None = None
                ) -> np.ndarray:
    """Stacked regressor rows (N, 6) of the primitive's ideal motion, both directions."""
    model = rig_model(robot, geometry)
    check_feasible(prim, robot, model)
    t = prim.sample_times()
    if rate_hz:
        t = t[:: max(1, int(round(prim.sample_rate_hz / rate_hz)))]
    ridx = [BODY_ROWS.index(r) for r in rows]
    blocks = []
    for d in prim.directions:
        r, rd, rdd = prim.trial_shape(d, t)
        blocks.append(regressor_chunked(model, r, rd, rdd)[:, ridx, :].reshape(-1, 6))
    return np.concatenate(blocks)


def observability(
    R: np.ndarray,
    model: str = "mass_quadratic",
    reference: Coefficients | None = None,
    noise_N: float = 0.05,
    trials_per_direction: int = 20,
    rows: tuple[str, ...] = ("thrust", "lateral"),
    free: tuple[str, ...] | None = None,
    weak_rel: float = 0.1,
    vif_max: float = 100.0,
    rank_tol: float = 1e-6,
) -> PlanReport:
    free = tuple(free or MODEL_FREE[model])
    idx = [COEFF_NAMES.index(n) for n in free]
    A = R[:, idx]
    norms = np.linalg.norm(A, axis=0)
    big = max(norms.max(), 1e-300)
    zero = norms < 1e-9 * big
    An = A / np.where(zero, 1.0, norms)
    _, sv, Vt = np.linalg.svd(An, full_matrices=False)
    rank = int(np.sum(sv > rank_tol * sv[0])) if sv[0] > 0 else 0
    cond = float(sv[0] / sv[-1]) if sv[-1] > 0 else float("inf")
    ref = (reference.as_array() if reference is not None else np.zeros(6))[idx]
    O = R @ (reference.as_array() if reference is not None else np.zeros(6))
    o_rms = float(np.sqrt(np.mean(O**2))) if reference is not None else 0.0
    G = An.T @ An
    try:
        Ginv = np.linalg.inv(G + 1e-15 * np.eye(len(idx)))
    except np.linalg.LinAlgError:
        Ginv = np.full_like(G, np.inf)
    vif = np.diag(Ginv)
    corr = Ginv / np.sqrt(np.outer(np.abs(vif), np.abs(vif)))
    n_rep = max(trials_per_direction, 1)
    per = []
    for k, name in enumerate(free):
        entry: dict[str, Any] = {"name": name}
        if zero[k]:
            entry.update(weak=True, reason="zero column: this motion does not excite it",
                         std=None, relative_std=None, vif=None, confounded_with=None)
            per.append(entry)
            continue
        std = noise_N * np.sqrt(max(vif[k], 0.0)) / norms[k] / np.sqrt(n_rep)
        a_rms = norms[k] / np.sqrt(len(A))
        scale = ref[k] if ref[k] > 0 else (0.1 * o_rms / a_rms if o_rms > 0 else np.nan)
        rel = float(std / scale) if np.isfinite(scale) and scale > 0 else None
        others = [j for j in range(len(free)) if j != k and not zero[j]]
        partner = max(others, key=lambda j: abs(corr[k, j]), default=None)
        # inflated by a partner AND left uncertain by it (a big column survives a high VIF)
        confounded = (bool(vif[k] > vif_max) and partner is not None
                      and (rel is None or rel > 0.2 * weak_rel))
        entry.update(
            std=float(std), relative_std=rel, vif=float(vif[k]),
            weak=bool(rel is not None and rel > weak_rel) or not np.isfinite(vif[k]),
            confounded_with=free[partner] if confounded else None,
            correlation=float(corr[k, partner]) if partner is not None else None,
            reason="",
        )
        reasons = []
        if entry["weak"]:
            reasons.append(f"expected std {100 * (rel or np.inf):.0f} % of its scale")
        if confounded:
            reasons.append(f"confounded with {free[partner]} (VIF {vif[k]:.0f}, "
                           f"correlation {corr[k, partner]:+.3f})")
        entry["reason"] = "; ".join(reasons)
        per.append(entry)
    nulls = []
    for s, v in zip(sv if sv[0] > 0 else [], Vt, strict=False):
        if s <= rank_tol * sv[0] or s <= 1e-3 * sv[0]:
            terms = [f"{v[j]:+.2f}*{free[j]}" for j in np.argsort(-np.abs(v)) if abs(v[j]) > 0.1]
            nulls.append(f"{' '.join(terms)} (singular value {s / sv[0]:.1e} of the largest)")
    for k in np.flatnonzero(zero):
        nulls.append(f"{free[k]} alone (its column is zero)")
    return PlanReport(model, free, rank, cond, tuple(rows), per, nulls, len(A))
