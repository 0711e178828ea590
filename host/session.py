"""Wiring of the host parts into runnable sessions. Units: s, m, rad.

- `LockstepSim`: the emulator on a `VirtualClock` with in-process links (missions, tests,
  benchmarks): deterministic for a seed, as fast as the machine allows.
- `console_loop`: the real-time pilot with the terminal console.
- `console_view`: what the console shows, gathered from the pilot and its link.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from amoebot.host.clock import VirtualClock
from amoebot.host.console import SYNC_KEY, ConsoleView, render
from amoebot.host.emulator import Emulator
from amoebot.host.inputs import KeyboardSource
from amoebot.host.link import RobotLink, VirtualTransport
from amoebot.host.pilot import PilotLoop
from amoebot.shared.pilot_log import PilotLogWriter


def default_log_path(kind: str = "pilot") -> str:
    stamp = datetime.now(UTC).strftime("%Y%m%d-%H%M%S")
    d = Path("amoebot-logs")
    d.mkdir(exist_ok=True)
    return str(d / f"{kind}-{stamp}.jsonl")


class LockstepSim:
    """An emulated robot and any number of in-process pilots on one virtual clock."""

    def __init__(self, emu: Emulator) -> None:
        self.emu = emu
        self.clock = VirtualClock(emu.t)
        self.clock.on_advance(emu.advance)
        self._peers = 0

    def link(self, log: PilotLogWriter | None = None, nonce: int | None = None) -> RobotLink:
        self._peers += 1
        peer = self._peers
        net = self.emu.network(peer)
        return RobotLink(VirtualTransport(net, self.clock.now), self.clock.now, log=log,
                         nonce=nonce if nonce is not None else 0x1000 + peer)

    def log(self, path: str, robot_path: str | None, gaits_path: str | None) -> PilotLogWriter:
        # Virtual time for t; wall time as simulated seconds after the real start.
        wall0 = time.time()
        return PilotLogWriter(path, robot=robot_path, gaits=gaits_path, clock=self.clock.now,
                              wall=lambda: wall0 + self.clock.now())


def console_view(pilot: PilotLoop, robot, log_path: str | None,
                 sim_pose: np.ndarray | None = None) -> ConsoleView:
    lk = pilot.link
    st = pilot.status_
    tel = lk.telemetry
    now = pilot.clock.now()
    return ConsoleView(
        gait=st.gait, stick=(st.stick.forward, st.stick.rotation),
        input_message=st.stick.message,
        control_points=pilot.library.control_points,
        shape=None if tel is None else np.asarray(tel.shape_commanded),
        shape_measured=None if tel is None else np.asarray(tel.shape_measured),
        r_min=robot.r_min, r_max=robot.r_max, session=lk.state,
        uplink_loss=lk.stats.uplink_loss, downlink_loss=lk.stats.downlink_loss,
        rtt_s=lk.stats.rtt_s, telemetry_age_s=lk.stats.telemetry_age(now),
        battery_V=None if tel is None else tel.battery_V,
        flags=() if tel is None else tuple(tel.flags), log_path=log_path,
        events=list(st.events), window_seq=st.window_seq, compute_ms=1000 * st.compute_s,
        robot=robot.name if len(robot.name) < 30 else robot.name[:29] + "…",
        sim_pose=sim_pose, lateness_ms=1000 * st.lateness_s, skipped=st.skipped,
    )


def console_loop(pilot: PilotLoop, robot, keyboard: KeyboardSource, keys,
                 log_path: str | None, duration_s: float | None = None,
                 sim_pose: Callable[[], np.ndarray] | None = None, console=None) -> None:
    """Run the pilot in real time with the screen and the keyboard until Ctrl-C/duration."""
    from rich.console import Console
    from rich.live import Live

    console = console or Console()

    def handle_keys() -> None:
        for k in keys.read():
            if k == SYNC_KEY:
                pilot.sync()
            else:
                keyboard.key(k)

    pilot.on_poll = handle_keys
    view = console_view(pilot, robot, log_path)
    with keys.active(), Live(render(view), console=console, auto_refresh=False,
                             screen=False, transient=False) as live:
        t0 = pilot.clock.now()
        while True:
            tick = pilot.wait_polling()
            handle_keys()
            pilot.step(tick)
            pose = sim_pose() if sim_pose is not None else None
            live.update(render(console_view(pilot, robot, log_path, pose)), refresh=True)
            if duration_s is not None and tick.now - t0 >= duration_s:
                return
