"""The thesis' rig figures (matplotlib, Agg backend: no screen needed).

- Fig. 4.6: thrust, lateral force, fin angle and base length across trials, mean ± std
  per direction, against the trial's time (s); forces tared, in N.
- Fig. 4.7: the measured thrust and lateral force (mean ± std) with the best linear
  combination of the coefficient "trendlines", and below them each free coefficient's
  trendline: the force the motion would produce with that coefficient at unit value and all
  others zero (the filtered regressor columns), in N per SI unit of the coefficient.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from amoebot.shared.robot import COEFF_NAMES, COEFF_UNITS
from amoebot.sysid_rig.fit import FitResult
from amoebot.sysid_rig.session import Session

_COLOURS = {"forward": "#1f5fa8", "reverse": "#b8452a"}


def _band(ax, t, Y, colour, label):
    m, s = Y.mean(0), Y.std(0)
    ax.plot(t, m, color=colour, lw=1.2, label=label)
    ax.fill_between(t, m - s, m + s, color=colour, alpha=0.25, lw=0)


def _savefig(fig, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp{path.suffix}")
    fig.savefig(tmp, dpi=130)
    plt.close(fig)
    tmp.replace(path)
    return path


def fig_4_6(session: Session, out: str | Path) -> Path:
    """Recorded forces and shape across trials, mean ± std per direction."""
    geom = session.geometry
    fig, axes = plt.subplots(4, 1, figsize=(7.5, 9), sharex=True)
    for direction in ("forward", "reverse"):
        trials = [t for t in session.trials if t.direction == direction]
        if not trials:
            continue
        t_end = min(float(t.data["t"].max()) for t in trials)
        dt = float(np.median(np.diff(trials[0].data["t"])))
        grid = np.arange(0.0, t_end, dt)
        cols = {k: [] for k in ("thrust", "lateral", "a", "D")}
        for tr in trials:
            d = tr.data
            ft = np.column_stack([d[c] for c in ("Fx", "Fy", "Fz", "Tx", "Ty", "Tz")])
            body = geom.sensor_to_body(np.nan_to_num(ft - tr.tare))
            o = np.argsort(d["t"], kind="stable")
            cols["thrust"].append(np.interp(grid, d["t"][o], body[o, 0]))
            cols["lateral"].append(np.interp(grid, d["t"][o], body[o, 1]))
            cols["a"].append(np.interp(grid, d["t"][o], np.degrees(d["a_meas"][o])))
            cols["D"].append(np.interp(grid, d["t"][o], d["D_meas"][o] * 1000))
        label = f"{direction} ({len(trials)} trials)"
        for ax, key in zip(axes, cols, strict=True):
            _band(ax, grid, np.array(cols[key]), _COLOURS[direction], label)
    for ax, lab in zip(axes, ("(a) thrust F_x [N]", "(b) lateral F_y [N]",
                              "(c) fin angle a [deg]", "(d) base length D [mm]"), strict=True):
        ax.set_ylabel(lab)
        ax.grid(alpha=0.3)
    axes[0].legend(loc="best", fontsize=8)
    axes[-1].set_xlabel("time in trial [s]")
    fig.suptitle(f"Fig. 4.6 - rig session {session.path.name}: mean ± std across trials")
    fig.tight_layout()
    return _savefig(fig, Path(out))


def fig_4_7(fit: FitResult, out: str | Path, direction: str = "forward") -> Path:
    """Best fit as a combination of per-coefficient trendlines (one direction)."""
    rows = list(fit.options.rows)[:2]
    keep = [k for k, p in enumerate(fit.prepared) if p.trial.direction == direction]
    if not keep:
        keep = list(range(len(fit.prepared)))
        direction = fit.prepared[0].trial.direction
    t = fit.t_fit
    O = np.array([fit.O[k] for k in keep])  # (trials, m, rows)
    R = np.array([fit.R[k] for k in keep])  # (trials, m, rows, 6)
    rho = fit.coeffs.as_array()
    pred = R @ rho
    free = [COEFF_NAMES.index(n) for n in fit.free]
    fig, axes = plt.subplots(1 + len(free), len(rows), figsize=(4.2 * len(rows),
                                                               2.2 * (1 + len(free))),
                             sharex=True, squeeze=False)
    for j, row in enumerate(rows):
        ax = axes[0, j]
        _band(ax, t, O[:, :, j], "#1f5fa8", f"measured {row} (mean ± std)")
        ax.plot(t, pred[:, :, j].mean(0), color="#c0392b", lw=1.4, label="best fit  R rho")
        ax.set_ylabel(f"{row} [N]")
        ax.legend(fontsize=7, loc="best")
        ax.grid(alpha=0.3)
        for i, c in enumerate(free, start=1):
            ax = axes[i, j]
            col = R[:, :, j, c].mean(0)
            ax.plot(t, col, color="#7d3c98", lw=1.2)
            ax.set_ylabel(f"{COEFF_NAMES[c]}\n[N per {COEFF_UNITS[c]}]", fontsize=7)
            ax.set_title(f"{COEFF_NAMES[c]} = {rho[c]:.4g} {COEFF_UNITS[c]}  ->  "
                         f"{np.abs(col).max() * rho[c]:.3g} N peak", fontsize=7)
            ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("time in trial [s]")
    f_c = fit.quality["filter"]["cutoff_hz"]
    fig.suptitle(f"Fig. 4.7 - trendlines ({direction}); filter {f_c:.3g}"
                 f" Hz, lag {1000 * fit.quality['lag_s']:.2f} ms")
    fig.tight_layout()
    return _savefig(fig, Path(out))
