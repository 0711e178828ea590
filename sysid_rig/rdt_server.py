"""A Net F/T RDT server on loopback, fed by the simulated rig: any RDT client can stream from it.

It answers the RDT requests a real Net F/T answers over UDP (``sysid_rig.rdt``): 0x0002
starts real-time streaming (count 0 = until stopped, else that many records) to the
requester's address, 0x0000 stops, 0x0042 sets the software bias to the current reading.
One 36-byte record per datagram, ``ft_sequence`` = the sample index on the bench clock,
``rdt_sequence`` = records sent. Faults can be injected for tests: drop every n-th record,
swap neighbours every n-th record, or go silent after some seconds.
"""

from __future__ import annotations

import math
import select
import socket
import threading
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from amoebot.sysid_rig import rdt


@dataclass(frozen=True)
class Faults:
    drop_every: int = 0  # drop record n, 2n, ... (0 = never)
    swap_every: int = 0  # send records n and n+1 swapped, every n (0 = never)
    silent_after_s: float = 0.0  # stop answering this long after streaming starts (0 = never)


class RdtServer:
    """UDP RDT server; ``ft(k0, n) -> (n, 6)`` in N, N*m gives sample k at clock k / rate."""

    def __init__(
        self,
        ft: Callable[[int, int], np.ndarray],
        clock,
        rate_hz: float = 1000.0,
        host: str = "127.0.0.1",
        port: int = 0,
        counts_per_force: float = 1e6,
        counts_per_torque: float = 1e6,
        faults: Faults | None = None,
    ) -> None:
        self.ft, self.clock, self.rate_hz = ft, clock, float(rate_hz)
        self.cpf, self.cpt = counts_per_force, counts_per_torque
        self.faults = faults or Faults()
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.sock.bind((host, port))
        self.address = self.sock.getsockname()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._client = None
        self._remaining = 0  # records left to send (-1 = infinite)
        self._k = 0
        self._rdt_seq = 0
        self._bias = np.zeros(6)
        self._t_start = 0.0
        self.sent = 0
        self._dead = False
        self.requests: list[int] = []

    @property
    def port(self) -> int:
        return int(self.address[1])

    def start(self) -> RdtServer:
        self._thread = threading.Thread(target=self.serve_forever, name="rdt-server", daemon=True)
        self._thread.start()
        return self

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        self.sock.close()

    def __enter__(self) -> RdtServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _handle(self, data: bytes, addr) -> None:
        req = rdt.unpack_request(data)
        if req is None:
            return  # not RDT: a real sensor ignores it too
        cmd, count = req
        self.requests.append(cmd)
        if cmd in (rdt.CMD_START_REALTIME, rdt.CMD_START_BUFFERED):
            if self._client == addr and self._remaining != 0:
                return  # a repeated start while streaming changes nothing
            self._client = addr
            self._remaining = count if count else -1
            self._k = int(math.floor(self.clock.now() * self.rate_hz)) + 1
            self._t_start = self.clock.now()
        elif cmd == rdt.CMD_STOP:
            self._remaining = 0
        elif cmd == rdt.CMD_SET_BIAS:
            k = int(math.floor(self.clock.now() * self.rate_hz))
            self._bias = self.ft(k, 1)[0]

    def serve_forever(self) -> None:
        while not self._stop.is_set():
            r, _, _ = select.select([self.sock], [], [], 0.001)
            if r:
                try:
                    data, addr = self.sock.recvfrom(2048)
                except OSError:
                    continue
                self._handle(data, addr)
            if self._remaining == 0 or self._client is None:
                continue
            f = self.faults
            if f.silent_after_s and self.clock.now() - self._t_start > f.silent_after_s:
                self._dead = True  # a dead sensor stays dead, whatever it is asked
            if self._dead:
                continue
            k_due = int(math.floor(self.clock.now() * self.rate_hz))
            n = k_due - self._k + 1
            if self._remaining > 0:
                n = min(n, self._remaining)
            if n <= 0:
                continue
            self._send(n)

    def _send(self, n: int) -> None:
        k = np.arange(self._k, self._k + n)
        ft = self.ft(self._k, n) - self._bias
        self._k += n
        if self._remaining > 0:
            self._remaining -= n
        seq = self._rdt_seq + 1 + np.arange(n)
        self._rdt_seq += n
        counts = rdt.to_counts(ft, self.cpf, self.cpt)
        payloads = rdt.pack_records(seq, k, np.zeros(n, np.uint32), counts)
        f = self.faults
        order = list(range(n))
        if f.swap_every:
            for i in range(n - 1):
                if seq[i] % f.swap_every == 0:
                    order[i], order[i + 1] = order[i + 1], order[i]
        for i in order:
            if f.drop_every and seq[i] % f.drop_every == 0:
                continue
            try:
                self.sock.sendto(payloads[i], self._client)
                self.sent += 1
            except OSError:
                self._client = None  # client went away; wait for the next start request
                return
