"""The simulated rig: one fin on a fixed base, its load cell and its servo, on one clock.

Physics: the model with ``parts=("left_fin",)`` on a fixed base; the force the base exerts
on the fin is ``constraint_force`` (PHYSICS.md §4.4, thesis 4.36–4.39 with xi = 0). The
sensor adds what a real one does (thesis §4.3.2): white noise, a constant bias (removed by
the explicit tare), a slow drift, and the cantilever resonance of the fin mount — a lightly
damped second-order mode y'' + 2 zeta w y' + w^2 y = w^2 F excited by the motion, of which
a fraction ``resonance_gain`` is seen (measured = F + g (y - F)).

Clocks: everything here reads one clock (:class:`WallClock` for the real-time RDT server,
:class:`VirtualClock` for fast in-process sessions), so sample k of the sensor is at
clock time k / rate and the servo's trajectory starts at a clock time (PITFALLS: one
simulated clock). Units SI: s, rad, m, N, N*m.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from amoebot.shared.hydro import AmoebotModel
from amoebot.shared.robot import Coefficients, Robot
from amoebot.sysid_rig.geometry import RigGeometry
from amoebot.sysid_rig.loadcell import FLAG_OK, FTBlock, LoadCell
from amoebot.sysid_rig.mount import Mount
from amoebot.sysid_rig.primitives import Primitive, ShapePath
from amoebot.sysid_rig.servo import first_order_servo

ShapeFn = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]]


class WallClock:
    """Host monotonic time in s since this clock was made."""

    def __init__(self) -> None:
        self.t0 = time.monotonic()

    def now(self) -> float:
        return time.monotonic() - self.t0

    def sleep(self, dt: float) -> None:
        if dt > 0:
            time.sleep(dt)


class VirtualClock:
    """Simulated time that advances only when someone sleeps: deterministic, fast."""

    def __init__(self) -> None:
        self.t = 0.0

    def now(self) -> float:
        return self.t

    def sleep(self, dt: float) -> None:
        self.t += max(dt, 0.0)


@dataclass(frozen=True)
class SensorModel:
    """What the simulated load cell adds to the true force (N, N*m, Hz, s)."""

    noise_N: float = 0.0
    noise_Nm: float = 0.0
    bias_N: float = 0.0
    drift_N: float = 0.0  # amplitude of a slow sinusoidal drift per channel
    drift_period_s: float = 120.0
    resonance_hz: float = 8.0
    resonance_zeta: float = 0.03
    resonance_gain: float = 0.0
    servo_delay_s: float = 0.0  # actual motion lags the command by this much
    servo_tau_s: float = 0.0  # and follows it through a first-order lag of this time constant
    servo_counts_per_rev: int = 0  # >0: measured angle quantised like the encoder

    @classmethod
    def preset(cls, name: str) -> SensorModel:
        if name == "noiseless":
            return cls()
        if name == "realistic":
            # White noise of a small ATI cell at 1 kHz (~1 % of the sweep's 2.3 N peak), bias
            # and drift of a strain gauge, a visible cantilever ring (Fig. 4.6; a fifth of
            # the force passes through a 15 Hz, 5 %-damped mode) and the servo's lag. The angle is
            # reported unquantised: a 4096-count encoder read at 1 kHz is a staircase whose
            # second difference swamps rho_m_x (docs/rig.md); add it with
            # servo_counts_per_rev=4096 and fit the commanded shape instead.
            return cls(
                noise_N=0.02,
                noise_Nm=0.002,
                bias_N=0.5,
                drift_N=0.02,
                resonance_hz=15.0,
                resonance_zeta=0.05,
                resonance_gain=0.2,
                servo_delay_s=0.02,
            )
        raise ValueError(f"unknown sensor preset {name!r} (noiseless, realistic)")

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def _true_force(model: AmoebotModel, r, rd, rdd) -> np.ndarray:
    """(n, 3) force the fixed base exerts on the fin, in chunks (the model is memory-bound)."""
    try:
        from amoebot.shared.dynamics import constraint_force

        fn = lambda a, b, c: constraint_force(model, a, b, c)  # noqa: E731
    except ImportError:  # the lead's dynamics module not landed yet: same physics, R @ rho
        from amoebot.shared.regressor import regressor

        fn = lambda a, b, c: regressor(model, a, b, c) @ model.rho  # noqa: E731
    n = 4000
    out = [fn(r[i : i + n], rd[i : i + n], rdd[i : i + n]) for i in range(0, len(r), n)]
    return np.concatenate(out) if out else np.zeros((0, 3))


@dataclass
class _Segment:
    k0: int
    ft: np.ndarray  # (m, 6) sensor-frame contribution from sample k0 on


class SimBench:
    """The fin, its servo and its load cell on a fixed base, sampled at ``rate_hz``."""

    def __init__(
        self,
        robot: Robot,
        geometry: RigGeometry,
        coeffs: Coefficients,
        sensor: SensorModel,
        clock: WallClock | VirtualClock,
        rate_hz: float = 1000.0,
        seed: int = 0,
        tail_s: float = 1.5,
        r0: np.ndarray | None = None,
    ) -> None:
        self.robot, self.geometry, self.coeffs, self.sensor = robot, geometry, coeffs, sensor
        self.clock, self.rate_hz, self.tail_s = clock, float(rate_hz), tail_s
        self.model = AmoebotModel(robot, coeffs, parts=("left_fin",), fin_root=geometry.fin_root_m)
        self.rng = np.random.default_rng(seed)
        self.bias = self.rng.normal(0.0, 1.0, 6) * sensor.bias_N * np.r_[1, 1, 1, 0.1, 0.1, 0.1]
        self.drift_phase = self.rng.uniform(0, 2 * np.pi, 6)
        self.segments: list[_Segment] = []
        self.lock = threading.Lock()
        # the mount's ring, the same second-order filter the fit models (mount.py)
        self._mount = Mount(sensor.resonance_hz, sensor.resonance_zeta, sensor.resonance_gain)
        # the shape the fin actually has: (t_clock_start, fn(local t)); starts at rest at r0
        if r0 is None:
            r0 = robot.r_min + 0.5 * (robot.r_max - robot.r_min)
        r0 = np.asarray(r0, dtype=float)
        self._motion: tuple[float, ShapeFn] = (0.0, ShapePath(np.r_[0.0, 1.0],
                                                              np.r_[r0[0], r0[0]],
                                                              np.r_[r0[2], r0[2]]).evaluate)

    # -- motion ----------------------------------------------------------------------------
    def start_motion(self, fn: ShapeFn, t_active: tuple[float, float]) -> float:
        """Make the fin follow fn(local t) from now; forces over the active local window.

        Returns the clock time at which local t = 0 (the command's start).
        """
        lag = self.sensor.servo_delay_s
        lo, hi = t_active
        # the command starts "now"; the force is evaluated at the sensor's own sample instants
        t0 = self.clock.now()
        k0 = int(math.ceil((t0 + lag + lo) * self.rate_hz))
        k1 = int(math.ceil((t0 + lag + hi + self.tail_s) * self.rate_hz))
        t_loc = np.arange(k0, k1) / self.rate_hz - (t0 + lag)
        if self.sensor.servo_tau_s > 0:
            fn = first_order_servo(fn, self.sensor.servo_tau_s, lo - 0.5, hi + self.tail_s)
        r, rd, rdd = fn(t_loc)
        f_body = _true_force(self.model, r, rd, rdd)
        f = self.geometry.body_to_sensor(f_body)
        if self.sensor.resonance_gain > 0:
            f = self._mount.filter(f, self.rate_hz)
        with self.lock:
            self.segments.append(_Segment(k0, f))
            self._motion = (t0 + lag, fn)
        return t0

    def actual_shape(self, t_clock: np.ndarray) -> np.ndarray:
        t_start, fn = self._motion
        return fn(np.asarray(t_clock, dtype=float) - t_start)[0]

    # -- sensor ----------------------------------------------------------------------------
    def ft(self, k0: int, n: int) -> np.ndarray:
        """(n, 6) sensor reading (N, N*m) for samples k0 .. k0+n-1 (clock t = k / rate)."""
        k = np.arange(k0, k0 + n)
        t = k / self.rate_hz
        s = self.sensor
        out = np.empty((n, 6))
        out[:] = self.bias
        if s.drift_N:
            out += s.drift_N * np.sin(2 * np.pi * t[:, None] / s.drift_period_s + self.drift_phase)
        if s.noise_N or s.noise_Nm:
            sd = np.r_[[s.noise_N] * 3, [s.noise_Nm] * 3]
            out += self.rng.standard_normal((n, 6)) * sd
        with self.lock:
            keep = []
            for seg in self.segments:
                lo = max(k0, seg.k0)
                hi = min(k0 + n, seg.k0 + len(seg.ft))
                if hi > lo:
                    out[lo - k0 : hi - k0] += seg.ft[lo - seg.k0 : hi - seg.k0]
                if seg.k0 + len(seg.ft) > k0 + n:
                    keep.append(seg)
            self.segments = keep
        return out

    def describe(self) -> dict[str, Any]:
        return {
            "kind": "simulated",
            "coefficients_true": self.coeffs.as_dict(),
            "sensor_model": self.sensor.as_dict(),
            "rate_hz": self.rate_hz,
        }


class SimulatedFin:
    """The fin driver of the simulated rig (same interface as a robot-link driver)."""

    def __init__(self, bench: SimBench) -> None:
        self.bench = bench
        self._cmd: tuple[float, ShapeFn] | None = None

    def describe(self) -> dict[str, Any]:
        return {"kind": "simulated_fin", "servo_delay_s": self.bench.sensor.servo_delay_s}

    def begin(self, prim: Primitive, direction: str) -> float:
        """Start a trial's timeline (rest, motion, hold); returns its start on the clock."""
        path = prim.direction_path(direction)

        def fn(t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
            return path.evaluate(np.asarray(t) - prim.start_s)

        t0 = self.bench.start_motion(fn, (prim.start_s, prim.start_s + path.duration))
        self._cmd = (t0, fn)
        return t0

    def move_to(self, r: np.ndarray) -> float:
        """Reposition (not a trial): a blend at 90 % of the speed limits; returns its length."""
        r = np.asarray(r, dtype=float)
        now = self.bench.clock.now()
        cur = self.bench.actual_shape(np.array([now]))[0]
        lim = self.bench.robot.shape_speed_max
        T = max(1.875 * abs(r[0] - cur[0]) / lim[0], 1.875 * abs(r[2] - cur[2]) / lim[2]) / 0.9
        if T < 1e-3:
            return 0.0
        path = ShapePath(np.r_[0.0, T], np.r_[cur[0], r[0]], np.r_[cur[2], r[2]])
        t0 = self.bench.start_motion(path.evaluate, (0.0, T))
        self._cmd = (t0, path.evaluate)
        return T

    def commanded(self, t_clock: np.ndarray) -> np.ndarray:
        """(n, 2) commanded (a, D) at clock times."""
        if self._cmd is None:
            return self.measured(t_clock)
        t0, fn = self._cmd
        r = fn(np.asarray(t_clock, dtype=float) - t0)[0]
        return r[:, [0, 2]]

    def measured(self, t_clock: np.ndarray) -> np.ndarray:
        """(n, 2) measured (a, D): the actual shape, the angle quantised by the encoder."""
        r = self.bench.actual_shape(np.asarray(t_clock, dtype=float))[:, [0, 2]]
        cpr = self.bench.sensor.servo_counts_per_rev
        if cpr:
            q = 2 * np.pi / cpr
            r[:, 0] = np.round(r[:, 0] / q) * q
        return r

    def close(self) -> None:
        pass


class SimLoadCell(LoadCell):
    """The simulated sensor read in-process on the bench's clock (no network)."""

    def __init__(self, bench: SimBench, latency_s: float = 0.0005) -> None:
        super().__init__()
        self.bench = bench
        self.clock = bench.clock
        self.sample_rate_hz = bench.rate_hz
        self.latency_s = latency_s
        self._k = None
        self._k_first = None

    def describe(self) -> dict[str, Any]:
        d = self.bench.describe()
        d["address"] = "sim://in-process"
        return d

    def start(self) -> None:
        self._k = int(math.floor(self.clock.now() * self.sample_rate_hz)) + 1
        self._k_first = self._k
        self._last_rx = time.monotonic()

    def stop(self) -> None:
        pass

    def close(self) -> None:
        pass

    def _poll(self, timeout: float) -> FTBlock:
        if self._k is None:
            self.start()
        # virtual time: hand out 0.1 s at a time (a real sensor would have streamed them)
        self.clock.sleep(max(timeout, 1.0 / self.sample_rate_hz))
        k_now = int(math.floor(self.clock.now() * self.sample_rate_hz))
        n = max(k_now - self._k + 1, 0)
        if n == 0:
            return FTBlock.empty()
        k = np.arange(self._k, self._k + n)
        ft = self.bench.ft(self._k, n)
        self._k += n
        self.stats.received += n
        t_host = k / self.sample_rate_hz + self.latency_s
        t_sensor = (k - self._k_first) / self.sample_rate_hz
        z = np.zeros(n, dtype=np.int64)
        return FTBlock(t_host, t_sensor, k - self._k_first, k, z, np.full(n, FLAG_OK), ft)
