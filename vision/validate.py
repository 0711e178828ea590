"""Validation: tracked displacement and rotation per gait cycle against the model.

Units: displacements dx, dy in m in the body frame at the start of each cycle (dx forward
= +x body), rotations dtheta in rad (counter-clockwise +), times in s on the log clock.

This is the thesis' claim under test: coefficients identified on the constrained rig
predict free swimming. For each cycle of each commanded gait (the cycle length is the
gait's period from the library, cycles counted from the gait record), the tracked
motion is compared with (a) the model (shared.dynamics.simulate_free) driven by the
logged, commanded shapes over the whole run, so momentum carried between cycles is
included, and (b) the library's own per-cycle prediction. The first cycle after a gait
change is marked as a transition (the control field is still converging on the gait).
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from typing import Any

import numpy as np

from amoebot.shared.errors import AmoebotError
from amoebot.shared.fileio import atomic_file, atomic_write_text
from amoebot.shared.gaits import se2
from amoebot.vision.kalman import wrap
from amoebot.vision.logtime import gait_segments


class ValidationError(AmoebotError):
    pass


@dataclass
class Cycle:
    gait: str
    index: int
    t0: float
    t1: float
    tracked: np.ndarray     # dx m, dy m, dtheta rad
    model: np.ndarray
    library: np.ndarray
    transition: bool
    observed: bool = True   # the marker was seen near both ends of the cycle


def _interp_pose(t: np.ndarray, pose: np.ndarray, tq: np.ndarray) -> np.ndarray:
    th = np.unwrap(pose[:, 2])
    return np.column_stack([np.interp(tq, t, pose[:, 0]), np.interp(tq, t, pose[:, 1]),
                            np.interp(tq, t, th)])


def body_displacement(p0: np.ndarray, p1: np.ndarray) -> np.ndarray:
    """(..., 3) poses -> displacement of p1 in the body frame of p0 (m, m, rad): the
    group difference g0^-1 g1 on SE(2), the frame in which the thesis states per-cycle
    displacement (g-dot = R(theta) xi, 4.1-4.4)."""
    return se2.compose(se2.inverse(p0), p1)


def cycles(log: Any, library: Any, track_t_log: np.ndarray, track_pose: np.ndarray,
           sim_t: np.ndarray, sim_g: np.ndarray, detected: np.ndarray | None = None,
           max_gap_s: float = 0.15) -> list[Cycle]:
    """Per-cycle motion. `detected` (bool per track row) marks frames with a detection; a
    cycle whose start or end is farther than `max_gap_s` from one is flagged unobserved
    (an occlusion: the smoother only bridges it) and left out of the summary."""
    t_det = track_t_log if detected is None else track_t_log[np.asarray(detected, bool)]

    def seen(tq: np.ndarray) -> np.ndarray:
        if len(t_det) == 0:
            return np.zeros(len(tq), bool)
        i = np.clip(np.searchsorted(t_det, tq), 1, max(len(t_det) - 1, 1))
        near = np.minimum(np.abs(t_det[i - 1] - tq), np.abs(t_det[np.minimum(i, len(t_det)
                                                                           - 1)] - tq))
        return near <= max_gap_s

    t_lo = max(track_t_log[0], sim_t[0])
    t_hi = min(track_t_log[-1], sim_t[-1])
    out: list[Cycle] = []
    for seg in gait_segments(log, t_end=t_hi):
        if seg.gait == "zero" or seg.gait not in library.names:
            continue
        pred = library.predicted(seg.gait)
        T = float(pred["period_s"])
        if not np.isfinite(T) or T <= 0:
            continue
        k = np.arange(int(np.floor((seg.t1 - seg.t0) / T + 1e-9)))
        a, b = seg.t0 + k * T, seg.t0 + (k + 1) * T
        keep = (a >= t_lo) & (b <= t_hi)
        a, b, k = a[keep], b[keep], k[keep]
        if len(a) == 0:
            continue
        tr = body_displacement(_interp_pose(track_t_log, track_pose, a),
                               _interp_pose(track_t_log, track_pose, b))
        md = body_displacement(_interp_pose(sim_t, sim_g, a), _interp_pose(sim_t, sim_g, b))
        lib = np.array([pred["dx_per_cycle_m"], pred["dy_per_cycle_m"],
                        pred["dtheta_per_cycle_rad"]], dtype=float)
        obs = seen(a) & seen(b)
        for j in range(len(a)):
            out.append(Cycle(seg.gait, int(k[j]), float(a[j]), float(b[j]), tr[j], md[j], lib,
                             bool(k[j] == 0), bool(obs[j])))
    return out


def summarise(cyc: list[Cycle], include_transitions: bool = False) -> list[dict[str, Any]]:
    rows = []
    for g in dict.fromkeys(c.gait for c in cyc):
        cs = [c for c in cyc if c.gait == g and c.observed
              and (include_transitions or not c.transition)]
        if not cs:
            cs = [c for c in cyc if c.gait == g and c.observed]
        if not cs:
            continue
        tr = np.array([c.tracked for c in cs])
        md = np.array([c.model for c in cs])
        err = tr - md
        err[:, 2] = wrap(err[:, 2])
        rows.append({"gait": g, "cycles": len(cs),
                     "tracked": tr.mean(axis=0), "tracked_std": tr.std(axis=0),
                     "model": md.mean(axis=0), "library": cs[0].library,
                     "rms_error": np.sqrt(np.mean(err ** 2, axis=0))})
    return rows


def write_cycles_csv(cyc: list[Cycle], path: str) -> None:
    import io


    f = io.StringIO()
    f.write("# amoebot validation v1\n# units: t s (log clock), dx m, dy m (body frame at "
            "cycle start), dtheta rad\n")
    w = csv.writer(f, lineterminator="\n")
    w.writerow(["gait", "cycle", "t0", "t1", "transition", "observed",
                "tracked_dx", "tracked_dy", "tracked_dtheta",
                "model_dx", "model_dy", "model_dtheta",
                "library_dx", "library_dy", "library_dtheta"])
    for c in cyc:
        w.writerow([c.gait, c.index, f"{c.t0:.4f}", f"{c.t1:.4f}", int(c.transition),
                    int(c.observed),
                    *(f"{v:.6g}" for v in (*c.tracked, *c.model, *c.library))])
    atomic_write_text(path, f.getvalue())


def plot_validation(rows: list[dict[str, Any]], cyc: list[Cycle], path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(13, 4.2))
    labels = [r["gait"] for r in rows]
    x = np.arange(len(rows))
    for ax, j, name, unit, sc in zip(axes, range(3), ("dx (forward)", "dy (left)", "dtheta"),
                                     ("mm", "mm", "deg"), (1000, 1000, 180 / np.pi),
                                     strict=True):
        ax.bar(x - 0.27, [r["tracked"][j] * sc for r in rows], 0.27,
               yerr=[r["tracked_std"][j] * sc for r in rows], label="tracked")
        ax.bar(x, [r["model"][j] * sc for r in rows], 0.27, label="model (logged shapes)")
        ax.bar(x + 0.27, [r["library"][j] * sc for r in rows], 0.27, label="library")
        ax.set_xticks(x, labels, rotation=35, ha="right", fontsize=8)
        ax.set_title(f"{name} per cycle ({unit})")
        ax.axhline(0, color="0.5", lw=0.8)
    axes[0].legend(fontsize=8)
    fig.suptitle("tracked vs. predicted motion per gait cycle")
    fig.tight_layout()
    with atomic_file(path, "wb") as fh:
        fig.savefig(fh, format="png", dpi=110)
    plt.close(fig)
