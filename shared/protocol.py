"""AmoeBot wire protocols, Python side: the v2 UDP codec and the legacy TCP framing.

The v2 codec is driven by ``shared/protocol.toml`` (message ids, fields, types, units,
scales); nothing here restates its numbers. The firmware's C++ codec is generated from the
same table, and both are tested against ``shared/vectors/protocol_v2.json``.

Units: dataclass fields are SI (s, rad, m, V); the wire carries scaled integers
(SI = raw * scale, e.g. a_L in 1e-4 rad, D in 1e-5 m, times in microseconds).

v2 datagram: header (magic u16, version u8, type u8, session u32, seq u32, length u16) |
payload | CRC-32 (zlib.crc32 of everything before it), little-endian.

Typical host use (issue 6 builds the robot link on this)::

    from amoebot.shared import protocol as p
    pkt = p.encode(p.Claim(client_nonce=0x1234), session=0, seq=1)
    reply = p.decode(datagram)          # -> Packet(type, session, seq, message)
    if isinstance(reply.message, p.SessionReply) and reply.message.result == "granted":
        session = reply.message.granted_session
    pkt = p.encode(p.Window(start=0.0, period=0.01, shapes=shapes, relative=True),
                   session=session, seq=2)

Every malformed input raises :class:`ProtocolError` whose ``reason`` is one of
``REASONS`` (the same names the firmware counts in telemetry).

Legacy (``shared/LEGACY-PROTOCOL.md``): ``legacy_frame(type, data)``, ``LegacyParser``
(stream splitting, as the robot does), ``legacy_trajectory(rows)`` (the column-major body
of ACT_GOAL_TRAJ, as MATLAB's ``AmoebotProtocol.SetGoalTrajectory`` builds it).
"""

from __future__ import annotations

import math
import struct
import tomllib
import zlib
from dataclasses import dataclass, field
from functools import cache
from importlib import resources
from typing import Any, ClassVar

import numpy as np

from amoebot.shared.errors import AmoebotError

_FMT = {"u8": "B", "u16": "H", "u32": "I", "u64": "Q", "i16": "h"}
_RANGE = {
    "u8": (0, 0xFF),
    "u16": (0, 0xFFFF),
    "u32": (0, 0xFFFFFFFF),
    "u64": (0, 0xFFFFFFFFFFFFFFFF),
    "i16": (-0x8000, 0x7FFF),
}


class ProtocolError(AmoebotError):
    """A datagram or message that does not follow the protocol; ``reason`` names why."""

    def __init__(self, reason: str, detail: str) -> None:
        super().__init__(f"protocol v2: {reason}: {detail}")
        self.reason = reason


@cache
def spec() -> dict[str, Any]:
    """The parsed ``shared/protocol.toml`` (cached)."""
    text = resources.files("amoebot.shared").joinpath("protocol.toml").read_text("utf-8")
    return tomllib.loads(text)


def _messages() -> dict[str, dict[str, Any]]:
    return {m["name"]: m for m in spec()["message"]}


def _by_id() -> dict[int, dict[str, Any]]:
    return {m["id"]: m for m in spec()["message"]}


REASONS: tuple[str, ...] = tuple(spec()["reasons"]["names"])
FLAGS: tuple[str, ...] = tuple(spec()["flags"]["names"])
UDP_PORT: int = spec()["transport"]["udp_port"]
LEGACY_TCP_PORT: int = spec()["transport"]["legacy_tcp_port"]
HEADER_SIZE: int = spec()["header"]["size"]
CRC_SIZE: int = spec()["header"]["crc_size"]
MAGIC: int = spec()["header"]["magic"]
VERSION: int = spec()["version"]
MAX_DATAGRAM: int = spec()["transport"]["max_datagram_bytes"]
LED_SYNC_BITS: tuple[int, ...] = tuple(spec()["led_sync"]["bits"])
LED_SYNC_BIT_PERIOD_S: float = spec()["led_sync"]["bit_period_s"]
_HEADER_FMT = "<" + "".join(_FMT[f["type"]] for f in spec()["header"]["fields"])
assert struct.calcsize(_HEADER_FMT) == HEADER_SIZE, "protocol.toml header size"


def crc32(data: bytes) -> int:
    """CRC-32/IEEE of ``data`` (the trailer of every v2 datagram)."""
    return zlib.crc32(data) & 0xFFFFFFFF


# ---------------------------------------------------------------- raw (integer) layer
def _fields_fmt(fields: list[dict[str, Any]]) -> str:
    out = ""
    for f in fields:
        n = len(spec()[f["array"]]["names"]) if "array" in f else 1
        out += _FMT[f["type"]] * n
    return out


def _check_raw(msg: str, f: dict[str, Any], value: Any) -> int:
    name = f"{msg}.{f['name']}"
    if isinstance(value, float) and not math.isfinite(value):
        raise ProtocolError("out_of_range", f"{name} is {value}")
    if isinstance(value, bool):
        value = int(value)
    if not isinstance(value, int | np.integer):
        raise ProtocolError("out_of_range", f"{name} must be an integer raw value")
    lo, hi = _RANGE[f["type"]]
    lo, hi = max(lo, f.get("min", lo)), min(hi, f.get("max", hi))
    if not lo <= int(value) <= hi:
        raise ProtocolError("out_of_range", f"{name} = {value} outside {lo}..{hi} (raw)")
    if "bits" in f and int(value) >> len(f["bits"]):
        raise ProtocolError("out_of_range", f"{name} has reserved bits set ({value:#x})")
    return int(value)


def encode_payload(msg_name: str, raw: dict[str, Any]) -> bytes:
    """Pack raw integer fields of ``msg_name`` (arrays as lists, repeat as list of dicts)."""
    m = _messages()[msg_name]
    values: list[int] = []
    for f in m["fields"]:
        if "array" in f:
            arr = list(raw[f["name"]])
            if len(arr) != len(spec()[f["array"]]["names"]):
                raise ProtocolError("bad_length", f"{msg_name}.{f['name']} length")
            values += [_check_raw(msg_name, f, v) for v in arr]
        else:
            values.append(_check_raw(msg_name, f, raw[f["name"]]))
    out = struct.pack("<" + _fields_fmt(m["fields"]), *values)
    if "repeat" in m:
        rep = m["repeat"]
        rows = raw["points"]
        if len(rows) != raw[rep["count"]]:
            raise ProtocolError("bad_length", f"{msg_name}: {len(rows)} points, count says "
                                f"{raw[rep['count']]}")
        fmt = "<" + _fields_fmt(rep["fields"])
        for row in rows:
            out += struct.pack(fmt, *(_check_raw(msg_name, f, row[f["name"]])
                                      for f in rep["fields"]))
    return out


def decode_payload(msg_name: str, payload: bytes) -> dict[str, Any]:
    """Unpack ``payload`` of ``msg_name`` into raw integers; checks length and ranges."""
    m = _messages()[msg_name]
    fmt = "<" + _fields_fmt(m["fields"])
    fixed = struct.calcsize(fmt)
    # Check order (the firmware's too): length of a fixed-size message, then field ranges,
    # then a repeated group's exact length, then its points.
    if len(payload) < fixed or ("repeat" not in m and len(payload) != fixed):
        raise ProtocolError("bad_length", f"{msg_name} payload {len(payload)} bytes, expected "
                            f"{fixed}" + (" or more" if "repeat" in m else ""))
    vals = list(struct.unpack_from(fmt, payload))
    raw: dict[str, Any] = {}
    for f in m["fields"]:
        if "array" in f:
            n = len(spec()[f["array"]]["names"])
            raw[f["name"]] = [_check_raw(msg_name, f, v) for v in vals[:n]]
            vals = vals[n:]
        else:
            raw[f["name"]] = _check_raw(msg_name, f, vals.pop(0))
    if "repeat" in m:
        rep = m["repeat"]
        rfmt = "<" + _fields_fmt(rep["fields"])
        size = struct.calcsize(rfmt)
        n = raw[rep["count"]]
        if len(payload) != fixed + n * size:
            raise ProtocolError("bad_length", f"{msg_name} payload {len(payload)} bytes for "
                                f"{n} points (expected {fixed + n * size})")
        raw["points"] = [
            {f["name"]: _check_raw(msg_name, f, v) for f, v in
             zip(rep["fields"], struct.unpack_from(rfmt, payload, fixed + i * size),
                 strict=True)}
            for i in range(n)
        ]
    return raw


def _scale(msg_name: str, field_name: str) -> float:
    m = _messages()[msg_name]
    for f in m["fields"] + m.get("repeat", {}).get("fields", []):
        if f["name"] == field_name:
            return float(f.get("scale", 1.0))
    raise KeyError(field_name)


def _to_raw(msg: str, name: str, value: float) -> int:
    v = float(value)
    if not math.isfinite(v):
        raise ProtocolError("out_of_range", f"{msg}.{name} is {v} (not a finite number)")
    return round(v / _scale(msg, name))


# ---------------------------------------------------------------- messages (SI)
@dataclass(frozen=True)
class Claim:
    """Ask for the session; ``takeover`` replaces another pilot's session."""

    NAME: ClassVar[str] = "claim"
    client_nonce: int
    takeover: bool = False

    def to_raw(self) -> dict[str, Any]:
        return {"client_nonce": self.client_nonce, "flags": int(bool(self.takeover))}

    @classmethod
    def from_raw(cls, r: dict[str, Any]) -> Claim:
        return cls(r["client_nonce"], bool(r["flags"] & 1))


@dataclass(frozen=True)
class Window:
    """Command window: setpoints ``shapes[i]`` = (a_L rad, a_R rad, D m) at
    ``start + i * period`` on the robot clock (s); ``relative``: start counts from arrival.

    Send one every 100 ms with a horizon (count * period) of ~300 ms, so that one or two
    lost datagrams do not stall the fins; the firmware plays the newest started window.
    """

    NAME: ClassVar[str] = "window"
    start: float
    period: float
    shapes: np.ndarray = field(compare=False)
    relative: bool = False

    def __post_init__(self) -> None:
        s = np.asarray(self.shapes, dtype=float)
        if s.ndim != 2 or s.shape[1] != 3:
            raise ProtocolError("bad_length", f"window shapes must be (N, 3), got {s.shape}")
        object.__setattr__(self, "shapes", s)

    @property
    def horizon(self) -> float:
        """Time covered by the window (s): from the first to one period past the last."""
        return self.period * len(self.shapes)

    def times(self) -> np.ndarray:
        return self.start + self.period * np.arange(len(self.shapes))

    def to_raw(self) -> dict[str, Any]:
        s = self.shapes
        if not np.all(np.isfinite(s)):
            raise ProtocolError("out_of_range", "window shapes contain NaN or inf")
        sa, sd = _scale("window", "a_L"), _scale("window", "D")
        pts = [{"a_L": round(a / sa), "a_R": round(b / sa), "D": round(d / sd)}
               for a, b, d in s.tolist()]
        return {
            "start": _to_raw("window", "start", self.start),
            "period": _to_raw("window", "period", self.period),
            "flags": int(bool(self.relative)),
            "count": len(pts),
            "points": pts,
        }

    @classmethod
    def from_raw(cls, r: dict[str, Any]) -> Window:
        sa, sd = _scale("window", "a_L"), _scale("window", "D")
        shapes = np.array([[p["a_L"] * sa, p["a_R"] * sa, p["D"] * sd] for p in r["points"]],
                          dtype=float).reshape(-1, 3)
        return cls(r["start"] * _scale("window", "start"),
                   r["period"] * _scale("window", "period"), shapes, bool(r["flags"] & 1))

    def __eq__(self, other: object) -> bool:
        return (isinstance(other, Window) and self.to_raw() == other.to_raw())

    __hash__ = None  # type: ignore[assignment]


@dataclass(frozen=True)
class Sync:
    """Flash the LED sync pattern now (``LED_SYNC_BITS``)."""

    NAME: ClassVar[str] = "sync"
    pattern: int = 0

    def to_raw(self) -> dict[str, Any]:
        return {"pattern": self.pattern}

    @classmethod
    def from_raw(cls, r: dict[str, Any]) -> Sync:
        return cls(r["pattern"])


@dataclass(frozen=True)
class Torque:
    """Torque on/off (both servos and the actuator pulse). Windows need torque on."""

    NAME: ClassVar[str] = "torque"
    on: bool

    def to_raw(self) -> dict[str, Any]:
        return {"on": int(bool(self.on))}

    @classmethod
    def from_raw(cls, r: dict[str, Any]) -> Torque:
        return cls(bool(r["on"]))


@dataclass(frozen=True)
class Ping:
    """Round-trip probe; the robot answers :class:`Pong` (no session needed)."""

    NAME: ClassVar[str] = "ping"
    host_time: float

    def to_raw(self) -> dict[str, Any]:
        return {"host_time": _to_raw("ping", "host_time", self.host_time)}

    @classmethod
    def from_raw(cls, r: dict[str, Any]) -> Ping:
        return cls(r["host_time"] * _scale("ping", "host_time"))


@dataclass(frozen=True)
class Release:
    """Give the session up."""

    NAME: ClassVar[str] = "release"

    def to_raw(self) -> dict[str, Any]:
        return {}

    @classmethod
    def from_raw(cls, r: dict[str, Any]) -> Release:
        return cls()


@dataclass(frozen=True)
class SessionReply:
    """Robot's answer to a claim/release; ``result`` in granted, refused_busy, taken_over,
    released. ``t_robot`` is the robot clock (s) when it answered."""

    NAME: ClassVar[str] = "session"
    RESULTS: ClassVar[tuple[str, ...]] = ("granted", "refused_busy", "taken_over", "released")
    result: str
    granted_session: int
    client_nonce: int
    t_robot: float

    def to_raw(self) -> dict[str, Any]:
        return {"result": self.RESULTS.index(self.result), "granted_session": self.granted_session,
                "client_nonce": self.client_nonce,
                "t_robot": _to_raw("session", "t_robot", self.t_robot)}

    @classmethod
    def from_raw(cls, r: dict[str, Any]) -> SessionReply:
        if r["result"] >= len(cls.RESULTS):
            raise ProtocolError("out_of_range", f"session.result = {r['result']}")
        return cls(cls.RESULTS[r["result"]], r["granted_session"], r["client_nonce"],
                   r["t_robot"] * _scale("session", "t_robot"))


@dataclass(frozen=True)
class Pong:
    """Reply to :class:`Ping`: ``host_time`` echoed, ``t_robot_rx`` robot clock (s)."""

    NAME: ClassVar[str] = "pong"
    host_time: float
    t_robot_rx: float

    def to_raw(self) -> dict[str, Any]:
        return {"host_time": _to_raw("pong", "host_time", self.host_time),
                "t_robot_rx": _to_raw("pong", "t_robot_rx", self.t_robot_rx)}

    @classmethod
    def from_raw(cls, r: dict[str, Any]) -> Pong:
        s = _scale("pong", "host_time")
        return cls(r["host_time"] * s, r["t_robot_rx"] * s)


@dataclass(frozen=True)
class Telemetry:
    """Robot state at ``t_robot`` (robot clock, s). Shapes are (a_L rad, a_R rad, D m);
    ``shape_measured[2]`` is the firmware's estimate (the actuator has no feedback).
    ``flags``: names from ``FLAGS`` that are set; ``rejected``: reason -> count."""

    NAME: ClassVar[str] = "telemetry"
    t_robot: float
    last_window_seq: int
    last_window_rx: float
    shape_measured: tuple[float, float, float]
    shape_commanded: tuple[float, float, float]
    battery_V: float
    flags: tuple[str, ...]
    led: bool
    sync_count: int
    sync_start: float
    accepted: int
    rejected: dict[str, int]

    def counters(self) -> dict[str, int]:
        """Counters as the pilot log stores them: accepted and rejected_<reason>."""
        out = {"accepted": self.accepted, "sync_count": self.sync_count}
        out.update({f"rejected_{k}": v for k, v in self.rejected.items()})
        return out

    def to_raw(self) -> dict[str, Any]:
        sa, sd, st = _scale("telemetry", "a_L_measured"), _scale("telemetry", "D_measured"), \
            _scale("telemetry", "t_robot")
        mask = 0
        for name in self.flags:
            mask |= 1 << FLAGS.index(name)
        raw = {"t_robot": round(self.t_robot / st), "last_window_seq": self.last_window_seq,
               "last_window_rx": round(self.last_window_rx / st),
               "battery": _to_raw("telemetry", "battery", self.battery_V), "flags": mask,
               "led": int(self.led), "sync_count": self.sync_count,
               "sync_start": round(self.sync_start / st), "accepted": self.accepted,
               "rejected": [self.rejected.get(r, 0) for r in REASONS]}
        for tag, s in (("measured", self.shape_measured), ("commanded", self.shape_commanded)):
            raw[f"a_L_{tag}"] = round(float(s[0]) / sa)
            raw[f"a_R_{tag}"] = round(float(s[1]) / sa)
            raw[f"D_{tag}"] = round(float(s[2]) / sd)
        return raw

    @classmethod
    def from_raw(cls, r: dict[str, Any]) -> Telemetry:
        sa, sd, st = _scale("telemetry", "a_L_measured"), _scale("telemetry", "D_measured"), \
            _scale("telemetry", "t_robot")
        flags = tuple(n for i, n in enumerate(FLAGS) if r["flags"] >> i & 1)
        return cls(
            t_robot=r["t_robot"] * st,
            last_window_seq=r["last_window_seq"],
            last_window_rx=r["last_window_rx"] * st,
            shape_measured=(r["a_L_measured"] * sa, r["a_R_measured"] * sa,
                            r["D_measured"] * sd),
            shape_commanded=(r["a_L_commanded"] * sa, r["a_R_commanded"] * sa,
                             r["D_commanded"] * sd),
            battery_V=r["battery"] * _scale("telemetry", "battery"),
            flags=flags,
            led=bool(r["led"]),
            sync_count=r["sync_count"],
            sync_start=r["sync_start"] * st,
            accepted=r["accepted"],
            rejected=dict(zip(REASONS, r["rejected"], strict=True)),
        )


Message = Claim | Window | Sync | Torque | Ping | Release | SessionReply | Pong | Telemetry
MESSAGE_CLASSES: dict[str, type] = {c.NAME: c for c in
                                    (Claim, Window, Sync, Torque, Ping, Release, SessionReply,
                                     Pong, Telemetry)}
assert set(MESSAGE_CLASSES) == set(_messages()), "protocol.toml and protocol.py disagree"


@dataclass(frozen=True)
class Packet:
    """A decoded datagram: header fields and the message."""

    type: int
    session: int
    seq: int
    message: Any


def message_id(name: str) -> int:
    return int(_messages()[name]["id"])


def encode(msg: Any, *, session: int, seq: int) -> bytes:
    """One v2 datagram carrying ``msg`` (a message dataclass). ProtocolError on bad values."""
    payload = encode_payload(msg.NAME, msg.to_raw())
    for name, v in (("session", session), ("seq", seq)):
        if not 0 <= int(v) <= 0xFFFFFFFF:
            raise ProtocolError("out_of_range", f"header.{name} = {v} outside 0..2^32-1")
    head = struct.pack(_HEADER_FMT, MAGIC, VERSION, message_id(msg.NAME), int(session),
                       int(seq), len(payload))
    body = head + payload
    if len(body) + CRC_SIZE > MAX_DATAGRAM:
        raise ProtocolError("long", f"{msg.NAME} datagram {len(body) + CRC_SIZE} bytes > "
                            f"{MAX_DATAGRAM}")
    return body + struct.pack("<I", crc32(body))


def decode_header(data: bytes) -> tuple[int, int, int, bytes]:
    """Check framing and CRC; return (type id, session, seq, payload)."""
    data = bytes(data)
    if len(data) < HEADER_SIZE + CRC_SIZE:
        raise ProtocolError("short", f"{len(data)} bytes < {HEADER_SIZE + CRC_SIZE}")
    if len(data) > MAX_DATAGRAM:
        raise ProtocolError("long", f"{len(data)} bytes > {MAX_DATAGRAM}")
    magic, version, mtype, session, seq, length = struct.unpack_from(_HEADER_FMT, data)
    if magic != MAGIC:
        raise ProtocolError("bad_magic", f"magic {magic:#06x} != {MAGIC:#06x}")
    if version != VERSION:
        raise ProtocolError("bad_version", f"version {version} != {VERSION}")
    total = HEADER_SIZE + length + CRC_SIZE
    if len(data) < total:
        raise ProtocolError("short", f"{len(data)} bytes, header says {total}")
    if len(data) > total:
        raise ProtocolError("long", f"{len(data)} bytes, header says {total}")
    (crc,) = struct.unpack_from("<I", data, total - CRC_SIZE)
    want = crc32(data[: total - CRC_SIZE])
    if crc != want:
        raise ProtocolError("bad_crc", f"crc {crc:#010x} != {want:#010x}")
    return mtype, session, seq, data[HEADER_SIZE: HEADER_SIZE + length]


def decode(data: bytes) -> Packet:
    """Decode one v2 datagram into a :class:`Packet`; ProtocolError(reason) when malformed."""
    mtype, session, seq, payload = decode_header(data)
    m = _by_id().get(mtype)
    if m is None:
        raise ProtocolError("unknown_type", f"message type {mtype:#04x}")
    raw = decode_payload(m["name"], payload)
    return Packet(mtype, session, seq, MESSAGE_CLASSES[m["name"]].from_raw(raw))


# ---------------------------------------------------------------- legacy TCP framing
LEGACY = spec()["legacy"]
LEGACY_HEADER = bytes(LEGACY["header"])
LEGACY_TAIL = bytes(LEGACY["tail"])
LEGACY_TYPES: dict[str, int] = dict(LEGACY["types"])
LEGACY_MAX_ROWS: int = LEGACY["max_rows"]


def legacy_frame(msg_type: int, data: bytes = b"") -> bytes:
    """``FF FD CF | type | len(data)+2 | data | 0D 0A EF CD`` (LEGACY-PROTOCOL.md)."""
    if len(data) + 2 > 0xFF:
        raise ProtocolError("legacy_malformed", f"legacy data of {len(data)} bytes > 253")
    return LEGACY_HEADER + bytes([msg_type, len(data) + 2]) + bytes(data) + LEGACY_TAIL


def legacy_u32s(values: Any) -> bytes:
    """Little-endian uint32 array (MATLAB ``typecast(uint32(v), 'uint8')``)."""
    v = [int(x) for x in np.asarray(values).ravel()]
    if any(not 0 <= x <= 0xFFFFFFFF for x in v):
        raise ProtocolError("out_of_range", "legacy value outside uint32")
    return struct.pack(f"<{len(v)}I", *v)


def legacy_trajectory(rows: Any) -> bytes:
    """ACT_GOAL_TRAJ body from an (n<=10, 4) array of (time ms, left counts, right counts,
    actuator value), flattened column by column as MATLAB's reshape does."""
    a = np.asarray(rows)
    if a.ndim != 2 or a.shape[1] != 4 or not 1 <= a.shape[0] <= LEGACY_MAX_ROWS:
        raise ProtocolError("legacy_malformed", f"trajectory must be (1..10, 4), got {a.shape}")
    return legacy_u32s(a.T.ravel())


class LegacyParser:
    """Split a TCP byte stream into legacy messages ``(type, data)``; resynchronises on
    garbage (counted in ``errors``), keeps partial messages until the rest arrives."""

    def __init__(self) -> None:
        self._buf = b""
        self.errors = 0

    def feed(self, data: bytes) -> list[tuple[int, bytes]]:
        self._buf += bytes(data)
        out: list[tuple[int, bytes]] = []
        while True:
            i = self._buf.find(LEGACY_HEADER)
            if i < 0:
                keep = max(len(self._buf) - (len(LEGACY_HEADER) - 1), 0)
                if keep:
                    self.errors += 1
                self._buf = self._buf[keep:]
                return out
            if i > 0:
                self.errors += 1
                self._buf = self._buf[i:]
            if len(self._buf) < 5:
                return out
            mtype, length = self._buf[3], self._buf[4]
            if length < 2:
                self.errors += 1
                self._buf = self._buf[1:]
                continue
            end = 5 + length - 2
            if len(self._buf) < end + len(LEGACY_TAIL):
                return out
            if self._buf[end: end + len(LEGACY_TAIL)] != LEGACY_TAIL:
                self.errors += 1
                self._buf = self._buf[1:]
                continue
            out.append((mtype, self._buf[5:end]))
            self._buf = self._buf[end + len(LEGACY_TAIL):]
