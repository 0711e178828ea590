"""Replay the exact byte sequences MATLAB's AmoebotProtocol sends (torque off, limits
request, torque on, a 10-row trajectory, position requests) and check every reply byte
for byte; then check the replies parse the way the MATLAB class parses them."""

from __future__ import annotations

import json
import math
import struct
from importlib import resources

import numpy as np
import pytest

from amoebot.firmware.sitl import PORT_LEGACY, PORT_UDP, FirmwareCore
from amoebot.shared import protocol as p

VEC = json.loads(resources.files("amoebot.shared").joinpath("vectors/legacy.json").read_text())


def _legacy_out(core):
    return [d for k, _, d in core.outgoing() if k == PORT_LEGACY]


def _core():
    core = FirmwareCore(0.0)
    core.set_measured(*VEC["servo_present_counts"])
    return core


def _replay(core, chunks_of=None, rng=None):
    got = []
    for step in VEC["sequence"]:
        data = bytes.fromhex(step["send"])
        if chunks_of is None:
            core.deliver(PORT_LEGACY, data, step["t"])
        else:  # TCP may split a message anywhere
            cuts = sorted(rng.choice(np.arange(1, len(data)), size=min(chunks_of, len(data) - 1),
                                     replace=False)) if len(data) > 1 else []
            for a, b in zip([0, *cuts], [*cuts, len(data)], strict=True):
                core.deliver(PORT_LEGACY, data[a:b], step["t"])
        core.set_measured(*VEC["servo_present_counts"])
        got.append(_legacy_out(core))
    return got


def test_matlab_sequence_replies_byte_for_byte():
    core = _core()
    got = _replay(core)
    for step, replies in zip(VEC["sequence"], got, strict=True):
        assert [r.hex() for r in replies] == step["expect"], step["name"]
    assert core.counters()["rejected_legacy_malformed"] == 0


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_replies_do_not_depend_on_tcp_segmentation(seed):
    got = _replay(_core(), chunks_of=5, rng=np.random.default_rng(seed))
    assert [[r.hex() for r in g] for g in got] == [s["expect"] for s in VEC["sequence"]]


def test_sent_bytes_are_what_matlab_builds():
    # AmoebotProtocol.Send: [header inst lenData data tail], lenData = numel(data) + 2
    for step in VEC["sequence"]:
        data = bytes.fromhex(step["send"])
        assert data[:3] == p.LEGACY_HEADER and data[-4:] == p.LEGACY_TAIL
        assert data[4] == len(data) - 9 + 2
    traj = next(s for s in VEC["sequence"] if s["name"] == "trajectory_10_rows")
    body = bytes.fromhex(traj["send"])[5:-4]
    assert body == p.legacy_trajectory(np.array(traj["rows"]))


def _matlab_extract(buf: bytes):
    """AmoebotProtocol.ExtractDatas/ExtractOneData: header and tail counts must match,
    msgLength == numel(msgData) + 2; returns (type, data) or raises."""
    heads = [i for i in range(len(buf) - 2) if buf[i:i + 3] == p.LEGACY_HEADER]
    tails = [i for i in range(len(buf) - 3) if buf[i:i + 4] == p.LEGACY_TAIL]
    assert len(heads) == len(tails), "Incomplete packet recieved."
    out = []
    for h, t in zip(heads, tails, strict=True):
        data = buf[h + 5:t]
        assert buf[h + 4] == len(data) + 2, "Incomplete packet recieved."
        out.append((buf[h + 3], data))
    return out


def test_matlab_parses_our_replies(robot):
    core = _core()
    got = b"".join(b"".join(g) for g in _replay(core))
    msgs = _matlab_extract(got)
    by_type = {}
    for t, d in msgs:
        by_type.setdefault(t, []).append(d)
    lim = struct.unpack("<6I", by_type[0x0B][0])
    assert lim == (robot.servo_left.min_counts, robot.servo_left.max_counts,
                   robot.servo_right.min_counts, robot.servo_right.max_counts, 0,
                   robot.actuator.command_max)
    begin, end = struct.unpack("<2I", by_type[0x04][0])
    assert begin == 1500 and end == 1600  # ms on the robot clock: delivered at 1.5 s
    assert by_type[0x01][0] == b"torque off"


def test_trajectory_plays_the_rows(robot):
    core = _core()
    seq = VEC["sequence"]
    for step in seq[:3]:
        core.deliver(PORT_LEGACY, bytes.fromhex(step["send"]), step["t"])
    traj = seq[3]
    core.deliver(PORT_LEGACY, bytes.fromhex(traj["send"]), traj["t"])
    rows = np.array(traj["rows"], dtype=float)
    lefts = []
    for t_ms in rows[:, 0]:
        core.advance_to(traj["t"] + t_ms / 1000)
        o = core.outputs()
        lefts.append(o.target[0])
        core.set_measured(o.left_goal_counts, o.right_goal_counts)
    # the last control tick (10 ms grid) before each row time plays the rows interpolated
    tick = np.floor(rows[:, 0] / 10 + 1e-9) * 10
    want = np.interp(tick, rows[:, 0], robot.servo_left.to_rad(rows[:, 1]))
    # (row 0 is due at the delivery instant itself, whose tick ran before the message)
    np.testing.assert_allclose(lefts[1:], want[1:], atol=1e-5)
    core.advance_to(traj["t"] + 0.3)
    o = core.outputs()
    assert o.left_goal_counts == int(rows[-1, 1]) and o.right_goal_counts == int(rows[-1, 2])


@pytest.mark.parametrize("case", VEC["malformed"], ids=lambda c: c["name"])
def test_malformed_legacy_is_counted_never_executed(case):
    core = _core()
    for step in VEC["sequence"][:3]:  # torque on, as MATLAB leaves it
        core.deliver(PORT_LEGACY, bytes.fromhex(step["send"]), step["t"])
    core.outgoing()
    before = core.outputs()
    core.deliver(PORT_LEGACY, bytes.fromhex(case["send"]), 1.3)
    core.advance_to(1.6)
    after = core.outputs()
    assert core.counters()[f"rejected_{case['reason']}"] >= 1
    np.testing.assert_allclose(after.target, before.target)
    # the parser recovers: a valid limits request right after is answered
    core.outgoing()
    core.deliver(PORT_LEGACY, bytes.fromhex(VEC["sequence"][1]["send"]), 1.7)
    assert bytes.fromhex(VEC["sequence"][1]["expect"][0]) in _legacy_out(core)


def test_legacy_refused_while_a_v2_pilot_holds_the_session(driven):
    core, _pilot = driven
    traj = VEC["sequence"][3]
    core.deliver(PORT_LEGACY, bytes.fromhex(traj["send"]), 0.2)
    replies = _legacy_out(core)
    assert replies and b"rejected" in replies[0]
    assert core.counters()["rejected_legacy_rejected"] == 1


def test_legacy_garbage_never_crashes():
    rng = np.random.default_rng(5)
    core = _core()
    for i in range(300):
        blob = rng.integers(0, 256, size=int(rng.integers(1, 300)), dtype=np.uint8).tobytes()
        if i % 7 == 0:
            blob = p.LEGACY_HEADER + blob
        core.deliver(PORT_LEGACY, blob, 0.01 * i)
        core.deliver(PORT_UDP, blob, 0.01 * i)
    o = core.outputs()
    assert all(math.isfinite(x) for x in o.target)
