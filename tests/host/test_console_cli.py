"""The console in a real terminal (tmux), key parsing, and the CLI's clean errors."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
import uuid

import numpy as np
import pytest
from click.testing import CliRunner

from amoebot.cli import cli
from amoebot.host.console import ConsoleView, parse_keys, render
from amoebot.shared.pilot_log import read_pilot_log


def test_parse_keys():
    assert parse_keys("\x1b[Aw\x1b[D \x1bq") == ["up", "w", "left", " ", "q"]


def _view(**kw):
    base = dict(gait="forward", stick=(1.0, 0.0), input_message="keyboard",
                control_points={"forward": (0.0, 1.0), "zero": (0.0, 0.0)},
                shape=np.array([1.0, 1.2, 0.2]), shape_measured=None,
                r_min=np.array([0.35, 0.35, 0.15]), r_max=np.array([2.0, 2.0, 0.25]),
                session="granted", uplink_loss=0.2, downlink_loss=0.1, rtt_s=0.012,
                telemetry_age_s=0.05, battery_V=11.7, flags=("torque_on", "failsafe"),
                log_path="x.jsonl", events=["session granted"], window_seq=12,
                compute_ms=0.4, robot="test")
    base.update(kw)
    return ConsoleView(**base)


def _text(view) -> str:
    from rich.console import Console

    c = Console(record=True, width=130, file=open(os.devnull, "w"))
    c.print(render(view))
    return c.export_text()


def test_render_shows_everything_at_a_glance():
    t = _text(_view())
    for s in ("forward", "LINK OK", "loss up 20 %", "RTT 12 ms", "11.70 V", "FAILSAFE",
              "x.jsonl", "1.000 rad", "0.200 m"):
        assert s in t, s
    t = _text(_view(telemetry_age_s=None, shape=None, battery_V=None, rtt_s=None, flags=()))
    assert "LINK LOST" in t and "never" in t


def _run(args, **kw):
    return CliRunner().invoke(cli, args, catch_exceptions=False, **kw)


@pytest.mark.parametrize(
    "args, msg",
    [
        (["pilot"], "choose one of --sim"),
        (["pilot", "--sim", "--robot", "1.2.3.4"], "choose one of --sim"),
        (["pilot", "--sim", "--input", "script"], "needs --script"),
        (["pilot", "--sim", "--tank", "0,2", "--headless"], "positive"),
        (["pilot", "--sim", "--loss", "1.5", "--headless"], "probability"),
        (["mission", "waypoints", "--sim", "--tank", "abc"], "W,H"),
        (["mission", "waypoints", "--sim", "--start", "1,2"], "x,y,theta"),
        (["mission", "waypoints", "--sim", "--start", "0,0,0"], "outside"),
        (["sim", "--servo-dead", "left", "--brownout-s", "0", "--duration", "0.1"],
         "brown-out"),
    ],
)
def test_cli_bad_options_give_one_clean_line(args, msg, tmp_path):
    r = _run(args, env={"HOME": str(tmp_path)})
    assert r.exit_code == 1
    assert msg in r.output and "Traceback" not in r.output


def test_log_export_and_show(tmp_path):
    bad = tmp_path / "bad.jsonl"
    bad.write_text("not json\n")
    r = _run(["log", "export", str(bad), "--mat"])
    assert r.exit_code == 1 and "line 1" in r.output
    r = _run(["pilot", "--sim", "--headless", "--duration", "1.5", "--log",
              str(tmp_path / "p.jsonl")])
    assert r.exit_code == 0, r.output
    r = _run(["log", "export", str(tmp_path / "p.jsonl"), "--mat"])
    assert r.exit_code == 0 and (tmp_path / "p.mat").exists()
    r = _run(["log", "show", str(tmp_path / "p.jsonl")])
    assert "telemetry" in r.output and "window" in r.output


def test_sim_serves_and_stops(tmp_path):
    r = _run(["sim", "--udp-port", "0", "--legacy-port", "0", "--speed", "0",
              "--duration", "2", "--truth-out", str(tmp_path / "t.csv")])
    assert r.exit_code == 0, r.output
    assert "stopped at t = 2.00 s" in r.output
    assert (tmp_path / "t.csv").read_text().startswith("# amoebot truth log v1")


@pytest.mark.skipif(shutil.which("tmux") is None, reason="tmux not installed")
def test_console_in_tmux_responds_to_keys(tmp_path):
    """Press keys in a real terminal and read the screen back (issue 6, done when)."""
    name = f"amoebot-test-{uuid.uuid4().hex[:8]}"
    log = tmp_path / "pilot.jsonl"
    cmd = (f"cd {tmp_path} && env -u COLUMNS -u LINES {sys.executable} -m amoebot pilot --sim --input keyboard "
           f"--log {log}; echo EXITED; sleep 30")
    subprocess.run(["tmux", "new-session", "-d", "-s", name, "-x", "130", "-y", "45", cmd],
                   check=True)

    def screen() -> str:
        return subprocess.run(["tmux", "capture-pane", "-t", name, "-p"], check=True,
                              capture_output=True, text=True).stdout

    def wait_for(text: str, timeout: float = 30.0) -> str:
        end = time.monotonic() + timeout
        s = ""
        while time.monotonic() < end:
            s = screen()
            if text in s:
                return s
            time.sleep(0.2)
        raise AssertionError(f"{text!r} never appeared on the screen:\n{s}")

    def keys(*k: str) -> None:
        subprocess.run(["tmux", "send-keys", "-t", name, *k], check=True)

    try:
        wait_for("granted")
        wait_for("GAIT  zero")
        keys("w")
        wait_for("GAIT  forward")
        keys("Right")
        wait_for("GAIT  steer_forward_right")
        keys("d")
        wait_for("GAIT  turn_cw")
        keys("l")
        wait_for("sync pattern requested")
        keys("C-c")
        wait_for("EXITED")
    finally:
        subprocess.run(["tmux", "kill-session", "-t", name], check=False)
    lg = read_pilot_log(log)
    assert lg.gait["gait"][:3] == ["forward", "steer_forward_right", "turn_cw"]
    assert lg.sync["t"].size == 1
    assert not lg.truncated


def test_mission_cli_exit_codes_and_report(tmp_path):
    args = ["mission", "waypoints", "--sim", "--log", str(tmp_path / "m.jsonl"),
            "--truth-out", str(tmp_path / "t.csv")]
    r = _run([*args, "--timeout", "3"])
    assert r.exit_code == 2 and "NOT completed" in r.output
    r = _run([*args, "--scale", "0.2", "--timeout", "300", "--sync-every", "5",
              "--plot", str(tmp_path / "m.png")])
    assert r.exit_code == 0, r.output
    assert "COMPLETED" in r.output and "closest" in r.output and "path length" in r.output
    assert (tmp_path / "m.png").exists() and (tmp_path / "t.csv").exists()
    lg = read_pilot_log(tmp_path / "m.jsonl")
    assert lg.gait["gait"] and lg.sync["t"].size >= 2
    r = _run([*args, "--sync-every", "0"])
    assert r.exit_code == 1 and "--sync-every" in r.output


@pytest.mark.parametrize(
    "args, msg",
    [
        (["mission", "waypoints"], "choose one of --sim"),
        (["mission", "waypoints", "--robot", "127.0.0.1:9"], "--pose-udp"),
    ],
)
def test_mission_cli_needs_a_robot_and_a_pose(args, msg):
    r = _run(args)
    assert r.exit_code == 1 and msg in r.output
