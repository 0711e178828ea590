"""Scripted missions (the thesis' waypoint and figure-eight runs, §4.3.5, Fig. 4.14/4.16)
flown by a simple closed-loop pilot through the same pilot loop and link as a person.

Units: m, rad, s; poses (x, y, theta) in the tank frame.

The pilot sees only the robot's pose (ground truth in the emulator; a vision track or a
live pose feed on hardware) and answers with joystick commands, once per 10 Hz tick:
face the next waypoint with a turn gait, then swim to it with a straight gait. Which way a
gait really moves the robot is *learned* while flying: each gait starts from the library's
prediction (`predicted(name)`: displacement and turn per cycle over the period) and its
estimate is updated from the pose change over each full gait cycle it was held for. Time
reversal pairs share one estimate (backward = -forward, turn_cw = -turn_ccw), so a single
surprise is enough to fix both. That keeps the pilot honest when a library's predictions
and the real (or emulated) robot disagree, as the thesis' robot's angular momentum did.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from amoebot.host.emulator import Emulator
from amoebot.host.inputs import FunctionSource
from amoebot.host.pilot import PilotLoop
from amoebot.host.session import LockstepSim
from amoebot.shared.gaits.library import load_library

REACH_M = 0.15           # a waypoint counts as reached within this distance of the centre
GO_RAD = math.radians(25)
STOP_GO_RAD = math.radians(50)
STICK = {"forward": (1.0, 0.0), "backward": (-1.0, 0.0), "turn_ccw": (0.0, -1.0),
         "turn_cw": (0.0, 1.0), "zero": (0.0, 0.0)}
PAIR = {"forward": ("forward", 1.0), "backward": ("forward", -1.0),
        "turn_ccw": ("turn_ccw", 1.0), "turn_cw": ("turn_ccw", -1.0)}


def wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def course(kind: str, tank_m: tuple[float, float], scale: float = 1.0, n8: int = 12
           ) -> np.ndarray:
    """Waypoints (n, 2) in m. waypoints: a loop of four points around the tank centre;
    figure-eight: `n8` (12) points along a lemniscate around two imaginary posts."""
    W, H = tank_m
    c = np.array([W / 2, H / 2])
    if kind == "waypoints":
        pts = np.array([[0.28 * W, 0.0], [0.0, 0.25 * H], [-0.28 * W, 0.0], [0.0, -0.25 * H]])
    elif kind == "figure-eight":
        s = np.linspace(0, 2 * np.pi, n8, endpoint=False) + np.pi / n8
        pts = np.column_stack([0.32 * W * np.sin(s), 0.55 * H * np.sin(s) * np.cos(s)])
    else:
        raise ValueError(f"unknown mission {kind!r}: waypoints or figure-eight")
    return c + scale * pts


@dataclass
class GaitEstimate:
    vx: float        # net body-frame forward speed (m/s) of the pair's reference gait
    omega: float     # net turn rate (rad/s, counter-clockwise +) of the reference gait
    updates: int = 0


class WaypointPilot:
    """Chooses joystick commands from the pose; see the module docstring."""

    def __init__(self, library, waypoints: np.ndarray, pose_fn, reach_m: float = REACH_M
                 ) -> None:
        self.lib = library
        self.wp = np.asarray(waypoints, dtype=float)
        self.pose_fn = pose_fn
        self.reach = reach_m
        self.k = 0
        self.gait = "zero"
        self.since = 0.0
        self.going = False
        self.history: list[tuple[float, np.ndarray]] = []
        pf, pt = library.predicted("forward"), library.predicted("turn_ccw")
        self.period = {n: max(float(library.predicted(n)["period_s"]), 0.5) for n in PAIR}
        self.est = {
            "forward": GaitEstimate(pf["dx_per_cycle_m"] / max(pf["period_s"], 1e-6), 0.0),
            "turn_ccw": GaitEstimate(0.0, pt["dtheta_per_cycle_rad"] / max(pt["period_s"],
                                                                           1e-6)),
        }
        self.closest = np.full(len(self.wp), np.inf)
        self.reached_t: list[float] = []
        self.trace: list[tuple[float, float, float, float, str]] = []
        self.stale = 0                    # ticks without a fresh pose

    @property
    def done(self) -> bool:
        return self.k >= len(self.wp)

    def _learn(self, t: float, g: np.ndarray) -> None:
        """Update the active gait's estimate from its last full cycle of pose."""
        if self.gait not in PAIR:
            return
        T = self.period[self.gait]
        if t - self.since < T + 0.5:
            return
        old = None
        for tt, gg in reversed(self.history):
            if tt <= t - T:
                old = (tt, gg)
                break
        if old is None:
            return
        t0, g0 = old
        c, s = math.cos(g0[2]), math.sin(g0[2])
        dx, dy = g[0] - g0[0], g[1] - g0[1]
        vx = (c * dx + s * dy) / (t - t0)
        om = wrap(g[2] - g0[2]) / (t - t0)
        ref, sign = PAIR[self.gait]
        e = self.est[ref]
        a = 0.15
        if ref == "forward":
            e.vx = (1 - a) * e.vx + a * sign * vx
        else:
            e.omega = (1 - a) * e.omega + a * sign * om
        e.updates += 1

    def command(self, t: float) -> tuple[float, float]:
        pose = self.pose_fn()
        if pose is None:                  # no (fresh) pose: hold until it comes back
            self.stale += 1
            if self.gait != "zero":
                self.gait, self.since = "zero", t
            return STICK["zero"]
        g = np.asarray(pose, dtype=float)
        self.history.append((t, g.copy()))
        if len(self.history) > 2000:
            del self.history[:1000]
        d_all = np.hypot(*(self.wp - g[:2]).T)
        self.closest = np.minimum(self.closest, d_all)
        while not self.done and d_all[self.k] <= self.reach:
            self.k += 1
            self.reached_t.append(t)
            self.going = False
        self._learn(t, g)
        if self.done:
            gait = "zero"
        elif self.gait in PAIR and t - self.since < self.dwell_s(self.gait, g):
            gait = self.gait      # hold: a gait moves the robot only over whole cycles
        else:
            gait = self._choose(g)
        if gait != self.gait:
            self.gait = gait
            self.since = t
        self.trace.append((t, g[0], g[1], g[2], gait))
        return STICK[gait]

    def dwell_s(self, gait: str, g: np.ndarray) -> float:
        """How long to hold a gait once chosen: one full cycle for the straight gaits;
        for turns, the time the estimated turn rate needs to face the target (at least a
        quarter cycle, at most one cycle)."""
        T = self.period[gait]
        if gait in ("forward", "backward"):
            return T
        err = abs(self._heading_error(g)[1])
        om = abs(self.est["turn_ccw"].omega)
        need = err / om if om > 1e-6 else T
        return float(np.clip(need, 0.25 * T, T))

    def _heading_error(self, g: np.ndarray) -> tuple[str, float]:
        """(straight gait toward the target, heading error it leaves, rad)."""
        w = self.wp[self.k]
        bearing = wrap(math.atan2(w[1] - g[1], w[0] - g[0]) - g[2])   # in the body frame
        vx = self.est["forward"].vx
        plus = "forward" if vx >= 0 else "backward"      # the gait that moves along +x
        minus = "backward" if plus == "forward" else "forward"
        if abs(bearing) < math.pi / 2:
            return plus, bearing
        return minus, wrap(bearing - math.pi)

    def _choose(self, g: np.ndarray) -> str:
        straight, err = self._heading_error(g)
        limit = STOP_GO_RAD if self.going else GO_RAD
        if abs(err) <= limit:
            self.going = True
            return straight
        self.going = False
        om = self.est["turn_ccw"].omega
        want_ccw = err > 0
        return "turn_ccw" if (om >= 0) == want_ccw else "turn_cw"


@dataclass
class MissionResult:
    kind: str
    completed: bool
    time_s: float
    path_m: float
    waypoints: np.ndarray
    closest_m: np.ndarray
    reached_t: list[float]
    log_path: str
    truth_path: str | None
    plot_path: str | None
    contacts: int | None          # wall contacts (None: not observable, on hardware)
    stats: dict = field(default_factory=dict)
    simulated: bool = True

    def report(self) -> str:
        clock = "simulated" if self.simulated else "real time"
        walls = (f"{self.contacts} wall contact(s)" if self.contacts is not None
                 else "wall contacts not observed")
        lines = [f"mission {self.kind}: {'COMPLETED' if self.completed else 'NOT completed'} "
                 f"in {self.time_s:.1f} s ({clock}), path length {self.path_m:.2f} m, "
                 f"{walls}"]
        for i, (w, d) in enumerate(zip(self.waypoints, self.closest_m, strict=True)):
            when = f" reached at {self.reached_t[i]:.1f} s" if i < len(self.reached_t) else ""
            lines.append(f"  waypoint {i + 1} ({w[0]:.2f}, {w[1]:.2f}) m: closest "
                         f"{d:.3f} m{when}")
        lines.append(f"pilot log: {self.log_path}")
        if self.truth_path:
            lines.append(f"truth log: {self.truth_path}")
        if self.plot_path:
            lines.append(f"plot: {self.plot_path}")
        return "\n".join(lines)


def plot_mission(pilot: WaypointPilot, tank_m: tuple[float, float], path: str, title: str
                 ) -> None:
    """Path coloured by gait, waypoints numbered (thesis Fig. 4.14/4.16)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection

    tr = pilot.trace
    if len(tr) < 2:
        return
    xy = np.array([[x, y] for _, x, y, _, _ in tr])
    gaits = [gname for *_, gname in tr]
    names = sorted(set(gaits))
    cmap = plt.get_cmap("tab10")
    colour = {n: cmap(i % 10) for i, n in enumerate(names)}
    segs = np.stack([xy[:-1], xy[1:]], axis=1)
    fig, ax = plt.subplots(figsize=(7, 7 * tank_m[1] / tank_m[0] + 0.5))
    ax.add_collection(LineCollection(segs, colors=[colour[g] for g in gaits[:-1]], lw=2))
    for n in names:
        ax.plot([], [], color=colour[n], lw=3, label=n)
    for i, w in enumerate(pilot.wp):
        ax.add_patch(plt.Circle(w, pilot.reach, fill=False, ls="--", color="k"))
        ax.text(w[0], w[1], str(i + 1), ha="center", va="center")
    ax.plot([0, tank_m[0], tank_m[0], 0, 0], [0, 0, tank_m[1], tank_m[1], 0], "k-", lw=1)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title)
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _fly(kind: str, loop: PilotLoop, wp_pilot: WaypointPilot, clock, timeout_s: float,
         progress: bool, clock_name: str) -> float:
    """Run the pilot loop until the course is done or timeout_s; returns the start time."""
    t0 = clock.now()
    prog = None
    if progress:
        from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

        prog = Progress(TextColumn("[bold]{task.description}"), BarColumn(),
                        TextColumn("{task.completed}/{task.total} waypoints"),
                        TextColumn(clock_name + " {task.fields[sim]:.0f} s"),
                        TimeElapsedColumn())
        task = prog.add_task(kind, total=len(wp_pilot.wp), sim=0.0)
        prog.start()
    try:
        def stop() -> bool:
            if prog is not None:
                prog.update(task, completed=wp_pilot.k, sim=clock.now() - t0)
            return wp_pilot.done or clock.now() - t0 >= timeout_s

        loop.run(stop=stop)
        # hold still a moment so the logs end on a settled robot
        loop.run(until=clock.now() - loop.scheduler.t0 + 0.5)
    finally:
        if prog is not None:
            prog.stop()
        loop.shutdown()
    return t0


def _result(kind: str, wp_pilot: WaypointPilot, clock, t0: float, loop: PilotLoop,
            tank: tuple[float, float], log_path: str, truth: str | None,
            plot_path: str | None, contacts: int | None, simulated: bool) -> MissionResult:
    xy = np.array([[x, y] for _, x, y, _, _ in wp_pilot.trace])
    path_m = float(np.sum(np.hypot(*np.diff(xy, axis=0).T))) if len(xy) > 1 else 0.0
    t_done = (wp_pilot.reached_t[-1] if wp_pilot.done else clock.now()) - t0
    if plot_path:
        plot_mission(wp_pilot, tank, plot_path, f"{kind}: {t_done:.0f} s, {path_m:.2f} m")
    return MissionResult(kind, wp_pilot.done, t_done, path_m, wp_pilot.wp, wp_pilot.closest,
                         [t - t0 for t in wp_pilot.reached_t], log_path, truth, plot_path,
                         contacts, {"pilot_resyncs": loop.planner.resyncs,
                                    "stale_pose_ticks": wp_pilot.stale,
                                    "estimates": {k: vars(v) for k, v in
                                                  wp_pilot.est.items()}}, simulated)


def run_mission(kind: str, emu: Emulator, robot, gaits_path: str | None, log_path: str,
                timeout_s: float = 1800.0, scale: float = 1.0, plot_path: str | None = None,
                progress: bool = False, reach_m: float = REACH_M,
                waypoints: np.ndarray | None = None,
                sync_every_s: float | None = None) -> MissionResult:
    """Fly a mission in the lock-step emulator; returns the result (and writes the logs).
    `waypoints` (n, 2) m replaces the named course (tests fly shorter ones)."""
    lib = load_library(gaits_path)
    tank = (emu.tank.W, emu.tank.H)
    wps = course(kind, tank, scale) if waypoints is None else np.asarray(waypoints, float)
    sim = LockstepSim(emu)
    log = sim.log(log_path, robot.source, str(lib.path))
    log.note(f"mission {kind}: waypoints {np.round(wps, 3).tolist()} m, reach {reach_m} m")
    link = sim.link(log, nonce=0xA0EB07 + emu.seed)
    wp_pilot = WaypointPilot(lib, wps, lambda: emu.pose, reach_m)
    loop = PilotLoop(link, lib, robot, FunctionSource(wp_pilot.command, "mission pilot"), log,
                     sim.clock)
    loop.sync_every_s = sync_every_s
    try:
        t0 = _fly(kind, loop, wp_pilot, sim.clock, timeout_s, progress, "sim")
    finally:
        log.note(f"mission {kind} {'completed' if wp_pilot.done else 'not completed'}")
        log.close()
        emu.flush_truth()
    res = _result(kind, wp_pilot, sim.clock, t0, loop, tank, log_path,
                  emu.truth.path if emu.truth else None, plot_path, emu.contacts, True)
    emu.close()
    return res


def run_mission_live(kind: str, robot, host: str, port: int, feed, tank_m: tuple[float, float],
                     gaits_path: str | None, log_path: str, timeout_s: float = 1800.0,
                     scale: float = 1.0, plot_path: str | None = None,
                     progress: bool = False, reach_m: float = REACH_M,
                     waypoints: np.ndarray | None = None, sync_every_s: float | None = None,
                     takeover: bool = False) -> MissionResult:
    """Fly a mission on a robot reached over UDP, in real time, with poses from `feed`
    (a `PoseFeed`: a tracker's live output). Same pilot, loop and logs as in the emulator."""
    from amoebot.host.clock import RealClock
    from amoebot.host.link import RobotLink, UdpTransport
    from amoebot.shared.pilot_log import PilotLogWriter

    lib = load_library(gaits_path)
    wps = course(kind, tank_m, scale) if waypoints is None else np.asarray(waypoints, float)
    clock = RealClock()
    log = PilotLogWriter(log_path, robot=robot.source,
                         gaits=str(lib.path), clock=clock.now)
    log.note(f"mission {kind} (live pose feed on UDP {feed.port}): waypoints "
             f"{np.round(wps, 3).tolist()} m, reach {reach_m} m")
    link = RobotLink(UdpTransport(host, port), clock.now, log=log)
    wp_pilot = WaypointPilot(lib, wps, feed.pose, reach_m)
    loop = PilotLoop(link, lib, robot, FunctionSource(wp_pilot.command, "mission pilot"), log,
                     clock, takeover=takeover)
    loop.sync_every_s = sync_every_s
    try:
        t0 = _fly(kind, loop, wp_pilot, clock, timeout_s, progress, "t")
    finally:
        log.note(f"mission {kind} {'completed' if wp_pilot.done else 'not completed'}")
        log.close()
    return _result(kind, wp_pilot, clock, t0, loop, tank_m, log_path, None, plot_path, None,
                   False)
