"""End to end, as fast as possible: the firmware core + physics emulator with the pilot loop,
link, logs and missions (issue 6 'done when')."""

from __future__ import annotations

import socket
import time

import numpy as np
import pytest
from rich.console import Console

from amoebot.host import mission as M
from amoebot.host.console import render
from amoebot.host.emulator import Emulator, RobotFaults
from amoebot.host.faults import FaultSpec
from amoebot.host.inputs import KeyboardSource
from amoebot.host.pilot import PilotLoop
from amoebot.host.server import RealtimeServer, bind_legacy_tcp
from amoebot.host.session import LockstepSim, console_view
from amoebot.shared import protocol as proto
from amoebot.shared.gaits.library import load_library
from amoebot.shared.pilot_log import read_pilot_log
from amoebot.shared.robot import load_robot
from amoebot.shared.truth_log import read_truth


@pytest.fixture(scope="module")
def robot():
    return load_robot()


@pytest.fixture(scope="module")
def lib():
    return load_library()


@pytest.fixture(scope="module")
def table(robot):
    from amoebot.host.swimmer import JacobianTable
    from amoebot.shared.hydro import AmoebotModel

    return JacobianTable(AmoebotModel(robot))


def _pilot(robot, lib, table, key="w", faults=None, record=True, log=None, truth=None):
    emu = Emulator(robot, (3.0, 2.0), faults=faults, record=record, table=table,
                   truth_out=truth)
    sim = LockstepSim(emu)
    kb = KeyboardSource()
    kb.key(key)
    link = sim.link(log)
    loop = PilotLoop(link, lib, robot, kb, log, sim.clock)
    return emu, sim, kb, loop


def render_text(view) -> str:
    c = Console(record=True, width=130, file=open("/dev/null", "w"))
    c.print(render(view))
    return c.export_text()


def test_pilot_drives_the_emulated_robot_and_logs_everything(robot, lib, table, tmp_path):
    emu = Emulator(robot, (3.0, 2.0), record=True, table=table,
                   truth_out=str(tmp_path / "truth.csv"))
    sim = LockstepSim(emu)
    log = sim.log(str(tmp_path / "p.jsonl"), robot.source, "default")
    kb = KeyboardSource()
    kb.key("w")
    loop = PilotLoop(sim.link(log), lib, robot, kb, log, sim.clock)
    loop.run(until=8.0)
    kb.key("d")
    loop.run(until=12.0)
    loop.sync()
    loop.run(until=14.0)
    loop.shutdown()
    log.close()
    emu.close()
    lg = read_pilot_log(tmp_path / "p.jsonl")
    assert lg.gait["gait"][:2] == ["forward", "turn_cw"]
    assert len(lg.window["seq"]) >= 130 and np.all(np.diff(lg.window["seq"]) > 0)
    assert len(lg.telemetry["t"]) >= 120
    assert lg.sync["t"].size == 1
    tr = read_truth(tmp_path / "truth.csv")
    assert tr.n == len(emu.record.t)
    # the fins really moved, within the limits, and the robot swam
    assert np.ptp(tr.shape[:, 0]) > 0.3
    assert np.all(tr.shape >= robot.r_min - 1e-6) and np.all(tr.shape <= robot.r_max + 1e-6)
    assert np.hypot(*(tr.pose[-1, :2] - tr.pose[0, :2])) > 0.004
    # the sync pattern showed on the LED after the request
    t_sync = lg.sync["t"][0]
    assert tr["led"][(tr["t"] > t_sync) & (tr["t"] < t_sync + 2.0)].any()
    text = render_text(console_view(loop, robot, str(tmp_path / "p.jsonl")))
    assert "turn_cw" in text and "LINK OK" in text


def test_gait_switch_is_seamless(robot, lib, table):
    emu, _, kb, loop = _pilot(robot, lib, table)
    loop.run(until=5.0)
    kb.key("a")
    loop.run(until=10.0)
    kb.key("x")
    loop.run(until=15.0)
    target = np.array(emu.record.target)
    step = np.abs(np.diff(target, axis=0))
    # per 10 ms control tick, never more than the actuator speed allows (+ quantisation)
    assert np.all(step <= robot.shape_speed_max * emu.dt * 1.05 + 2e-4)
    assert loop.planner.resyncs == 0


def test_same_seed_same_run_at_any_pausing(robot, lib, table):
    spec = FaultSpec(loss=0.1, reorder=0.1, seed=5)
    poses = []
    for chunks in ([10.0], [1.3, 4.4, 7.0, 10.0]):
        emu, _, _, loop = _pilot(robot, lib, table, faults=spec)
        for c in chunks:
            loop.run(until=c)
        poses.append(emu.pose)
    np.testing.assert_array_equal(poses[0], poses[1])


def test_cut_link_holds_within_300ms_and_console_shows_it(robot, lib, table):
    emu, _, _, loop = _pilot(robot, lib, table)
    loop.run(until=6.0)
    t_cut = emu.t
    for net in emu.nets.values():
        net.cut = True
    loop.run(until=8.0)
    rec = emu.record
    t = np.array(rec.t)
    fs = np.array(["failsafe" in f for f in rec.flags])
    first = t[fs & (t > t_cut)].min()
    assert first - t_cut <= 0.3 + 2 * emu.dt
    target = np.array(rec.target)
    held = target[t >= first]
    assert np.ptp(held, axis=0).max() < 2e-5          # the setpoint holds still (1e-5 m LSB)
    shape = np.array(rec.shape)
    assert np.abs(np.diff(shape[t >= first + 0.2], axis=0)).max() < 1e-4   # fins stop
    text = render_text(console_view(loop, robot, None))
    assert "LINK LOST" in text
    # the link comes back: the pilot claims the robot again and the fins move again
    for net in emu.nets.values():
        net.cut = False
    loop.run(until=12.0)
    assert loop.link.state == "granted"
    assert "LINK OK" in render_text(console_view(loop, robot, None))
    shape = np.array(emu.record.shape)
    assert np.abs(np.diff(shape[-100:], axis=0)).max() > 1e-3


def test_second_pilot_refused_unless_it_takes_over(robot, lib, table):
    _, sim, _, loop = _pilot(robot, lib, table)
    loop.run(until=2.0)
    assert loop.link.state == "granted"
    other = sim.link(nonce=777)
    other.claim(takeover=False)
    sim.clock.sleep(0.1)
    other.poll()
    assert other.state == "refused_busy"
    other.claim(takeover=True)
    loop.run(until=2.5)
    other.poll()
    assert other.state == "granted"
    assert loop.link.state == "taken_over"
    loop.run(until=3.5)
    assert loop.status_.session == "taken_over"


def test_servo_dead_and_brownout_are_reported_and_survived(robot, lib, table):
    emu = Emulator(robot, (3.0, 2.0), record=True, table=table,
                   robot_faults=RobotFaults(servo_dead="left", servo_dead_at_s=3.0,
                                            brownout_at_s=6.0, brownout_s=0.5))
    sim = LockstepSim(emu)
    kb = KeyboardSource()
    kb.key("w")
    loop = PilotLoop(sim.link(), lib, robot, kb, None, sim.clock)
    loop.run(until=5.0)
    assert "servo_left_lost" in loop.link.telemetry.flags
    loop.run(until=12.0)
    assert emu.boots == 2
    assert loop.link.state == "granted"          # the pilot claimed the rebooted robot again
    assert loop.link.stats.telemetry_age(sim.clock.now()) < 0.3


def test_waypoint_mission_completes(robot, table, tmp_path):
    emu = Emulator(robot, (3.0, 2.0), table=table, truth_out=str(tmp_path / "t.csv"))
    res = M.run_mission("waypoints", emu, robot, None, str(tmp_path / "m.jsonl"),
                        timeout_s=400, plot_path=str(tmp_path / "m.png"),
                        waypoints=[[1.85, 1.0], [1.5, 1.3]])
    assert res.completed, res.report()
    assert res.time_s < 120 and np.all(res.closest_m <= M.REACH_M)   # ~45 s expected
    assert (tmp_path / "m.png").stat().st_size > 1000
    assert read_truth(tmp_path / "t.csv").n > 100
    assert "COMPLETED" in res.report()
    # the log names and hashes the library actually flown (the shipped one here)
    from amoebot.shared.gaits.library import default_library_path
    from amoebot.shared.pilot_log import read_pilot_log

    head = read_pilot_log(tmp_path / "m.jsonl").header
    assert head["gaits"] == str(default_library_path())
    assert head["gaits_sha256"] is not None and len(head["gaits_sha256"]) == 64


def test_figure_eight_completes(robot, table, tmp_path):
    emu = Emulator(robot, (3.0, 2.0), table=table)
    pts = M.course("figure-eight", (3.0, 2.0), scale=0.4, n8=8)
    res = M.run_mission("figure-eight", emu, robot, None, str(tmp_path / "f.jsonl"),
                        timeout_s=600, waypoints=pts)
    assert res.completed, res.report()
    assert res.time_s < 400 and len(res.reached_t) == 8   # ~190 s expected
    assert np.all(res.closest_m <= M.REACH_M)


def test_mission_under_loss_and_reordering_never_plays_stale(robot, table, tmp_path):
    emu = Emulator(robot, (3.0, 2.0), table=table, record=True,
                   faults=FaultSpec(loss=0.2, reorder=0.2, seed=11))
    res = M.run_mission("waypoints", emu, robot, None, str(tmp_path / "m.jsonl"),
                        timeout_s=400, waypoints=[[1.85, 1.0], [1.5, 1.3]])
    assert res.completed, res.report()
    assert res.time_s < 150      # the same course as without faults (~45 s), slower
    seq = np.array(emu.record.source_seq)
    assert np.all(np.diff(seq[seq > 0]) >= 0)       # a newer window is never replaced by older
    c = emu.core.counters()
    assert c["rejected_stale"] > 0                   # reordering did bring stale ones


def test_legacy_tcp_with_matlab_bytes(robot):
    emu = Emulator(robot, (3.0, 2.0))
    srv = RealtimeServer(emu, udp_port=0, legacy_port=0, speed=1.0, say=lambda m: None)
    srv.start()
    try:
        s = socket.create_connection(("127.0.0.1", srv.legacy_port), timeout=2.0)
        s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        parser = proto.LegacyParser()

        def ask(frame: bytes, want: int, timeout: float = 2.0):
            s.sendall(frame)
            end = time.monotonic() + timeout
            got = []
            while time.monotonic() < end:
                try:
                    got += parser.feed(s.recv(4096))
                except TimeoutError:
                    pass
                hits = [m for m in got if m[0] == want]
                if hits:
                    return hits[0][1]
            raise AssertionError(f"no reply of type {want:#x}: {got}")

        T = proto.LEGACY_TYPES
        # exactly what AmoebotProtocol.m writes: header, type, length, data, tail
        assert bytes.fromhex("FFFDCF03020D0AEFCD") == proto.legacy_frame(T["torque_off"])
        ask(bytes.fromhex("FFFDCF03020D0AEFCD"), T["string"])
        lim = np.frombuffer(ask(bytes.fromhex("FFFDCF0B020D0AEFCD"), T["act_pos_lim"]),
                            "<u4")
        assert lim.tolist() == [robot.servo_left.min_counts, robot.servo_left.max_counts,
                                robot.servo_right.min_counts, robot.servo_right.max_counts,
                                0, robot.actuator.command_max]
        ask(bytes.fromhex("FFFDCF02020D0AEFCD"), T["string"])       # torque on
        goal = robot.shape_to_commands(np.array([1.6, 0.8, 0.2]))
        rows = np.column_stack([np.arange(1, 11) * 100, np.full(10, goal[0]),
                                np.full(10, goal[1]), np.full(10, goal[2])]).round()
        body = proto.legacy_trajectory(rows.astype(np.uint32))
        times = np.frombuffer(ask(proto.legacy_frame(T["act_goal_traj"], body),
                                  T["act_goal_traj"]), "<u4")
        assert 885 <= int(times[1]) - int(times[0]) <= 1015   # ms, begin..end of the rows
        time.sleep(1.6)
        with srv.lock:
            np.testing.assert_allclose(emu.shape[:2], [1.6, 0.8], atol=0.02)
        left = np.frombuffer(ask(bytes.fromhex("FFFDCF08020D0AEFCD"), T["l_dxl_cur_pos"]),
                             "<u4")[0]
        assert abs(int(left) - int(round(goal[0]))) <= 25
        s.close()
    finally:
        srv.stop()


def test_legacy_port_falls_back_with_a_message():
    busy = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    busy.bind(("127.0.0.1", 0))
    busy.listen(1)
    said = []
    try:
        s = bind_legacy_tcp(busy.getsockname()[1], said.append)
        assert s.getsockname()[1] != busy.getsockname()[1]
        assert any("instead of" in m for m in said)
        s.close()
    finally:
        busy.close()


def test_exact_physics_option_agrees_with_the_fast_one(robot, lib):
    poses = {}
    for physics in ("table", "exact"):
        emu = Emulator(robot, (3.0, 2.0), physics=physics)
        sim = LockstepSim(emu)
        kb = KeyboardSource()
        kb.key("d")
        PilotLoop(sim.link(), lib, robot, kb, None, sim.clock).run(until=4.0)
        poses[physics] = emu.pose
    assert np.hypot(*(poses["table"][:2] - poses["exact"][:2])) < 5e-3
    assert abs(poses["table"][2] - poses["exact"][2]) < 0.01
    assert abs(poses["exact"][2]) > 0.01   # it did turn


def test_bad_physics_option(robot):
    from amoebot.host.emulator import EmulatorError

    with pytest.raises(EmulatorError, match="physics"):
        Emulator(robot, (3.0, 2.0), physics="magic")


def test_real_time_pilot_through_the_fault_relay(robot, lib):
    """Real sockets on 127.0.0.1: emulator <- relay (30 % loss up and down) <- pilot.
    The link statistics see the loss and the robot is still driven."""
    from amoebot.host.clock import RealClock
    from amoebot.host.faults import UdpFaultRelay
    from amoebot.host.link import RobotLink, UdpTransport

    emu = Emulator(robot, (3.0, 2.0), record=True)
    srv = RealtimeServer(emu, udp_port=0, legacy_port=None, speed=1.0, say=lambda m: None)
    srv.start()
    relay = UdpFaultRelay(srv.udp_port, up=FaultSpec(loss=0.3, seed=1),
                          down=FaultSpec(loss=0.3, seed=2))
    try:
        clock = RealClock()
        kb = KeyboardSource()
        kb.key("w")
        link = RobotLink(UdpTransport("127.0.0.1", relay.port), clock.now)
        loop = PilotLoop(link, lib, robot, kb, None, clock)
        loop.run(until=4.0)
        st = link.stats
        assert link.state == "granted"
        assert 0.1 < st.downlink_loss < 0.6 and 0.1 < st.uplink_loss < 0.6
        assert relay.models["up"].dropped > 0
    finally:
        relay.close()
        srv.stop()
    with srv.lock:
        shape = np.array(emu.record.shape)
    assert np.ptp(shape[:, 0]) > 0.1     # the fins swam despite the loss


def test_robot_bumps_a_wall_and_swims_off_again(robot, lib, table):
    W, H = 3.0, 2.0
    emu = Emulator(robot, (W, H), g0=np.array([W - 0.4, 1.0, 0.0]), table=table)
    sim = LockstepSim(emu)
    kb = KeyboardSource()
    kb.key("w")                                   # forward: toward the x = W wall
    loop = PilotLoop(sim.link(), lib, robot, kb, None, sim.clock)
    loop.run(until=40.0)
    assert emu.contacts >= 1
    hull = emu.tank.world_hull(emu.pose)
    assert hull[:, 0].max() <= W + 1e-9           # never through the wall
    x_at_wall = emu.pose[0]
    kb.key("x")                                   # backward: away from it
    loop.run(until=80.0)
    assert emu.pose[0] < x_at_wall - 0.2
