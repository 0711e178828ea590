"""`amoebot flash` end to end against pseudo-terminals and stand-in `arduino-cli` and
`bossac` executables on PATH: the 1200-baud touch, the bootloader wait and the exact
argument vectors; plus every failure path as one clean message."""

from __future__ import annotations

import json
import os
import pty
import stat
import sys
import termios
from pathlib import Path

import pytest
from click.testing import CliRunner

from amoebot.cli import cli
from amoebot.firmware import flash as fl

STANDIN = """#!{python}
import json, os, sys
argv = sys.argv[:]
with open(os.environ["AMOEBOT_STANDIN_LOG"], "a") as fh:
    fh.write(json.dumps(argv) + "\\n")
name = os.path.basename(argv[0])
if name == "arduino-cli":
    out = argv[argv.index("--output-dir") + 1]
    os.makedirs(out, exist_ok=True)
    with open(os.path.join(out, os.path.basename(argv[-1]) + ".ino.bin"), "wb") as fh:
        fh.write(b"\\x00\\x80\\x00\\x20" * 256)
    print("Sketch uses 52344 bytes (19%) of program storage space.")
    sys.exit(int(os.environ.get("STANDIN_COMPILE_RC", "0")))
port = [a for a in argv if a.startswith("--port=")][0][len("--port="):]
os.close(os.open(port, os.O_RDWR | os.O_NOCTTY))   # the port must exist and open
if os.environ.get("STANDIN_BOSSAC_FAIL"):
    print("No device found on " + port, file=sys.stderr)
    sys.exit(1)
print("Write 1024 bytes to flash (16 pages)")
print("Verify successful")
"""


@pytest.fixture
def tools(tmp_path, monkeypatch):
    bindir = tmp_path / "bin"
    bindir.mkdir()
    for name in ("arduino-cli", "bossac"):
        f = bindir / name
        f.write_text(STANDIN.format(python=sys.executable))
        f.chmod(f.stat().st_mode | stat.S_IEXEC)
    log = tmp_path / "calls.jsonl"
    monkeypatch.setenv("PATH", f"{bindir}{os.pathsep}{os.environ['PATH']}")
    monkeypatch.setenv("AMOEBOT_STANDIN_LOG", str(log))
    return bindir, log


@pytest.fixture
def board(monkeypatch):
    """Two ptys: the sketch's port, and the bootloader's port that 'appears' only after the
    sketch port saw the 1200-baud touch."""
    m_app, s_app = pty.openpty()
    m_boot, s_boot = pty.openpty()
    app, boot = os.ttyname(s_app), os.ttyname(s_boot)
    touched = []

    def lister():
        if termios.tcgetattr(m_app)[4] == termios.B1200:
            touched.append(True)
            return [fl.Port(boot, fl.ARDUINO_VID, fl.BOOTLOADER_PID)]
        return [fl.Port(app, fl.ARDUINO_VID, fl.SKETCH_PID), fl.Port("/dev/ttyS0", None, None)]

    monkeypatch.setattr(fl, "list_ports", lister)
    yield app, boot, touched
    for fd in (m_app, s_app, m_boot, s_boot):
        os.close(fd)


def _calls(log: Path) -> list[list[str]]:
    return [json.loads(x) for x in log.read_text().splitlines()] if log.exists() else []


def test_compile_touch_wait_upload_with_auto_port(tools, board, tmp_path):
    bindir, log = tools
    _app, boot, touched = board
    build = tmp_path / "build"
    r = CliRunner().invoke(cli, ["flash", "--port", "auto", "--build-dir", str(build)])
    assert r.exit_code == 0, r.output
    assert touched, "the sketch port never saw 1200 baud"
    compile_call, bossac_call = _calls(log)
    assert compile_call == [str(bindir / "arduino-cli"), "compile", "--profile", "amoebot",
                            "--build-property", "compiler.cpp.extra_flags=-std=gnu++17",
                            "--output-dir", str(build), str(fl.SKETCH_DIR)]
    image = build / "amoebot.ino.bin"
    assert bossac_call == [str(bindir / "bossac"), f"--port={boot}", "-U", "-i", "-e", "-w",
                           "-v", "--offset=0x2000", str(image), "-R"]
    assert f"flashed amoebot.ino.bin (1024 bytes) to the board on {boot}" in r.output


def test_binary_skips_compile_and_same_port_comes_back(tools, tmp_path, monkeypatch):
    bindir, log = tools
    m, s = pty.openpty()
    port = os.ttyname(s)
    monkeypatch.setattr(fl, "list_ports", lambda: [])  # no USB ids visible (e.g. a pty)
    image = tmp_path / "fw.bin"
    image.write_bytes(b"\x01" * 100)
    r = CliRunner().invoke(cli, ["flash", "--port", port, "--binary", str(image),
                                 "--bootloader-timeout", "0.2"])
    assert r.exit_code == 0, r.output
    assert termios.tcgetattr(m)[4] == termios.B1200  # the touch
    (call,) = _calls(log)
    assert call == [str(bindir / "bossac"), f"--port={port}", "-U", "-i", "-e", "-w", "-v",
                    "--offset=0x2000", str(image), "-R"]
    os.close(m)
    os.close(s)


def test_dry_run_prints_every_command_and_runs_none(tools, board, tmp_path):
    bindir, log = tools
    app, _boot, touched = board
    r = CliRunner().invoke(cli, ["flash", "--dry-run", "--build-dir", str(tmp_path / "b")])
    assert r.exit_code == 0, r.output
    lines = r.output.strip().splitlines()
    assert lines[0].startswith(f"{bindir / 'arduino-cli'} compile --profile amoebot")
    assert f"open {app} at 1200 baud" in lines[1]
    assert lines[3] == (f"{bindir / 'bossac'} --port={app} -U -i -e -w -v --offset=0x2000 "
                        f"{tmp_path / 'b' / 'amoebot.ino.bin'} -R")
    assert _calls(log) == [] and not touched


@pytest.mark.parametrize("bad", ["/dev/ttyACM0; rm -rf ~", "../../etc/passwd", "$(reboot)",
                                 "/dev/tty ACM0", "/dev/../dev/ttyS0", ""])
def test_port_names_are_validated(tools, bad):
    r = CliRunner().invoke(cli, ["flash", "--port", bad, "--dry-run", "--binary", "x.bin"])
    assert r.exit_code == 1 and "not a serial port name" in r.output
    assert "Traceback" not in r.output


def test_missing_arduino_cli_gives_install_hints(tmp_path, monkeypatch):
    bindir = tmp_path / "bin"
    bindir.mkdir()
    (bindir / "bossac").write_text("#!/bin/sh\n")
    (bindir / "bossac").chmod(0o755)
    monkeypatch.setenv("PATH", str(bindir))
    r = CliRunner().invoke(cli, ["flash", "--port", "/dev/ttyACM0"])
    assert r.exit_code == 1
    assert "arduino-cli is not installed" in r.output and "--binary" in r.output


def test_missing_bossac_is_a_clear_error(tmp_path, monkeypatch):
    monkeypatch.setenv("PATH", str(tmp_path))
    r = CliRunner().invoke(cli, ["flash", "--port", "/dev/ttyACM0", "--binary", "x.bin"])
    assert r.exit_code == 1 and "apt install bossa-cli" in r.output


def test_bossac_failure_is_reported_exactly(tools, tmp_path, monkeypatch):
    m, s = pty.openpty()
    port = os.ttyname(s)
    monkeypatch.setattr(fl, "list_ports", lambda: [])
    monkeypatch.setenv("STANDIN_BOSSAC_FAIL", "1")
    image = tmp_path / "fw.bin"
    image.write_bytes(b"\x01")
    r = CliRunner().invoke(cli, ["flash", "--port", port, "--binary", str(image),
                                 "--bootloader-timeout", "0"])
    assert r.exit_code == 1
    assert f"upload (bossac) failed (exit 1): No device found on {port}" in r.output
    os.close(m)
    os.close(s)


def test_compile_failure_and_bad_binary(tools, tmp_path, monkeypatch, board):
    monkeypatch.setenv("STANDIN_COMPILE_RC", "2")
    r = CliRunner().invoke(cli, ["flash", "--build-dir", str(tmp_path / "b")])
    assert r.exit_code == 1 and "compile failed (exit 2)" in r.output
    r = CliRunner().invoke(cli, ["flash", "--binary", str(tmp_path / "fw.elf")])
    assert r.exit_code == 1 and "expected a .bin" in r.output
    r = CliRunner().invoke(cli, ["flash", "--binary", str(tmp_path / "none.bin")])
    assert r.exit_code == 1 and "file not found" in r.output


def test_port_that_cannot_be_opened(tools, tmp_path, monkeypatch):
    monkeypatch.setattr(fl, "list_ports", lambda: [])
    image = tmp_path / "fw.bin"
    image.write_bytes(b"\x01")
    r = CliRunner().invoke(cli, ["flash", "--port", "/dev/ttyNOPE9", "--binary", str(image)])
    assert r.exit_code == 1 and "1200-baud reset of /dev/ttyNOPE9 failed" in r.output


def test_auto_port_finds_exactly_one_board():
    ports = [fl.Port("/dev/ttyS0"), fl.Port("/dev/ttyACM3", 0x2341, 0x8054)]
    assert fl.find_board(ports).device == "/dev/ttyACM3"
    with pytest.raises(fl.FlashError, match="several"):
        fl.find_board([*ports, fl.Port("/dev/ttyACM4", 0x2341, 0x0054)])
    with pytest.raises(fl.FlashError, match="no Arduino MKR WiFi 1010"):
        fl.find_board(ports[:1])


def test_dry_run_without_tools_warns_and_still_prints_the_plan(tmp_path, monkeypatch):
    monkeypatch.setenv("PATH", str(tmp_path))
    r = CliRunner().invoke(cli, ["flash", "--dry-run", "--port", "/dev/ttyACM0", "--build-dir",
                                 str(tmp_path / "b")])
    assert r.exit_code == 0, r.output
    lines = r.output.strip().splitlines()
    assert lines[0].startswith("# warning: bossac is not installed")
    assert lines[1].startswith("# warning: arduino-cli is not installed")
    assert lines[2].startswith("arduino-cli compile --profile amoebot")
    assert lines[-1].startswith("bossac --port=/dev/ttyACM0 -U -i -e -w -v --offset=0x2000")
