"""A live pose feed for missions on hardware: the robot's pose in the tank frame arriving
as UDP datagrams on 127.0.0.1 (from a tracker running on the same machine).

Units: x m, y m, theta rad (tank frame, as in the truth and track files), t s.

Each datagram is one pose, either JSON ``{"x": 1.2, "y": 0.8, "theta": 0.1}`` (an optional
``"t"`` is ignored: the receive time on the host's monotonic clock is what counts) or the
three numbers as text ``1.2,0.8,0.1``. Malformed datagrams are counted and dropped. A pose
older than `max_age_s` is stale: the mission pilot then holds (zero gait) until fresh
poses come back.
"""

from __future__ import annotations

import json
import math
import socket
import threading
import time

import numpy as np

from amoebot.shared.errors import AmoebotError


class PoseFeedError(AmoebotError):
    """The pose feed cannot listen."""


def parse_pose(data: bytes) -> np.ndarray | None:
    """(x, y, theta) from one datagram, None when it is not a pose."""
    try:
        text = data.decode("utf-8").strip()
        if text.startswith("{"):
            obj = json.loads(text)
            vals = [float(obj["x"]), float(obj["y"]), float(obj["theta"])]
        else:
            vals = [float(v) for v in text.split(",")]
    except (ValueError, KeyError, TypeError, UnicodeDecodeError):
        return None
    if len(vals) != 3 or not all(math.isfinite(v) for v in vals):
        return None
    return np.array(vals)


class PoseFeed:
    def __init__(self, port: int, max_age_s: float = 1.0, host: str = "127.0.0.1") -> None:
        if host not in ("127.0.0.1", "localhost"):
            raise PoseFeedError(f"the pose feed listens on 127.0.0.1 only, not {host}")
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.bind(("127.0.0.1", int(port)))
        except OSError as exc:
            self.sock.close()
            raise PoseFeedError(f"cannot listen for poses on UDP 127.0.0.1:{port} "
                                f"({exc.strerror})") from None
        self.sock.settimeout(0.1)
        self.port = self.sock.getsockname()[1]
        self.max_age_s = float(max_age_s)
        self._pose: np.ndarray | None = None
        self._t: float | None = None
        self.received = 0
        self.bad = 0
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="pose-feed", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                data, _ = self.sock.recvfrom(2048)
            except TimeoutError:
                continue
            except OSError:
                return
            pose = parse_pose(data)
            with self._lock:
                if pose is None:
                    self.bad += 1
                    continue
                self._pose, self._t = pose, time.monotonic()
                self.received += 1

    def age(self) -> float | None:
        with self._lock:
            return None if self._t is None else time.monotonic() - self._t

    def pose(self) -> np.ndarray | None:
        """The latest pose, or None when there is none or it is stale."""
        with self._lock:
            if self._t is None or time.monotonic() - self._t > self.max_age_s:
                return None
            return self._pose.copy()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=1.0)
        self.sock.close()
