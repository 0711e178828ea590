"""Real-time front end of the emulated robot: UDP (protocol v2) and the legacy TCP port,
on 127.0.0.1 only. Units: s.

The emulator stays in simulated time; this server paces it against the host's monotonic
clock (`speed` x real time; 0 = as fast as possible) and moves bytes between real sockets
and the emulator. Each UDP client address gets its own peer id (and its own seeded fault
network). The legacy TCP server accepts one client at a time (the lab's MATLAB class keeps
one connection open) with Nagle off; port 80 usually needs root, so when binding it is not
allowed the server falls back to an unprivileged port and says which.
"""

from __future__ import annotations

import contextlib
import errno
import select
import socket
import threading
import time
from collections.abc import Callable

from amoebot.host.emulator import Emulator, EmulatorError
from amoebot.shared import protocol as proto

LOOPBACK = "127.0.0.1"
LEGACY_FALLBACK_PORTS = (8080, 8000, 0)


def _bind_udp(port: int) -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        s.bind((LOOPBACK, port))
    except OSError as exc:
        s.close()
        raise EmulatorError(
            f"cannot listen on UDP {LOOPBACK}:{port} ({exc.strerror}); is another emulator "
            "running? choose another with --udp-port"
        ) from None
    s.setblocking(False)
    return s


def bind_legacy_tcp(port: int, say: Callable[[str], None]) -> socket.socket:
    """Listen on TCP 127.0.0.1:port, falling back to an unprivileged port (with a message)
    when the port is privileged or taken."""
    tried = [port, *[p for p in LEGACY_FALLBACK_PORTS if p != port]]
    last = None
    for p in tried:
        s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((LOOPBACK, p))
        except OSError as exc:
            s.close()
            last = exc
            why = "needs root (privileged port)" if exc.errno in (errno.EACCES, errno.EPERM) \
                else exc.strerror
            say(f"legacy TCP port {p} not available: {why}")
            continue
        s.listen(1)
        s.setblocking(False)
        got = s.getsockname()[1]
        if got != port and port != 0:
            say(f"legacy TCP protocol on {LOOPBACK}:{got} instead of {port} "
                f"(point the MATLAB AmoebotProtocol at that port)")
        return s
    raise EmulatorError(f"cannot listen for the legacy TCP protocol: {last}")


class RealtimeServer:
    """Serve an `Emulator` on loopback sockets in (scaled) real time."""

    def __init__(self, emu: Emulator, udp_port: int | None = None, legacy_port: int | None = 80,
                 speed: float = 1.0, say: Callable[[str], None] = print) -> None:
        self.emu = emu
        self.speed = float(speed)
        self.say = say
        port = proto.UDP_PORT if udp_port is None else udp_port
        self.udp = _bind_udp(port)
        self.udp_port = self.udp.getsockname()[1]
        self.tcp = bind_legacy_tcp(legacy_port, say) if legacy_port is not None else None
        self.legacy_port = self.tcp.getsockname()[1] if self.tcp is not None else None
        self._peers: dict[tuple[str, int], int] = {}
        self._addr_of: dict[int, tuple[str, int]] = {}
        self._client: socket.socket | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.lock = threading.Lock()      # held while the emulator steps (for readers)
        emu.on_legacy = self._legacy_send

    def _peer(self, addr: tuple[str, int]) -> int:
        if addr not in self._peers:
            pid = len(self._peers) + 1
            self._peers[addr] = pid
            self._addr_of[pid] = addr
            self.emu.network(pid)
        return self._peers[addr]

    def _legacy_send(self, data: bytes) -> None:
        if self._client is not None:
            try:
                self._client.sendall(data)
            except OSError:
                self._drop_client()

    def _drop_client(self) -> None:
        if self._client is not None:
            with contextlib.suppress(OSError):
                self._client.close()
        self._client = None

    def _io(self, timeout: float) -> None:
        socks = [self.udp]
        if self.tcp is not None:
            socks.append(self.tcp)
        if self._client is not None:
            socks.append(self._client)
        ready, _, _ = select.select(socks, [], [], max(0.0, timeout))
        for s in ready:
            if s is self.udp:
                while True:
                    try:
                        data, addr = self.udp.recvfrom(65535)
                    except (BlockingIOError, InterruptedError):
                        break
                    except OSError:
                        break
                    pid = self._peer(addr)
                    self.emu.network(pid).send("up", data, self.emu.t)
            elif s is self.tcp:
                try:
                    conn, _ = self.tcp.accept()
                except OSError:
                    continue
                conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
                conn.setblocking(False)
                self._drop_client()   # one legacy client at a time: the newest wins
                self._client = conn
            elif s is self._client:
                try:
                    data = self._client.recv(4096)
                except (BlockingIOError, InterruptedError):
                    continue
                except OSError:
                    data = b""
                if not data:
                    self._drop_client()
                    continue
                with self.lock:
                    self.emu.deliver_legacy(data)

    def _flush_down(self) -> None:
        for pid, net in self.emu.nets.items():
            addr = self._addr_of.get(pid)
            for data in net.receive("down", self.emu.t):
                if addr is not None:
                    with contextlib.suppress(OSError):
                        self.udp.sendto(data, addr)

    def run(self, duration_s: float | None = None) -> None:
        """Serve until `stop()` or `duration_s` of simulated time."""
        emu = self.emu
        t_wall0 = time.monotonic()
        t_sim0 = emu.t
        while not self._stop.is_set():
            if duration_s is not None and emu.t - t_sim0 >= duration_s - 1e-9:
                break
            if self.speed > 0:
                due = t_wall0 + (emu.t + emu.dt - t_sim0) / self.speed
                while not self._stop.is_set():
                    left = due - time.monotonic()
                    if left <= 0:
                        break
                    self._io(min(left, 0.005))
            else:
                self._io(0.0)
            with self.lock:
                emu.step()
            self._flush_down()

    def start(self) -> None:
        self._thread = threading.Thread(target=self.run, name="emulator", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        self._drop_client()
        self.udp.close()
        if self.tcp is not None:
            self.tcp.close()
        self.emu.close()
