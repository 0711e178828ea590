"""What the pilot log says happened, on the log's clock (host s since the log started).

Units: t s (pilot-log time), shapes (a_L rad, a_R rad, D m), body velocity (m/s, m/s,
rad/s). Windows are stamped in robot time (`t_robot_start`); telemetry pairs robot time
with the host's receive time, which gives the robot-to-host clock offset (the median of
t - t_robot, i.e. including the link's one-way latency).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from amoebot.shared.errors import FileFormatError
from amoebot.shared.pilot_log import PilotLog


def robot_to_host_offset(log: PilotLog) -> float | None:
    tel = log.telemetry
    if len(tel["t"]) == 0:
        return None
    return float(np.median(tel["t"] - tel["t_robot"]))


def commanded_shapes(log: PilotLog) -> tuple[np.ndarray, np.ndarray]:
    """(t (n,) log s, r (n, 3)): the shapes the windows command, later windows replacing
    the overlapping tails of earlier ones (their horizon is longer than their period)."""
    w = log.window
    if len(w["t"]) == 0:
        raise FileFormatError(f"{log.path}: no window records, so no commanded shapes")
    off = robot_to_host_offset(log)
    if off is None:
        starts = w["t"]          # no telemetry: assume windows start when sent
    else:
        starts = w["t_robot_start"] + off
    order = np.argsort(starts, kind="stable")
    ts, rs = [], []
    for j, i in enumerate(order):
        sh = w["shapes"][i]
        tk = starts[i] + np.arange(len(sh)) * w["period"][i]
        if j + 1 < len(order):
            keep = tk < starts[order[j + 1]] - 1e-9
            tk, sh = tk[keep], sh[keep]
        ts.append(tk)
        rs.append(sh)
    t = np.concatenate(ts)
    r = np.concatenate(rs)
    keep = np.concatenate([[True], np.diff(t) > 1e-9])
    return t[keep], r[keep]


@dataclass
class GaitSegment:
    gait: str
    t0: float
    t1: float


def gait_segments(log: PilotLog, t_end: float) -> list[GaitSegment]:
    g = log.gait
    out = []
    for k, (t, name) in enumerate(zip(g["t"], g["gait"], strict=True)):
        t1 = g["t"][k + 1] if k + 1 < len(g["t"]) else t_end
        if t1 > t:
            out.append(GaitSegment(name, float(t), float(t1)))
    return out


def gait_at(log: PilotLog, t: np.ndarray) -> np.ndarray:
    """Name of the active gait at log times t ('' before the first gait record)."""
    g = log.gait
    names = np.array(["", *g["gait"]], dtype=object)
    idx = np.searchsorted(g["t"], np.asarray(t), side="right")
    return names[idx]


def measured_shapes(log: PilotLog) -> tuple[np.ndarray, np.ndarray]:
    """(t (n,) log s, r (n, 3)) from telemetry `shape_measured` (what the servos report,
    after the firmware's slew limits), on the robot clock mapped to the log clock."""
    tel = log.telemetry
    if len(tel["t"]) < 4:
        raise FileFormatError(f"{log.path}: fewer than 4 telemetry records, no measured shapes")
    t = tel["t_robot"] + robot_to_host_offset(log)
    order = np.argsort(t, kind="stable")
    t, r = t[order], tel["shape_measured"][order]
    keep = np.concatenate([[True], np.diff(t) > 1e-9])
    return t[keep], r[keep]


def logged_shapes(log: PilotLog, source: str = "auto") -> tuple[np.ndarray, np.ndarray, str]:
    """Shapes to drive the model with: "telemetry" (measured), "windows" (commanded), or
    "auto" (telemetry when there are at least 5 Hz of it, else windows)."""
    if source not in ("auto", "telemetry", "windows"):
        raise ValueError(f"shape source must be auto, telemetry or windows, not {source!r}")
    if source == "auto":
        tel_t = log.telemetry["t"]
        dense = len(tel_t) >= 4 and (tel_t[-1] - tel_t[0]) / max(len(tel_t) - 1, 1) <= 0.2
        source = "telemetry" if dense else "windows"
    if source == "telemetry":
        return (*measured_shapes(log), "telemetry shape_measured")
    return (*commanded_shapes(log), "window commands")


def predicted_motion(log: PilotLog, model, dt: float = 0.005, source: str = "auto"):
    """Simulate the free robot (shared.dynamics: the momentum form of 4.27 with the
    shape prescribed) from the logged shapes (see `logged_shapes`), from rest at the
    identity pose: SimResult with t on the log clock."""
    from amoebot.shared.dynamics import ShapeTrajectory, simulate_free

    t, r, _ = logged_shapes(log, source)
    if len(t) < 4 or t[-1] - t[0] < 4 * dt:
        raise FileFormatError(f"{log.path}: too few commanded shapes to simulate")
    traj = ShapeTrajectory.from_samples(t, r)
    return simulate_free(model, traj, t_end=float(t[-1]), dt=dt, t_start=float(t[0]))
