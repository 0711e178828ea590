"""Uncertainty and validation of a rig fit, from its linearisation (nuisance.py).

- Bootstrap over trials: whole trials are resampled, because their noise and ringing are
  correlated in time. Each replicate solves for (rho, dtheta), so it re-estimates the lag
  and the ring to first order.
- Few trials make such a bootstrap too narrow. Its spread is the plug-in variance, low by
  (K-1)/K, and the normal quantile ignores that the spread is estimated from K trials. So
  the replicates are spread about the estimate by sqrt(K/(K-1)) t_{K-1}/z: 1.10 at K = 20.
- Leave-one-trial-out jackknife with a t interval. On 48 simulated sessions the percentile
  bootstrap covered the truth 90-94 % of the time, the jackknife 92-96 %
  (benchmarks/rig_coverage.py). The reported interval is the bootstrap's, extended to the
  jackknife's where that is wider.
- Leave-trials-out validation: every trial is predicted by a fit that never saw it
  (NRMSE = RMS error / range of the channel, and R^2).

Units: those of the coefficients (SI) and of the nuisance parameters (s, Hz, 1).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import stats

from amoebot.sysid_rig.nuisance import Linearised
from amoebot.sysid_rig.solve import Problem, gram_blocks


@dataclass
class Uncertainty:
    boot: np.ndarray  # (B, 6) the bootstrap replicates (they honour bounds and constraints)
    std: np.ndarray  # (6,) of the widened replicates (NaN for held coefficients)
    ci: np.ndarray  # (6, 2) the reported 95 % interval
    ci_boot: np.ndarray  # (6, 2) its bootstrap part
    ci_jack: np.ndarray  # (6, 2) its jackknife part
    nuisance: dict[str, Any]  # lag and ring: value, std, ci95
    method: str
    H: np.ndarray  # per-trial Gram blocks of the (augmented) problem
    g: np.ndarray
    scale: np.ndarray
    p_extra: int  # nuisance columns carried (0: held)


def trial_uncertainty(lin: Linearised, prob: Problem, n_boot: int, with_nuisance: bool,
                      seed: int) -> Uncertainty:
    rho = lin.rho
    p_extra = len(lin.names) if with_nuisance else 0
    plain = list(zip(lin.A, lin.O, strict=True))
    H, g, _c, scale = gram_blocks(lin.blocks() if p_extra else plain, prob)
    rng = np.random.default_rng(seed)
    K = len(lin.A)
    boot = np.empty((n_boot, 6))
    boot_theta = np.empty((n_boot, p_extra))
    for b in range(n_boot):
        w = np.bincount(rng.integers(0, K, K), minlength=K).astype(float)
        boot[b], boot_theta[b] = prob.solve_augmented(np.tensordot(w, H, 1), w @ g, scale,
                                                      p_extra)
    widen = 1.0
    if K > 2:
        widen = float(np.sqrt(K / (K - 1)) * stats.t.ppf(0.975, K - 1) / stats.norm.ppf(0.975))
    spread = np.maximum(rho + widen * (boot - rho), 0.0)
    std = np.full(6, np.nan)
    ci = np.full((6, 2), np.nan)
    ci_boot = ci.copy()
    ci_jack = ci.copy()
    free = prob.idx
    if n_boot > 1:
        std[free] = spread[:, free].std(axis=0, ddof=1)
        ci_boot[free] = np.percentile(spread[:, free], [2.5, 97.5], axis=0).T
        ci = ci_boot.copy()
    if K > 2 and n_boot > 1:
        jack = np.array([prob.solve_augmented(H.sum(0) - H[k], g.sum(0) - g[k], scale,
                                              p_extra)[0] for k in range(K)])
        sd = np.sqrt((K - 1) / K * np.sum((jack - jack.mean(0)) ** 2, axis=0))
        half = stats.t.ppf(0.975, K - 1) * sd
        ci_jack[free] = np.column_stack([np.maximum(rho - half, 0.0), rho + half])[free]
        ci[free, 0] = np.minimum(ci_boot[free, 0], ci_jack[free, 0])
        ci[free, 1] = np.maximum(ci_boot[free, 1], ci_jack[free, 1])
    for c in (ci, ci_boot, ci_jack):
        c[prob.fixed_idx] = prob.fixed[prob.fixed_idx, None]
    nuisance: dict[str, Any] = {}
    values = lin.theta.values()
    for j, name in enumerate(lin.names):
        v = float(values[name])
        nuisance[name] = {"value": v}
        if n_boot > 1 and p_extra:
            d = widen * boot_theta[:, j]
            nuisance[name]["std"] = float(d.std(ddof=1))
            nuisance[name]["ci95"] = [v + float(x) for x in np.percentile(d, [2.5, 97.5])]
    method = ("over trials, the lag and ring re-estimated in each replicate" if p_extra
              else "over trials") + f"; spread widened by {widen:.3f} for {K} trials"
    return Uncertainty(boot, std, ci, ci_boot, ci_jack, nuisance, method, H, g, scale,
                       p_extra)


def _nrmse_r2(y: np.ndarray, yhat: np.ndarray) -> tuple[float, float]:
    err = y - yhat
    rng = np.ptp(y)
    sst = np.sum((y - y.mean()) ** 2)
    nrmse = float(np.sqrt(np.mean(err**2)) / rng) if rng > 0 else float("nan")
    r2 = float(1 - np.sum(err**2) / sst) if sst > 0 else float("nan")
    return nrmse, r2


def validate(lin: Linearised, prob: Problem, unc: Uncertainty, rows: tuple[str, ...],
             n_folds: int) -> dict[str, Any]:
    """Leave-trials-out and in-sample NRMSE and R^2 per channel, and the condition number
    of the column-normalised regression matrix."""
    K, nr, p = len(lin.A), len(rows), unc.p_extra
    folds = max(2, min(n_folds, K)) if K > 1 else 1
    fold_of = np.arange(K) % folds
    pred: list[np.ndarray | None] = [None] * K
    for f in range(folds):
        train = fold_of != f
        if not train.any() or train.all():
            continue
        rho_f, d_f = prob.solve_augmented(unc.H[train].sum(0), unc.g[train].sum(0),
                                          unc.scale, p)
        for k in np.flatnonzero(~train):
            pred[k] = (lin.A[k] @ rho_f + lin.J[k][:, :p] @ d_f).reshape(-1, nr)
    out: dict[str, Any] = {
        "validation": {"method": f"leave-trials-out, {folds} folds", "nrmse": {}, "r2": {}},
        "in_sample": {"nrmse": {}, "r2": {}},
        "nrmse_definition": "RMS error / range of the measured channel",
    }
    obs = np.concatenate([O.reshape(-1, nr) for O in lin.O])
    fit_in = np.concatenate([(A @ lin.rho).reshape(-1, nr) for A in lin.A])
    have = [k for k in range(K) if pred[k] is not None]
    for j, name in enumerate(rows):
        n_, r_ = _nrmse_r2(obs[:, j], fit_in[:, j])
        out["in_sample"]["nrmse"][name], out["in_sample"]["r2"][name] = n_, r_
        if have:
            yv = np.concatenate([lin.O[k].reshape(-1, nr)[:, j] for k in have])
            pv = np.concatenate([pred[k][:, j] for k in have])
            n_, r_ = _nrmse_r2(yv, pv)
            out["validation"]["nrmse"][name], out["validation"]["r2"][name] = n_, r_
    A = np.concatenate(lin.A)[:, prob.idx]
    sv = np.linalg.svd(A / np.linalg.norm(A, axis=0).clip(1e-300), compute_uv=False)
    out["condition_number"] = float(sv[0] / sv[-1]) if sv[-1] > 0 else float("inf")
    return out
