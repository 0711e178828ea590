"""Truth log and pilot log: round trips, crash tolerance, strict errors, MATLAB export."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.io import loadmat

from amoebot.shared.errors import FileFormatError
from amoebot.shared.pilot_log import PilotLogWriter, export_mat, read_pilot_log
from amoebot.shared.truth_log import TruthLogWriter, read_truth


def _truth(tmp_path, n=50):
    p = tmp_path / "truth.csv"
    t = np.arange(n) * 0.01
    pose = np.column_stack([1 + 0.1 * t, 0.5 + 0 * t, np.sin(t)])
    shape = np.column_stack([1 + 0 * t, 1.2 + 0 * t, 0.2 + 0 * t])
    led = (np.arange(n) % 7 == 0).astype(int)
    with TruthLogWriter(p, (3.0, 2.0)) as w:
        w.write(t[:10], pose[:10], shape[:10], led[:10])
        w.write(t[10:], pose[10:], shape[10:], led[10:])
    return p, t, pose, shape, led


def test_truth_round_trip(tmp_path):
    p, t, pose, shape, led = _truth(tmp_path)
    log = read_truth(p)
    assert log.tank_m == (3.0, 2.0)
    np.testing.assert_allclose(log["t"], t, atol=1e-6)
    np.testing.assert_allclose(log.pose, pose, atol=1e-6)
    np.testing.assert_allclose(log.shape, shape, atol=1e-6)
    np.testing.assert_array_equal(log["led"], led)
    lines = p.read_text().splitlines()
    assert lines[0] == "# amoebot truth log v1"
    assert lines[1].startswith("# units: t s, x m, y m, theta rad")
    assert lines[2] == "# tank: 3,2 m"
    assert lines[3] == "t,x,y,theta,a_L,a_R,D,led"


def test_truth_truncated_last_row_is_dropped(tmp_path):
    p, t, *_ = _truth(tmp_path)
    text = p.read_text()
    p.write_text(text[:-9])  # cut in the middle of the last row
    log = read_truth(p)
    assert log.n == len(t) - 1


@pytest.mark.parametrize(
    "mutate, msg",
    [
        (lambda s: s.replace("t,x,y,theta,a_L,a_R,D,led", "t,x,y,a_L,a_R,D,led"), "theta"),
        (lambda s: s.replace("# tank: 3,2 m\n", ""), "tank"),
        (lambda s: s.replace("# amoebot truth log v1", "hello"), "not an amoebot truth log"),
        (lambda s: s.replace("0.010000,", "nan,", 1), "NaN"),
        (lambda s: s.replace("0.020000,", "abc,", 1), "non-number"),
        (lambda s: s.replace("0.030000,", "0.000000,", 1), "backwards"),
    ],
)
def test_truth_bad_files(tmp_path, mutate, msg):
    p, *_ = _truth(tmp_path)
    p.write_text(mutate(p.read_text()))
    with pytest.raises(FileFormatError, match=msg):
        read_truth(p)


def test_truth_bad_tank_and_missing_file(tmp_path):
    with pytest.raises(FileFormatError, match="tank size"):
        TruthLogWriter(tmp_path / "x.csv", (0.0, 2.0))
    with pytest.raises(FileFormatError, match="cannot read"):
        read_truth(tmp_path / "nope.csv")


class FakeClock:
    def __init__(self):
        self.now = 100.0

    def __call__(self):
        return self.now


def _pilot(tmp_path):
    p = tmp_path / "pilot.jsonl"
    clk = FakeClock()
    w = PilotLogWriter(p, robot="robot.toml", gaits=None, clock=clk, wall=lambda: 1.7e9)
    w.joystick(0.5, -0.25)
    clk.now += 0.1
    w.gait("forward")
    w.window(3, 12.5, 0.01, np.ones((10, 3)) * [1.0, 1.1, 0.2])
    clk.now += 0.05
    w.telemetry(12.55, [1, 1.1, 0.2], [1, 1.1, 0.2], 11.4, ["failsafe"], {"rx": 4})
    w.sync()
    w.fault("link lost")
    w.note("hello")
    w.close()
    return p


def test_pilot_round_trip(tmp_path):
    log = read_pilot_log(_pilot(tmp_path))
    assert log.header["format"] == "amoebot-pilot-log" and log.header["version"] == 1
    assert log.header["units"]["shape"] == "rad,rad,m"
    assert not log.truncated
    np.testing.assert_allclose(log.joystick["forward"], [0.5])
    np.testing.assert_allclose(log.joystick["t"], [0.0])
    assert log.gait["gait"] == ["forward"]
    np.testing.assert_allclose(log.gait["t"], [0.1])
    assert log.window["seq"].tolist() == [3]
    assert log.window["shapes_array"].shape == (1, 10, 3)
    np.testing.assert_allclose(log.telemetry["shape_measured"], [[1, 1.1, 0.2]])
    assert log.telemetry["flags"] == [["failsafe"]]
    assert log.sync["t"].shape == (1,)
    assert log.fault["what"] == ["link lost"] and log.note["text"] == ["hello"]


def test_pilot_truncated_last_line_tolerated(tmp_path):
    p = _pilot(tmp_path)
    data = p.read_bytes()
    p.write_bytes(data[:-7])
    log = read_pilot_log(p)
    assert log.truncated
    assert len(log.records) == 6  # the note was cut


@pytest.mark.parametrize(
    "bad, msg",
    [
        ('{"type":"joystick","t":1,"wall":2,"forward":1}\n', "rotation"),
        ('{"type":"gait","wall":2,"gait":"x"}\n', "'t'"),
        ("garbage\n", "not valid JSON"),
        ('{"type":"window","t":1,"wall":2,"seq":1,"t_robot_start":0,"period":0.01,'
         '"shapes":[[1,2]]}\n', "shapes"),
    ],
)
def test_pilot_malformed_middle_line_is_an_error(tmp_path, bad, msg):
    p = _pilot(tmp_path)
    lines = p.read_text().splitlines(keepends=True)
    lines.insert(2, bad)
    p.write_text("".join(lines))
    with pytest.raises(FileFormatError, match=msg):
        read_pilot_log(p)


def test_pilot_header_checks(tmp_path):
    p = tmp_path / "x.jsonl"
    p.write_text('{"type":"header","format":"other"}\n')
    with pytest.raises(FileFormatError, match="header"):
        read_pilot_log(p)
    p.write_text(json.dumps({"type": "header", "format": "amoebot-pilot-log",
                             "version": 9}) + "\n")
    with pytest.raises(FileFormatError, match="version"):
        read_pilot_log(p)
    p.write_text("")
    with pytest.raises(FileFormatError, match="empty"):
        read_pilot_log(p)


def test_pilot_export_mat(tmp_path):
    p = _pilot(tmp_path)
    out = export_mat(p, tmp_path / "pilot.mat")
    m = loadmat(out, squeeze_me=True, struct_as_record=False)
    assert float(m["joystick"].forward) == 0.5
    assert m["window"].shapes.shape == (10, 3)
    assert str(m["gait"].gait) == "forward"


def test_pilot_wall_clock_keeps_milliseconds(tmp_path):
    """Wall stamps (~1.8e9 s) survive the round trip to the microsecond, not to 10 s."""
    walls = iter([1797161040.123456, 1797161041.654321, 1797161042.5])
    w = PilotLogWriter(tmp_path / "w.jsonl", wall=lambda: next(walls))
    w.note("a")
    w.note("b")
    w.close()
    log = read_pilot_log(tmp_path / "w.jsonl")
    assert log.header["started_wall"] == 1797161040.123456
    walls = [r["wall"] for r in log.records if r["type"] == "note"]
    np.testing.assert_allclose(walls, [1797161041.654321, 1797161042.5], rtol=0, atol=1e-6)
