"""Deadline scheduler, seeded faults, UDP relay, and the input sources."""

from __future__ import annotations

import socket
import time

import numpy as np
import pytest

from amoebot.host.clock import DeadlineScheduler, RealClock, VirtualClock
from amoebot.host.faults import FaultSpec, FaultSpecError, UdpFaultRelay, VirtualNetwork
from amoebot.host.inputs import (
    GamepadSource,
    KeyboardSource,
    MuxSource,
    ScriptSource,
    wait_until,
)
from amoebot.shared.errors import FileFormatError


def test_scheduler_no_drift_and_lateness_virtual():
    clk = VirtualClock()
    work = []
    s = DeadlineScheduler(0.1, clk)
    for k in range(1, 101):
        tick = s.wait()
        assert tick.deadline == pytest.approx(0.1 * k)
        # "work" takes 30 ms every tick: deadlines stay on the grid (no accumulated drift)
        clk.sleep(0.03)
        work.append(tick.lateness)
    assert clk.now() == pytest.approx(10.03)
    assert max(work) == 0.0


def test_scheduler_skips_when_more_than_a_period_late():
    clk = VirtualClock()
    s = DeadlineScheduler(0.1, clk)
    s.wait()                 # t = 0.1
    clk.sleep(0.35)          # a stall of 350 ms -> now 0.45
    tick = s.wait()          # deadline 0.2 already missed by 0.25 s
    assert tick.lateness == pytest.approx(0.25)
    assert tick.skipped == 2
    nxt = s.wait()
    assert nxt.deadline == pytest.approx(0.5) and nxt.lateness == 0.0
    assert s.stats.skipped == 2


def test_scheduler_real_clock_keeps_grid():
    clk = RealClock()
    s = DeadlineScheduler(0.01, clk)
    ticks = [s.wait() for _ in range(20)]
    # deadlines stay on the grid whatever the lateness (a loaded machine may be late)
    for t in ticks:
        assert t.deadline == pytest.approx(s.t0 + 0.01 * t.index, abs=1e-12)
        assert t.now >= t.deadline
    assert clk.now() - s.t0 >= 0.2 - 1e-9


def test_scheduler_bad_period():
    with pytest.raises(ValueError, match="period"):
        DeadlineScheduler(0.0, VirtualClock())


def test_fault_model_is_seeded_and_rates_match():
    spec = FaultSpec(loss=0.2, reorder=0.1, duplicate=0.05, delay_s=0.01, seed=7)
    a, b = VirtualNetwork(spec), VirtualNetwork(spec)
    for n in range(5000):
        a.send("up", bytes([n % 256]), n * 0.01)
        b.send("up", bytes([n % 256]), n * 0.01)
    ra, rb = a.receive("up", 1e9), b.receive("up", 1e9)
    assert ra == rb
    m = a.models["up"]
    assert m.dropped / m.sent == pytest.approx(0.2, abs=0.02)
    assert m.duplicated / m.sent == pytest.approx(0.05 * 0.8, abs=0.015)
    assert len(ra) == m.sent - m.dropped + m.duplicated


def test_virtual_network_delay_reorder_and_cut():
    net = VirtualNetwork(FaultSpec(delay_s=0.05))
    net.send("up", b"a", 0.0)
    assert net.receive("up", 0.04) == []
    assert net.receive("up", 0.05) == [b"a"]
    net = VirtualNetwork(FaultSpec(reorder=1.0, reorder_hold_s=0.2), FaultSpec())
    net.send("up", b"1", 0.0)
    net.models["up"].spec = FaultSpec()  # the second one goes straight through
    net.send("up", b"2", 0.1)
    assert net.receive("up", 1.0) == [b"2", b"1"]
    net.cut = True
    net.send("down", b"x", 0.0)
    assert net.receive("down", 1.0) == []


@pytest.mark.parametrize("kw", [{"loss": 1.5}, {"delay_s": -1.0}, {"duplicate": -0.1}])
def test_fault_spec_bad_values(kw):
    with pytest.raises(FaultSpecError, match="fault option"):
        FaultSpec(**kw)


def test_udp_relay_loopback_round_trip_and_loss():
    robot = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    robot.bind(("127.0.0.1", 0))
    robot.settimeout(1.0)
    relay = UdpFaultRelay(robot.getsockname()[1], up=FaultSpec(delay_s=0.02))
    pilot = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    pilot.settimeout(1.0)
    try:
        t0 = time.monotonic()
        pilot.sendto(b"hello", ("127.0.0.1", relay.port))
        data, addr = robot.recvfrom(100)
        assert data == b"hello" and time.monotonic() - t0 >= 0.015
        robot.sendto(b"world", addr)
        assert pilot.recvfrom(100)[0] == b"world"
    finally:
        relay.close()
        pilot.close()
        robot.close()
    with pytest.raises(FaultSpecError, match=r"127\.0\.0\.1"):
        UdpFaultRelay(1234, host="0.0.0.0")


def test_keyboard_arrows_and_wheel():
    k = KeyboardSource()
    k.key("up")
    assert k.read(0).forward == 0.5
    k.key("up")
    k.key("up")
    assert k.read(0).forward == 1.0   # clipped
    k.key("right")
    assert k.read(0).rotation == 0.5  # clockwise
    k.key("a")
    s = k.read(0)
    assert (s.forward, s.rotation) == (0.0, -1.0)  # turn left (ccw)
    k.key(" ")
    assert (k.read(0).forward, k.read(0).rotation) == (0.0, 0.0)
    assert not k.key("?")


def test_script_source(tmp_path):
    p = tmp_path / "s.csv"
    p.write_text("# units: t s, forward 1, rotation 1\nt,forward,rotation\n0,1,0\n2.5,0,-1\n")
    s = ScriptSource.from_file(p)
    assert s.read(1.0).forward == 1.0
    assert s.read(3.0).rotation == -1.0
    assert s.done(2.5) and not s.done(2.4)


@pytest.mark.parametrize(
    "text, msg",
    [
        ("a,b\n1,2\n", "header"),
        ("t,forward,rotation\n0,1,x\n", "not three numbers"),
        ("t,forward,rotation\n0,2,0\n", r"\[-1, 1\]"),
        ("t,forward,rotation\n1,0,0\n0,0,0\n", "not decrease"),
        ("t,forward,rotation\n", "no rows"),
    ],
)
def test_script_bad_files(tmp_path, text, msg):
    p = tmp_path / "s.csv"
    p.write_text(text)
    with pytest.raises(FileFormatError, match=msg):
        ScriptSource.from_file(p)


class _Ev:
    def __init__(self, code, state):
        self.ev_type, self.code, self.state = "Absolute", code, state


class _Pad:
    name = "fake pad"

    def __init__(self, events, fail_after=True):
        self.events = list(events)
        self.fail_after = fail_after

    def read(self):
        if self.events:
            return [self.events.pop(0)]
        if self.fail_after:
            raise OSError("unplugged")
        time.sleep(0.01)
        return []


class _Devices:
    def __init__(self, pads):
        self.gamepads = pads


def test_gamepad_absent_then_plugged_then_unplugged():
    state = {"pads": []}
    g = GamepadSource(lambda: _Devices(state["pads"]), rescan_s=0.02)
    try:
        assert wait_until(lambda: "no gamepad" in g.read(0).message, 3.0)
        s = g.read(0)
        assert not s.ok and (s.forward, s.rotation) == (0.0, 0.0)
        pad = _Pad([_Ev("ABS_Y", -32767), _Ev("ABS_X", 16384)], fail_after=False)
        state["pads"] = [pad]
        assert wait_until(lambda: g.read(0).forward > 0.99, 3.0)  # stick up = forward
        assert g.read(0).rotation == pytest.approx(0.5, abs=0.01)
        assert g.read(0).ok
        state["pads"] = []
        pad.fail_after = True   # the pad raises, as inputs does when unplugged
        assert wait_until(lambda: not g.read(0).ok, 3.0)
        s = g.read(0)
        assert (s.forward, s.rotation) == (0.0, 0.0) and "unplugged" in s.message
        scans = g.scans
        assert wait_until(lambda: g.scans > scans + 1, 3.0)  # keeps polling
    finally:
        g.close()


def test_mux_prefers_a_deflected_pad():
    k = KeyboardSource()
    k.key("w")
    g = GamepadSource(lambda: _Devices([]), rescan_s=0.02)
    try:
        m = MuxSource(k, g)
        assert wait_until(lambda: "no gamepad" in m.read(0).message, 3.0)
        assert m.read(0).forward == 1.0
    finally:
        g.close()
    assert np.isfinite(m.read(0).forward)
