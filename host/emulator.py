"""The emulated robot: the firmware core (C++, through `amoebot.firmware.sitl`) in lock-step
with the actuator plant, the free-swimming dynamics and the tank.

Units: s (simulated time), robot clock in µs inside the core, shapes (rad, rad, m),
pose (m, m, rad) in the tank frame, V.

One simulated clock drives everything (PITFALLS.md, SITL practice): each control period
(10 ms, protocol.toml timing.control_period_s) the emulator delivers the datagrams whose
arrival time has come, gives the core the servo positions and battery, advances the core
to the end of the period, turns its outputs (servo goal counts, actuator command, torque)
into plant goals through the robot description's calibration, steps the plant and the
swimmer, resolves wall contact and writes one truth-log row. Nothing reads the wall clock,
so a run is identical at any speed-up; `RealtimeServer` (host/server.py) just paces it.

Datagram faults live in per-peer `VirtualNetwork`s (seeded, in simulated time), so the same
code path serves the in-process pilot (missions, tests) and real UDP clients. Robot faults:
a servo that stops answering at a time, and a brown-out (motor rail sags, the board resets).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from amoebot.firmware.sitl import PORT_LEGACY, PORT_UDP
from amoebot.host.faults import FaultSpec, VirtualNetwork
from amoebot.host.plant import ActuatorPlant, Battery
from amoebot.host.swimmer import ExactSwimmer, FreeSwimmer, JacobianTable
from amoebot.host.tank import Tank
from amoebot.shared import protocol as proto
from amoebot.shared.errors import AmoebotError
from amoebot.shared.hydro import AmoebotModel
from amoebot.shared.robot import Robot
from amoebot.shared.truth_log import TruthLogWriter


class EmulatorError(AmoebotError):
    """The emulated robot cannot start (firmware binding missing, bad option)."""


def load_core():
    """The firmware core binding (never a Python re-implementation of it)."""
    try:
        from amoebot.firmware.sitl import FirmwareCore
    except ImportError as exc:
        raise EmulatorError(
            f"the firmware core binding amoebot.firmware.sitl is not available ({exc}); "
            "reinstall with `python3 -m pip install .` so that it is built"
        ) from None
    return FirmwareCore


@dataclass
class RobotFaults:
    servo_dead: str | None = None        # "left" or "right"
    servo_dead_at_s: float = 0.0
    brownout_at_s: float | None = None
    brownout_s: float = 0.5

    def __post_init__(self) -> None:
        if self.servo_dead not in (None, "left", "right"):
            raise EmulatorError(f"--servo-dead must be left or right, got {self.servo_dead!r}")
        if self.brownout_s <= 0:
            raise EmulatorError(f"brown-out duration must be > 0 s, got {self.brownout_s}")


@dataclass
class StepRecord:
    """Per-step history the tests read (kept when `record=True`)."""

    t: list[float] = field(default_factory=list)
    source_seq: list[int] = field(default_factory=list)
    flags: list[tuple[str, ...]] = field(default_factory=list)
    shape: list[np.ndarray] = field(default_factory=list)
    target: list[np.ndarray] = field(default_factory=list)
    pose: list[np.ndarray] = field(default_factory=list)
    contact: list[bool] = field(default_factory=list)


class Emulator:
    def __init__(self, robot: Robot, tank_m: tuple[float, float] = (3.0, 2.0),
                 g0: np.ndarray | None = None, *, seed: int = 0,
                 faults: FaultSpec | None = None, robot_faults: RobotFaults | None = None,
                 truth_out: str | None = None, coeffs_model: str = "mass_quadratic",
                 record: bool = False, table: JacobianTable | None = None,
                 physics: str = "table") -> None:
        timing = proto.spec()["timing"]
        self.dt = float(timing["control_period_s"])
        self.robot = robot
        self.tank = Tank(robot, tank_m)
        g0 = self.tank.centre() if g0 is None else np.asarray(g0, dtype=float)
        self.tank.check_inside(g0)
        self.seed = seed
        self.faults = faults or FaultSpec(seed=seed)
        self.robot_faults = robot_faults or RobotFaults()
        self.t = 0.0
        self._Core = load_core()
        self.core = self._Core(t0=0.0)
        self.core.set_ap_up(True)
        self.boots = 1
        self.plant = ActuatorPlant(robot)
        self.battery = Battery()
        model = table.model if table is not None else AmoebotModel(robot,
                                                                    robot.coeffs(coeffs_model))
        if physics == "table":
            self.swimmer = FreeSwimmer(model, g0, table)
        elif physics == "exact":
            self.swimmer = ExactSwimmer(model, g0)
        else:
            raise EmulatorError(f"--physics must be table or exact, got {physics!r}")
        self.contact = False
        self.contacts = 0
        self.nets: dict[int, VirtualNetwork] = {}
        self.legacy_out: list[bytes] = []            # bytes for the legacy TCP client
        self.on_legacy: Callable[[bytes], None] | None = None
        self.led = False
        self.record = StepRecord() if record else None
        self.truth = TruthLogWriter(truth_out, tank_m) if truth_out else None
        self._truth_rows: list[tuple] = []
        self.outputs = self.core.outputs()
        self._brownout_active = False

    # -- network ------------------------------------------------------------------------
    def network(self, peer: int) -> VirtualNetwork:
        """The (faulty) datagram network between this robot and client `peer` (an id)."""
        if peer not in self.nets:
            spec = self.faults
            up = FaultSpec(**{**spec.__dict__, "seed": spec.seed * 1000 + 2 * peer})
            down = FaultSpec(**{**spec.__dict__, "seed": spec.seed * 1000 + 2 * peer + 1})
            self.nets[peer] = VirtualNetwork(up, down)
        return self.nets[peer]

    def deliver_legacy(self, data: bytes) -> None:
        """A chunk of the legacy TCP stream, delivered now (TCP: no datagram faults)."""
        if not self._brownout_active:
            self.core.deliver(PORT_LEGACY, bytes(data), self.t, 0)
            self._drain()

    def _drain(self) -> None:
        for kind, peer, data in self.core.outgoing():
            if kind == PORT_UDP:
                if peer in self.nets:
                    self.nets[peer].send("down", data, self.t)
            else:
                if self.on_legacy is not None:
                    self.on_legacy(data)
                else:
                    self.legacy_out.append(data)

    def _deliver_due(self) -> None:
        for peer, net in self.nets.items():
            for data in net.receive("up", self.t):
                if self._brownout_active:
                    continue   # the board is off: the datagram is lost
                self.core.deliver(PORT_UDP, data, self.t, peer)
        # replies go out with the tick's own drain in step(), at the same time and order

    # -- faults -------------------------------------------------------------------------
    def _apply_faults(self) -> None:
        rf = self.robot_faults
        if rf.servo_dead is not None and self.t >= rf.servo_dead_at_s:
            self.plant.servo_alive[0 if rf.servo_dead == "left" else 1] = False
        if rf.brownout_at_s is not None:
            on = rf.brownout_at_s <= self.t < rf.brownout_at_s + rf.brownout_s
            if on and not self._brownout_active:
                self._brownout_active = True
                self.plant.powered = False
                self.battery.brownout = True
            elif not on and self._brownout_active:
                # Power is back: the board reboots (fresh core state, same time base).
                self._brownout_active = False
                self.plant.powered = True
                self.battery.brownout = False
                self.core = self._Core(t0=self.t)
                self.core.set_ap_up(True)
                self.boots += 1

    # -- stepping -----------------------------------------------------------------------
    def step(self) -> None:
        """One control period of the whole robot."""
        self._apply_faults()
        self._deliver_due()
        p = self.plant
        cal_l, cal_r = self.robot.servo_left, self.robot.servo_right
        alive = p.servo_alive & p.powered
        v_bat = self.battery.voltage(self.t, p.rdot, p.vmax)
        t_next = self.t + self.dt
        if not self._brownout_active:
            self.core.set_measured(
                round(cal_l.zero_counts + cal_l.direction * float(p.r[0]) * cal_l.counts_per_rad),
                round(cal_r.zero_counts + cal_r.direction * float(p.r[1]) * cal_r.counts_per_rad),
                bool(alive[0]), bool(alive[1]), float(v_bat))
            self.core.advance_to(t_next)
            self._drain()
            out = self.core.outputs()
            self.outputs = out
            p.torque = bool(out.torque_on)
            # counts -> rad and command -> m through the description's calibration
            cal_a = self.robot.actuator
            p.set_goal(np.array([
                (out.left_goal_counts - cal_l.zero_counts) / (cal_l.direction
                                                              * cal_l.counts_per_rad),
                (out.right_goal_counts - cal_r.zero_counts) / (cal_r.direction
                                                               * cal_r.counts_per_rad),
                cal_a.D_zero_m + out.actuator_command / cal_a.command_max * cal_a.stroke_m]))
            self.led = bool(self.core.led())
        else:
            self.led = False
        ps = p.step(self.dt)
        sw = self.swimmer
        sw.step(self.dt, ps.r, ps.rdot)
        g, v, contact = self.tank.resolve(sw.g, sw.world_velocity())
        if contact.any:
            sw.g = g
            sw.apply_world_velocity(v, ps.r, ps.rdot)
            if not self.contact:
                self.contacts += 1
        self.contact = contact.any
        self.t = t_next
        if self.truth is not None:
            self._truth_rows.append((self.t, *sw.g, *ps.r, int(self.led)))
            if len(self._truth_rows) >= 10:
                self.flush_truth()
        if self.record is not None:
            rec = self.record
            rec.t.append(self.t)
            rec.source_seq.append(int(self.outputs.source_seq))
            rec.flags.append(self.outputs.flags)
            rec.shape.append(ps.r.copy())
            rec.target.append(np.array(self.outputs.commanded, dtype=float))
            rec.pose.append(sw.g.copy())
            rec.contact.append(contact.any)

    def advance(self, t_target: float) -> None:
        """Step until the simulated time reaches t_target (s)."""
        while self.t + 0.5 * self.dt <= t_target:
            self.step()

    @property
    def pose(self) -> np.ndarray:
        return self.swimmer.g.copy()

    @property
    def shape(self) -> np.ndarray:
        return self.plant.r.copy()

    def flush_truth(self) -> None:
        if self.truth is not None and self._truth_rows:
            a = np.array(self._truth_rows)
            self.truth.write(a[:, 0], a[:, 1:4], a[:, 4:7], a[:, 7])
            self._truth_rows = []

    def close(self) -> None:
        self.flush_truth()
        if self.truth is not None:
            self.truth.close()
