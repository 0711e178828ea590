"""`amoebot sim`, `amoebot pilot`, `amoebot mission`, `amoebot log` (issue 6).

Units on the command line: s, m, rad; probabilities in 0..1; tank W,H in m.
"""

from __future__ import annotations

import sys

import click

from amoebot.shared.clikit import robot_address, robot_from_context
from amoebot.shared.errors import AmoebotError


class UsageError(AmoebotError):
    """A command-line combination that cannot work."""


def fault_options(f):
    opts = [
        click.option("--loss", type=float, default=0.0, show_default=True,
                     help="Datagram loss probability (each direction)."),
        click.option("--delay", "delay_s", type=float, default=0.0, show_default=True,
                     help="One-way datagram delay (s)."),
        click.option("--jitter", "jitter_s", type=float, default=0.0, show_default=True,
                     help="Extra uniform delay 0..jitter (s)."),
        click.option("--reorder", type=float, default=0.0, show_default=True,
                     help="Probability a datagram is held back 150 ms (reordering)."),
        click.option("--duplicate", type=float, default=0.0, show_default=True,
                     help="Probability a datagram is delivered twice."),
        click.option("--servo-dead", type=click.Choice(["left", "right"]), default=None,
                     help="A servo that stops answering ..."),
        click.option("--servo-dead-at", type=float, default=0.0, show_default=True,
                     help="... from this simulated time on (s)."),
        click.option("--brownout-at", type=float, default=None,
                     help="Brown-out at this simulated time (s): motors limp, board resets."),
        click.option("--brownout-s", type=float, default=0.5, show_default=True,
                     help="Brown-out duration (s)."),
        click.option("--seed", type=int, default=0, show_default=True,
                     help="Seed of every random fault (same seed, same run)."),
        click.option("--tank", "tank", default="3,2", show_default=True,
                     help="Tank size W,H (m); the robot starts in its centre."),
        click.option("--start", "start", default=None,
                     help="Start pose x,y,theta (m, m, rad) in the tank frame."),
        click.option("--truth-out", type=click.Path(dir_okay=False), default=None,
                     help="Write the ground-truth pose/shape CSV (truth log v1)."),
        click.option("--physics", type=click.Choice(["table", "exact"]), default="table",
                     show_default=True,
                     help="Swimming dynamics: tabulated Jacobians (fast) or the model's "
                          "exact RK4 stepper (about 3x real time)."),
    ]
    for o in reversed(opts):
        f = o(f)
    return f


def _positive(value: float | None, name: str) -> float | None:
    if value is not None and not value > 0:
        raise UsageError(f"{name} must be a positive time in s, got {value}")
    return value


def _make_emulator(robot, kw: dict, record: bool = False):
    from amoebot.host.emulator import Emulator, RobotFaults
    from amoebot.host.faults import FaultSpec
    from amoebot.host.tank import parse_tank

    tank = parse_tank(kw["tank"])
    g0 = None
    if kw.get("start"):
        try:
            g0 = [float(v) for v in kw["start"].split(",")]
            assert len(g0) == 3
        except (ValueError, AssertionError):
            raise UsageError(f"--start must be x,y,theta (m, m, rad), got {kw['start']!r}"
                             ) from None
    spec = FaultSpec(loss=kw["loss"], delay_s=kw["delay_s"], jitter_s=kw["jitter_s"],
                     reorder=kw["reorder"], duplicate=kw["duplicate"], seed=kw["seed"])
    rf = RobotFaults(servo_dead=kw["servo_dead"], servo_dead_at_s=kw["servo_dead_at"],
                     brownout_at_s=kw["brownout_at"], brownout_s=kw["brownout_s"])
    return Emulator(robot, tank, g0, seed=kw["seed"], faults=spec, robot_faults=rf,
                    truth_out=kw["truth_out"], record=record, physics=kw["physics"])


def _sigterm_as_interrupt() -> None:
    """`kill PID` stops like Ctrl-C: logs closed, session released, summary printed."""
    import signal

    def handler(signum, frame):
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, handler)


# ------------------------------------------------------------------------------- sim
@click.command()
@fault_options
@click.option("--udp-port", type=int, default=None,
              help="v2 UDP port on 127.0.0.1 (default: protocol.toml transport.udp_port).")
@click.option("--legacy-port", type=int, default=80, show_default=True,
              help="Legacy TCP port on 127.0.0.1 (falls back to 8080/8000/any if denied).")
@click.option("--speed", type=float, default=1.0, show_default=True,
              help="Simulated seconds per real second; 0 = as fast as possible.")
@click.option("--duration", type=float, default=None, help="Stop after this simulated time (s).")
def sim(udp_port, legacy_port, speed, duration, **kw) -> None:
    """The emulated robot on 127.0.0.1: firmware core + actuators + swimming + tank."""
    from amoebot.host.server import RealtimeServer

    robot = robot_from_context()
    emu = _make_emulator(robot, kw)
    srv = RealtimeServer(emu, udp_port=udp_port, legacy_port=legacy_port, speed=speed,
                         say=lambda m: click.echo(m, err=True))
    click.echo(f"emulated AmoeBot: v2 UDP 127.0.0.1:{srv.udp_port}, legacy TCP "
               f"127.0.0.1:{srv.legacy_port}, tank {emu.tank.W:g} x {emu.tank.H:g} m, "
               f"{'as fast as possible' if speed <= 0 else f'{speed:g}x real time'}"
               + (f", truth log {kw['truth_out']}" if kw["truth_out"] else ""), err=True)
    _sigterm_as_interrupt()
    try:
        srv.run(duration)
    except KeyboardInterrupt:
        pass
    finally:
        srv.stop()
        x, y, th = emu.pose
        click.echo(f"stopped at t = {emu.t:.2f} s: x {x:.3f} m, y {y:.3f} m, theta {th:.3f} rad"
                   f", {emu.contacts} wall contact(s)", err=True)


# ----------------------------------------------------------------------------- pilot
@click.command()
@click.option("--sim", "use_sim", is_flag=True, help="Start the emulated robot and pilot it.")
@click.option("--robot", "robot_addr", default=None,
              help="Robot address (e.g. 192.168.4.1) or host:port.")
@click.option("--gaits", "gaits_path", type=click.Path(exists=True, dir_okay=False),
              default=None, help="Gait library (default: the one shipped with the package).")
@click.option("--log", "log_path", type=click.Path(dir_okay=False), default=None,
              help="Pilot log (JSON Lines; default amoebot-logs/pilot-<time>.jsonl).")
@click.option("--input", "input_kind", type=click.Choice(["auto", "keyboard", "gamepad",
                                                           "script"]),
              default="auto", show_default=True, help="Input source.")
@click.option("--script", "script_path", type=click.Path(exists=True, dir_okay=False),
              default=None, help="Timed joystick commands CSV t,forward,rotation (s, 1, 1).")
@click.option("--duration", type=float, default=None, help="Stop after this time (s).")
@click.option("--take-over", is_flag=True, help="Take the robot over from another pilot.")
@click.option("--headless", is_flag=True, help="No screen: one status line per second.")
@click.option("--sync-every", "sync_every", type=float, default=None,
              help="Flash the LED sync pattern every this many seconds (video sync).")
@fault_options
def pilot(use_sim, robot_addr, gaits_path, log_path, input_kind, script_path, duration,
          take_over, headless, sync_every, **kw) -> None:
    """Pilot the robot (or `--sim`, the emulated one) with a gamepad, keys or a script."""
    from amoebot.host.clock import RealClock
    from amoebot.host.console import TerminalKeys
    from amoebot.host.inputs import GamepadSource, KeyboardSource, MuxSource, ScriptSource
    from amoebot.host.link import RobotLink, UdpTransport
    from amoebot.host.pilot import PilotLoop
    from amoebot.host.session import console_loop, default_log_path
    from amoebot.shared import protocol as proto
    from amoebot.shared.gaits.library import load_library
    from amoebot.shared.pilot_log import PilotLogWriter

    robot = robot_from_context()
    if use_sim == bool(robot_addr):
        raise UsageError("choose one of --sim (the emulated robot) or --robot ADDRESS")
    if input_kind == "script" and not script_path:
        raise UsageError("--input script needs --script FILE (t,forward,rotation)")
    lib = load_library(gaits_path)
    port = proto.UDP_PORT
    srv = None
    if use_sim:
        from amoebot.host.server import RealtimeServer

        emu = _make_emulator(robot, kw)
        try:
            srv = RealtimeServer(emu, udp_port=port, legacy_port=None, speed=1.0,
                                 say=lambda m: None)
        except AmoebotError:   # the default port is taken (another emulator): any port
            srv = RealtimeServer(emu, udp_port=0, legacy_port=None, speed=1.0,
                                 say=lambda m: None)
        srv.start()
        host, port = "127.0.0.1", srv.udp_port
    else:
        host, port = robot_address(robot_addr)
    log_path = log_path or default_log_path()
    clock = RealClock()
    log = PilotLogWriter(log_path, robot=robot.source,
                         gaits=str(lib.path), clock=clock.now)
    keyboard = KeyboardSource()
    if script_path:
        source = ScriptSource.from_file(script_path)
    elif input_kind == "keyboard":
        source = keyboard
    elif input_kind == "gamepad":
        source = GamepadSource()
    else:
        source = MuxSource(keyboard, GamepadSource())
    link = RobotLink(UdpTransport(host, port), clock.now, log=log)
    loop = PilotLoop(link, lib, robot, source, log, clock, takeover=take_over)
    loop.sync_every_s = _positive(sync_every, "--sync-every")
    if isinstance(source, ScriptSource) and duration is None:
        duration = source.end_s + 1.0
    keys = TerminalKeys()
    _sigterm_as_interrupt()
    headless = headless or not (sys.stdout.isatty() and keys.ok)
    try:
        if headless:
            _headless(loop, duration, srv)
        else:
            console_loop(loop, robot, keyboard, keys, log_path, duration,
                         sim_pose=(lambda: srv.emu.pose) if srv else None)
    except KeyboardInterrupt:
        pass
    finally:
        loop.shutdown()
        source.close()
        log.close()
        if srv is not None:
            srv.stop()
        click.echo(f"pilot log: {log_path}", err=True)
    if link.state in ("refused_busy", "taken_over"):
        raise UsageError(f"session {link.state.replace('_', ' ')}: another pilot has the robot; "
                         "run with --take-over to take it")


def _headless(loop, duration, srv) -> None:
    t0 = loop.clock.now()
    last = -1.0
    while True:
        tick = loop.wait_polling()
        st = loop.step(tick)
        if tick.now - last >= 1.0:
            last = tick.now
            age = loop.link.stats.telemetry_age(tick.now)
            pose = f" pose {srv.emu.pose.round(3).tolist()}" if srv else ""
            click.echo(f"t {tick.now - t0:6.1f} s  gait {st.gait:<20} session {st.session}"
                       f"  telemetry age {'-' if age is None else f'{age:.2f} s'}{pose}")
        if duration is not None and tick.now - t0 >= duration:
            return
        if loop.link.state in ("refused_busy", "taken_over"):
            return


# --------------------------------------------------------------------------- mission
@click.command()
@click.argument("kind", type=click.Choice(["waypoints", "figure-eight"]))
@click.option("--sim", "use_sim", is_flag=True, help="Fly the emulated robot.")
@click.option("--robot", "robot_addr", default=None,
              help="Fly a real robot at this address (host or host:port) ...")
@click.option("--pose-udp", "pose_port", type=int, default=None,
              help="... with its pose from a live feed on UDP 127.0.0.1:PORT "
                   "(JSON {x,y,theta} or 'x,y,theta' per datagram; m, m, rad).")
@click.option("--take-over", is_flag=True, help="Take the robot over from another pilot.")
@click.option("--gaits", "gaits_path", type=click.Path(exists=True, dir_okay=False),
              default=None, help="Gait library (default: the shipped one).")
@click.option("--log", "log_path", type=click.Path(dir_okay=False), default=None,
              help="Pilot log (default amoebot-logs/mission-<time>.jsonl).")
@click.option("--plot", "plot_path", type=click.Path(dir_okay=False), default=None,
              help="Path plot coloured by gait (PNG/PDF; default next to the log).")
@click.option("--timeout", type=float, default=1800.0, show_default=True,
              help="Give up after this simulated time (s).")
@click.option("--scale", type=float, default=1.0, show_default=True,
              help="Scale the course about the tank centre (smaller = quicker).")
@click.option("--sync-every", "sync_every", type=float, default=None,
              help="Flash the LED sync pattern every this many seconds (video sync).")
@fault_options
def mission(kind, use_sim, robot_addr, pose_port, take_over, gaits_path, log_path, plot_path,
            timeout, scale, sync_every, **kw) -> None:
    """Scripted thesis experiments (waypoints, figure-eight) with a closed-loop pilot."""
    from amoebot.host.mission import run_mission
    from amoebot.host.session import default_log_path

    robot = robot_from_context()
    if use_sim == bool(robot_addr):
        raise UsageError("choose one of --sim (the emulated robot) or --robot ADDRESS")
    if robot_addr and pose_port is None:
        raise UsageError("a mission on a real robot needs its pose: --pose-udp PORT")
    sync_every = _positive(sync_every, "--sync-every")
    log_path = log_path or default_log_path("mission")
    plot_path = plot_path or log_path.rsplit(".", 1)[0] + ".png"
    if use_sim:
        emu = _make_emulator(robot, kw)
        res = run_mission(kind, emu, robot, gaits_path, log_path, timeout_s=timeout,
                          scale=scale, plot_path=plot_path, progress=True,
                          sync_every_s=sync_every)
    else:
        from amoebot.host.mission import run_mission_live
        from amoebot.host.posefeed import PoseFeed
        from amoebot.host.tank import parse_tank

        host, port = robot_address(robot_addr)
        feed = PoseFeed(pose_port)
        _sigterm_as_interrupt()
        try:
            res = run_mission_live(kind, robot, host, port, feed, parse_tank(kw["tank"]),
                                   gaits_path, log_path, timeout_s=timeout, scale=scale,
                                   plot_path=plot_path, progress=True,
                                   sync_every_s=sync_every, takeover=take_over)
        finally:
            feed.close()
    click.echo(res.report())
    if not res.completed:
        sys.exit(2)


# ------------------------------------------------------------------------------- log
@click.group()
def log() -> None:
    """Pilot logs: export, summary."""


@log.command("export")
@click.argument("path", type=click.Path(exists=True, dir_okay=False))
@click.option("--mat", "as_mat", is_flag=True, required=True, help="MATLAB .mat (v5).")
@click.option("-o", "--out", "out_path", type=click.Path(dir_okay=False), default=None,
              help="Output file (default: PATH with .mat).")
def export(path, as_mat, out_path) -> None:
    """Export a pilot log (JSON Lines) for MATLAB: one struct per record type."""
    from amoebot.shared.pilot_log import export_mat

    out = out_path or path.rsplit(".", 1)[0] + ".mat"
    click.echo(export_mat(path, out))


@log.command("show")
@click.argument("path", type=click.Path(exists=True, dir_okay=False))
def show(path) -> None:
    """Summary of a pilot log: duration, records by type, gaits used, faults."""
    from collections import Counter

    from amoebot.shared.pilot_log import read_pilot_log

    lg = read_pilot_log(path)
    counts = Counter(r["type"] for r in lg.records)
    t_end = lg.records[-1]["t"] if lg.records else 0.0
    click.echo(f"{path}: {t_end:.1f} s, " + ", ".join(f"{n} {k}" for k, n in
                                                      sorted(counts.items()))
               + (" (last line truncated)" if lg.truncated else ""))
    gaits = lg.gait["gait"]
    if gaits:
        click.echo("gaits: " + " -> ".join(gaits[:20]) + (" ..." if len(gaits) > 20 else ""))
    for t, w in zip(lg.fault["t"], lg.fault["what"], strict=True):
        click.echo(f"fault at {t:.2f} s: {w}")
