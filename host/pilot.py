"""The 10 Hz pilot loop: input -> gait (Voronoi) -> window -> robot, with logging.

Units: s (host clock of the loop, real or virtual), shapes (rad, rad, m), joystick
dimensionless in [-1, 1] (rotation + = clockwise).

Each tick (on a `DeadlineScheduler`): drain the link, read the input source, select the
gait, integrate the next window from the current shape estimate (`WindowPlanner`), send it
to start a little ahead on the robot clock (`lead()`: half the measured round trip plus a
margin, never less than `lead_s`), and log everything. The loop never blocks on
the network; if the session is lost or another pilot takes over, it stops sending and says
so. `status()` is what the console shows.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from amoebot.host.clock import DeadlineScheduler, Tick
from amoebot.host.inputs import InputSource, Stick
from amoebot.host.link import RobotLink
from amoebot.host.window import WindowPlanner
from amoebot.shared.pilot_log import PilotLogWriter


@dataclass
class PilotStatus:
    t: float = 0.0
    stick: Stick = field(default_factory=Stick)
    gait: str = "zero"
    session: str = "none"
    window_seq: int = 0
    compute_s: float = 0.0
    lateness_s: float = 0.0
    skipped: int = 0
    events: list[str] = field(default_factory=list)


class PilotLoop:
    def __init__(self, link: RobotLink, library, robot, source: InputSource,
                 log: PilotLogWriter | None, clock, period_s: float = 0.1,
                 lead_s: float = 0.02, points: int = 30, takeover: bool = False) -> None:
        self.link = link
        self.library = library
        self.robot = robot
        self.source = source
        self.log = log
        self.clock = clock
        self.period = float(period_s)
        self.lead_s = float(lead_s)
        self.takeover = takeover
        self.planner = WindowPlanner(library, robot, points=points)
        self.scheduler = DeadlineScheduler(self.period, clock)
        self.status_ = PilotStatus()
        self.compute_times: list[float] = []
        self._claimed_at: float | None = None
        self._torque_sent = False
        self._last_stick: tuple[float, float] | None = None
        self.link.on_event = self._event
        self.poll_s = 0.01
        self.on_poll = None   # e.g. the console's input handling between ticks
        self.reclaim_after_s = 1.5
        self.sync_every_s: float | None = None   # flash the LED sync pattern periodically
        self.react_to_input = True                # extra window on a gait change (see below)
        self._last_early = -1
        self._polled_stick: tuple[float, float] | None = None
        self.early_windows = 0
        self._last_sync: float | None = None

    def _event(self, text: str) -> None:
        self.status_.events.append(text)
        del self.status_.events[:-5]
        if self.log is not None:
            self.log.note(text)

    def lead(self) -> float:
        """How far ahead (s) a new window starts: it must arrive before its first setpoint
        (half the RTT, plus 15 ms for the robot's receive and tick), at least `lead_s`,
        at most 0.2 s (a third of the 300 ms horizon must remain after it)."""
        rtt = self.link.stats.rtt_s
        if rtt is None:
            return max(self.lead_s, 0.05)
        return float(min(max(self.lead_s, 0.5 * rtt + 0.015), 0.2))

    def sync(self) -> None:
        """Ask the robot to flash its LED sync pattern and log the moment."""
        self.link.sync()
        if self.log is not None:
            self.log.sync("led_sync")
        self._event("sync pattern requested")

    def fault(self, what: str) -> None:
        if self.log is not None:
            self.log.fault(what)
        self._event(what)

    def _session(self, now: float) -> None:
        lk = self.link
        if lk.state in ("none",) or (lk.state == "claiming" and self._claimed_at is not None
                                     and now - self._claimed_at > 0.5):
            lk.claim(self.takeover)
            self._claimed_at = now
        age = lk.stats.telemetry_age(now)
        if lk.state == "granted" and age is not None and age > self.reclaim_after_s \
                and (self._claimed_at is None or now - self._claimed_at > self.reclaim_after_s):
            # Silent robot (link cut, or it rebooted and forgot us): ask again, and
            # re-enable torque once it answers.
            lk.claim(self.takeover)
            self._claimed_at = now
            self._torque_sent = False
            self.planner.reset()
        if lk.state == "granted" and not self._torque_sent:
            lk.torque(True)
            self._torque_sent = True

    def step(self, tick: Tick | None = None) -> PilotStatus:
        """One control cycle (call once per scheduler tick)."""
        now = self.clock.now()
        c0 = time.perf_counter()
        lk = self.link
        lk.poll()
        self._session(now)
        stick = self.source.read(now - self.scheduler.t0)   # sources count from the start
        f, w = stick.forward, stick.rotation
        if self.log is not None and (f, w) != self._last_stick:
            self.log.joystick(f, w)   # changes only: 10 Hz of identical samples says nothing
        # the Voronoi lookup (~0.1 ms) only when the stick moved: select has no state
        gait = self.status_.gait if (f, w) == self._last_stick \
            else str(self.library.select(f, w))
        self._last_stick = (f, w)
        st = self.status_
        if gait != st.gait:
            st.gait = gait
            if self.log is not None:
                self.log.gait(gait)
        tel = lk.telemetry
        if lk.state == "granted" and tel is not None and lk.robot_now(now) is not None:
            t_start = lk.robot_now(now) + self.lead()
            cmd = np.asarray(tel.shape_commanded, dtype=float)
            plan = self.planner.next_window(gait, t_start, cmd, tel.t_robot)
            plan.seq = lk.send_window(plan.start, plan.period, plan.shapes)
            st.window_seq = plan.seq
        if self.sync_every_s and lk.state == "granted" and tel is not None and (
                self._last_sync is None or now - self._last_sync >= self.sync_every_s):
            self._last_sync = now
            self.sync()
        dt = time.perf_counter() - c0
        if len(self.compute_times) < 200_000:
            self.compute_times.append(dt)
        st.t = now
        st.stick = stick
        st.session = lk.state
        st.compute_s = dt
        if tick is not None:
            st.lateness_s = tick.lateness
            st.skipped += tick.skipped
        return st

    def _gait_changed(self, now: float) -> bool:
        """Has a reactive input (keyboard, pad, script) moved into another gait's cell?"""
        if not getattr(self.source, "reactive", False):
            return False
        st = self.source.read(now - self.scheduler.t0)
        stick = (st.forward, st.rotation)
        if stick == self._polled_stick:      # unchanged: skip the (costly) Voronoi lookup
            return False
        self._polled_stick = stick
        return str(self.library.select(*stick)) != self.status_.gait

    def wait_polling(self) -> Tick:
        """Wait for the next deadline, draining the link every `poll_s` meanwhile (as a
        receive thread would), so RTT and telemetry age are not quantised to 100 ms.

        When a reactive input switches gait between ticks, return at once for an extra
        window (at most one per period), so a stick change reaches the fins without
        waiting up to 100 ms for the next tick; the 10 Hz grid itself is unchanged."""
        deadline = self.scheduler.next_deadline()
        while True:
            now = self.clock.now()
            if deadline - now <= self.poll_s:
                break
            self.clock.sleep_until(min(deadline, now + self.poll_s))
            self.link.poll()
            if self.on_poll is not None:
                self.on_poll()
            now = self.clock.now()
            if (self.react_to_input and self._last_early != self.scheduler.k
                    and self._gait_changed(now)):
                self._last_early = self.scheduler.k
                self.early_windows += 1
                return Tick(self.scheduler.k, now, now, 0.0, 0)
        return self.scheduler.wait()

    def run(self, until: float | None = None, stop=None) -> None:
        """Tick until host time `until` (s since the loop started) or `stop()` is true."""
        t0 = self.scheduler.t0
        while True:
            tick = self.wait_polling()
            self.step(tick)
            if until is not None and tick.now - t0 >= until - 1e-9:
                return
            if stop is not None and stop():
                return

    def shutdown(self) -> None:
        """Hold and give the session up (the fins keep their last setpoint)."""
        try:
            self.link.release()
        finally:
            if self.log is not None:
                self.log.note("pilot stopped")
