"""The window sequencer (seamless, telemetry-corrected) and crash-safe pilot logs."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from amoebot.host.window import Plan, PointField, WindowPlanner
from amoebot.shared.gaits.library import load_library
from amoebot.shared.pilot_log import read_pilot_log
from amoebot.shared.robot import load_robot


@pytest.fixture(scope="module")
def robot():
    return load_robot()


@pytest.fixture(scope="module")
def lib():
    return load_library()


def test_point_field_matches_the_library(robot, lib):
    rng = np.random.default_rng(1)
    r = robot.r_min - 0.05 + rng.random((100, 3)) * (robot.r_max - robot.r_min + 0.1)
    for name in ("forward", "steer_backward_left", "zero"):
        pf = PointField(lib.field(name))
        np.testing.assert_allclose(np.array([pf(x) for x in r]), lib.field(name).evaluate(r),
                                   atol=1e-12)


def test_windows_chain_seamlessly_across_gait_switches(robot, lib):
    wp = WindowPlanner(lib, robot)
    mid = 0.5 * (robot.r_min + robot.r_max)
    p1 = wp.next_window("forward", 0.0, mid, 0.0)
    p2 = wp.next_window("turn_cw", 0.1, None, None)
    assert p2.start == pytest.approx(0.1)
    np.testing.assert_allclose(p2.shapes[0], p1.shapes[10])     # same setpoint, no jump
    # same gait: the new window is the old one's continuation
    p3 = wp.next_window("turn_cw", 0.2, None, None)
    np.testing.assert_allclose(p3.shapes[:20], p2.shapes[10:], atol=1e-12)
    # a start between grid points snaps forward onto the grid
    p4 = wp.next_window("turn_cw", 0.2345, None, None)
    assert p4.start == pytest.approx(0.24)
    for p in (p1, p2, p3, p4):
        assert np.all(p.shapes >= robot.r_min) and np.all(p.shapes <= robot.r_max)
        step = np.abs(np.diff(p.shapes, axis=0))
        assert np.all(step <= robot.shape_speed_max * p.period * 1.0001)


def test_telemetry_disagreement_restarts_the_plan(robot, lib):
    wp = WindowPlanner(lib, robot)
    mid = 0.5 * (robot.r_min + robot.r_max)
    wp.next_window("forward", 0.0, mid, 0.0)
    # the robot reports what the plan predicted: no restart
    wp.next_window("forward", 0.1, wp.predicted(0.05), 0.05)
    assert wp.resyncs == 0
    held = mid + np.array([0.3, -0.2, 0.01])   # e.g. it held elsewhere in failsafe
    p = wp.next_window("forward", 0.2, held, 0.15)
    assert wp.resyncs == 1
    np.testing.assert_allclose(p.shapes[0], np.clip(held, robot.r_min, robot.r_max))


def test_exhausted_plan_starts_from_telemetry(robot, lib):
    wp = WindowPlanner(lib, robot)
    mid = 0.5 * (robot.r_min + robot.r_max)
    wp.next_window("forward", 0.0, mid, 0.0)
    tel = mid + np.array([0.1, 0.1, 0.01])
    p = wp.next_window("forward", 5.0, tel, None)    # long after the plan ran out
    np.testing.assert_allclose(p.shapes[0], tel)
    assert p.start == pytest.approx(5.0)


def test_no_plan_no_telemetry_is_refused(robot, lib):
    with pytest.raises(RuntimeError, match="telemetry"):
        WindowPlanner(lib, robot).next_window("forward", 0.0, None, None)


def test_plan_interpolation():
    p = Plan(1.0, 0.01, np.array([[0.0, 0.0, 0.0], [1.0, 2.0, 3.0]]))
    np.testing.assert_allclose(p.at(1.005), [0.5, 1.0, 1.5])
    assert p.at(0.99) is None and p.at(1.02) is None


def test_killed_pilot_leaves_a_readable_log(tmp_path):
    """kill -9 in the middle of a run: every finished record is still readable."""
    log = tmp_path / "p.jsonl"
    env = {k: v for k, v in os.environ.items() if k not in ("COLUMNS", "LINES")}
    proc = subprocess.Popen([sys.executable, "-m", "amoebot", "pilot", "--sim", "--headless",
                             "--duration", "60", "--log", str(log)], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        end = time.monotonic() + 30
        while time.monotonic() < end:
            if log.exists() and log.read_text().count('"telemetry"') >= 10:
                break
            time.sleep(0.1)
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait(timeout=10)
    lg = read_pilot_log(log)
    assert len(lg.telemetry["t"]) >= 10 and len(lg.window["t"]) >= 8
    assert np.all(np.diff(lg.telemetry["t"]) >= 0)


def test_a_gait_change_between_ticks_sends_a_window_at_once(robot, lib):
    from amoebot.host.emulator import Emulator
    from amoebot.host.inputs import KeyboardSource
    from amoebot.host.pilot import PilotLoop
    from amoebot.host.session import LockstepSim

    emu = Emulator(robot, (3.0, 2.0))
    sim = LockstepSim(emu)
    kb = KeyboardSource()
    loop = PilotLoop(sim.link(), lib, robot, kb, None, sim.clock)
    loop.run(until=3.0)
    sent = loop.link.stats.windows_sent
    kb.key("w")
    sim.clock.sleep(0.001)
    tick = loop.wait_polling()
    assert tick.now - 3.0 <= loop.poll_s + 0.002     # not the next 100 ms tick
    loop.step(tick)
    assert loop.status_.gait == "forward" and loop.link.stats.windows_sent == sent + 1
    assert loop.early_windows == 1
    # the grid is unchanged: the next regular tick is still at 3.1 s
    assert loop.wait_polling().deadline == pytest.approx(3.1)
