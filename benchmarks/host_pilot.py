"""Benchmarks of the pilot and the emulated robot (issue 6). Prints figures; asserts nothing.

    python3 benchmarks/host_pilot.py

1. window computation time (p50/p99; goal p99 < 2 ms): WindowPlanner.next_window, every
   gait, from random shapes;
2. send-time jitter at 10 Hz (p99; goal < 5 ms): the deadline scheduler on the real clock
   sending a window datagram to a loopback socket, 300 ticks;
3. end-to-end latency from a joystick change to the emulated fins moving (goal < 150 ms):
   real-time emulator (UDP on 127.0.0.1) + pilot loop, keyboard changes every 2 s;
4. emulator speed in lock-step mode (goal >= 20x real time): 60 s of piloted swimming,
   wall-clock and CPU-time figures (the CPU figure is what an idle machine would see).
"""

from __future__ import annotations

import socket
import threading
import time

import numpy as np

from amoebot.host.clock import DeadlineScheduler, RealClock
from amoebot.host.emulator import Emulator
from amoebot.host.inputs import KeyboardSource
from amoebot.host.link import RobotLink, UdpTransport
from amoebot.host.pilot import PilotLoop
from amoebot.host.server import RealtimeServer
from amoebot.host.session import LockstepSim
from amoebot.host.window import WindowPlanner
from amoebot.shared import protocol as proto
from amoebot.shared.gaits.library import load_library
from amoebot.shared.robot import load_robot


def window_time(robot, lib) -> None:
    wp = WindowPlanner(lib, robot)
    rng = np.random.default_rng(0)
    names = [n for n in lib.names]
    comp, enc = [], []
    for k in range(3000):
        r0 = robot.r_min + rng.random(3) * (robot.r_max - robot.r_min)
        wp.reset()
        t = time.perf_counter()
        p = wp.next_window(names[k % len(names)], 0.0, r0, None)
        t1 = time.perf_counter()
        proto.encode(proto.Window(p.start, p.period, p.shapes), session=1, seq=k + 1)
        comp.append(t1 - t)
        enc.append(time.perf_counter() - t1)
    for what, ts in (("window computation", comp), ("window encoding (protocol codec)", enc)):
        ts = np.array(ts) * 1e3
        print(f"{what} ({wp.points} points): p50 {np.percentile(ts, 50):.3f} ms, "
              f"p99 {np.percentile(ts, 99):.3f} ms (goal for the computation: p99 < 2 ms)")


def send_jitter() -> None:
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    tx = UdpTransport("127.0.0.1", rx.getsockname()[1])
    clock = RealClock()
    s = DeadlineScheduler(0.1, clock)
    pkt = proto.encode(proto.Window(0.0, 0.01, np.full((30, 3), 0.2)), session=1, seq=1)
    sent = []
    for _ in range(300):
        tick = s.wait()
        tx.send(pkt)
        sent.append(clock.now() - tick.deadline)
    j = np.array(sent) * 1e3
    print(f"send-time jitter at 10 Hz (300 ticks): p50 {np.percentile(j, 50):.3f} ms, "
          f"p99 {np.percentile(j, 99):.3f} ms, max {j.max():.3f} ms (goal p99 < 5 ms)")
    rx.close()
    tx.close()


def latency(robot, lib) -> None:
    emu = Emulator(robot, (3.0, 2.0), record=True)
    srv = RealtimeServer(emu, udp_port=0, legacy_port=None, speed=1.0, say=lambda m: None)
    srv.start()
    clock = RealClock()
    kb = KeyboardSource()
    link = RobotLink(UdpTransport("127.0.0.1", srv.udp_port), clock.now)
    loop = PilotLoop(link, lib, robot, kb, None, clock)
    changes: list[tuple[float, float]] = []   # (host time of the key, emulator time then)
    stop = threading.Event()

    def presser() -> None:
        keys = ["w", "s", "d", "s", "x", "s", "a", "s"] * 2
        time.sleep(3.0)
        for k in keys:
            if stop.is_set():
                return
            kb.key(k)
            with srv.lock:
                changes.append((clock.now(), emu.t))
            time.sleep(2.0)

    th = threading.Thread(target=presser, daemon=True)
    th.start()
    loop.run(until=3.0 + 2.0 * 16 + 1.0)
    stop.set()
    srv.stop()
    rec = emu.record
    t = np.array(rec.t)
    target = np.array(rec.target)
    lat = []
    for _, t_emu in changes:
        i0 = int(np.searchsorted(t, t_emu))
        if i0 + 2 >= len(t):
            continue
        # fins "move" when the commanded setpoint departs from the path it was on
        # (linear extrapolation of the last 50 ms) by more than 2 mrad / 0.05 mm
        base = target[i0]
        vel = (target[i0] - target[max(i0 - 5, 0)]) / max(t[i0] - t[max(i0 - 5, 0)], 1e-9)
        for i in range(i0 + 1, min(i0 + 100, len(t))):
            pred = base + vel * (t[i] - t[i0])
            if np.any(np.abs(target[i] - pred) > [2e-3, 2e-3, 5e-5]):
                lat.append(t[i] - t_emu)
                break
    lat = np.array(lat) * 1e3
    if lat.size:
        print(f"joystick change -> emulated fins move ({lat.size} changes): p50 "
              f"{np.percentile(lat, 50):.0f} ms, max {lat.max():.0f} ms (goal < 150 ms)")
    else:
        print("joystick -> fins latency: no change detected")


def emulator_speed(robot, lib) -> None:
    emu = Emulator(robot, (3.0, 2.0))
    sim = LockstepSim(emu)
    kb = KeyboardSource()
    kb.key("w")
    loop = PilotLoop(sim.link(), lib, robot, kb, None, sim.clock)
    w0, c0 = time.perf_counter(), time.process_time()
    loop.run(until=60.0)
    w, c = time.perf_counter() - w0, time.process_time() - c0
    print(f"emulator in lock-step with the pilot: {60 / w:.1f}x real time (wall), "
          f"{60 / c:.1f}x per CPU second (goal >= 20x)")


def main() -> None:
    robot = load_robot()
    lib = load_library()
    window_time(robot, lib)
    send_jitter()
    latency(robot, lib)
    emulator_speed(robot, lib)


if __name__ == "__main__":
    main()
