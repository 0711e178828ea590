"""A synthetic lab run for trying and testing the video pipeline without the emulator:
the model swims a scripted sequence of sinusoidal gaits, giving a ground-truth pose log
(formats.md, truth log v1) and a matching pilot log (gait, window, telemetry and sync
records), with the LED flashing the `[led_sync]` pattern when the log says `sync`.

Units: s, m, rad. Clocks: the simulation/truth clock t; the pilot log's clock is
t + log_lead_s; the robot clock (windows, telemetry) is t + robot_clock_s.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from amoebot.shared.robot import Robot

# (gait name, a_L amplitude rad, a_R amplitude rad, D amplitude m)
# Within the description's speed limits at the default 2 s period (servo 2.5 rad/s,
# actuator 24 mm/s: D amplitude 7 mm).
DEFAULT_SCRIPT = (("forward", 0.45, 0.45, 0.007), ("turn_ccw", 0.1, 0.55, 0.007),
                  ("forward", 0.45, 0.45, 0.007), ("steer_forward_right", 0.55, 0.25, 0.007))


@dataclass
class SyntheticRun:
    truth_path: str
    log_path: str
    period_s: float
    log_lead_s: float
    sync_truth_s: list[float]
    segments: list[tuple[str, float, float]] = field(default_factory=list)  # name, t0, t1


def make_run(out_dir: str | Path, robot: Robot, cycles_per_gait: int = 3,
             period_s: float = 2.0, script=DEFAULT_SCRIPT, tank_m=(1.2, 0.9),
             start=(0.35, 0.4, 0.3), log_lead_s: float = 1.3, robot_clock_s: float = 5.0,
             latency_s: float = 0.0, sync_at: tuple[float, ...] = (0.4,),
             sync_at_end: bool = True, dt_truth: float = 0.01) -> SyntheticRun:
    from amoebot.shared.dynamics import ShapeTrajectory, simulate_free
    from amoebot.shared.hydro import AmoebotModel
    from amoebot.shared.pilot_log import PilotLogWriter
    from amoebot.shared.truth_log import TruthLogWriter
    from amoebot.vision.sync import led_pattern

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    bits, bit_period = led_pattern()
    T_pat = len(bits) * bit_period
    lead_in = T_pat + 0.6            # the first flash happens before the gaits start
    seg_T = cycles_per_gait * period_s
    t_end = lead_in + len(script) * seg_T + (T_pat + 0.6 if sync_at_end else 0.3)
    t = np.arange(0.0, t_end + 1e-9, dt_truth)
    mean = np.array([1.2, 1.2, 0.2])
    amp = np.zeros((len(t), 3))
    segs = []
    ramp = min(0.5, period_s / 3)
    for k, (_name, aL, aR, aD) in enumerate(script):
        t0 = lead_in + k * seg_T
        # Amplitudes blend over `ramp` s (raised cosine) so the shape stays smooth.
        wgt = np.clip(np.minimum(t - t0 + ramp / 2, t0 + seg_T + ramp / 2 - t) / ramp, 0, 1)
        wgt = 0.5 - 0.5 * np.cos(np.pi * wgt)
        amp += wgt[:, None] * np.array([aL, aR, aD])
        segs.append((_name, t0, t0 + seg_T))
    # D leads the fin angles by a quarter cycle: the stroke is done long, the return short.
    w = 2 * np.pi / period_s
    phase = np.array([0.0, 0.0, np.pi / 2])
    r = mean + amp * np.sin(w * (t[:, None] - lead_in) + phase)
    r = np.clip(r, robot.r_min + 1e-3, robot.r_max - 1e-3)
    traj = ShapeTrajectory.from_samples(t, r)
    model = AmoebotModel(robot)
    sim = simulate_free(model, traj, t_end=float(t[-1]), dt=0.005, g0=start)
    g = np.column_stack([np.interp(t, sim.t, sim.g[:, i]) for i in range(3)])
    r_s, _, _ = traj(t)
    sync_truth = [float(s) for s in sync_at]
    if sync_at_end:
        sync_truth.append(float(lead_in + len(script) * seg_T + 0.3))
    led = np.zeros(len(t), int)
    for s in sync_truth:
        k = np.floor((t - s) / bit_period + 1e-9).astype(int)
        inside = (k >= 0) & (k < len(bits))
        led[inside] = bits[k[inside]].astype(int)
    truth_path = str(out / "truth.csv")
    with TruthLogWriter(truth_path, tank_m, {"source": "amoebot.vision.synthetic"}) as tw:
        tw.write(t, g, r_s, led)
    clock = {"t": 0.0}
    log_path = str(out / "pilot.jsonl")
    events: list[tuple[float, str, dict]] = []
    for name, t0, _t1 in segs:
        events.append((t0, "gait", {"name": name}))
    events.append((0.0, "gait", {"name": "zero"}))
    events.append((segs[-1][2], "gait", {"name": "zero"}))
    for s in sync_truth:
        events.append((s - latency_s, "sync", {}))
    horizon = 20
    for k, tw0 in enumerate(np.arange(0.0, t_end - 0.2, 0.1)):
        tk = tw0 + np.arange(horizon) * 0.01
        events.append((tw0 - 0.05, "window", {"seq": k, "t_robot_start": tw0 + robot_clock_s,
                                              "shapes": traj(tk)[0]}))
        rr = traj(np.array([tw0]))[0][0]
        events.append((tw0 + latency_s, "telemetry", {"t_robot": tw0 + robot_clock_s,
                                                      "shape": rr}))
    events.sort(key=lambda e: e[0])
    with PilotLogWriter(log_path, robot=robot.source, gaits=None,
                        clock=lambda: clock["t"], wall=lambda: 1.7e9 + clock["t"]) as lw:
        for te, kind, d in events:
            clock["t"] = max(te + log_lead_s, 0.0)
            if kind == "gait":
                lw.gait(d["name"])
            elif kind == "sync":
                lw.sync("led_sync")
            elif kind == "window":
                lw.window(d["seq"], d["t_robot_start"], 0.01, d["shapes"])
            else:
                lw.telemetry(d["t_robot"], d["shape"], d["shape"], 11.1, [], {})
    return SyntheticRun(truth_path, log_path, period_s, log_lead_s, sync_truth,
                        [(n, a + log_lead_s, b + log_lead_s) for n, a, b in segs])


def write_demo_library(path: str | Path, period_s: float) -> str:
    """A copy of the shipped gait library whose gaits' periods are `period_s`, so that
    `vision validate` counts a synthetic run's cycles right (the other predictions are
    the shipped library's)."""
    from amoebot.shared.gaits.library import load_library, save_library

    lib = load_library()
    for g in lib.gaits.values():
        if not g.is_zero:
            g.predicted["period_s"] = float(period_s)
    save_library(path, lib)
    return str(path)
