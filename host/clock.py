"""Clocks and the 10 Hz deadline scheduler. Units: s.

Two clocks behind one interface: `RealClock` (monotonic, for piloting) and `VirtualClock`
(for the emulator's as-fast-as-possible mode: sleeping advances virtual time by running the
callbacks registered with `on_advance`, e.g. the emulator's lock-step, so the same run gives
the same result at any speed; PITFALLS.md "SITL practice").

`DeadlineScheduler` ticks at t0 + k * period (never t_prev + period, so no drift). A late
tick is reported with its lateness; when a tick is more than one period late the missed
ticks are skipped and counted rather than run in a burst.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np


class RealClock:
    """Monotonic host time. `sleep_until` sleeps, then spins the last 1 ms for low jitter."""

    spin_s = 0.001

    def now(self) -> float:
        return time.monotonic()

    def sleep_until(self, t: float) -> None:
        while True:
            left = t - time.monotonic()
            if left <= 0:
                return
            if left > self.spin_s:
                time.sleep(left - self.spin_s)


class VirtualClock:
    """Virtual time (s). `sleep_until(t)` runs every `on_advance` callback with the target
    time (they step the emulated world up to it), then jumps the clock to t."""

    def __init__(self, t0: float = 0.0) -> None:
        self.t = float(t0)
        self._hooks: list[Callable[[float], None]] = []

    def now(self) -> float:
        return self.t

    def on_advance(self, hook: Callable[[float], None]) -> None:
        self._hooks.append(hook)

    def sleep_until(self, t: float) -> None:
        if t <= self.t:
            return
        for hook in self._hooks:
            hook(t)
        self.t = float(t)

    def sleep(self, dt: float) -> None:
        self.sleep_until(self.t + dt)


Clock = RealClock | VirtualClock


@dataclass
class Tick:
    index: int          # k, the tick's number since start
    deadline: float     # s, t0 + k * period
    now: float          # s, when the wait returned
    lateness: float     # s, now - deadline (>= 0)
    skipped: int        # ticks skipped before this one because we were > 1 period late


@dataclass
class SchedulerStats:
    ticks: int = 0
    skipped: int = 0
    lateness_s: list[float] = field(default_factory=list)

    def summary(self) -> dict[str, float]:
        lat = np.asarray(self.lateness_s) if self.lateness_s else np.zeros(1)
        return {"ticks": self.ticks, "skipped": self.skipped,
                "lateness_p50_s": float(np.percentile(lat, 50)),
                "lateness_p99_s": float(np.percentile(lat, 99)),
                "lateness_max_s": float(lat.max())}


class DeadlineScheduler:
    """Periodic deadlines at t0 + k * period on the given clock."""

    def __init__(self, period_s: float, clock: Clock, t0: float | None = None,
                 keep: int = 100_000) -> None:
        if not (period_s > 0 and math.isfinite(period_s)):
            raise ValueError(f"scheduler period must be positive (s), got {period_s}")
        self.period = float(period_s)
        self.clock = clock
        self.t0 = clock.now() if t0 is None else float(t0)
        self.k = 0
        self.stats = SchedulerStats()
        self._keep = keep

    def next_deadline(self) -> float:
        return self.t0 + (self.k + 1) * self.period

    def wait(self) -> Tick:
        self.k += 1
        deadline = self.t0 + self.k * self.period
        self.clock.sleep_until(deadline)
        now = self.clock.now()
        lateness = max(0.0, now - deadline)
        skipped = 0
        if lateness >= self.period:
            # Run this tick now, but re-anchor on the grid: the next deadline stays in the
            # future instead of bursting through the ones already missed.
            skipped = int(lateness // self.period)
            self.k += skipped
        self.stats.ticks += 1
        self.stats.skipped += skipped
        if len(self.stats.lateness_s) < self._keep:
            self.stats.lateness_s.append(lateness)
        return Tick(self.k - skipped, deadline, now, lateness, skipped)
