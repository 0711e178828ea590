"""The firmware core, compiled for the host, in lock-step with a simulator (SITL).

This is the robot's own C++ logic (``firmware/amoebot/src/core``) loaded through its C ABI
(``firmware/host/c_api.h``) from the ``amoebot.firmware._core`` shared library that
``pip install`` builds. Nothing here re-implements firmware behaviour: the emulated robot
(``amoebot sim``) feeds packets and plant measurements in and reads actuator commands out.

Units: time in seconds on the robot clock (the core counts integer microseconds; one
simulated clock for the core and the physics), shapes (a_L rad, a_R rad, D m), servo
positions in counts, battery in V. Lock-step use::

    core = FirmwareCore(t0=0.0)
    core.set_measured(left_counts=2300, right_counts=1800)       # plant -> firmware
    core.deliver(PORT_UDP, datagram, t=0.05, peer=1)             # host -> firmware
    core.advance_to(0.10)                                        # 100 Hz control ticks
    out = core.outputs()          # servo goal counts, actuator command, shapes, flags
    for kind, peer, data in core.outgoing():                     # firmware -> host
        ...
    core.led()                    # deck LED (status code or sync pattern)

``peer`` is an opaque integer naming the sender (the HAL uses address and port); replies
go back to the peer they answer, telemetry to the session owner's peer.
"""

from __future__ import annotations

import ctypes
import importlib.util
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import numpy as np

from amoebot.shared import protocol
from amoebot.shared.errors import AmoebotError

PORT_UDP = 0
"""Port kind of v2 datagrams (UDP, ``protocol.UDP_PORT``)."""
PORT_LEGACY = 1
"""Port kind of the legacy TCP stream (port 80): deliver any chunk of the byte stream."""
_ABI_VERSION = 1
_US = 1_000_000
FATAL_STACK_OVERFLOW = 1
FATAL_MALLOC_FAILED = 2
FATAL_RTOS = 3


class FirmwareBuildError(AmoebotError):
    """The compiled core is missing or does not match this Python wrapper."""


class _Outputs(ctypes.Structure):
    _fields_ = [
        ("torque_on", ctypes.c_int32),
        ("left_goal_counts", ctypes.c_int32),
        ("right_goal_counts", ctypes.c_int32),
        ("actuator_command", ctypes.c_int32),
        ("actuator_pulse_us", ctypes.c_int32),
        ("target", ctypes.c_float * 3),
        ("commanded", ctypes.c_float * 3),
        ("measured", ctypes.c_float * 3),
        ("flags", ctypes.c_uint32),
        ("source_seq", ctypes.c_uint32),
    ]


@dataclass(frozen=True)
class Outputs:
    """What the firmware drives right now.

    ``target``: the window setpoint after limits (rad, rad, m); ``commanded``: after the
    slew limits (what the actuators are told); ``measured``: servo present positions and
    the estimated D. ``flags``: names from ``protocol.FLAGS``. ``source_seq``: seq of the
    window being played (0 before any)."""

    torque_on: bool
    left_goal_counts: int
    right_goal_counts: int
    actuator_command: int
    actuator_pulse_us: int
    target: np.ndarray
    commanded: np.ndarray
    measured: np.ndarray
    flags: tuple[str, ...]
    source_seq: int


def library_path() -> Path:
    """Where the compiled core lives (the ``amoebot.firmware._core`` extension file)."""
    spec = importlib.util.find_spec("amoebot.firmware._core")
    if spec is None or spec.origin is None:
        raise FirmwareBuildError(
            "amoebot.firmware._core is not built: reinstall the package "
            "(python3 -m pip install -e . or pip install .) with a C++17 compiler present"
        )
    return Path(spec.origin)


@cache
def _lib() -> ctypes.CDLL:
    lib = ctypes.CDLL(str(library_path()))
    u8p = ctypes.POINTER(ctypes.c_uint8)
    sig = {
        "amb_abi_version": (ctypes.c_uint32, []),
        "amb_core_size": (ctypes.c_size_t, []),
        "amb_init": (None, [ctypes.c_void_p, ctypes.c_uint64]),
        "amb_deliver": (None, [ctypes.c_void_p, ctypes.c_uint32, u8p, ctypes.c_size_t,
                               ctypes.c_uint64, ctypes.c_uint64]),
        "amb_advance_to": (None, [ctypes.c_void_p, ctypes.c_uint64]),
        "amb_set_measured": (None, [ctypes.c_void_p, ctypes.c_int32, ctypes.c_int32,
                                    ctypes.c_int32, ctypes.c_int32, ctypes.c_float]),
        "amb_outputs": (None, [ctypes.c_void_p, ctypes.POINTER(_Outputs)]),
        "amb_led": (ctypes.c_int32, [ctypes.c_void_p]),
        "amb_led_code": (ctypes.c_int32, [ctypes.c_void_p]),
        "amb_now_us": (ctypes.c_uint64, [ctypes.c_void_p]),
        "amb_pop_outgoing": (ctypes.c_size_t, [ctypes.c_void_p, ctypes.POINTER(ctypes.c_uint32),
                                               ctypes.POINTER(ctypes.c_uint64), u8p,
                                               ctypes.c_size_t]),
        "amb_accepted": (ctypes.c_uint32, [ctypes.c_void_p]),
        "amb_rejected": (ctypes.c_uint32, [ctypes.c_void_p, ctypes.c_uint32]),
        "amb_report_fatal": (None, [ctypes.c_void_p, ctypes.c_int32]),
        "amb_set_ap_up": (None, [ctypes.c_void_p, ctypes.c_int32]),
        "amb_v2_decode": (ctypes.c_uint32, [u8p, ctypes.c_size_t,
                                            ctypes.POINTER(ctypes.c_uint32),
                                            ctypes.POINTER(ctypes.c_uint32),
                                            ctypes.POINTER(ctypes.c_uint32),
                                            ctypes.POINTER(ctypes.c_int64), ctypes.c_size_t,
                                            ctypes.POINTER(ctypes.c_size_t)]),
    }
    for name, (res, args) in sig.items():
        fn = getattr(lib, name)
        fn.restype, fn.argtypes = res, args
    if lib.amb_abi_version() != _ABI_VERSION:
        raise FirmwareBuildError(
            f"{library_path()}: ABI {lib.amb_abi_version()} != {_ABI_VERSION}: rebuild "
            "with python3 -m pip install -e ."
        )
    return lib


@cache
def _flag_names(mask: int) -> tuple[str, ...]:
    return tuple(n for i, n in enumerate(protocol.FLAGS) if mask >> i & 1)


def _bytes_arg(data: bytes) -> tuple[ctypes.Array, int]:
    buf = (ctypes.c_uint8 * max(len(data), 1)).from_buffer_copy(bytes(data) or b"\0")
    return buf, len(data)


def _us(t: float) -> int:
    us = round(float(t) * _US)
    if us < 0:
        raise ValueError(f"robot time must not be negative, got {t} s")
    return us


class FirmwareCore:
    """One emulated robot's firmware core (the real C++ logic), driven in lock-step.

    All methods take and return SI (seconds of robot clock). Time never goes backwards: a
    ``t`` earlier than :attr:`now` is treated as now.
    """

    def __init__(self, t0: float = 0.0) -> None:
        lib = _lib()
        # 8-byte aligned storage for the C++ object (it holds uint64 fields).
        n = (lib.amb_core_size() + 7) // 8
        self._mem = (ctypes.c_uint64 * n)()
        self._p = ctypes.cast(self._mem, ctypes.c_void_p)
        lib.amb_init(self._p, _us(t0))
        # reused buffers: outputs() runs every control tick in the emulator
        self._out = _Outputs()
        self._out_ref = ctypes.byref(self._out)
        start = _Outputs.target.offset
        self._shapes = np.frombuffer(self._out, dtype=np.float32, count=9,
                                     offset=start).reshape(3, 3)
        self._pkt = (ctypes.c_uint8 * 512)()

    @property
    def now(self) -> float:
        """The core's clock (s)."""
        return _lib().amb_now_us(self._p) / _US

    def advance_to(self, t: float) -> None:
        """Run every 100 Hz control tick up to and including time ``t`` (s)."""
        _lib().amb_advance_to(self._p, _us(t))

    def deliver(self, port_kind: int, data: bytes, t: float, peer: int = 0) -> None:
        """Hand the core one received UDP datagram (``PORT_UDP``) or a chunk of the legacy
        TCP stream (``PORT_LEGACY``) at time ``t`` (advances to ``t`` first)."""
        if port_kind not in (PORT_UDP, PORT_LEGACY):
            raise ValueError(f"port_kind must be PORT_UDP or PORT_LEGACY, got {port_kind}")
        buf, n = _bytes_arg(data)
        _lib().amb_deliver(self._p, port_kind, buf, n, int(peer), _us(t))

    def set_measured(self, left_counts: int, right_counts: int, left_alive: bool = True,
                     right_alive: bool = True, battery_V: float = 11.1) -> None:
        """Feed the servos' present positions (counts), whether each answered on the bus,
        and the battery voltage (V), as the HAL does after each bus read."""
        _lib().amb_set_measured(self._p, int(left_counts), int(right_counts), int(left_alive),
                                int(right_alive), float(battery_V))

    def outputs(self) -> Outputs:
        o = self._out
        _lib().amb_outputs(self._p, self._out_ref)
        shapes = self._shapes.astype(float)  # target, commanded, measured (float32 inside)
        return Outputs(
            torque_on=bool(o.torque_on),
            left_goal_counts=o.left_goal_counts,
            right_goal_counts=o.right_goal_counts,
            actuator_command=o.actuator_command,
            actuator_pulse_us=o.actuator_pulse_us,
            target=shapes[0],
            commanded=shapes[1],
            measured=shapes[2],
            flags=_flag_names(o.flags),
            source_seq=o.source_seq,
        )

    def outgoing(self) -> list[tuple[int, int, bytes]]:
        """Drain the packets the firmware wants to send: (port_kind, peer, bytes)."""
        lib = _lib()
        out = []
        buf = self._pkt
        kind, peer = ctypes.c_uint32(), ctypes.c_uint64()
        while True:
            n = lib.amb_pop_outgoing(self._p, ctypes.byref(kind), ctypes.byref(peer), buf, 512)
            if n == 0:
                return out
            out.append((kind.value, peer.value, bytes(buf[:n])))

    def led(self) -> bool:
        """Deck LED on? (status code, or the sync pattern while it runs)."""
        return bool(_lib().amb_led(self._p))

    def led_code(self) -> str:
        """Name of the status code shown (``protocol.toml [led_codes] order``)."""
        return protocol.spec()["led_codes"]["order"][_lib().amb_led_code(self._p)]

    def counters(self) -> dict[str, int]:
        """accepted and rejected_<reason> counts, as in telemetry."""
        lib = _lib()
        out = {"accepted": lib.amb_accepted(self._p)}
        for i, r in enumerate(protocol.REASONS):
            out[f"rejected_{r}"] = lib.amb_rejected(self._p, i)
        return out

    def report_fatal(self, code: int) -> None:
        """Mirror a FreeRTOS fatal hook (FATAL_STACK_OVERFLOW, FATAL_MALLOC_FAILED, FATAL_RTOS)."""
        _lib().amb_report_fatal(self._p, int(code))

    def set_ap_up(self, up: bool = True) -> None:
        _lib().amb_set_ap_up(self._p, int(up))


def decode_with_firmware(data: bytes) -> tuple[str, dict]:
    """Decode a datagram with the firmware's C++ parser: ("ok", fields) or (reason, {}).

    Fields are raw integers (type, session, seq, values in protocol.toml field order);
    used by the shared-vector tests to hold both codecs to the same bytes."""
    lib = _lib()
    buf, n = _bytes_arg(data)
    t, s, q = ctypes.c_uint32(), ctypes.c_uint32(), ctypes.c_uint32()
    vals = (ctypes.c_int64 * 256)()
    nout = ctypes.c_size_t()
    r = lib.amb_v2_decode(buf, n, ctypes.byref(t), ctypes.byref(s), ctypes.byref(q), vals, 256,
                          ctypes.byref(nout))
    if r != 255:
        return protocol.REASONS[r], {}
    return "ok", {"type": t.value, "session": s.value, "seq": q.value,
                  "values": list(vals[: nout.value])}
