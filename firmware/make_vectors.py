"""Write the shared protocol test vectors (``shared/vectors/*.json``).

    python3 -m amoebot.firmware.make_vectors          # rewrite both files
    python3 -m amoebot.firmware.make_vectors --check  # exit 1 if they would change

The bytes are packed here with explicit ``struct`` formats written out by hand from the
protocol description (not through ``shared/protocol.py``'s table machinery) and CRC'd with
``zlib.crc32``, so that the two codecs under test (Python and C++) are each checked
against an independent packing. Raw fields are wire integers (angles 1e-4 rad, D 1e-5 m,
times us); ``fields`` are the SI values the Python dataclasses decode to.

Legacy vectors replay what MATLAB's ``AmoebotProtocol`` sends (the same arithmetic as its
``Send``/``SetGoalTrajectory``: uint32 rounding, column-major flattening) and the firmware's
replies, byte for byte, for a given robot clock and servo state.
"""

from __future__ import annotations

import argparse
import json
import math
import struct
import sys
import zlib
from pathlib import Path
from typing import Any

from amoebot.shared.fileio import atomic_write_text
from amoebot.shared.robot import load_robot

VECTOR_DIR = Path(__file__).resolve().parent.parent / "shared" / "vectors"
MAGIC, VERSION = 0x3241, 2


def frame(mtype: int, session: int, seq: int, payload: bytes) -> bytes:
    body = struct.pack("<HBBIIH", MAGIC, VERSION, mtype, session, seq, len(payload)) + payload
    return body + struct.pack("<I", zlib.crc32(body) & 0xFFFFFFFF)


def window_payload(start: int, period: int, flags: int, pts: list[tuple[int, int, int]]) -> bytes:
    out = struct.pack("<QIBB", start, period, flags, len(pts))
    for a, b, d in pts:
        out += struct.pack("<hhH", a, b, d)
    return out


def _v(name: str, direction: str, msg: str, data: bytes, session: int, seq: int,
       raw: dict[str, Any], fields: dict[str, Any]) -> dict[str, Any]:
    return {"name": name, "direction": direction, "message": msg, "hex": data.hex(),
            "session": session, "seq": seq, "raw": raw, "fields": fields}


def v2_vectors() -> dict[str, Any]:
    ok: list[dict[str, Any]] = []
    ok.append(_v("claim", "host_to_robot", "claim",
                 frame(0x01, 0, 1, struct.pack("<IB", 0x12345678, 0)), 0, 1,
                 {"client_nonce": 0x12345678, "flags": 0},
                 {"client_nonce": 0x12345678, "takeover": False}))
    ok.append(_v("claim_takeover", "host_to_robot", "claim",
                 frame(0x01, 0, 7, struct.pack("<IB", 0xCAFEF00D, 1)), 0, 7,
                 {"client_nonce": 0xCAFEF00D, "flags": 1},
                 {"client_nonce": 0xCAFEF00D, "takeover": True}))
    pts3 = [(10000, 10000, 18000), (10250, 9750, 18010), (10500, 9500, 18020)]
    ok.append(_v("window_relative_3", "host_to_robot", "window",
                 frame(0x02, 0xA5A5A5A5, 42, window_payload(20000, 10000, 1, pts3)),
                 0xA5A5A5A5, 42,
                 {"start": 20000, "period": 10000, "flags": 1, "count": 3,
                  "points": [{"a_L": a, "a_R": b, "D": d} for a, b, d in pts3]},
                 {"start": 0.02, "period": 0.01, "relative": True,
                  "shapes": [[a * 1e-4, b * 1e-4, d * 1e-5] for a, b, d in pts3]}))
    # 300 ms horizon at 10 ms: the pilot's normal window, on the robot clock.
    pts30 = [(round((1.0 + 0.5 * math.sin(i / 5)) * 1e4), round((1.2 - 0.01 * i) * 1e4),
              round((0.2 + 0.0002 * i) * 1e5)) for i in range(30)]
    ok.append(_v("window_absolute_30", "host_to_robot", "window",
                 frame(0x02, 0x01020304, 1000, window_payload(12_345_678, 10000, 0, pts30)),
                 0x01020304, 1000,
                 {"start": 12_345_678, "period": 10000, "flags": 0, "count": 30,
                  "points": [{"a_L": a, "a_R": b, "D": d} for a, b, d in pts30]},
                 {"start": 12.345678, "period": 0.01, "relative": False,
                  "shapes": [[a * 1e-4, b * 1e-4, d * 1e-5] for a, b, d in pts30]}))
    ok.append(_v("sync", "host_to_robot", "sync", frame(0x03, 77, 5, b"\x00"), 77, 5,
                 {"pattern": 0}, {"pattern": 0}))
    ok.append(_v("torque_on", "host_to_robot", "torque", frame(0x04, 77, 6, b"\x01"), 77, 6,
                 {"on": 1}, {"on": True}))
    ok.append(_v("torque_off", "host_to_robot", "torque", frame(0x04, 77, 9, b"\x00"), 77, 9,
                 {"on": 0}, {"on": False}))
    ok.append(_v("ping", "host_to_robot", "ping",
                 frame(0x05, 0, 3, struct.pack("<Q", 1_700_000_000_123_456)), 0, 3,
                 {"host_time": 1_700_000_000_123_456}, {"host_time": 1_700_000_000.123456}))
    ok.append(_v("release", "host_to_robot", "release", frame(0x06, 77, 11, b""), 77, 11,
                 {}, {}))
    ok.append(_v("session_granted", "robot_to_host", "session",
                 frame(0x81, 0x0BADBEEF, 1,
                       struct.pack("<BIIQ", 0, 0x0BADBEEF, 0x12345678, 2_500_000)),
                 0x0BADBEEF, 1,
                 {"result": 0, "granted_session": 0x0BADBEEF, "client_nonce": 0x12345678,
                  "t_robot": 2_500_000},
                 {"result": "granted", "granted_session": 0x0BADBEEF,
                  "client_nonce": 0x12345678, "t_robot": 2.5}))
    ok.append(_v("session_refused", "robot_to_host", "session",
                 frame(0x81, 0, 2, struct.pack("<BIIQ", 1, 0, 99, 3_000_000)), 0, 2,
                 {"result": 1, "granted_session": 0, "client_nonce": 99, "t_robot": 3_000_000},
                 {"result": "refused_busy", "granted_session": 0, "client_nonce": 99,
                  "t_robot": 3.0}))
    rejected = [0] * 16
    rejected[4], rejected[10], rejected[11] = 2, 5, 1  # bad_crc, duplicate, stale
    flags = (1 << 0) | (1 << 3) | (1 << 4)  # torque_on, session, sync_active
    tel = struct.pack("<QIQhhHhhHHIBHQI16H", 5_000_000, 41, 4_950_000, 10000, 12000, 18000,
                      10010, 11990, 18005, 11100, flags, 1, 3, 4_900_000, 123, *rejected)
    ok.append(_v("telemetry", "robot_to_host", "telemetry", frame(0x82, 0x0BADBEEF, 50, tel),
                 0x0BADBEEF, 50,
                 {"t_robot": 5_000_000, "last_window_seq": 41, "last_window_rx": 4_950_000,
                  "a_L_measured": 10000, "a_R_measured": 12000, "D_measured": 18000,
                  "a_L_commanded": 10010, "a_R_commanded": 11990, "D_commanded": 18005,
                  "battery": 11100, "flags": flags, "led": 1, "sync_count": 3,
                  "sync_start": 4_900_000, "accepted": 123, "rejected": rejected},
                 {"t_robot": 5.0, "last_window_seq": 41, "last_window_rx": 4.95,
                  "shape_measured": [1.0, 1.2, 0.18], "shape_commanded": [1.001, 1.199, 0.18005],
                  "battery_V": 11.1, "flags": ["torque_on", "session", "sync_active"],
                  "led": True, "sync_count": 3, "sync_start": 4.9, "accepted": 123,
                  "rejected": {"bad_crc": 2, "duplicate": 5, "stale": 1}}))
    ok.append(_v("pong", "robot_to_host", "pong",
                 frame(0x83, 0, 4, struct.pack("<QQ", 1_700_000_000_123_456, 7_000_001)), 0, 4,
                 {"host_time": 1_700_000_000_123_456, "t_robot_rx": 7_000_001},
                 {"host_time": 1_700_000_000.123456, "t_robot_rx": 7.000001}))

    good = frame(0x04, 77, 6, b"\x01")
    bad: list[dict[str, Any]] = []

    def b(name: str, data: bytes, reason: str, layer: str = "codec") -> None:
        bad.append({"name": name, "hex": data.hex(), "reason": reason, "layer": layer})

    b("empty", b"", "short")
    b("short", good[:10], "short")
    b("truncated", good[:-1], "short")
    b("trailing_byte", good + b"\x00", "long")
    b("oversize", frame(0x01, 0, 1, b"\x00" * 290), "long")
    b("bad_magic", b"\x41\x33" + good[2:], "bad_magic")
    b("bad_version", good[:2] + b"\x01" + good[3:], "bad_version")
    b("bad_crc", good[:-1] + bytes([good[-1] ^ 0x01]), "bad_crc")
    b("payload_bit_flip", good[:14] + b"\x03" + good[15:], "bad_crc")
    b("length_says_more", good[:12] + struct.pack("<H", 9) + good[14:], "short")
    b("unknown_type", frame(0x7F, 77, 1, b""), "unknown_type")
    b("robot_type_from_host", frame(0x99, 77, 1, b""), "unknown_type")
    b("claim_bad_length", frame(0x01, 0, 1, b"\x01\x02\x03"), "bad_length")
    b("claim_reserved_flag", frame(0x01, 0, 1, struct.pack("<IB", 5, 2)), "out_of_range")
    b("torque_value_2", frame(0x04, 77, 1, b"\x02"), "out_of_range")
    b("torque_bad_length", frame(0x04, 77, 1, b"\x01\x01"), "bad_length")
    b("sync_unknown_pattern", frame(0x03, 77, 1, b"\x01"), "out_of_range")
    b("ping_bad_length", frame(0x05, 0, 1, b"\x00" * 4), "bad_length")
    b("release_with_payload", frame(0x06, 77, 1, b"\x00"), "bad_length")
    ok_pt = [(10000, 10000, 18000)]
    b("window_fixed_part_short", frame(0x02, 77, 1, b"\x00" * 10), "bad_length")
    b("window_count_zero", frame(0x02, 77, 1, window_payload(0, 10000, 1, [])), "out_of_range")
    b("window_count_41", frame(0x02, 77, 1, window_payload(0, 10000, 1, ok_pt * 41)),
      "out_of_range")
    b("window_count_vs_length",
      frame(0x02, 77, 1, window_payload(0, 10000, 1, ok_pt * 3)[:-6]), "bad_length")
    b("window_period_too_short", frame(0x02, 77, 1, window_payload(0, 1000, 1, ok_pt)),
      "out_of_range")
    b("window_period_too_long", frame(0x02, 77, 1, window_payload(0, 200000, 1, ok_pt)),
      "out_of_range")
    b("window_reserved_flag", frame(0x02, 77, 1, window_payload(0, 10000, 3, ok_pt)),
      "out_of_range")
    b("window_nan_angle", frame(0x02, 77, 1, window_payload(0, 10000, 1, [(-32768, 10000,
                                                                            18000)])),
      "out_of_range")
    b("window_nan_D", frame(0x02, 77, 1, window_payload(0, 10000, 1, [(10000, 10000, 65535)])),
      "out_of_range")
    # Wire-valid values outside the robot description's shape limits: the Python codec
    # decodes them, the firmware refuses to play them.
    b("window_leaves_a_limits", frame(0x02, 77, 1, window_payload(0, 10000, 1,
                                                                  [(25000, 10000, 18000)])),
      "out_of_range", "firmware")
    b("window_leaves_D_limits", frame(0x02, 77, 1, window_payload(0, 10000, 1,
                                                                  [(10000, 10000, 30000)])),
      "out_of_range", "firmware")
    b("window_negative_angle", frame(0x02, 77, 1, window_payload(0, 10000, 1,
                                                                 [(-5000, 10000, 18000)])),
      "out_of_range", "firmware")
    return {"format": "amoebot-protocol-vectors", "version": 2,
            "units": {"raw": "wire integers: angles 1e-4 rad, D 1e-5 m, times us, battery mV",
                      "fields": "SI: rad, m, s, V"},
            "valid": ok, "invalid": bad}


def _legacy(mtype: int, data: bytes = b"") -> bytes:
    return bytes([0xFF, 0xFD, 0xCF, mtype, len(data) + 2]) + data + bytes([0x0D, 0x0A, 0xEF,
                                                                          0xCD])


def _matlab_uint32(x: float) -> int:
    # MATLAB uint32(): round half away from zero, saturate at 0.
    return max(0, int(math.floor(x + 0.5)))


def legacy_vectors() -> dict[str, Any]:
    robot = load_robot()
    L, R = robot.servo_left, robot.servo_right
    lim = [L.min_counts, L.max_counts, R.min_counts, R.max_counts, 0, robot.actuator.command_max]
    # generateCommandStructure.m: 10 points over 100 ms, times 1000*linspace(0, 0.1, 10)
    times = [1000 * 0.1 * i / 9 for i in range(10)]
    a_l = [1.0 + 0.02 * i for i in range(10)]
    a_r = [1.0 - 0.015 * i for i in range(10)]
    act = [math.floor(1000 * (0.51 + 0.001 * i - 0.5) / 0.328084) for i in range(10)]
    k = 4096 / (2 * math.pi)
    rows = [[t, a * k + lim[0], lim[3] - b * k, lim[4] + c]
            for t, a, b, c in zip(times, a_l, a_r, act, strict=True)]
    flat = [_matlab_uint32(rows[i][j]) for j in range(4) for i in range(10)]  # column-major
    traj = struct.pack("<40I", *flat)
    t_traj_ms = 1500
    begin, end = t_traj_ms, t_traj_ms + flat[9]
    hello = "AmoeBot firmware (amoebot v2 core)"
    seq = [
        {"name": "torque_off", "t": 1.0, "send": _legacy(0x03).hex(),
         "expect": [_legacy(0x01, b"torque off").hex()]},
        {"name": "limits_request", "t": 1.1, "send": _legacy(0x0B).hex(),
         "expect": [_legacy(0x0B, struct.pack("<6I", *lim)).hex()]},
        {"name": "torque_on", "t": 1.2, "send": _legacy(0x02).hex(),
         "expect": [_legacy(0x01, b"torque on").hex()]},
        {"name": "trajectory_10_rows", "t": t_traj_ms / 1000, "send": _legacy(0x04, traj).hex(),
         "expect": [_legacy(0x04, struct.pack("<2I", begin, end)).hex()],
         "rows": [[flat[i], flat[10 + i], flat[20 + i], flat[30 + i]] for i in range(10)]},
        {"name": "left_position_request", "t": 1.6, "send": _legacy(0x08).hex(),
         "expect": [_legacy(0x08, struct.pack("<I", 2351)).hex()]},
        {"name": "right_position_request", "t": 1.7, "send": _legacy(0x09).hex(),
         "expect": [_legacy(0x09, struct.pack("<I", 1749)).hex()]},
        {"name": "string", "t": 1.8, "send": _legacy(0x01, b"hello").hex(),
         "expect": [_legacy(0x01, hello.encode()).hex()]},
    ]
    return {
        "format": "amoebot-legacy-vectors", "version": 1,
        "source": "MATLAB AmoebotProtocol.m (NathanJustus/AmoeBotControl): runAmoeBotControl's "
                  "start-up sequence and SetGoalTrajectory of a 10-row schedule",
        "units": {"t": "s robot clock at delivery", "hex": "bytes on the TCP stream"},
        "servo_present_counts": [2351, 1749],
        "limits": lim,
        "sequence": seq,
        "malformed": [
            {"name": "bad_tail", "send": (_legacy(0x02)[:-1] + b"\x00").hex(),
             "reason": "legacy_malformed"},
            {"name": "length_below_2", "send": "fffdcf0201" + "0d0aefcd",
             "reason": "legacy_malformed"},
            {"name": "trajectory_not_multiple_of_16", "send": _legacy(0x04, b"\x00" * 15).hex(),
             "reason": "legacy_malformed"},
            {"name": "trajectory_11_rows", "send": _legacy(0x04, b"\x00" * 176).hex(),
             "reason": "legacy_malformed"},
            {"name": "unknown_type", "send": _legacy(0x42).hex(), "reason": "legacy_malformed"},
            {"name": "trajectory_outside_limits",
             "send": _legacy(0x04, struct.pack("<4I", 0, 3500, 2000, 10)).hex(),
             "reason": "legacy_rejected"},
        ],
    }


def _write(path: Path, obj: dict[str, Any]) -> None:
    atomic_write_text(path, json.dumps(obj, indent=1) + "\n")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true")
    args = ap.parse_args(argv)
    files = {VECTOR_DIR / "protocol_v2.json": v2_vectors(),
             VECTOR_DIR / "legacy.json": legacy_vectors()}
    stale = []
    for path, obj in files.items():
        text = json.dumps(obj, indent=1) + "\n"
        if args.check:
            if not path.exists() or path.read_text() != text:
                stale.append(str(path))
        else:
            _write(path, obj)
            print(f"wrote {path}")
    if stale:
        print("out of date: " + ", ".join(stale), file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
