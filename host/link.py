"""The robot link, pilot side of protocol v2 (shared/protocol.toml): session, windows,
telemetry, ping, link statistics. Units: s (host monotonic clock unless named t_robot),
shapes (rad, rad, m), V.

Transports behind one interface (`send(bytes)`, `recv() -> list[bytes]`):
`UdpTransport` (a real socket, e.g. to the emulator on 127.0.0.1 or a robot at
192.168.4.1) and `VirtualTransport` (the emulator's in-process network in virtual time).

Link health the console shows: uplink loss (from the robot's `accepted` counter against
the datagrams we sent), downlink loss (telemetry received against the 10 Hz it is sent
at), round-trip time (ping/pong), and the age of the last telemetry.
"""

from __future__ import annotations

import collections
import random
import socket
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from amoebot.shared import protocol as proto
from amoebot.shared.errors import AmoebotError


class LinkError(AmoebotError):
    """The robot cannot be reached or refused the session."""


class Transport(Protocol):
    def send(self, data: bytes) -> None: ...

    def recv(self) -> list[bytes]: ...

    def close(self) -> None: ...


class UdpTransport:
    """Non-blocking UDP socket to (host, port); `recv` drains everything waiting."""

    def __init__(self, host: str, port: int) -> None:
        self.addr = (host, int(port))
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("0.0.0.0" if host not in ("127.0.0.1", "localhost") else "127.0.0.1",
                        0))
        self.sock.setblocking(False)

    def send(self, data: bytes) -> None:
        try:
            self.sock.sendto(data, self.addr)
        except OSError:
            pass  # unreachable right now: the link statistics will show it

    def recv(self) -> list[bytes]:
        out = []
        while True:
            try:
                data, _ = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return out
            except OSError:
                return out  # ICMP port unreachable etc.: treat as nothing received
            out.append(data)

    def fileno(self) -> int:
        return self.sock.fileno()

    def close(self) -> None:
        self.sock.close()


class VirtualTransport:
    """Pilot end of a `faults.VirtualNetwork` ("up" = to the robot), in virtual time."""

    def __init__(self, net, clock: Callable[[], float]) -> None:
        self.net = net
        self.clock = clock

    def send(self, data: bytes) -> None:
        self.net.send("up", data, self.clock())

    def recv(self) -> list[bytes]:
        return self.net.receive("down", self.clock())

    def close(self) -> None:
        pass


@dataclass
class LinkStats:
    sent: int = 0                 # datagrams sent
    windows_sent: int = 0
    telemetry_rx: int = 0
    bad_rx: int = 0               # datagrams that failed to decode
    rtt_s: float | None = None
    uplink_loss: float = 0.0      # fraction, from the robot's accepted counter
    downlink_loss: float = 0.0    # fraction of the 10 Hz telemetry that did not arrive
    last_telemetry_host_t: float | None = None
    _tel_times: collections.deque = field(default_factory=lambda: collections.deque(maxlen=50))
    _acc: collections.deque = field(default_factory=lambda: collections.deque(maxlen=50))

    def telemetry_age(self, now: float) -> float | None:
        if self.last_telemetry_host_t is None:
            return None
        return now - self.last_telemetry_host_t


class RobotLink:
    """One pilot's session with one robot.

    `log` (optional) is a PilotLogWriter: every window sent and telemetry received is
    logged. `on_event(text)` gets human-readable events (session lost, taken over).
    """

    def __init__(self, transport: Transport, clock: Callable[[], float], log=None,
                 nonce: int | None = None, on_event: Callable[[str], None] | None = None
                 ) -> None:
        self.t = transport
        self.clock = clock
        self.log = log
        self.nonce = nonce if nonce is not None else random.getrandbits(32)
        self.on_event = on_event or (lambda _msg: None)
        self.session = 0
        self.state = "none"          # none, claiming, granted, refused_busy, taken_over, released
        self.seq = 0
        self.stats = LinkStats()
        self.telemetry: proto.Telemetry | None = None
        self.clock_offset: float | None = None   # t_robot - t_host (s)
        self._last_ping = -1e9
        self.telemetry_period = float(proto.spec()["timing"]["telemetry_period_s"])
        self.sync_count = 0

    # -- sending ----------------------------------------------------------------------
    def _send(self, msg, session: int | None = None) -> int:
        self.seq += 1
        self.t.send(proto.encode(msg, session=self.session if session is None else session,
                                 seq=self.seq))
        self.stats.sent += 1
        return self.seq

    def claim(self, takeover: bool = False) -> None:
        self.state = "claiming"
        self._send(proto.Claim(client_nonce=self.nonce, takeover=takeover), session=0)

    def release(self) -> None:
        if self.state == "granted":
            self._send(proto.Release())
            self.state = "released"

    def torque(self, on: bool) -> None:
        self._send(proto.Torque(on=on))

    def sync(self) -> None:
        self._send(proto.Sync(0))

    def ping(self) -> None:
        now = self.clock()
        self._last_ping = now
        self._send(proto.Ping(host_time=max(now, 0.0)))

    def send_window(self, start_robot: float, period: float, shapes: np.ndarray) -> int:
        seq = self._send(proto.Window(start=start_robot, period=period, shapes=shapes))
        self.stats.windows_sent += 1
        if self.log is not None:
            self.log.window(seq, start_robot, period, shapes)
        return seq

    # -- receiving --------------------------------------------------------------------
    def robot_now(self, host_t: float | None = None) -> float | None:
        if self.clock_offset is None:
            return None
        return (self.clock() if host_t is None else host_t) + self.clock_offset

    def poll(self) -> list[proto.Packet]:
        """Read and handle everything that arrived. Returns the decoded packets."""
        now = self.clock()
        got = []
        for data in self.t.recv():
            try:
                pkt = proto.decode(data)
            except proto.ProtocolError:
                self.stats.bad_rx += 1
                continue
            got.append(pkt)
            self._handle(pkt, now)
        if self.state == "granted" and now - self._last_ping >= 1.0:
            self.ping()
        return got

    def _handle(self, pkt: proto.Packet, now: float) -> None:
        m = pkt.message
        if isinstance(m, proto.SessionReply):
            if m.client_nonce != self.nonce:
                return   # an answer meant for another pilot
            if m.result == "granted":
                self.session = m.granted_session
                self.state = "granted"
                if self.clock_offset is None:
                    self.clock_offset = m.t_robot - now
                self.on_event("session granted")
            elif m.result == "refused_busy":
                self.state = "refused_busy"
                self.on_event("another pilot holds the robot (use --take-over)")
            elif m.result == "taken_over" and self.state == "granted":
                self.state = "taken_over"
                self.on_event("another pilot took the robot over")
            elif m.result == "released":
                self.state = "released"
        elif isinstance(m, proto.Pong):
            # The pong echoes our host time: RTT without a lookup (pongs may be reordered).
            sent = m.host_time
            rtt = max(0.0, now - sent)
            self.stats.rtt_s = rtt if self.stats.rtt_s is None else \
                0.8 * self.stats.rtt_s + 0.2 * rtt
            self.clock_offset = m.t_robot_rx - (sent + rtt / 2)
        elif isinstance(m, proto.Telemetry):
            if self.session and pkt.session not in (0, self.session):
                return
            if self.telemetry is not None and m.t_robot <= self.telemetry.t_robot:
                return  # an old (reordered/duplicated) report: keep the newest
            self.telemetry = m
            st = self.stats
            st.telemetry_rx += 1
            st.last_telemetry_host_t = now
            st._tel_times.append(now)
            st._acc.append((st.sent, m.accepted))
            if len(st._tel_times) >= 5:
                span = st._tel_times[-1] - st._tel_times[0]
                expected = span / self.telemetry_period + 1
                st.downlink_loss = float(np.clip(1.0 - len(st._tel_times) / expected, 0, 1))
                (s0, a0), (s1, a1) = st._acc[0], st._acc[-1]
                if s1 > s0:
                    st.uplink_loss = float(np.clip(1.0 - (a1 - a0) / (s1 - s0), 0, 1))
            if self.clock_offset is None:
                self.clock_offset = m.t_robot - now
            if self.log is not None:
                self.log.telemetry(m.t_robot, m.shape_measured, m.shape_commanded,
                                   m.battery_V, list(m.flags), m.counters())
