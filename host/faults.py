"""Seeded network faults and the links that apply them. Units: s, probabilities in [0, 1].

`FaultModel` decides, per packet, when (if ever) it arrives: loss, fixed delay plus jitter,
reordering (a packet held back by an extra delay so later ones overtake it) and
duplication. One model per direction, each with its own seeded generator, so a run is
repeatable.

Two links use it:
- `VirtualNetwork`: in-process, virtual time (the emulator's as-fast-as-possible mode);
- `UdpFaultRelay`: a real loopback UDP relay (127.0.0.1 only) between a pilot and a robot
  for real-time runs; the pilot talks to the relay's port instead of the robot's.
"""

from __future__ import annotations

import heapq
import math
import select
import socket
import threading
import time
from dataclasses import dataclass

import numpy as np

from amoebot.shared.errors import AmoebotError


class FaultSpecError(AmoebotError):
    """A fault-injection option out of range."""


@dataclass(frozen=True)
class FaultSpec:
    loss: float = 0.0          # probability a packet is dropped
    delay_s: float = 0.0       # fixed one-way delay (s)
    jitter_s: float = 0.0      # uniform extra delay in [0, jitter_s] (s)
    reorder: float = 0.0       # probability a packet is held back by reorder_hold_s
    reorder_hold_s: float = 0.15
    duplicate: float = 0.0     # probability a packet is delivered twice
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("loss", "reorder", "duplicate"):
            v = getattr(self, name)
            if not (0.0 <= v <= 1.0):
                raise FaultSpecError(f"fault option {name} must be a probability in 0..1, got {v}")
        for name in ("delay_s", "jitter_s", "reorder_hold_s"):
            v = getattr(self, name)
            if not (v >= 0.0 and math.isfinite(v)):
                raise FaultSpecError(f"fault option {name} must be >= 0 s, got {v}")

    @property
    def active(self) -> bool:
        return any((self.loss, self.delay_s, self.jitter_s, self.reorder, self.duplicate))


class FaultModel:
    def __init__(self, spec: FaultSpec, stream: int = 0) -> None:
        self.spec = spec
        self.rng = np.random.default_rng([spec.seed, stream])
        self.sent = 0
        self.dropped = 0
        self.duplicated = 0
        self.reordered = 0

    def plan(self, now: float) -> list[float]:
        """Arrival times (s) for one packet sent at `now`; empty when it is lost."""
        s = self.spec
        self.sent += 1
        u = self.rng.random(4)  # always draw 4 numbers: outcomes stay aligned across specs
        if u[0] < s.loss:
            self.dropped += 1
            return []
        t = now + s.delay_s + u[1] * s.jitter_s
        if u[2] < s.reorder:
            self.reordered += 1
            t += s.reorder_hold_s
        times = [t]
        if u[3] < s.duplicate:
            self.duplicated += 1
            times.append(t + 0.001)
        return times


class VirtualNetwork:
    """Two directions ("up" host->robot, "down" robot->host) of datagrams in virtual time."""

    def __init__(self, up: FaultSpec | None = None, down: FaultSpec | None = None) -> None:
        up = up or FaultSpec()
        down = down or FaultSpec(**{**up.__dict__, "seed": up.seed + 1})
        self.models = {"up": FaultModel(up, 0), "down": FaultModel(down, 1)}
        self._queues: dict[str, list[tuple[float, int, bytes]]] = {"up": [], "down": []}
        self._n = 0
        self.cut = False   # a cut link drops everything, both ways

    def send(self, direction: str, data: bytes, now: float) -> None:
        if self.cut:
            return
        for t in self.models[direction].plan(now):
            self._n += 1
            heapq.heappush(self._queues[direction], (t, self._n, bytes(data)))

    def receive(self, direction: str, now: float) -> list[bytes]:
        q = self._queues[direction]
        out = []
        while q and q[0][0] <= now:
            out.append(heapq.heappop(q)[2])
        return out

    def next_arrival(self, direction: str) -> float | None:
        q = self._queues[direction]
        return q[0][0] if q else None


def _loopback_only(host: str) -> None:
    if host not in ("127.0.0.1", "localhost"):
        raise FaultSpecError(f"the fault relay listens on 127.0.0.1 only, not {host}")


class UdpFaultRelay:
    """Real-time UDP relay on 127.0.0.1: datagrams from the pilot to `listen_port` go to the
    robot at `robot_port`; the robot's replies go back to the last pilot address. Faults per
    direction as in `FaultModel`. Runs in its own thread; `close()` stops it."""

    def __init__(self, robot_port: int, listen_port: int = 0, up: FaultSpec | None = None,
                 down: FaultSpec | None = None, host: str = "127.0.0.1") -> None:
        _loopback_only(host)
        up = up or FaultSpec()
        down = down or FaultSpec(**{**up.__dict__, "seed": up.seed + 1})
        self.models = {"up": FaultModel(up, 0), "down": FaultModel(down, 1)}
        self.robot_addr = ("127.0.0.1", int(robot_port))
        self.pilot_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.pilot_sock.bind(("127.0.0.1", listen_port))
        self.robot_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.robot_sock.bind(("127.0.0.1", 0))
        self.port = self.pilot_sock.getsockname()[1]
        self._pilot_addr: tuple[str, int] | None = None
        self._heap: list[tuple[float, int, str, bytes]] = []
        self._n = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="udp-fault-relay", daemon=True)
        self._thread.start()

    def _queue(self, direction: str, data: bytes) -> None:
        for t in self.models[direction].plan(time.monotonic()):
            self._n += 1
            heapq.heappush(self._heap, (t, self._n, direction, data))

    def _run(self) -> None:
        socks = [self.pilot_sock, self.robot_sock]
        while not self._stop.is_set():
            timeout = 0.05
            if self._heap:
                timeout = max(0.0, min(timeout, self._heap[0][0] - time.monotonic()))
            ready, _, _ = select.select(socks, [], [], timeout)
            for s in ready:
                try:
                    data, addr = s.recvfrom(65535)
                except OSError:
                    continue
                if s is self.pilot_sock:
                    self._pilot_addr = addr
                    self._queue("up", data)
                else:
                    self._queue("down", data)
            now = time.monotonic()
            while self._heap and self._heap[0][0] <= now:
                _, _, direction, data = heapq.heappop(self._heap)
                try:
                    if direction == "up":
                        self.robot_sock.sendto(data, self.robot_addr)
                    elif self._pilot_addr is not None:
                        self.pilot_sock.sendto(data, self._pilot_addr)
                except OSError:
                    pass  # a peer that went away: the packet is lost, as on WiFi

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=1.0)
        self.pilot_sock.close()
        self.robot_sock.close()
