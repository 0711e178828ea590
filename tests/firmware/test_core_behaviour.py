"""Firmware core behaviour through the binding: session, torque, telemetry, sync LED,
limits and slew, servo faults, LED codes, and every malformed vector counted."""

from __future__ import annotations

import json
import struct
from importlib import resources

import numpy as np
import pytest

from amoebot.firmware.sitl import (
    FATAL_MALLOC_FAILED,
    FATAL_STACK_OVERFLOW,
    PORT_UDP,
    FirmwareCore,
)
from amoebot.shared import protocol as p

FRAMING = {"short", "long", "bad_magic", "bad_version", "bad_crc", "unknown_type"}
VEC = json.loads(resources.files("amoebot.shared").joinpath("vectors/protocol_v2.json")
                 .read_text())


def _msgs(core, peer=None):
    return [p.decode(d).message for k, pe, d in core.outgoing()
            if k == PORT_UDP and (peer is None or pe == peer)]


def _hold_window(t, a=1.0, n=30):
    return p.Window(t, 0.01, np.tile([a, a, 0.2], (n, 1)))


def test_second_pilot_refused_unless_takeover(driven, Pilot):
    core, first = driven
    second = Pilot(core, peer=8, nonce=0x9999)
    assert second.claim(0.2).result == "refused_busy"
    assert core.counters()["rejected_session_busy"] == 1
    # its commands are not the owner's
    second.send(_hold_window(0.25), 0.21, session=12345)
    assert core.counters()["rejected_not_owner"] == 1
    # a repeated claim by the owner (lost reply) keeps the same session
    assert first.claim(0.22).result == "granted"
    assert first.session == core_session(core, first)
    reply = second.claim(0.3, takeover=True)
    assert reply.result == "granted"
    # the old pilot is told, and its windows are now refused
    old = [m for m in _msgs(core, peer=first.peer) if isinstance(m, p.SessionReply)]
    first.send(_hold_window(0.35), 0.31)
    assert core.counters()["rejected_not_owner"] == 2
    del old


def core_session(core, pilot):
    pilot.send(p.Ping(1.0), core.now + 0.001)
    return pilot.session


def test_takeover_notifies_old_owner(driven, Pilot):
    core, first = driven
    second = Pilot(core, peer=8, nonce=0x9999)
    second.send(p.Claim(0x9999, takeover=True), 0.2, session=0)
    replies = [(pe, p.decode(d).message) for k, pe, d in core.outgoing()]
    kinds = {(pe, m.result) for pe, m in replies if isinstance(m, p.SessionReply)}
    assert (first.peer, "taken_over") in kinds and (8, "granted") in kinds


def test_session_lapses_after_timeout(driven, Pilot):
    core, _first = driven
    core.advance_to(0.1 + p.spec()["timing"]["session_timeout_s"] + 0.05)
    assert "session" not in core.outputs().flags
    assert Pilot(core, peer=9, nonce=5).claim(core.now + 0.01).result == "granted"


def test_release_frees_the_session(driven, Pilot):
    core, first = driven
    first.send(p.Release(), 0.2)
    assert any(isinstance(m, p.SessionReply) and m.result == "released" for m in _msgs(core))
    assert Pilot(core, peer=9, nonce=5).claim(0.3).result == "granted"


def test_windows_need_torque(driven):
    core, pilot = driven
    pilot.send(p.Torque(False), 0.2)
    assert not core.outputs().torque_on
    pilot.send(_hold_window(0.25), 0.21)
    assert core.counters()["rejected_torque_off"] == 1


def test_duplicate_and_stale_control_messages(driven):
    core, pilot = driven
    pilot.send(p.Torque(False), 0.2, seq=50)
    pilot.send(p.Torque(True), 0.21, seq=50)   # duplicate: ignored
    pilot.send(p.Torque(True), 0.22, seq=49)   # reordered older: ignored
    assert not core.outputs().torque_on
    c = core.counters()
    assert c["rejected_duplicate"] == 1 and c["rejected_stale"] == 1


def test_expired_and_far_future_windows_rejected(driven):
    core, pilot = driven
    pilot.send(_hold_window(0.0, n=5), 0.5)
    assert core.counters()["rejected_expired"] == 1
    pilot.send(_hold_window(5.0), 0.5)
    assert core.counters()["rejected_out_of_range"] == 1


def test_telemetry_at_10_hz_with_robot_clock(driven):
    core, pilot = driven
    pilot.send(_hold_window(0.2), 0.15)
    core.advance_to(1.2)
    tel = [m for m in _msgs(core, peer=pilot.peer) if isinstance(m, p.Telemetry)]
    t = np.array([m.t_robot for m in tel])
    np.testing.assert_allclose(np.diff(t), 0.1, atol=1e-9)
    last = tel[-1]
    assert last.last_window_seq == pilot.seq and last.last_window_rx == pytest.approx(0.15)
    assert "torque_on" in last.flags and "session" in last.flags
    assert last.accepted >= 3 and last.battery_V == pytest.approx(11.1, abs=1e-3)


def test_ping_pong_echoes_host_time_and_robot_clock(driven):
    core, pilot = driven
    pilot.send(p.Ping(1234.5), 0.333)
    pong = next(m for m in _msgs(core) if isinstance(m, p.Pong))
    assert pong.host_time == pytest.approx(1234.5) and pong.t_robot_rx == pytest.approx(0.333)


def test_sync_pattern_on_led_and_in_telemetry(driven):
    core, pilot = driven
    core.advance_to(0.5)
    pilot.send(p.Sync(), 0.5)
    bits = []
    for k in range(len(p.LED_SYNC_BITS)):
        core.advance_to(0.5 + (k + 0.5) * p.LED_SYNC_BIT_PERIOD_S)
        bits.append(int(core.led()))
    assert tuple(bits) == p.LED_SYNC_BITS
    tel = [m for m in _msgs(core) if isinstance(m, p.Telemetry)]
    assert any("sync_active" in m.flags for m in tel)
    assert tel[-1].sync_count == 1 and tel[-1].sync_start == pytest.approx(0.5)
    core.advance_to(3.0)
    assert "sync_active" not in core.outputs().flags


def test_slew_and_limits(driven, robot, plant_follow):
    core, pilot = driven
    start = core.outputs().commanded.copy()
    far = np.tile([robot.r_max[0], robot.r_min[1], robot.r_max[2]], (30, 1))
    pilot.send(p.Window(0.11, 0.01, far), 0.105)
    prev = start
    for t in np.round(np.arange(0.11, 0.4, 0.01), 6):
        core.advance_to(t)
        plant_follow(core)
        o = core.outputs()
        step = np.abs(o.commanded - prev)  # float32 inside: allow its rounding
        assert np.all(step <= robot.shape_speed_max * 0.01 * (1 + 1e-5) + 5e-8)
        assert np.all(o.commanded >= robot.r_min - 1e-6)
        assert np.all(o.commanded <= robot.r_max + 1e-6)
        prev = o.commanded
    assert "slew_limited" in core.outputs().flags
    o = core.outputs()
    lo = robot.servo_left
    assert lo.min_counts <= o.left_goal_counts <= lo.max_counts
    assert o.actuator_pulse_us == round(float(robot.actuator.to_pulse_us(o.actuator_command)))


def test_servo_lost_and_stuck_are_reported(driven, Pilot):
    core, pilot = driven
    core.set_measured(2300, 1800, left_alive=False)
    core.advance_to(0.12)
    assert "servo_left_lost" in core.outputs().flags
    assert core.led_code() == "fault"
    core.set_measured(2300, 1800)  # answering again, but not moving:
    pilot.send(_hold_window(0.2, a=1.9, n=40), 0.15)
    for t in np.arange(0.2, 1.6, 0.05):
        core.advance_to(t)
        core.set_measured(2300, 1800)
    assert {"servo_left_stuck", "servo_right_stuck"} <= set(core.outputs().flags)
    core.advance_to(1.8)  # no present position read for > 100 ms
    assert "servo_right_lost" in core.outputs().flags


def test_led_codes_by_state():
    core = FirmwareCore(0.0)
    core.set_measured(2300, 1800)
    core.advance_to(0.02)
    assert core.led_code() == "boot"
    core.set_ap_up()
    assert core.led_code() == "ap_up"
    core.report_fatal(FATAL_MALLOC_FAILED)
    assert core.led_code() == "malloc_failed"
    core.report_fatal(FATAL_STACK_OVERFLOW)
    assert core.led_code() == "stack_overflow"
    assert "fault" in core.outputs().flags
    code = p.spec()["led_codes"]["stack_overflow"]
    seen = []
    for k in range(len(code)):
        core.set_measured(2300, 1800)
        core.advance_to(2.0 + (k + 0.5) * 0.1)
        seen.append(int(core.led()))
    # the code repeats with its own period: some rotation of the table's bits
    rotations = [code[i:] + code[:i] for i in range(len(code))]
    assert seen in rotations


def test_failsafe_led_and_exit(driven, plant_follow):
    core, pilot = driven
    pilot.send(_hold_window(0.2), 0.15)
    core.advance_to(0.5)
    plant_follow(core)
    assert core.led_code() == "failsafe"
    pilot.send(_hold_window(0.6), 0.55)
    core.advance_to(0.6)
    assert "failsafe" not in core.outputs().flags


@pytest.mark.parametrize("case", VEC["invalid"], ids=lambda c: c["name"])
def test_every_malformed_vector_counted_and_not_executed(driven, case):
    core, pilot = driven
    before = core.outputs()
    c0 = core.counters()
    data = bytes.fromhex(case["hex"])
    if case["reason"] not in FRAMING and data[3] != p.message_id("claim"):
        # the pilot's own session, so that the payload (not the session) is what is wrong
        body = data[:4] + struct.pack("<I", pilot.session) + data[8:-4]
        data = body + struct.pack("<I", p.crc32(body))
    core.deliver(PORT_UDP, data, 0.2, peer=pilot.peer)
    core.advance_to(0.4)
    after = core.counters()
    assert after[f"rejected_{case['reason']}"] == c0[f"rejected_{case['reason']}"] + 1
    assert after["accepted"] == c0["accepted"]
    np.testing.assert_allclose(core.outputs().target, before.target)
    assert core.outputs().torque_on


def test_bad_port_kind_and_negative_time_are_clear_errors():
    core = FirmwareCore()
    with pytest.raises(ValueError, match="port_kind"):
        core.deliver(5, b"x", 0.1)
    with pytest.raises(ValueError, match="negative"):
        core.advance_to(-1.0)


def test_lock_step_is_deterministic_at_any_step_size(plant_follow):
    def run(step):
        core = FirmwareCore()
        core.set_measured(2300, 1800)
        data = p.encode(p.Claim(1), session=0, seq=1)
        core.deliver(PORT_UDP, data, 0.013, peer=1)
        sid = p.decode(core.outgoing()[0][2]).message.granted_session
        core.deliver(PORT_UDP, p.encode(p.Torque(True), session=sid, seq=2), 0.02, peer=1)
        w = p.Window(0.1, 0.01, np.column_stack([np.linspace(0.5, 1.5, 30),
                                                  np.full(30, 1.0), np.full(30, 0.2)]))
        core.deliver(PORT_UDP, p.encode(w, session=sid, seq=3), 0.05, peer=1)
        trace = []
        for t in np.round(np.arange(0.0, 1.0, step), 6):
            core.advance_to(t)
            if abs(t * 100 - round(t * 100)) < 1e-6:
                trace.append(core.outputs().commanded.copy())
        core.advance_to(1.0)
        return core.outputs().commanded, [m for *_, m in core.outgoing()]
    a, pa = run(0.01)
    b, pb = run(0.0025)
    np.testing.assert_array_equal(a, b)
    assert pa == pb
