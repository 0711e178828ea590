"""The rig's fin driven through the robot link the pilot uses (protocol v2, host/link.py).

The primitive's shape path goes out as the pilot's windows: every 100 ms, 30 setpoints
10 ms apart starting a lead time ahead on the robot clock, both servos at the path's angle
(one fin is on the load cell; the other follows it) and the actuator at its base length.
Between trials the last setpoint is held. A primitive whose base length is constant and
outside the actuator's range is a fixed-base fixture (the lab's rig held D = 0.375 ft, shorter
than the robot's actuator reaches): the actuator is then held where it is and the fixture's
D is what the session records. A varying D must lie inside the actuator's range.

What the session records for each load-cell sample, at its host receive time:

- commanded: the path itself (what was sent; the robot plays the setpoint for robot time
  T at T, which the link's clock offset maps to host time);
- measured: the shape the robot last reported (telemetry, 10 Hz, held until the next).

A 10 Hz shape cannot be differentiated twice, so a session recorded this way is fitted on
the commanded shape (``describe()["fit_shape"]``; ``rig fit`` follows it): the fit finds
the servo's delay, and ``--servo-tau`` models a first-order servo.

Servicing: ``service(now)`` polls the link, keeps the session (claim, torque) and sends the
next window when one is due. With the real clock ``start()`` runs it on a thread; with the
emulator's virtual clock :class:`ServicedClock` runs it whenever the recorder sleeps.
Units: s (host monotonic clock unless named robot), rad, m.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable
from typing import Any

import numpy as np

from amoebot.shared import protocol as proto
from amoebot.shared.errors import AmoebotError
from amoebot.sysid_rig.primitives import Primitive, ShapePath

# setpoints on the firmware's control grid; a window every 100 ms with a 300 ms horizon,
# as the pilot sends them (one or two lost datagrams do not stall the fin)
POINT_DT = float(proto.spec()["timing"]["control_period_s"])
WINDOW_PERIOD_S = 0.1
POINTS = 30
LOST_AFTER_S = 1.0  # no telemetry for this long during a trial: the link is lost


class FinLinkError(AmoebotError):
    """The robot cannot be reached, refused the session, or went silent."""


class ServicedClock:
    """A clock whose sleeps call ``service(now)`` at least every ``period`` s (virtual time:
    the emulator advances inside ``inner.sleep``)."""

    def __init__(self, inner: Any, service: Callable[[float], None],
                 period: float = POINT_DT) -> None:
        self.inner, self.service, self.period = inner, service, period

    def now(self) -> float:
        return self.inner.now()

    def sleep(self, dt: float) -> None:
        end = self.inner.now() + max(dt, 0.0)
        while True:
            left = end - self.inner.now()
            if left <= 1e-12:
                return
            self.inner.sleep(min(left, self.period))
            self.service(self.inner.now())


class LinkFin:
    """Fin driver over a :class:`~amoebot.host.link.RobotLink` (same interface as
    :class:`~amoebot.sysid_rig.simrig.SimulatedFin`)."""

    def __init__(self, link: Any, clock: Any, robot: Any, address: str = "",
                 lead_s: float = 0.05, virtual: bool = False) -> None:
        """``virtual``: ``clock`` is the emulator's; the recorder must then use
        ``self.clock``, which services the link as it sleeps."""
        self.link, self.robot = link, robot
        self.clock = ServicedClock(clock, self.service) if virtual else clock
        self.address = address
        self.lead_s = lead_s
        self.lock = threading.RLock()
        self._plan: tuple[float, Callable[[np.ndarray], tuple]] | None = None
        self._next_window = -math.inf
        self._claimed_at = -math.inf
        self._torque = False
        self._tel: list[tuple[float, float, float]] = []  # (host t, a_left, D) reported
        self._robot_cmd: list[tuple[float, float, float]] = []  # what the robot commands
        self._last_tel_robot_t = -math.inf
        self._thread: threading.Thread | None = None
        self._failed: Exception | None = None  # what stopped the service thread
        self._stop = threading.Event()
        self.windows = 0
        self.fixture_D: float | None = None  # m: the base length is the fixture's

    def describe(self) -> dict[str, Any]:
        return {"kind": "robot_link", "address": self.address, "protocol": "v2",
                "window": {"period_s": WINDOW_PERIOD_S, "points": POINTS, "dt_s": POINT_DT},
                "measured_shape": "robot telemetry, 10 Hz, latest report held",
                "fit_shape": "commanded"}

    # -- servicing -------------------------------------------------------------------------
    def service(self, now: float) -> None:
        with self.lock:
            lk = self.link
            for _ in lk.poll():
                pass
            if lk.state in ("none", "claiming") and now - self._claimed_at > 0.5:
                lk.claim(False)
                self._claimed_at = now
            if lk.state == "granted" and not self._torque:
                lk.torque(True)
                self._torque = True
            tel = lk.telemetry
            if tel is not None and tel.t_robot > self._last_tel_robot_t \
                    and lk.clock_offset is not None:
                self._last_tel_robot_t = tel.t_robot
                t_host = tel.t_robot - lk.clock_offset
                self._tel.append((t_host, tel.shape_measured[0], tel.shape_measured[2]))
                self._robot_cmd.append((t_host, tel.shape_commanded[0], tel.shape_commanded[2]))
            if lk.state == "granted" and self._plan is not None and now >= self._next_window:
                self._send_window(now)

    def _send_window(self, now: float) -> None:
        lk = self.link
        rtt = lk.stats.rtt_s or 0.0
        robot_now = lk.robot_now(now)
        if robot_now is None:
            return
        start = math.ceil((robot_now + max(self.lead_s, 0.5 * rtt + 0.015)) / POINT_DT) * POINT_DT
        t_host = start - lk.clock_offset + POINT_DT * np.arange(POINTS)
        r = self._shape(t_host)
        D = r[:, 1]
        if self.fixture_D is not None:  # hold the actuator; the fixture sets the base
            D = np.full(len(r), self._tel[-1][2] if self._tel else self.robot.r_min[2])
        shapes = np.column_stack([r[:, 0], r[:, 0], D])
        lk.send_window(start, POINT_DT, shapes)
        self.windows += 1
        self._next_window = now + WINDOW_PERIOD_S - 1e-9

    def start(self) -> LinkFin:
        """Service on a thread every 10 ms (real clock)."""
        def run() -> None:
            while not self._stop.wait(POINT_DT):
                try:
                    self.service(self.clock.now())
                except Exception as exc:  # reported to the recorder by _check_alive
                    self._failed = exc
                    return

        self._thread = threading.Thread(target=run, name="rig-link", daemon=True)
        self._thread.start()
        return self

    def connect(self, timeout_s: float = 3.0) -> None:
        """Claim the robot and wait for its first report (the shape it holds)."""
        t_end = self.clock.now() + timeout_s
        while self.clock.now() < t_end:
            self.service(self.clock.now())
            with self.lock:
                if self.link.state == "refused_busy":
                    raise FinLinkError(f"robot {self.address}: another pilot holds it (stop "
                                       "the pilot console first)")
                if self.link.state == "granted" and self._tel:
                    _, a, D = self._tel[-1]
                    self.hold(np.array([a, a, D]))
                    return
            self.clock.sleep(POINT_DT)
        raise FinLinkError(f"robot {self.address}: no answer within {timeout_s:g} s (is it "
                           "powered, and is this computer on its WiFi network?)")

    # -- driver interface ------------------------------------------------------------------
    def _set_plan(self, t0: float, fn: Callable[[np.ndarray], tuple]) -> None:
        with self.lock:
            self._plan = (t0, fn)
            self._next_window = -math.inf  # the new plan goes out at the next service

    def hold(self, r: np.ndarray) -> None:
        r = np.asarray(r, dtype=float)
        path = ShapePath(np.r_[0.0, 1.0], np.r_[r[0], r[0]], np.r_[r[2], r[2]])
        self._set_plan(self.clock.now(), path.evaluate)

    def check(self, prim: Primitive) -> None:
        """Can the robot play this primitive? Sets the fixture mode (see the module doc)."""
        lo, hi = self.robot.r_min, self.robot.r_max
        t = prim.sample_times()
        D_all, a_all = [], []
        for d in prim.directions:
            r = prim.trial_shape(d, t)[0]
            a_all.append(r[:, 0])
            D_all.append(r[:, 2])
        a, D = np.concatenate(a_all), np.concatenate(D_all)
        if a.min() < lo[0] - 1e-9 or a.max() > hi[0] + 1e-9:
            raise FinLinkError(f"{prim.source}: fin angle {np.degrees(a.min()):.1f}.."
                               f"{np.degrees(a.max()):.1f} deg outside the servos' "
                               f"{np.degrees(lo[0]):.1f}..{np.degrees(hi[0]):.1f} deg")
        inside = (D >= lo[2] - 1e-9) & (D <= hi[2] + 1e-9)
        if inside.all():
            self.fixture_D = None
        elif np.ptp(D) < 1e-9:
            self.fixture_D = float(D[0])
        else:
            raise FinLinkError(f"{prim.source}: base length {D.min():.4f}..{D.max():.4f} m "
                               f"varies and leaves the actuator's {lo[2]:.4f}..{hi[2]:.4f} m")

    def begin(self, prim: Primitive, direction: str) -> float:
        path = prim.direction_path(direction)

        def fn(t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
            return path.evaluate(np.asarray(t) - prim.start_s)

        # the command starts a window's lead from now, so its first setpoints are not late
        t0 = self.clock.now() + 2 * self.lead_s
        self._set_plan(t0, fn)
        return t0

    def move_to(self, r: np.ndarray) -> float:
        """Reposition at 90 % of the speed limits; returns how long it takes (s)."""
        r = np.asarray(r, dtype=float)
        now = self.clock.now()
        cur = self._shape(np.array([now]))[0]
        lim = self.robot.shape_speed_max
        dD = 0.0 if self.fixture_D is not None else abs(r[2] - cur[1])
        T = max(1.875 * abs(r[0] - cur[0]) / lim[0], 1.875 * dD / lim[2]) / 0.9
        if T < 1e-3:
            return 0.0
        path = ShapePath(np.r_[0.0, T], np.r_[cur[0], r[0]], np.r_[cur[1], r[2]])
        t0 = now + 2 * self.lead_s
        self._set_plan(t0, path.evaluate)
        return T + 2 * self.lead_s + 0.1  # and the servo's lag behind the command

    def _shape(self, t_host: np.ndarray) -> np.ndarray:
        """(n, 2) planned (a, D) at host times."""
        with self.lock:
            if self._plan is None:
                return self.measured(t_host)
            t0, fn = self._plan
        return fn(np.asarray(t_host, dtype=float) - t0)[0][:, [0, 2]]

    def commanded(self, t_clock: np.ndarray) -> np.ndarray:
        self._check_alive()
        return self._shape(t_clock)

    def measured(self, t_clock: np.ndarray) -> np.ndarray:
        with self.lock:
            if not self._tel:
                raise FinLinkError(f"robot {self.address}: no shape reported yet")
            h = np.array(self._tel)
        # the latest report at or before each time (the recorder asks as samples arrive,
        # before the next report exists: a hold, the same whenever it is asked)
        k = np.clip(np.searchsorted(h[:, 0], np.asarray(t_clock, dtype=float), "right") - 1,
                    0, len(h) - 1)
        D = h[k, 2] if self.fixture_D is None else np.full(len(k), self.fixture_D)
        return np.column_stack([h[k, 1], D])

    def robot_commanded(self) -> np.ndarray:
        """(n, 3) host t, a, D of what the robot reported commanding (telemetry)."""
        with self.lock:
            return np.array(self._robot_cmd).reshape(-1, 3)

    def _check_alive(self) -> None:
        if self._failed is not None:
            raise FinLinkError(f"robot {self.address}: the link's thread stopped: "
                               f"{self._failed}")
        now = self.clock.now()
        with self.lock:
            age = self.link.stats.telemetry_age(now)
            state = self.link.state
        if state in ("taken_over", "refused_busy"):
            raise FinLinkError(f"robot {self.address}: another pilot took the robot over")
        if age is not None and age > LOST_AFTER_S:
            raise FinLinkError(f"robot {self.address}: link lost (no telemetry for "
                               f"{age:.1f} s)")

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)
        with self.lock:
            try:
                self.link.torque(False)
                self.link.release()
            except OSError:
                pass
