"""The pilot console: a terminal screen read at a glance, and its keyboard.

Units shown: shapes in rad / m against their limits, RTT and ages in ms / s, battery V.

Screen (rich): the joystick plane with every gait's control point and the stick dot, the
active gait, the three shape values as bars between their limits, link health (uplink and
downlink loss, RTT, last telemetry age; LINK LOST when it is silent), battery, the robot's
flags (failsafe, starved, servo lost/stuck, ...), recent events and the log file's path.

Keys (cbreak mode, read between pilot ticks so input never waits on the screen): arrows
move the stick in half steps; q w e / a s d / z x c jump to a gait (shift: half gaits);
space centres; l asks the robot to flash its LED sync pattern (logged); Ctrl-C quits
(the robot holds its last setpoint and the session is released).
"""

from __future__ import annotations

import contextlib
import os
import select
import sys
import termios
import tty
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
from rich.console import Group
from rich.panel import Panel
from rich.table import Table
from rich.text import Text

SYNC_KEY = "l"
ESCAPES = {"\x1b[A": "up", "\x1b[B": "down", "\x1b[C": "right", "\x1b[D": "left",
           "\x1bOA": "up", "\x1bOB": "down", "\x1bOC": "right", "\x1bOD": "left"}
SHORT = {"forward": "F", "backward": "B", "half_forward": "f", "half_backward": "b",
         "turn_ccw": "L", "turn_cw": "R", "half_turn_ccw": "l", "half_turn_cw": "r",
         "steer_forward_left": "\\", "steer_forward_right": "/",
         "steer_backward_left": "/", "steer_backward_right": "\\", "zero": "0"}


def parse_keys(data: str) -> list[str]:
    """Split raw terminal input into key names (arrows) and characters."""
    out, i = [], 0
    while i < len(data):
        if data[i] == "\x1b" and data[i:i + 3] in ESCAPES:
            out.append(ESCAPES[data[i:i + 3]])
            i += 3
        elif data[i] == "\x1b":
            i += 1   # a lone or unknown escape: ignore
        else:
            out.append(data[i])
            i += 1
    return out


class TerminalKeys:
    """Non-blocking key reader on a TTY stdin (cbreak: Ctrl-C still interrupts)."""

    def __init__(self, stream=None) -> None:
        self.stream = stream or sys.stdin
        try:
            self.fd = self.stream.fileno()
            self.ok = os.isatty(self.fd)
        except (OSError, ValueError):   # no real stdin (piped, test runner): no keys
            self.fd, self.ok = -1, False
        self._saved = None

    @contextlib.contextmanager
    def active(self) -> Iterator[TerminalKeys]:
        if self.ok:
            self._saved = termios.tcgetattr(self.fd)
            tty.setcbreak(self.fd)
        try:
            yield self
        finally:
            if self._saved is not None:
                termios.tcsetattr(self.fd, termios.TCSADRAIN, self._saved)

    def read(self) -> list[str]:
        if not self.ok:
            return []
        chunks = []
        while select.select([self.fd], [], [], 0)[0]:
            data = os.read(self.fd, 64)
            if not data:
                break
            chunks.append(data.decode("utf-8", errors="ignore"))
        return parse_keys("".join(chunks))


@dataclass
class ConsoleView:
    """Everything the screen shows, gathered by the caller once per tick."""

    gait: str
    stick: tuple[float, float]          # (forward, rotation)
    input_message: str
    control_points: dict[str, tuple[float, float]]   # name -> (rotation, forward)
    shape: np.ndarray | None            # last commanded (from telemetry)
    shape_measured: np.ndarray | None
    r_min: np.ndarray
    r_max: np.ndarray
    session: str
    uplink_loss: float
    downlink_loss: float
    rtt_s: float | None
    telemetry_age_s: float | None
    battery_V: float | None
    flags: tuple[str, ...]
    log_path: str | None
    events: list[str]
    window_seq: int
    compute_ms: float
    robot: str
    sim_pose: np.ndarray | None = None
    link_lost_s: float = 0.5
    lateness_ms: float = 0.0           # last tick's lateness against its deadline
    skipped: int = 0                   # ticks skipped so far (loop more than a period late)

    @property
    def link_lost(self) -> bool:
        return self.telemetry_age_s is None or self.telemetry_age_s > self.link_lost_s


def joystick_map(view: ConsoleView, cols: int = 25, rows: int = 13) -> Text:
    """The joystick plane (rotation right = clockwise, forward up) with gait points."""
    grid = [[" "] * cols for _ in range(rows)]
    for i in range(rows):
        grid[i][cols // 2] = "│"
    grid[rows // 2] = ["─"] * cols
    grid[rows // 2][cols // 2] = "┼"

    def cell(rot: float, fwd: float) -> tuple[int, int]:
        c = int(round((np.clip(rot, -1, 1) + 1) / 2 * (cols - 1)))
        r = int(round((1 - np.clip(fwd, -1, 1)) / 2 * (rows - 1)))
        return r, c

    active = None
    for name, (rot, fwd) in view.control_points.items():
        r, c = cell(rot, fwd)
        grid[r][c] = SHORT.get(name, "?")
        if name == view.gait:
            active = (r, c)
    sr, sc = cell(view.stick[1], view.stick[0])
    text = Text()
    for i, row in enumerate(grid):
        for j, ch in enumerate(row):
            if (i, j) == (sr, sc):
                text.append("●", style="bold red")
            elif (i, j) == active:
                text.append(ch, style="bold black on yellow")
            elif ch not in " │─┼":
                text.append(ch, style="cyan")
            else:
                text.append(ch, style="dim")
        text.append("\n")
    return text


def _bar(v: float, lo: float, hi: float, width: int = 12) -> str:
    u = float(np.clip((v - lo) / (hi - lo), 0, 1))
    k = int(round(u * (width - 1)))
    return "[" + "".join("█" if i == k else "·" for i in range(width)) + "]"


def render(view: ConsoleView) -> Group:
    head = Text()
    head.append(" AmoeBot pilot ", style="bold white on blue")
    head.append(f"  robot: {view.robot}   session: {view.session}")
    gait = Text()
    gait.append("GAIT ", style="bold")
    gait.append(f" {view.gait} ", style="bold black on yellow")
    gait.append(f"\nstick forward {view.stick[0]:+.2f}  rotation {view.stick[1]:+.2f} (cw +)")
    gait.append(f"\ninput: {view.input_message}")

    shape = Table.grid(padding=(0, 1))
    names = (("a_L", "rad"), ("a_R", "rad"), ("D", "m"))
    for k, (n, u) in enumerate(names):
        lo, hi = float(view.r_min[k]), float(view.r_max[k])
        if view.shape is None:
            shape.add_row(n, "—", f"{lo:.3f}..{hi:.3f} {u}")
            continue
        v = float(view.shape[k])
        shape.add_row(n, f"{v:6.3f} {u}", _bar(v, lo, hi), f"{lo:.2f}..{hi:.2f}")

    link = Text()
    if view.link_lost:
        age = "never" if view.telemetry_age_s is None else f"{view.telemetry_age_s:.1f} s ago"
        link.append(" LINK LOST ", style="bold white on red")
        link.append(f" last telemetry {age}; the robot holds its last setpoint (failsafe)\n")
    else:
        link.append(" LINK OK ", style="bold black on green")
        link.append(f" telemetry {1000 * view.telemetry_age_s:.0f} ms ago\n")
    rtt = "—" if view.rtt_s is None else f"{1000 * view.rtt_s:.0f} ms"
    link.append(f"loss up {100 * view.uplink_loss:.0f} %  down {100 * view.downlink_loss:.0f} %"
                f"  RTT {rtt}  window #{view.window_seq}  compute {view.compute_ms:.2f} ms"
                f"  late {view.lateness_ms:.1f} ms  skipped {view.skipped}\n")
    bat = "—" if view.battery_V is None else f"{view.battery_V:.2f} V"
    link.append(f"battery {bat}   ")
    shown = [f for f in view.flags if f not in ("torque_on", "session")]
    if view.session in ("refused_busy", "taken_over"):
        link.append(f" {view.session.upper().replace('_', ' ')} ", style="bold white on red")
        link.append(" another pilot has the robot (--take-over to take it)\n")
    if "failsafe" in view.flags:
        link.append(" FAILSAFE ", style="bold white on red")
        link.append(" ")
    link.append("flags: " + (", ".join(shown) if shown else "none"))
    if view.sim_pose is not None:
        x, y, th = view.sim_pose
        link.append(f"\nemulator pose x {x:.3f} m  y {y:.3f} m  theta {th:+.3f} rad")

    foot = Text()
    foot.append(f"log: {view.log_path or '(none)'}\n", style="dim")
    for e in view.events[-3:]:
        foot.append(f"• {e}\n")
    foot.append("keys: arrows move stick · q w e / a s d / z x c gaits (shift = half) · "
                f"space centre · {SYNC_KEY} LED sync · Ctrl-C quit", style="dim")

    top = Table.grid(padding=(0, 2))
    top.add_row(Panel(joystick_map(view), title="joystick / gait map", expand=False),
                Group(gait, Text(""), Panel(shape, title="shape (commanded)", expand=False)))
    return Group(head, top, Panel(link, title="link", expand=False), foot)
