"""Pilot input sources behind one interface: gamepad, keyboard and timed script.

Every source answers `read(t) -> Stick` with the joystick plane (forward, rotation), each
dimensionless in [-1, 1], rotation + = clockwise (thesis Fig. 4.9), plus whether the source
is usable and a message for the console. An unusable source reads (0, 0): the zero gait.

- `GamepadSource`: `inputs` events read in their own thread. The `inputs` package does not
  hot-plug, so when no pad is found (or it is unplugged mid-run) the source reads zero, says
  so, and re-scans for devices every `rescan_s` seconds until one comes back.
- `KeyboardSource`: arrow keys move the stick in steps of 0.5 (one press = a half gait, two
  = a full gait); the gait-wheel keys jump straight to a gait's control point
  (q w e / a s d / z x c as the 3x3 wheel, shift for the half gaits); space centres.
- `ScriptSource`: a CSV of timed commands `t,forward,rotation` (s, 1, 1) held piecewise
  constant; `done(t)` after the last row's time.
- `FunctionSource`: a callable (used by the mission pilot).
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from amoebot.shared.errors import FileFormatError
from amoebot.shared.fileio import read_file


@dataclass(frozen=True)
class Stick:
    forward: float = 0.0
    rotation: float = 0.0
    ok: bool = True
    message: str = ""


def clip_stick(forward: float, rotation: float) -> tuple[float, float]:
    return float(np.clip(forward, -1.0, 1.0)), float(np.clip(rotation, -1.0, 1.0))


class InputSource(Protocol):
    name: str

    def read(self, t: float) -> Stick: ...

    def close(self) -> None: ...


D = math.sqrt(0.5)
# Gait wheel (key -> (forward, rotation)), laid out as the keys sit on a QWERTY keyboard;
# rotation + = clockwise = right. Upper case: the half gaits (and half steering).
WHEEL_KEYS: dict[str, tuple[float, float]] = {
    "w": (1.0, 0.0), "x": (-1.0, 0.0), "a": (0.0, -1.0), "d": (0.0, 1.0),
    "q": (D, -D), "e": (D, D), "z": (-D, -D), "c": (-D, D), "s": (0.0, 0.0),
    "W": (0.5, 0.0), "X": (-0.5, 0.0), "A": (0.0, -0.5), "D": (0.0, 0.5),
    "Q": (D / 2, -D / 2), "E": (D / 2, D / 2), "Z": (-D / 2, -D / 2), "C": (-D / 2, D / 2),
    "S": (0.0, 0.0), " ": (0.0, 0.0),
}
ARROW_STEP = 0.5
ARROWS = {"up": (ARROW_STEP, 0.0), "down": (-ARROW_STEP, 0.0),
          "left": (0.0, -ARROW_STEP), "right": (0.0, ARROW_STEP)}


class KeyboardSource:
    """Stick state driven by key names ("up", "down", "left", "right" or characters)."""

    name = "keyboard"
    reactive = True     # the pilot may send an extra window as soon as the gait changes

    def __init__(self) -> None:
        self.forward = 0.0
        self.rotation = 0.0
        self._lock = threading.Lock()

    def key(self, k: str) -> bool:
        """Apply one key; True if it moved the stick."""
        with self._lock:
            if k in ARROWS:
                df, dr = ARROWS[k]
                self.forward, self.rotation = clip_stick(self.forward + df, self.rotation + dr)
                return True
            if k in WHEEL_KEYS:
                self.forward, self.rotation = WHEEL_KEYS[k]
                return True
        return False

    def set(self, forward: float, rotation: float) -> None:
        with self._lock:
            self.forward, self.rotation = clip_stick(forward, rotation)

    def read(self, t: float) -> Stick:
        with self._lock:
            return Stick(self.forward, self.rotation, True, "keyboard")

    def close(self) -> None:
        pass


class FunctionSource:
    name = "function"

    def __init__(self, fn: Callable[[float], tuple[float, float]], name: str = "mission") -> None:
        self.fn = fn
        self.name = name

    def read(self, t: float) -> Stick:
        f, r = self.fn(t)
        f, r = clip_stick(f, r)
        return Stick(f, r, True, self.name)

    def close(self) -> None:
        pass


class ScriptSource:
    """Timed joystick commands, piecewise constant. `rows`: (n, 3) t, forward, rotation with
    t (s) non-decreasing and starting at or after 0; before the first row the stick is 0."""

    name = "script"
    reactive = True

    def __init__(self, rows: Any, source: str = "<script>") -> None:
        a = np.asarray(rows, dtype=float).reshape(-1, 3)
        if a.shape[0] == 0:
            raise FileFormatError(f"{source}: joystick script has no rows (t,forward,rotation)")
        if not np.all(np.isfinite(a)):
            raise FileFormatError(f"{source}: the joystick script holds NaN/inf")
        if np.any(np.diff(a[:, 0]) < 0) or a[0, 0] < 0:
            raise FileFormatError(f"{source}: column t (s) must start >= 0 and not decrease")
        if np.any(np.abs(a[:, 1:]) > 1.0):
            raise FileFormatError(
                f"{source}: columns forward and rotation must lie in [-1, 1] (dimensionless)"
            )
        self.rows = a
        self.source = source

    @classmethod
    def from_file(cls, path: str | Path) -> ScriptSource:
        src = str(path)
        lines = read_file(path, "joystick script").splitlines()
        body = [ln for ln in lines if ln.strip() and not ln.lstrip().startswith("#")]
        if not body or [c.strip() for c in body[0].split(",")] != ["t", "forward", "rotation"]:
            raise FileFormatError(
                f"{src}: a joystick script is a CSV with header 't,forward,rotation' "
                "(s, 1, 1)"
            )
        rows = []
        for n, ln in enumerate(body[1:], start=2):
            try:
                rows.append([float(v) for v in ln.split(",")])
            except ValueError:
                raise FileFormatError(f"{src}: row {n} is not three numbers: {ln!r}") from None
            if len(rows[-1]) != 3:
                raise FileFormatError(f"{src}: row {n} must have 3 fields (t,forward,rotation)")
        return cls(rows, src)

    @property
    def end_s(self) -> float:
        return float(self.rows[-1, 0])

    def done(self, t: float) -> bool:
        return t >= self.end_s

    def read(self, t: float) -> Stick:
        i = int(np.searchsorted(self.rows[:, 0], t, side="right")) - 1
        if i < 0:
            return Stick(0.0, 0.0, True, "script (waiting)")
        return Stick(float(self.rows[i, 1]), float(self.rows[i, 2]), True, "script")

    def close(self) -> None:
        pass


# Axis codes of common pads under Linux evdev (what `inputs` reports): left stick.
FORWARD_AXES = {"ABS_Y": -1.0}          # up is negative on evdev
ROTATION_AXES = {"ABS_X": 1.0, "ABS_RX": 1.0}


def _norm_axis(value: int, code: str) -> float:
    # inputs reports raw evdev values: +-32768 for XInput pads, 0..255 for many others.
    if code.startswith("ABS_HAT"):
        return float(value)
    if abs(value) > 255:
        return float(np.clip(value / 32767.0, -1.0, 1.0))
    return float(np.clip((value - 127.5) / 127.5, -1.0, 1.0))


class GamepadSource:
    """Gamepad through `inputs`, read in a thread; falls back to zero when absent/unplugged.

    `devices_factory` returns an object with a `.gamepads` list (default: a fresh
    `inputs.DeviceManager()`, since the package only scans at construction); each gamepad
    has `.read()` returning events with `.ev_type`, `.code`, `.state`."""

    name = "gamepad"
    reactive = True

    def __init__(self, devices_factory: Callable[[], Any] | None = None,
                 rescan_s: float = 2.0, deadzone: float = 0.08) -> None:
        self._factory = devices_factory or _default_devices
        self.rescan_s = rescan_s
        self.deadzone = deadzone
        self._lock = threading.Lock()
        self._forward = 0.0
        self._rotation = 0.0
        self.connected = False
        self.message = "looking for a gamepad"
        self.scans = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="gamepad", daemon=True)
        self._thread.start()

    def _scan(self) -> Any | None:
        self.scans += 1
        try:
            pads = list(self._factory().gamepads)
        except Exception:
            pads = []
        return pads[0] if pads else None

    def _run(self) -> None:
        while not self._stop.is_set():
            pad = self._scan()
            if pad is None:
                with self._lock:
                    self.connected = False
                    self._forward = self._rotation = 0.0
                    self.message = "no gamepad: zero gait (keyboard works; still looking)"
                self._stop.wait(self.rescan_s)
                continue
            with self._lock:
                self.connected = True
                self.message = f"gamepad: {getattr(pad, 'name', 'connected')}"
            try:
                while not self._stop.is_set():
                    for ev in pad.read():
                        self._event(ev)
            except Exception:
                with self._lock:
                    self.connected = False
                    self._forward = self._rotation = 0.0
                    self.message = "gamepad unplugged: zero gait (still looking)"
                self._stop.wait(self.rescan_s)

    def _event(self, ev: Any) -> None:
        if getattr(ev, "ev_type", None) != "Absolute":
            return
        code = ev.code
        v = _norm_axis(int(ev.state), code)
        if abs(v) < self.deadzone:
            v = 0.0
        with self._lock:
            if code in FORWARD_AXES:
                self._forward = FORWARD_AXES[code] * v
            elif code in ROTATION_AXES:
                self._rotation = ROTATION_AXES[code] * v

    def read(self, t: float) -> Stick:
        with self._lock:
            return Stick(self._forward, self._rotation, self.connected, self.message)

    def close(self) -> None:
        self._stop.set()


def _default_devices() -> Any:
    import inputs

    return inputs.DeviceManager()


class MuxSource:
    """Gamepad when one is connected and deflected, otherwise the keyboard: nobody needs a
    pad, and a pad that is plugged in takes over as soon as its stick moves."""

    name = "auto"
    reactive = True

    def __init__(self, keyboard: KeyboardSource, gamepad: GamepadSource | None) -> None:
        self.keyboard = keyboard
        self.gamepad = gamepad

    def read(self, t: float) -> Stick:
        k = self.keyboard.read(t)
        if self.gamepad is None:
            return k
        g = self.gamepad.read(t)
        if g.ok and (g.forward or g.rotation):
            return g
        return Stick(k.forward, k.rotation, True, g.message if not g.ok else "keyboard+gamepad")

    def close(self) -> None:
        if self.gamepad is not None:
            self.gamepad.close()


def wait_until(pred: Callable[[], bool], timeout_s: float) -> bool:
    """Poll `pred` for up to timeout_s (s); used by tests of the gamepad thread."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(0.005)
    return pred()
