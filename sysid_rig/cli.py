"""`amoebot rig`: record, plan, fit and plot rig sessions; simulate the load cell; legacy files."""

from __future__ import annotations

import json
import math
import signal as _signal
import threading
import time
from pathlib import Path

import click
import numpy as np
from rich.console import Console
from rich.table import Table

from amoebot.shared.clikit import robot_address, robot_from_context
from amoebot.shared.errors import AmoebotError
from amoebot.shared.robot import COEFF_NAMES, COEFF_UNITS, Coefficients
from amoebot.sysid_rig.geometry import CHANNELS, RigGeometry

console = Console()


def _coeffs(path: str | None, robot) -> Coefficients:
    if path is None:
        return robot.coeffs("mass_quadratic")
    from amoebot.shared.coeffs_file import read_coefficients

    return read_coefficients(path)[0]


def _pair(text: str | None, what: str) -> tuple[float, float] | None:
    if text is None:
        return None
    try:
        a, b = (float(v) for v in text.split(","))
    except ValueError:
        raise click.BadParameter(f"{what} must be two numbers 'A,B', got {text!r}") from None
    return a, b


def _geometry(fin_root: str | None, thrust_axis: str, lateral_axis: str, flip_thrust: bool,
              flip_lateral: bool) -> RigGeometry:
    root = _pair(fin_root, "--fin-root") or (0.0, 0.0)
    return RigGeometry(fin_root_m=root, thrust_axis=thrust_axis, lateral_axis=lateral_axis,
                       thrust_sign=-1 if flip_thrust else 1,
                       lateral_sign=-1 if flip_lateral else 1)


@click.group()
def rig() -> None:
    """System-identification rig: load cells, trials, observability, coefficient fitting."""


_axis = click.Choice(CHANNELS)


def _mount_options(f):
    f = click.option("--fin-root", default=None, metavar="X,Y",
                     help="Fin front connection relative to the load cell centre, m.")(f)
    f = click.option("--thrust-axis", type=_axis, default="Fx", show_default=True,
                     help="Load-cell channel along the spine (thrust).")(f)
    f = click.option("--lateral-axis", type=_axis, default="Fy", show_default=True,
                     help="Load-cell channel across the spine (lateral).")(f)
    f = click.option("--flip-thrust", is_flag=True, help="The thrust channel reads negative.")(f)
    f = click.option("--flip-lateral", is_flag=True,
                     help="The lateral channel reads negative.")(f)
    return f


@rig.command("sim-loadcell")
@click.option("--port", type=int, default=49152, show_default=True, help="UDP port (RDT).")
@click.option("--host", default="127.0.0.1", show_default=True,
              help="Address to bind (loopback only by default).")
@click.option("--coeffs", "coeffs_file", type=click.Path(exists=True, dir_okay=False),
              help="True coefficients (coefficients file; default: thesis values).")
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--primitive", type=click.Path(exists=True, dir_okay=False),
              help="Motion the simulated fin repeats (default: the thesis sweep).")
@click.option("--sensor", type=click.Choice(["realistic", "noiseless"]), default="realistic",
              show_default=True)
@click.option("--rate", type=float, default=1000.0, show_default=True, help="Output rate, Hz.")
@click.option("--duration", type=float, default=0.0, help="Stop after this many s (0: never).")
@_mount_options
def sim_loadcell(port, host, coeffs_file, seed, primitive, sensor, rate, duration, fin_root,
                 thrust_axis, lateral_axis, flip_thrust, flip_lateral) -> None:
    """Run the simulated load cell as an ATI Net F/T RDT server (any RDT client can stream).

    The simulated fin repeats the primitive's trials (directions alternating) while the
    server streams its constraint forces with noise, bias, drift and the mount's ring.
    Counts per force and per torque are 1e6 (per N, per N*m).
    """
    from amoebot.sysid_rig.primitives import example_primitive_path, load_primitive
    from amoebot.sysid_rig.rdt_server import RdtServer
    from amoebot.sysid_rig.simrig import SensorModel, SimBench, SimulatedFin, WallClock

    robot = robot_from_context()
    prim = load_primitive(primitive or example_primitive_path())
    geom = _geometry(fin_root, thrust_axis, lateral_axis, flip_thrust, flip_lateral)
    clock = WallClock()
    bench = SimBench(robot, geom, _coeffs(coeffs_file, robot), SensorModel.preset(sensor),
                     clock, rate, seed, r0=prim.start_shape(prim.directions[0]))
    fin = SimulatedFin(bench)
    try:
        server = RdtServer(bench.ft, clock, rate, host=host, port=port)
    except OSError as exc:
        raise AmoebotError(f"cannot bind UDP {host}:{port} ({exc.strerror})") from None
    stop = threading.Event()

    def motion() -> None:
        k = 0
        while not stop.is_set():
            d = prim.directions[k % len(prim.directions)]
            fin.begin(prim, d)
            stop.wait(prim.trial_s + prim.rest_s)
            k += 1

    server.start()
    threading.Thread(target=motion, daemon=True).start()
    console.print(f"simulated Net F/T: RDT on udp://{host}:{server.port}, {rate:g} Hz, "
                  f"cpf = cpt = 1e6; primitive {prim.name}; Ctrl-C stops")
    _signal.signal(_signal.SIGTERM, lambda *a: stop.set())
    t_end = time.monotonic() + duration if duration > 0 else math.inf
    try:
        while not stop.is_set() and time.monotonic() < t_end:
            time.sleep(0.1)
    except KeyboardInterrupt:
        pass
    stop.set()
    server.close()
    console.print(f"sent {server.sent} records")


@rig.command()
@click.option("--primitive", type=click.Path(exists=True, dir_okay=False), required=True,
              help="Motion-primitive file (TOML).")
@click.option("--trials", type=int, default=None,
              help="Trials per direction (default: the primitive's).")
@click.option("--out", type=click.Path(file_okay=False), required=True,
              help="Session directory.")
@click.option("--loadcell", default=None,
              help="netft://HOST[:PORT]?cpf=..&cpt=..&rate=.. or serial:///dev/ttyUSB0?baud=..")
@click.option("--robot", "robot_addr", default=None,
              help="The robot whose fin is on the rig: address (e.g. 192.168.4.1) or "
                   "host:port; it is driven through the pilot's link (protocol v2).")
@click.option("--sim", is_flag=True, help="Simulated rig: fin and load cell (RDT on loopback).")
@click.option("--fast", is_flag=True, help="With --sim: virtual time, in-process, no network.")
@click.option("--coeffs", "coeffs_file", type=click.Path(exists=True, dir_okay=False),
              help="With --sim: the true coefficients (default: thesis values).")
@click.option("--sensor", type=click.Choice(["realistic", "noiseless"]), default="realistic",
              show_default=True, help="With --sim: the simulated sensor.")
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--resume", is_flag=True, help="Continue an interrupted session.")
@_mount_options
def record(primitive, trials, out, loadcell, robot_addr, sim, fast, coeffs_file, sensor, seed,
           resume, fin_root, thrust_axis, lateral_axis, flip_thrust, flip_lateral) -> None:
    """Record a session: every trial of the primitive, load cell and shape, crash-safe."""
    from amoebot.sysid_rig.fit import rig_model
    from amoebot.sysid_rig.loadcell import NetFTLoadCell, open_loadcell
    from amoebot.sysid_rig.primitives import check_feasible, load_primitive
    from amoebot.sysid_rig.rdt_server import RdtServer
    from amoebot.sysid_rig.record import record_session
    from amoebot.sysid_rig.simrig import (
        SensorModel,
        SimBench,
        SimLoadCell,
        SimulatedFin,
        VirtualClock,
        WallClock,
    )

    robot = robot_from_context()
    prim = load_primitive(primitive)
    geom = _geometry(fin_root, thrust_axis, lateral_axis, flip_thrust, flip_lateral)
    if resume:
        from amoebot.sysid_rig.session import read_session_meta

        geom = RigGeometry.from_dict(read_session_meta(out)["rig"], f"{out}/session.json")
    check_feasible(prim, robot, rig_model(robot, geom))
    if trials is not None and trials < 1:
        raise click.BadParameter("--trials must be at least 1")
    if sim and (loadcell or robot_addr):
        raise click.UsageError("--sim simulates the fin and the load cell: drop --loadcell "
                               "and --robot")
    if not sim:
        if not (loadcell and robot_addr):
            raise click.UsageError("a session on the rig needs --loadcell URL and --robot "
                                   "ADDRESS (or --sim for the simulated rig)")
        _signal.signal(_signal.SIGTERM, _raise_interrupt)
        _record_on_robot(out, prim, open_loadcell(loadcell), robot_addr, robot, geom, trials,
                         resume)
        return
    server = None
    if fast:
        clock = VirtualClock()
        bench = SimBench(robot, geom, _coeffs(coeffs_file, robot), SensorModel.preset(sensor),
                         clock, prim.sample_rate_hz, seed, r0=prim.start_shape(prim.directions[0]))
        lc = SimLoadCell(bench)
    else:
        clock = WallClock()
        bench = SimBench(robot, geom, _coeffs(coeffs_file, robot), SensorModel.preset(sensor),
                         clock, prim.sample_rate_hz, seed, r0=prim.start_shape(prim.directions[0]))
        # the simulated sensor as a real RDT server on loopback, read by the Net F/T driver
        server = RdtServer(bench.ft, clock, prim.sample_rate_hz).start()
        lc = NetFTLoadCell("127.0.0.1", server.port, rate_hz=prim.sample_rate_hz)
    _signal.signal(_signal.SIGTERM, _raise_interrupt)
    try:
        meta = record_session(out, prim, lc, SimulatedFin(bench), robot=robot, geometry=geom,
                              clock=clock, trials_per_direction=trials, resume=resume,
                              progress=True,
                              source="amoebot rig record --sim" + (" --fast" if fast else ""))
    finally:
        if server is not None:
            server.close()
    done = sum(1 for e in meta["trials"] if e["status"] == "complete")
    console.print(f"{out}: {done} complete trials")


def _record_on_robot(out, prim, lc, robot_addr, robot, geom, trials, resume) -> None:
    from amoebot.host.link import RobotLink, UdpTransport
    from amoebot.sysid_rig.linkfin import LinkFin
    from amoebot.sysid_rig.record import record_session
    from amoebot.sysid_rig.simrig import WallClock

    host, port = robot_address(robot_addr)
    clock = WallClock()
    fin = LinkFin(RobotLink(UdpTransport(host, port), clock.now), clock, robot,
                  f"{host}:{port}")
    try:
        fin.check(prim)
        fin.start()
        fin.connect()
        meta = record_session(out, prim, lc, fin, robot=robot, geometry=geom, clock=clock,
                              trials_per_direction=trials, resume=resume, progress=True,
                              source=f"amoebot rig record --robot {robot_addr}")
    finally:
        fin.close()
        lc.close()
    done = sum(1 for e in meta["trials"] if e["status"] == "complete")
    console.print(f"{out}: {done} complete trials")


def _raise_interrupt(*_: object) -> None:
    raise KeyboardInterrupt


@rig.command()
@click.option("--primitive", type=click.Path(exists=True, dir_okay=False), required=True)
@click.option("--model", "model_name", type=click.Choice(["linear", "mass-quadratic", "all"]),
              default="mass-quadratic", show_default=True)
@click.option("--free", default=None, help="Comma list of coefficients (overrides --model).")
@click.option("--noise", type=float, default=0.05, show_default=True,
              help="Expected sensor noise per sample, N.")
@click.option("--trials", type=int, default=None, help="Trials per direction (default: file).")
@click.option("--rows", default="thrust,lateral", show_default=True,
              help="Observed channels: thrust, lateral, torque.")
@click.option("--json", "as_json", is_flag=True, help="Print the report as JSON.")
@click.option("--strict", is_flag=True, help="Exit with status 2 if anything is unobservable.")
@_mount_options
def plan(primitive, model_name, free, noise, trials, rows, as_json, strict, fin_root,
         thrust_axis, lateral_axis, flip_thrust, flip_lateral) -> None:
    """Before an experiment: can the planned motion identify the chosen coefficients?"""
    from amoebot.sysid_rig.plan import observability, plan_matrix
    from amoebot.sysid_rig.primitives import load_primitive
    from amoebot.sysid_rig.solve import coeff_name

    robot = robot_from_context()
    prim = load_primitive(primitive)
    geom = _geometry(fin_root, thrust_axis, lateral_axis, flip_thrust, flip_lateral)
    model = model_name.replace("-", "_")
    row_t = _rows(rows)
    R = plan_matrix(robot, prim, geom, row_t, rate_hz=min(prim.sample_rate_hz, 200.0))
    free_t = tuple(coeff_name(n) for n in free.split(",")) if free else None
    ref = robot.coeffs("linear" if model == "linear" else "mass_quadratic")
    # rows at 200 Hz carry the information of the sensor's faster samples: sigma / sqrt(k)
    rate = min(prim.sample_rate_hz, 200.0)
    rep = observability(R, model, ref, noise * math.sqrt(rate / prim.sample_rate_hz),
                        trials or prim.trials_per_direction, row_t, free_t)
    if as_json:
        click.echo(json.dumps(rep.as_dict(), indent=2))
    else:
        t = Table(title=f"{prim.name}: {model} model, rows {', '.join(row_t)} — rank "
                        f"{rep.rank}/{len(rep.free)}, condition number {rep.condition_number:.1f}")
        for c in ("coefficient", "expected std", "rel. std", "VIF", "verdict"):
            t.add_column(c)
        for c in rep.per_coeff:
            unit = COEFF_UNITS[COEFF_NAMES.index(c["name"])]
            verdict = "ok" if not (c["weak"] or c["confounded_with"]) else c["reason"]
            if c["weak"] and c["std"] is None:
                verdict = c["reason"]
            t.add_row(c["name"], "-" if c["std"] is None else f"{c['std']:.3g} {unit}",
                      "-" if c["relative_std"] is None else f"{100 * c['relative_std']:.1f} %",
                      "-" if c["vif"] is None else f"{c['vif']:.1f}", verdict)
        console.print(t)
        for n in rep.null_combinations:
            console.print(f"[yellow]not observable:[/] {n}")
        console.print("[green]all chosen coefficients are observable[/]" if rep.observable else
                      "[red]this motion cannot identify every chosen coefficient[/]")
    if strict and not rep.observable:
        raise SystemExit(2)


def _rows(text: str) -> tuple[str, ...]:
    rows = tuple(r.strip() for r in text.split(",") if r.strip())
    bad = [r for r in rows if r not in ("thrust", "lateral", "torque")]
    if bad or not rows:
        raise click.BadParameter(f"--rows: unknown {bad}; use thrust, lateral, torque")
    return rows


def _servo_tau(text: str) -> float | None:
    if text.strip().lower() == "auto":
        return None
    try:
        return float(text)
    except ValueError:
        raise click.BadParameter(f"--servo-tau wants seconds or auto, got {text!r}") from None


def _fit_options(model_name, free, fix, constraint, rows, cutoff, order, window, lag,
                 direction, bootstrap, shape, servo_tau, mount, seed):
    from amoebot.sysid_rig.fit import FitOptions
    from amoebot.sysid_rig.solve import coeff_name

    fixed = {}
    for item in fix:
        if "=" not in item:
            raise click.BadParameter(f"--fix wants NAME=VALUE (SI), got {item!r}")
        k, v = item.split("=", 1)
        try:
            fixed[coeff_name(k)] = float(v)
        except ValueError:
            raise click.BadParameter(f"--fix {item!r}: value is not a number") from None
    return FitOptions(
        model=model_name.replace("-", "_"),
        free=tuple(coeff_name(n) for n in free.split(",")) if free else None,
        fixed=fixed, constraints=tuple(constraint), rows=_rows(rows), cutoff_hz=cutoff,
        order=order,
        window_s=_pair(window, "--window"), lag_s=lag, direction=direction,
        bootstrap=bootstrap, use_commanded={"auto": None, "commanded": True}.get(shape, False),
        servo_tau_s=_servo_tau(servo_tau), mount=mount, seed=seed,
    )


def _fit_flags(f):
    for opt in reversed([
        click.option("--model", "model_name", type=click.Choice(["linear", "mass-quadratic",
                     "all"]), default="mass-quadratic", show_default=True),
        click.option("--free", default=None, help="Comma list of free coefficients."),
        click.option("--fix", multiple=True, help="NAME=VALUE for a held coefficient (SI)."),
        click.option("--constraint", multiple=True,
                     help="Linear inequality, e.g. '4*m_x <= m_y' (repeatable)."),
        click.option("--rows", default="thrust,lateral", show_default=True),
        click.option("--cutoff", type=float, default=None,
                     help="Low-pass cut-off, Hz (default: min(20, 0.2 fs), below the mount "
                          "resonance)."),
        click.option("--order", type=int, default=4, show_default=True,
                     help="Butterworth order (applied forward and backward)."),
        click.option("--window", default=None, metavar="T0,T1",
                     help="Trial-local time window, s."),
        click.option("--lag", type=float, default=None,
                     help="Force clock minus shape clock, s (default: searched)."),
        click.option("--direction", type=click.Choice(["forward", "reverse"]), default=None),
        click.option("--bootstrap", type=int, default=200, show_default=True),
        click.option("--shape", type=click.Choice(["auto", "measured", "commanded"]),
                     default="auto", show_default=True,
                     help="Shape to fit against; auto: measured, unless the session was "
                          "recorded through the robot link (10 Hz telemetry): commanded."),
        click.option("--servo-tau", default="auto", show_default=True,
                     metavar="SECONDS|auto",
                     help="With the commanded shape: the servo follows it through a "
                          "first-order lag of this time constant (s); auto estimates it "
                          "(with the lag searched; 0 with --lag), 0 means a pure delay."),
        click.option("--mount", type=click.Choice(["model", "cutoff", "off"]),
                     default="model", show_default=True,
                     help="Mount resonance: model it, filter below it, or ignore it."),
        click.option("--seed", type=int, default=0, show_default=True),
    ]):
        f = opt(f)
    return f


@rig.command()
@click.argument("session", type=click.Path(exists=True, file_okay=False))
@click.option("--out", type=click.Path(dir_okay=False), required=True,
              help="Coefficients file to write (JSON).")
@click.option("--plots", type=click.Path(file_okay=False), default=None,
              help="Directory for Fig. 4.6 / 4.7.")
@_fit_flags
def fit(session, out, plots, **kw) -> None:
    """Fit the tape coefficients to a session and write the coefficients file."""
    from rich.progress import Progress

    from amoebot.shared.coeffs_file import write_coefficients
    from amoebot.sysid_rig.fit import fit_session
    from amoebot.sysid_rig.session import read_session

    robot = robot_from_context()
    opts = _fit_options(**kw)
    s = read_session(session)
    for t in s.incomplete:
        console.print(f"[yellow]skipping incomplete trial[/] {t.file.name}")
    with Progress(transient=True) as bar:
        # the lag search computes the regressor of ten trials twice, then of all of them
        task = bar.add_task("regressor", total=len(s.trials) + 2 * min(10, len(s.trials)))
        res = fit_session(s, robot, opts, progress=lambda: bar.advance(task))
    q = dict(res.quality)
    q["fit_model"] = opts.model
    meta = {
        "model": "linear" if opts.model == "linear" else "mass_quadratic",
        "std": res.std, "ci95": res.ci95, "quality": q,
        "session_sha256": s.sha256(), "session": str(Path(session).resolve()),
        "robot": robot.source,
    }
    write_coefficients(out, res.coeffs, meta)
    _print_fit(res, out)
    if plots:
        from amoebot.sysid_rig.plots import fig_4_6, fig_4_7

        p1 = fig_4_6(s, Path(plots) / "fig_4_6_session.png")
        p2 = fig_4_7(res, Path(plots) / "fig_4_7_trendlines.png")
        console.print(f"plots: {p1}, {p2}")


def _print_fit(res, out) -> None:
    t = Table(title=f"{out}: {len(res.prepared)} trials, lag {1000 * res.quality['lag_s']:.2f} "
                    f"ms, low-pass {res.quality['filter']['cutoff_hz']:.3g} Hz")
    for c in ("coefficient", "value", "std", "95 % interval", "unit"):
        t.add_column(c)
    v = res.coeffs.as_array()
    for i, n in enumerate(COEFF_NAMES):
        free = n in res.free
        t.add_row(n, f"{v[i]:.5g}", f"{res.std[i]:.3g}" if free else "held",
                  f"[{res.ci95[i, 0]:.4g}, {res.ci95[i, 1]:.4g}]" if free else "-",
                  COEFF_UNITS[i])
    console.print(t)
    val = res.quality["validation"]
    for row in val["nrmse"]:
        console.print(f"held-out {row}: NRMSE {100 * val['nrmse'][row]:.2f} %, "
                      f"R² {val['r2'][row]:.4f}")
    for w in res.quality.get("warnings", []):
        console.print(f"[yellow]warning:[/] {w}")
    nu = res.quality["nuisance"]

    def pm(name: str, scale: float, fmt: str) -> str:
        e = nu.get(name, {})
        sd = f" ± {scale * e['std']:{fmt}}" if "std" in e else ""
        return f"{scale * e['value']:{fmt}}{sd}" if e else ""

    if "lag_s" in nu:
        console.print(f"clock lag {pm('lag_s', 1e3, '.3f')} ms (force after shape)")
    m = res.quality["mount"]["resonance"]
    if m and res.quality["mount"]["handling"] == "model":
        f0 = pm("f0_hz", 1.0, ".2f") or f"{m['f0_hz']:.2f}"
        zeta = pm("zeta", 1.0, ".3f") or f"{m['zeta']:.3f}"
        console.print(f"mount resonance {f0} Hz, damping {zeta}, gain {pm('gain', 1.0, '.3f')}"
                      " (modelled; its uncertainty is in the intervals)")
    elif m:
        console.print(f"mount resonance {m['f0_hz']:.2f} Hz, damping {m['zeta']:.3f} "
                      f"({res.quality['mount']['handling']})")


@rig.command()
@click.argument("session", type=click.Path(exists=True, file_okay=False))
@click.option("--out", type=click.Path(file_okay=False), required=True, help="Plot directory.")
@_fit_flags
def plot(session, out, **kw) -> None:
    """Plot Fig 4.6 (recorded forces and shape) and Fig 4.7 (trendlines of a fit)."""
    from amoebot.sysid_rig.fit import fit_session
    from amoebot.sysid_rig.plots import fig_4_6, fig_4_7
    from amoebot.sysid_rig.session import read_session

    robot = robot_from_context()
    s = read_session(session)
    p1 = fig_4_6(s, Path(out) / "fig_4_6_session.png")
    opts = _fit_options(**{**kw, "bootstrap": 0})
    p2 = fig_4_7(fit_session(s, robot, opts), Path(out) / "fig_4_7_trendlines.png")
    console.print(f"plots: {p1}, {p2}")


@rig.command("import-mat")
@click.argument("matfile", type=click.Path(exists=True, dir_okay=False))
@click.option("--out", type=click.Path(file_okay=False), required=True)
@click.option("--force-unit", type=click.Choice(["lbf", "N"]), default="lbf", show_default=True)
@click.option("--flip-thrust", is_flag=True, help="Fx reads negative thrust.")
@click.option("--flip-lateral", is_flag=True, help="Fy reads negative lateral force.")
def import_mat_cmd(matfile, out, force_unit, flip_thrust, flip_lateral) -> None:
    """Import the lab's loadCellTest_boxed.mat layout (ft, rad, lbf) as a session (SI)."""
    from amoebot.sysid_rig.matfile import import_mat
    from amoebot.sysid_rig.session import read_session

    p = import_mat(matfile, out, force_unit, flip_thrust, flip_lateral)
    console.print(f"{p}: {len(read_session(p).trials)} trials imported")


@rig.command("export-mat")
@click.argument("session", type=click.Path(exists=True, file_okay=False))
@click.option("--out", type=click.Path(dir_okay=False), required=True)
@click.option("--force-unit", type=click.Choice(["lbf", "N"]), default="lbf", show_default=True)
def export_mat_cmd(session, out, force_unit) -> None:
    """Write a session in the lab's legacy .mat layout (for their MATLAB scripts)."""
    from amoebot.sysid_rig.matfile import export_mat

    console.print(f"wrote {export_mat(session, out, force_unit)}")


@rig.command()
@click.argument("session", type=click.Path(exists=True, file_okay=False))
@click.option("--model", "model_name", type=click.Choice(["linear", "mass-quadratic", "all"]),
              default="mass-quadratic", show_default=True)
@click.option("--rate", type=float, default=100.0, show_default=True,
              help="Update rate of the estimator, Hz.")
@click.option("--cutoff", type=float, default=10.0, show_default=True, help="Low-pass, Hz.")
def online(session, model_name, rate, cutoff) -> None:
    """Run the online estimator (4.45-4.48 as a Kalman filter) through a session's trials."""
    from amoebot.sysid_rig.fit import FitOptions, fit_session
    from amoebot.sysid_rig.online import OnlineEstimator
    from amoebot.sysid_rig.session import read_session
    from amoebot.sysid_rig.solve import MODEL_FREE

    robot = robot_from_context()
    s = read_session(session)
    model = model_name.replace("-", "_")
    res = fit_session(s, robot, FitOptions(model=model, bootstrap=0, cutoff_hz=cutoff,
                                           fit_rate_hz=rate, mount="off"))
    free = np.array([n in MODEL_FREE[model] for n in COEFF_NAMES])
    resid = np.concatenate([O - R @ res.coeffs.as_array() for O, R in zip(res.O, res.R,
                                                                          strict=True)])
    # the residuals are low-passed (cut-off << rate), so neighbouring rows are correlated:
    # count rate / (2 cut-off) rows as one independent observation in the noise level
    corr = max(1.0, res.quality["fit_rate_hz"] / (2.0 * cutoff))
    est = OnlineEstimator(rho0=np.zeros(6), free=free, P0=np.where(free, 1e4, 0.0),
                          q=np.where(free, 1e-6, 0.0), r=corr * float(np.var(resid)) + 1e-12,
                          arm_after=len(res.O[0]))
    for R, O in zip(res.R, res.O, strict=True):
        for k in range(len(O)):
            est.update(R[k], O[k])
    t = Table(title=f"online estimate after {est.count} updates ({len(s.trials)} trials)")
    t.add_column("coefficient")
    t.add_column("online")
    t.add_column("batch fit")
    for i, n in enumerate(COEFF_NAMES):
        t.add_row(n, f"{est.rho[i]:.5g}", f"{res.coeffs.as_array()[i]:.5g}")
    console.print(t)
    console.print(f"residual-monitor alarms: {[a.index for a in est.alarms] or 'none'}")
