"""Build and upload the firmware the way the Arduino SAMD tools do.

1. compile: ``arduino-cli compile --profile amoebot --output-dir BUILD SKETCH`` (skipped
   with ``binary``), C++17 via ``--build-property compiler.cpp.extra_flags=-std=gnu++17``;
2. reset into the SAM-BA bootloader: open the port at 1200 baud and close it;
3. wait for the bootloader's port (a new port, the board's bootloader USB id, or the same
   name coming back; 10 s by default);
4. ``bossac --port=PORT -U -i -e -w -v --offset=0x2000 FILE.bin -R`` (bossa-cli 1.9.1).

Every external program runs from an argument vector (never a shell) and port names are
validated first. Errors are :class:`FlashError` with the failing step and the tool's own
output. Units: times in seconds, baud in bit/s.
"""

from __future__ import annotations

import errno
import re
import shutil
import subprocess
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from amoebot.shared.errors import AmoebotError

FIRMWARE_DIR = Path(__file__).resolve().parent
SKETCH_DIR = FIRMWARE_DIR / "amoebot"
PROFILE = "amoebot"
TOUCH_BAUD = 1200
FLASH_OFFSET = "0x2000"  # the first 8 KB hold the bootloader
ARDUINO_VID = 0x2341
SKETCH_PID = 0x8054       # MKR WiFi 1010 running a sketch
BOOTLOADER_PID = 0x0054   # MKR WiFi 1010 in the SAM-BA bootloader
# /dev/ttyACM0, /dev/ttyUSB1, /dev/cu.usbmodem14101, /dev/pts/3, COM7
_PORT_RE = re.compile(r"^(/dev/(tty|cu\.)[A-Za-z0-9_.-]{1,64}|/dev/pts/\d{1,6}|COM\d{1,3})$")

INSTALL_HINT = (
    "arduino-cli is not installed (or not on PATH). Install it "
    "(https://arduino.github.io/arduino-cli/latest/installation/), then run "
    "`arduino-cli core install arduino:samd@1.8.14` once; or build the .bin elsewhere and "
    "pass --binary FILE.bin"
)


class FlashError(AmoebotError):
    """A step of `amoebot flash` failed; the message names the step and the tool output."""


@dataclass(frozen=True)
class Port:
    device: str
    vid: int | None = None
    pid: int | None = None


def list_ports() -> list[Port]:
    """Serial ports with their USB ids (pyserial)."""
    from serial.tools import list_ports as lp

    return [Port(p.device, p.vid, p.pid) for p in lp.comports()]


def validate_port(name: str) -> str:
    """A device path we are willing to open and hand to bossac (no shell, no surprises)."""
    if not isinstance(name, str) or not _PORT_RE.match(name) or ".." in name:
        raise FlashError(
            f"--port {name!r}: not a serial port name (expected e.g. /dev/ttyACM0, "
            "/dev/cu.usbmodem1101, COM3, or 'auto')"
        )
    return name


def find_board(ports: Sequence[Port]) -> Port:
    """The one MKR WiFi 1010 by USB id (sketch or bootloader)."""
    found = [p for p in ports if p.vid == ARDUINO_VID and p.pid in (SKETCH_PID, BOOTLOADER_PID)]
    if not found:
        seen = ", ".join(f"{p.device} ({p.vid or 0:04x}:{p.pid or 0:04x})" for p in ports)
        raise FlashError(
            f"--port auto: no Arduino MKR WiFi 1010 (USB {ARDUINO_VID:04x}:{SKETCH_PID:04x} or "
            f":{BOOTLOADER_PID:04x}) found; ports seen: {seen or 'none'}. Plug the board in "
            "or double-tap its reset button, or pass --port"
        )
    if len(found) > 1:
        raise FlashError("--port auto: several MKR WiFi 1010 boards found ("
                         + ", ".join(p.device for p in found) + "): pass --port")
    return found[0]


def compile_argv(arduino_cli: str, sketch: Path, build_dir: Path) -> list[str]:
    return [arduino_cli, "compile", "--profile", PROFILE, "--build-property",
            "compiler.cpp.extra_flags=-std=gnu++17", "--output-dir", str(build_dir),
            str(sketch)]


def bossac_argv(bossac: str, port: str, binary: Path) -> list[str]:
    """bossa-cli 1.9.1: erase, write, verify at 0x2000, then reset into the new sketch."""
    return [bossac, f"--port={port}", "-U", "-i", "-e", "-w", "-v",
            f"--offset={FLASH_OFFSET}", str(binary), "-R"]


def touch_1200(port: str) -> None:
    """Open and close ``port`` at 1200 baud: the SAMD core's request to reset into SAM-BA."""
    import serial

    try:
        s = serial.Serial()
        s.port = port
        s.baudrate = TOUCH_BAUD
        s.open()
        try:
            s.dtr = False  # the SAMD core resets on DTR dropping while at 1200 baud
        except OSError as exc:  # a pty or an adapter without modem lines
            if exc.errno not in (errno.EINVAL, errno.ENOTTY):
                raise
        s.close()
    except (serial.SerialException, OSError) as exc:
        raise FlashError(f"1200-baud reset of {port} failed: {exc}") from None


def wait_for_bootloader(before: Sequence[Port], original: str, timeout_s: float,
                        lister: Callable[[], list[Port]], poll_s: float = 0.1,
                        exists: Callable[[str], bool] | None = None) -> str:
    """The bootloader's port after the touch: a port that was not there before, or one with
    the bootloader's USB id; at the timeout, the original name if it is back (Linux often
    reuses ttyACM0)."""
    exists = exists or (lambda d: Path(d).exists())
    known = {p.device for p in before}
    deadline = time.monotonic() + timeout_s
    while True:
        now = lister()
        for p in now:
            if p.vid == ARDUINO_VID and p.pid == BOOTLOADER_PID:
                return p.device
        new = [p.device for p in now if p.device not in known]
        if new:
            return new[0]
        if time.monotonic() >= deadline:
            break
        time.sleep(poll_s)
    if exists(original):
        return original
    raise FlashError(f"no bootloader port appeared within {timeout_s:g} s after the 1200-baud "
                     f"reset of {original} (double-tap reset and retry)")


@dataclass
class Plan:
    """What `amoebot flash` will do, step by step (printed by --dry-run)."""

    compile: list[str] | None
    binary: Path
    port: str
    bossac: list[str]
    warnings: tuple[str, ...] = ()

    def describe(self) -> list[str]:
        steps = [f"# warning: {w}" for w in self.warnings]
        if self.compile:
            steps.append(" ".join(self.compile))
        steps.append(f"open {self.port} at {TOUCH_BAUD} baud and close it (reset to bootloader)")
        steps.append("wait for the bootloader's serial port")
        steps.append(" ".join(self.bossac))
        return steps


def plan(port: str, binary: Path | None, sketch: Path, build_dir: Path,
         lister: Callable[[], list[Port]] | None = None, strict: bool = True) -> Plan:
    """Resolve the port and the tools; nothing is run yet. With ``strict=False`` (dry
    run) a missing tool is a warning and its bare name stands in the printed command."""
    warnings: list[str] = []

    def tool(name: str, hint: str) -> str:
        path = shutil.which(name)
        if path is None:
            if strict:
                raise FlashError(hint)
            warnings.append(hint)
            return name
        return path

    if port == "auto":
        port = find_board((lister or list_ports)()).device
    port = validate_port(port)
    bossac = tool("bossac", "bossac is not installed: apt install bossa-cli (1.9.1)")
    if binary is not None:
        binary = Path(binary)
        if binary.suffix != ".bin":
            raise FlashError(f"--binary {binary}: expected a .bin image (bossac writes raw "
                             "binaries, not .elf/.hex)")
        return Plan(None, binary, port, bossac_argv(bossac, port, binary), tuple(warnings))
    cli = tool("arduino-cli", INSTALL_HINT)
    if not (sketch / "sketch.yaml").exists():
        raise FlashError(f"{sketch}: no sketch.yaml (pass --sketch firmware/amoebot)")
    out = build_dir / f"{sketch.name}.ino.bin"
    return Plan(compile_argv(cli, sketch, build_dir), out, port, bossac_argv(bossac, port, out),
                tuple(warnings))


def _run(step: str, argv: list[str], echo: Callable[[str], None]) -> None:
    echo("$ " + " ".join(argv))
    try:
        proc = subprocess.run(argv, capture_output=True, text=True, timeout=600)
    except OSError as exc:
        raise FlashError(f"{step}: cannot run {argv[0]}: {exc}") from None
    if proc.stdout.strip():
        echo(proc.stdout.rstrip())
    if proc.returncode != 0:
        out = (proc.stderr or proc.stdout).strip().splitlines()[-15:]
        raise FlashError(f"{step} failed (exit {proc.returncode}): " + " | ".join(out))


def execute(p: Plan, echo: Callable[[str], None], bootloader_timeout_s: float = 10.0,
            lister: Callable[[], list[Port]] | None = None) -> str:
    """Run the plan; returns the port bossac wrote to."""
    lister = lister or list_ports
    if p.compile:
        _run("compile", p.compile, echo)
    if not p.binary.is_file():
        raise FlashError(f"{p.binary}: firmware image not found")
    before = lister()
    echo(f"resetting {p.port} into the bootloader (1200-baud touch)")
    touch_1200(p.port)
    boot_port = validate_port(wait_for_bootloader(before, p.port, bootloader_timeout_s, lister))
    argv = [a if not a.startswith("--port=") else f"--port={boot_port}" for a in p.bossac]
    _run("upload (bossac)", argv, echo)
    return boot_port
