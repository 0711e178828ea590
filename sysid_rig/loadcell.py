"""Load-cell drivers behind one interface: ATI Net F/T (UDP RDT) and a serial ADC.

Every driver hands out :class:`FTBlock` s: host receive times (``time.monotonic`` s), the
sensor's own clock where it has one, sequence numbers, a status word, a per-sample flag
(0 ok, 1 = records were lost just before this one, 2 = out of order or duplicated) and
the raw force/torque (N, N*m) in the SENSOR's axes with NO tare subtracted. Taring is
explicit (:meth:`LoadCell.tare`) and its result is recorded in the session by the caller,
never applied behind the user's back (PITFALLS: ati_sensor #3).

URLs accepted by :func:`open_loadcell`::

    netft://HOST[:PORT][?cpf=1000000&cpt=1000000&rate=1000&seq_rate=1000&stall=1.0]
    serial:///dev/ttyUSB0[?baud=115200&columns=t_ms,Fx,Fy&force_scale=1&torque_scale=1]

``cpf``/``cpt``: counts per N and per N*m; ``rate``: the RDT output rate set on the sensor
(Hz); ``seq_rate``: the rate at which its ``ft_sequence`` counts (Hz, default = rate);
``stall``: seconds without data before the sensor is declared silent. Serial ``columns``
names the CSV fields of each line (Fx Fy Fz Tx Ty Tz, t_s|t_ms|t_us for the device clock,
seq for a device counter, ``_`` to skip); channels the device does not send are NaN;
``force_scale`` (N per device unit) and ``torque_scale`` (N*m per unit) convert to SI.
"""

from __future__ import annotations

import select
import socket
import time
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Any
from urllib.parse import parse_qs, urlparse

import numpy as np

from amoebot.shared.errors import AmoebotError
from amoebot.sysid_rig import rdt

CHANNELS = ("Fx", "Fy", "Fz", "Tx", "Ty", "Tz")
FLAG_OK, FLAG_GAP, FLAG_OUT_OF_ORDER = 0, 1, 2


class _MonotonicClock:
    def now(self) -> float:
        return time.monotonic()

    def sleep(self, dt: float) -> None:
        if dt > 0:
            time.sleep(dt)


class LoadCellError(AmoebotError):
    """A load cell that cannot be opened, is misconfigured or stopped answering."""


class LoadCellTimeout(LoadCellError):
    """No sample arrived within the stall time."""


@dataclass
class FTBlock:
    """A batch of samples, all arrays of length n (ft is (n, 6), N and N*m)."""

    t_host: np.ndarray
    t_sensor: np.ndarray
    seq: np.ndarray
    ft_seq: np.ndarray
    status: np.ndarray
    flag: np.ndarray
    ft: np.ndarray

    @classmethod
    def empty(cls) -> FTBlock:
        z = np.zeros(0)
        zi = np.zeros(0, dtype=np.int64)
        return cls(z, z, zi, zi, zi, zi, np.zeros((0, 6)))

    def __len__(self) -> int:
        return len(self.t_host)

    @classmethod
    def concat(cls, blocks: list[FTBlock]) -> FTBlock:
        if not blocks:
            return cls.empty()
        return cls(*(np.concatenate([getattr(b, f) for b in blocks]) for f in cls._fields()))

    @staticmethod
    def _fields() -> tuple[str, ...]:
        return ("t_host", "t_sensor", "seq", "ft_seq", "status", "flag", "ft")


@dataclass
class LinkStats:
    received: int = 0
    lost: int = 0
    out_of_order: int = 0
    bad_lines: int = 0
    extra: dict[str, Any] = field(default_factory=dict)

    def as_dict(self) -> dict[str, int]:
        return {
            "received": self.received,
            "lost": self.lost,
            "out_of_order": self.out_of_order,
            "bad_lines": self.bad_lines,
        }


class LoadCell(ABC):
    """start -> read... -> tare (at rest) -> read... -> stop -> close."""

    sample_rate_hz: float
    stall_s: float = 1.0

    def __init__(self) -> None:
        self.stats = LinkStats()
        self._last_rx: float | None = None
        # Host receive times come from this clock (anything with now() and sleep()); the
        # recorder hands the same clock to the fin driver so both streams share a time base.
        self.clock: Any = _MonotonicClock()

    @abstractmethod
    def start(self) -> None: ...

    @abstractmethod
    def _poll(self, timeout: float) -> FTBlock:
        """Everything available now (drained), waiting up to ``timeout`` for the first."""

    @abstractmethod
    def stop(self) -> None: ...

    @abstractmethod
    def close(self) -> None: ...

    @abstractmethod
    def describe(self) -> dict[str, Any]:
        """Sensor settings for the session metadata (kind, address, scales, rate)."""

    def read(self, timeout: float = 0.05) -> FTBlock:
        """Drain the samples that have arrived; LoadCellTimeout after ``stall_s`` of silence."""
        now = time.monotonic()
        if self._last_rx is None:
            self._last_rx = now
        blk = self._poll(timeout)
        now = time.monotonic()
        if len(blk):
            self._last_rx = now
        elif now - self._last_rx > self.stall_s:
            raise LoadCellTimeout(
                f"{self.describe().get('address', 'load cell')}: no sample for "
                f"{now - self._last_rx:.1f} s (stall limit {self.stall_s} s)"
            )
        return blk

    def read_for(self, duration_s: float) -> FTBlock:
        """Samples received over the next ``duration_s`` seconds (host clock)."""
        end = self.clock.now() + duration_s
        blocks = []
        while self.clock.now() < end:
            blocks.append(self.read(min(0.05, max(end - self.clock.now(), 0.0))))
        return FTBlock.concat(blocks)

    def tare(self, duration_s: float = 0.2) -> np.ndarray:
        """Mean reading (6,) over ``duration_s`` at rest: the bias the caller records."""
        blk = self.read_for(duration_s)
        if len(blk) == 0:
            raise LoadCellTimeout(f"{self.describe().get('address')}: no samples to tare")
        return np.nanmean(blk.ft, axis=0)

    def __enter__(self) -> LoadCell:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class NetFTLoadCell(LoadCell):
    """ATI Net F/T over RDT: real-time streaming, drained on every read."""

    def __init__(
        self,
        host: str,
        port: int = rdt.RDT_PORT,
        counts_per_force: float = 1e6,
        counts_per_torque: float = 1e6,
        rate_hz: float = 1000.0,
        seq_rate_hz: float | None = None,
        stall_s: float = 1.0,
    ) -> None:
        super().__init__()
        if counts_per_force <= 0 or counts_per_torque <= 0 or rate_hz <= 0:
            raise LoadCellError("netft: cpf, cpt (counts per N, N*m) and rate (Hz) must be > 0")
        self.host, self.port = host, int(port)
        self.cpf, self.cpt = float(counts_per_force), float(counts_per_torque)
        self.sample_rate_hz = float(rate_hz)
        self.seq_rate_hz = float(seq_rate_hz or rate_hz)
        self.stall_s = stall_s
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        # A big receive buffer so that a slow reader loses nothing between drains.
        self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
        try:
            self._sock.connect((self.host, self.port))
        except OSError as exc:
            self._sock.close()
            raise LoadCellError(f"netft://{host}:{port}: cannot open ({exc})") from None
        self._sock.setblocking(False)
        self._max_seq: int | None = None
        self._ft_seq0: int | None = None

    def describe(self) -> dict[str, Any]:
        return {
            "kind": "netft",
            "address": f"netft://{self.host}:{self.port}",
            "protocol": "ATI RDT over UDP, real-time streaming (command 0x0002)",
            "counts_per_force": self.cpf,
            "counts_per_torque": self.cpt,
            "rate_hz": self.sample_rate_hz,
            "seq_rate_hz": self.seq_rate_hz,
            "units": {"force": "N", "torque": "N*m"},
        }

    def _send(self, command: int, count: int = 0) -> None:
        try:
            self._sock.send(rdt.pack_request(command, count))
        except OSError as exc:
            raise LoadCellError(f"netft://{self.host}:{self.port}: send failed ({exc})") from None

    def start(self) -> None:
        self._send(rdt.CMD_START_REALTIME, 0)
        self._last_rx = time.monotonic()
        self._last_start = self._last_rx
        self._streaming = True

    def read(self, timeout: float = 0.05) -> FTBlock:
        # UDP loses requests too (or the sensor was not up yet): while nothing arrives,
        # repeat the start request every 0.25 s until the stall limit gives up
        now = time.monotonic()
        if (getattr(self, "_streaming", False) and self._last_rx is not None
                and now - self._last_rx > 0.25 and now - self._last_start > 0.25):
            self._last_start = now
            try:
                self._send(rdt.CMD_START_REALTIME, 0)
            except LoadCellError:
                pass
        return super().read(timeout)

    def stop(self) -> None:
        self._streaming = False
        self._send(rdt.CMD_STOP, 0)

    def close(self) -> None:
        if getattr(self, "_streaming", False):  # never talk to a sensor we did not start
            try:
                self.stop()
            except LoadCellError:
                pass
        self._sock.close()

    def _poll(self, timeout: float) -> FTBlock:
        chunks: list[bytes] = []
        times: list[float] = []
        ready, _, _ = select.select([self._sock], [], [], max(timeout, 0.0))
        if ready:
            while True:  # drain: never leave a backlog of stale samples
                try:
                    data = self._sock.recv(65536)
                except BlockingIOError:
                    break
                except ConnectionRefusedError:
                    break  # ICMP port unreachable: nobody listening yet; stall logic reports it
                chunks.append(data)
                times.append(self.clock.now())
        if not chunks:
            return FTBlock.empty()
        recs = [rdt.unpack_records(c) for c in chunks]
        t_host = np.concatenate([np.full(len(r), t) for r, t in zip(recs, times, strict=True)])
        rec = np.concatenate(recs)
        if len(rec) == 0:
            return FTBlock.empty()
        return self._decode(rec, t_host)

    def _decode(self, rec: np.ndarray, t_host: np.ndarray) -> FTBlock:
        seq = rec["rdt_seq"].astype(np.int64)
        ft_seq = rec["ft_seq"].astype(np.int64)
        if self._max_seq is None:
            self._max_seq = int(seq[0]) - 1
            self._ft_seq0 = int(ft_seq[0])
        # Unwrap against the largest sequence seen so far (uint32 wrap-around aware).
        u = self._max_seq + (((seq - self._max_seq) + 2**31) % 2**32) - 2**31
        prev_max = np.maximum.accumulate(np.concatenate([[self._max_seq], u]))[:-1]
        d = u - prev_max
        flag = np.where(d == 1, FLAG_OK, np.where(d > 1, FLAG_GAP, FLAG_OUT_OF_ORDER))
        self.stats.received += len(u)
        # A late record that fills an earlier gap was counted lost: count it back.
        self.stats.lost += int(np.sum(np.where(d > 1, d - 1, 0)) - np.sum(d < 0))
        self.stats.out_of_order += int(np.sum(d <= 0))
        self._max_seq = int(max(self._max_seq, u.max()))
        ft_u = self._ft_seq0 + ((ft_seq - self._ft_seq0 + 2**31) % 2**32) - 2**31
        t_sensor = (ft_u - self._ft_seq0) / self.seq_rate_hz
        ft = rdt.from_counts(rec["ft"], self.cpf, self.cpt)
        return FTBlock(t_host, t_sensor, u, ft_u, rec["status"].astype(np.int64), flag, ft)


_TIME_COLUMNS = {"t_s": 1.0, "t_ms": 1e-3, "t_us": 1e-6}


class SerialLoadCell(LoadCell):
    """A line-based CSV load cell (HX711/ADC on an Arduino and the like) via pyserial."""

    def __init__(
        self,
        port: str,
        baud: int = 115200,
        columns: tuple[str, ...] = ("Fx", "Fy"),
        force_scale: float = 1.0,
        torque_scale: float = 1.0,
        rate_hz: float = 0.0,
        stall_s: float = 1.0,
        serial_obj: Any = None,
    ) -> None:
        super().__init__()
        allowed = set(CHANNELS) | set(_TIME_COLUMNS) | {"seq", "_"}
        bad = [c for c in columns if c not in allowed]
        if bad:
            raise LoadCellError(
                f"serial://{port}: unknown column(s) {bad}; allowed {sorted(allowed)}"
            )
        if not any(c in CHANNELS for c in columns):
            raise LoadCellError(f"serial://{port}: columns must name at least one of {CHANNELS}")
        self.port, self.baud, self.columns = port, int(baud), tuple(columns)
        self.force_scale, self.torque_scale = float(force_scale), float(torque_scale)
        self.sample_rate_hz = float(rate_hz)
        self.stall_s = stall_s
        if serial_obj is None:
            import serial  # pyserial, imported only when a serial cell is used

            try:
                serial_obj = serial.Serial(port, self.baud, timeout=0)
            except (serial.SerialException, OSError) as exc:
                raise LoadCellError(f"serial://{port}: cannot open ({exc})") from None
        self._ser = serial_obj
        self._buf = b""
        self._count = 0
        self._t0_dev: float | None = None

    def describe(self) -> dict[str, Any]:
        return {
            "kind": "serial",
            "address": f"serial://{self.port}?baud={self.baud}",
            "columns": list(self.columns),
            "force_scale_N_per_unit": self.force_scale,
            "torque_scale_Nm_per_unit": self.torque_scale,
            "rate_hz": self.sample_rate_hz,
            "units": {"force": "N", "torque": "N*m"},
        }

    def start(self) -> None:
        self._ser.reset_input_buffer()
        self._buf = b""
        self._last_rx = time.monotonic()

    def stop(self) -> None:
        pass

    def close(self) -> None:
        self._ser.close()

    def _poll(self, timeout: float) -> FTBlock:
        end = time.monotonic() + max(timeout, 0.0)
        while True:
            n = self._ser.in_waiting
            if n:
                self._buf += self._ser.read(n)
            if b"\n" in self._buf or time.monotonic() >= end:
                break
            time.sleep(0.002)
        *lines, self._buf = self._buf.split(b"\n")
        t_rx = self.clock.now()
        return self._parse(lines, t_rx)

    def _parse(self, lines: list[bytes], t_rx: float) -> FTBlock:
        rows = []
        ncol = len(self.columns)
        for raw in lines:
            parts = raw.strip().split(b",")
            try:
                if len(parts) != ncol:
                    raise ValueError
                rows.append([float(p) for p in parts])
            except ValueError:
                if raw.strip():
                    self.stats.bad_lines += 1  # counted and reported, never silently used
        if not rows:
            return FTBlock.empty()
        a = np.array(rows)
        n = len(a)
        ft = np.full((n, 6), np.nan)
        for j, name in enumerate(self.columns):
            if name in CHANNELS:
                k = CHANNELS.index(name)
                ft[:, k] = a[:, j] * (self.force_scale if k < 3 else self.torque_scale)
        seq = np.arange(self._count, self._count + n, dtype=np.int64)
        self._count += n
        t_sensor = np.full(n, np.nan)
        for name, scale in _TIME_COLUMNS.items():
            if name in self.columns:
                t_dev = a[:, self.columns.index(name)] * scale
                if self._t0_dev is None:
                    self._t0_dev = float(t_dev[0])
                t_sensor = t_dev - self._t0_dev
        ft_seq = seq
        if "seq" in self.columns:
            ft_seq = a[:, self.columns.index("seq")].astype(np.int64)
        flag = np.full(n, FLAG_OK)
        self.stats.received += n
        return FTBlock(np.full(n, t_rx), t_sensor, seq, ft_seq, np.zeros(n, np.int64), flag, ft)


def _q(query: dict[str, list[str]], key: str, default: Any, cast: type = float) -> Any:
    if key not in query:
        return default
    try:
        return cast(query[key][-1])
    except ValueError:
        raise LoadCellError(f"load cell URL: {key}={query[key][-1]!r} is not a number") from None


def open_loadcell(url: str) -> LoadCell:
    """netft://HOST[:PORT]?... or serial:///dev/ttyUSB0?... (see the module docstring)."""
    u = urlparse(url)
    q = parse_qs(u.query)
    if u.scheme == "netft":
        if not u.hostname:
            raise LoadCellError(f"load cell URL {url!r}: missing host (netft://HOST)")
        return NetFTLoadCell(
            u.hostname,
            u.port or rdt.RDT_PORT,
            counts_per_force=_q(q, "cpf", 1e6),
            counts_per_torque=_q(q, "cpt", 1e6),
            rate_hz=_q(q, "rate", 1000.0),
            seq_rate_hz=_q(q, "seq_rate", None),
            stall_s=_q(q, "stall", 1.0),
        )
    if u.scheme == "serial":
        if not u.path:
            raise LoadCellError(f"load cell URL {url!r}: missing device path")
        cols = tuple(q["columns"][-1].split(",")) if "columns" in q else ("Fx", "Fy")
        return SerialLoadCell(
            u.path,
            baud=_q(q, "baud", 115200, int),
            columns=cols,
            force_scale=_q(q, "force_scale", 1.0),
            torque_scale=_q(q, "torque_scale", 1.0),
            rate_hz=_q(q, "rate", 0.0),
            stall_s=_q(q, "stall", 1.0),
        )
    raise LoadCellError(
        f"load cell URL {url!r}: scheme must be netft:// or serial:// (got {u.scheme or 'none'})"
    )
