"""Live pose feed and a real-time mission on a robot reached over UDP (the emulator on
127.0.0.1 stands in for the hardware and a tracker)."""

from __future__ import annotations

import json
import socket
import threading
import time

import numpy as np
import pytest

from amoebot.host.emulator import Emulator
from amoebot.host.mission import run_mission_live
from amoebot.host.posefeed import PoseFeed, PoseFeedError, parse_pose
from amoebot.host.server import RealtimeServer
from amoebot.shared.pilot_log import read_pilot_log
from amoebot.shared.robot import load_robot


@pytest.mark.parametrize(
    "data, want",
    [
        (b'{"x": 1.0, "y": 2.0, "theta": 0.5}', [1.0, 2.0, 0.5]),
        (b'{"t": 3, "x": 1, "y": 2, "theta": -1}', [1.0, 2.0, -1.0]),
        (b"1.5,0.5,0.25\n", [1.5, 0.5, 0.25]),
        (b"1,2", None),
        (b'{"x": 1, "y": 2}', None),
        (b"nan,1,2", None),
        (b"\xff\xfe", None),
    ],
)
def test_parse_pose(data, want):
    got = parse_pose(data)
    assert (got is None) if want is None else np.allclose(got, want)


def test_feed_latest_stale_and_bad():
    feed = PoseFeed(0, max_age_s=0.3)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        assert feed.pose() is None
        tx.sendto(b"garbage", ("127.0.0.1", feed.port))
        tx.sendto(b"1,2,3", ("127.0.0.1", feed.port))
        end = time.monotonic() + 3
        while feed.pose() is None and time.monotonic() < end:
            time.sleep(0.01)
        assert np.allclose(feed.pose(), [1, 2, 3]) and feed.bad == 1
        time.sleep(0.4)
        assert feed.pose() is None          # stale
    finally:
        tx.close()
        feed.close()
    with pytest.raises(PoseFeedError, match=r"127\.0\.0\.1"):
        PoseFeed(0, host="0.0.0.0")


def test_live_mission_over_udp_with_a_pose_feed(tmp_path):
    robot = load_robot()
    emu = Emulator(robot, (3.0, 2.0))
    srv = RealtimeServer(emu, udp_port=0, legacy_port=None, speed=1.0, say=lambda m: None)
    srv.start()
    feed = PoseFeed(0)
    stop = threading.Event()

    def tracker() -> None:      # what a live tracker would send: the pose at 20 Hz
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        while not stop.is_set():
            with srv.lock:
                x, y, th = emu.pose.tolist()
            s.sendto(json.dumps({"x": x, "y": y, "theta": th}).encode(),
                     ("127.0.0.1", feed.port))
            time.sleep(0.05)
        s.close()

    th = threading.Thread(target=tracker, daemon=True)
    th.start()
    try:
        res = run_mission_live("waypoints", robot, "127.0.0.1", srv.udp_port, feed,
                               (3.0, 2.0), None, str(tmp_path / "live.jsonl"),
                               timeout_s=40.0, waypoints=[[1.72, 1.0]])
    finally:
        stop.set()
        th.join(timeout=2)
        feed.close()
        srv.stop()
    assert res.completed, res.report()
    assert "real time" in res.report() and "not observed" in res.report()
    lg = read_pilot_log(tmp_path / "live.jsonl")
    assert len(lg.telemetry["t"]) > 20 and "forward" in lg.gait["gait"]


def test_live_mission_holds_without_poses(tmp_path):
    robot = load_robot()
    emu = Emulator(robot, (3.0, 2.0))
    srv = RealtimeServer(emu, udp_port=0, legacy_port=None, speed=1.0, say=lambda m: None)
    srv.start()
    feed = PoseFeed(0)
    try:
        res = run_mission_live("waypoints", robot, "127.0.0.1", srv.udp_port, feed,
                               (3.0, 2.0), None, str(tmp_path / "live.jsonl"),
                               timeout_s=2.0, waypoints=[[1.72, 1.0]])
    finally:
        feed.close()
        srv.stop()
    assert not res.completed and res.stats["stale_pose_ticks"] >= 15
    assert read_pilot_log(tmp_path / "live.jsonl").gait["gait"] in ([], ["zero"])
