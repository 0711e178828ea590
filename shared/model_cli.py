"""`amoebot model`: inspect the robot description and run the AmoeBot model."""

from __future__ import annotations

import json
from importlib import resources
from pathlib import Path

import click
import numpy as np
from rich.console import Console
from rich.table import Table

from amoebot import __version__
from amoebot.shared.clikit import robot_from_context
from amoebot.shared.csvio import read_table, write_table
from amoebot.shared.errors import FileFormatError
from amoebot.shared.geometry import solve_fin
from amoebot.shared.robot import description_rows

EXAMPLE_SHAPES = "examples/forward_sine.csv"


def example_shapes_path() -> Path:
    return Path(str(resources.files("amoebot.shared").joinpath(EXAMPLE_SHAPES)))


@click.group()
def model() -> None:
    """Robot description, fin geometry, dynamics simulation and pictures."""


@model.command()
def show() -> None:
    """Print the robot description as a table (SI units)."""
    robot = robot_from_context()
    table = Table(title=f"{robot.name}\n{robot.source}")
    table.add_column("key")
    table.add_column("value", justify="right")
    table.add_column("unit")
    for key, value, unit in description_rows(robot):
        table.add_row(key, value, unit)
    Console().print(table)


@model.command()
@click.option("--a", "a_rad", type=float, help="Servo angle a (rad).")
@click.option("--D", "D_m", type=float, help="Spine distance D (m).")
@click.option("--json", "as_json", is_flag=True, help="Print JSON instead of a table.")
@click.option(
    "--csv",
    "csv_in",
    type=click.Path(exists=True, dir_okay=False),
    help="Batch: CSV with columns a (rad), D (m).",
)
@click.option(
    "--out",
    type=click.Path(dir_okay=False),
    help="Batch output CSV (default: print to stdout).",
)
def fin(
    a_rad: float | None, D_m: float | None, as_json: bool, csv_in: str | None, out: str | None
) -> None:
    """Solve the tape-fin geometry (thesis 4.49–4.56) for one (a, D) or a CSV batch.

    Outputs L1, L2, L3 (m) and the passive rear angle b (rad), with the tape length and
    bend radius of the robot description.
    """
    robot = robot_from_context()
    C, d = robot.tape_length_m, robot.bend_radius_m
    if csv_in:
        cols, _ = read_table(csv_in, ["a", "D"])
        sol = solve_fin(cols["a"], cols["D"], C, d)
        table = {
            "a": cols["a"],
            "D": cols["D"],
            "L1": sol.L1,
            "L2": sol.L2,
            "L3": sol.L3,
            "b": sol.b,
            "feasible": sol.feasible.astype(float),
        }
        units = {"a": "rad", "D": "m", "L1": "m", "L2": "m", "L3": "m", "b": "rad"}
        units["feasible"] = "1 (0 = no solution; lengths then 0)"
        comments = [f"amoebot model fin {__version__}; C = {C} m, d = {d} m; source {csv_in}"]
        if out:
            write_table(out, table, units, comments)
            n_bad = int((~sol.feasible).sum())
            click.echo(f"wrote {out}: {len(sol.L1)} rows, {n_bad} infeasible")
        else:
            click.echo(f"# units: {', '.join(f'{k} {v}' for k, v in units.items())}")
            click.echo(",".join(table))
            for row in np.column_stack(list(table.values())):
                click.echo(",".join(f"{v:.9g}" for v in row))
        return
    if a_rad is None or D_m is None:
        raise click.UsageError("give --a RAD and --D M, or --csv FILE")
    sol = solve_fin(a_rad, D_m, C, d, check=True)
    values = {
        "a_rad": a_rad,
        "D_m": D_m,
        "L1_m": float(sol.L1),
        "L2_m": float(sol.L2),
        "L3_m": float(sol.L3),
        "b_rad": float(sol.b),
    }
    if as_json:
        click.echo(json.dumps(values, indent=2))
        return
    table = Table(title=f"tape fin, C = {C} m, d = {d} m")
    table.add_column("quantity")
    table.add_column("value", justify="right")
    for k, v in values.items():
        table.add_row(k, f"{v:.6f}")
    Console().print(table)


def _parse_shape(text: str) -> np.ndarray:
    try:
        vals = [float(v) for v in text.split(",")]
    except ValueError:
        raise click.BadParameter("expected three numbers a_L,a_R,D (rad, rad, m)") from None
    if len(vals) != 3 or not np.all(np.isfinite(vals)):
        raise click.BadParameter("expected three finite numbers a_L,a_R,D (rad, rad, m)")
    return np.array(vals)


@model.command()
@click.option(
    "--shapes",
    type=click.Path(exists=True, dir_okay=False),
    help="CSV with columns t, a_L, a_R, D (s, rad, rad, m). Default: the shipped example.",
)
@click.option(
    "--out",
    type=click.Path(dir_okay=False),
    default="amoebot-simulate.csv",
    show_default=True,
    help="Result CSV (units in its header).",
)
@click.option(
    "--mode",
    type=click.Choice(["free", "fixed", "flow", "rail"]),
    default="free",
    show_default=True,
    help="Free swimming, fixed base (the rig), constant flow, or a rail with a spring.",
)
@click.option("--speed", type=float, default=0.05, show_default=True, help="Flow speed U (m/s).")
@click.option(
    "--k", "k_spring", type=float, default=5.0, show_default=True, help="Rail spring (N/m)."
)
@click.option(
    "--dt", type=float, default=0.01, show_default=True, help="Integration and output step (s)."
)
@click.option(
    "--coeffs-set",
    type=click.Choice(["mass_quadratic", "linear"]),
    default="mass_quadratic",
    show_default=True,
    help="Which coefficient set of the robot description to use.",
)
def simulate(
    shapes: str | None,
    out: str,
    mode: str,
    speed: float,
    k_spring: float,
    dt: float,
    coeffs_set: str,
) -> None:
    """Simulate the robot under a prescribed shape trajectory and write the result."""
    from amoebot.shared.dynamics import (
        ShapeTrajectory,
        simulate_fixed,
        simulate_flow,
        simulate_free,
        simulate_rail,
    )
    from amoebot.shared.hydro import AmoebotModel

    robot = robot_from_context()
    src = shapes or str(example_shapes_path())
    cols, _ = read_table(src, ["t", "a_L", "a_R", "D"])
    if not dt > 0:
        raise click.BadParameter("--dt must be positive (s)")
    t = cols["t"]
    r = np.column_stack([cols["a_L"], cols["a_R"], cols["D"]])
    try:
        traj = ShapeTrajectory.from_samples(t, r)
    except FileFormatError as exc:
        raise FileFormatError(f"{src}: {exc}") from None
    m = AmoebotModel(robot, robot.coeffs(coeffs_set))
    bad = ~m.feasible(r)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise FileFormatError(
            f"{src}: row {i + 2} shape (a_L, a_R, D) = {tuple(np.round(r[i], 6))} "
            "(rad, rad, m) has no tape-fin solution"
        )
    outside = (r < robot.r_min - 1e-9) | (r > robot.r_max + 1e-9)
    if outside.any():
        i, j = np.argwhere(outside)[0]
        click.echo(
            f"warning: {src} row {i + 2}: {('a_L', 'a_R', 'D')[j]} = {r[i, j]:.6g} is outside "
            "the robot's shape limits (simulated anyway)",
            err=True,
        )
    t_out = np.arange(t[0], t[-1] + 0.5 * dt, dt)
    if mode == "free":
        res = simulate_free(m, traj, t_end=t_out[-1], dt=dt, t_start=t[0])
    elif mode == "fixed":
        res = simulate_fixed(m, traj, t_out)
    elif mode == "flow":
        res = simulate_flow(m, traj, t_out, speed)
    else:
        res = simulate_rail(m, traj, t_end=t_out[-1], k_spring=k_spring, dt=dt, t_start=t[0])
    table = {
        "t": res.t,
        "x": res.g[:, 0],
        "y": res.g[:, 1],
        "theta": res.g[:, 2],
        "v_x": res.xi[:, 0],
        "v_y": res.xi[:, 1],
        "omega": res.xi[:, 2],
        "a_L": res.r[:, 0],
        "a_R": res.r[:, 1],
        "D": res.r[:, 2],
    }
    units = {
        "t": "s", "x": "m", "y": "m", "theta": "rad", "v_x": "m/s", "v_y": "m/s",
        "omega": "rad/s", "a_L": "rad", "a_R": "rad", "D": "m",
        "F_x": "N", "F_y": "N", "tau_z": "N*m",
    }  # fmt: skip
    if res.force is not None:
        table.update(F_x=res.force[:, 0], F_y=res.force[:, 1], tau_z=res.force[:, 2])
    comments = [
        f"amoebot model simulate {__version__}; mode {mode}; shapes {src}; "
        f"coefficients {coeffs_set} of {robot.source}",
        "frame: world pose x, y, theta; body velocity v_x, v_y, omega; forces on the body "
        "from the constraint, body frame",
    ]
    write_table(out, table, units, comments)
    dx, dy, dth = res.g[-1] - res.g[0]
    click.echo(
        f"{mode}: {res.t[-1] - res.t[0]:.2f} s simulated; net displacement "
        f"({dx:+.4f}, {dy:+.4f}) m, {np.hypot(dx, dy):.4f} m; rotation {np.degrees(dth):+.2f} deg"
    )
    if res.force is not None:
        click.echo(
            "peak constraint force |F_x| {:.4f} N, |F_y| {:.4f} N, |tau_z| {:.5f} N m".format(
                *np.abs(res.force).max(axis=0)
            )
        )
    click.echo(f"wrote {out}")


@model.command()
@click.option(
    "--shape",
    "shape_text",
    default=None,
    help="a_L,a_R,D in rad, rad, m (default: the middle of the shape limits).",
)
@click.option(
    "--out", type=click.Path(dir_okay=False), default="robot.png", show_default=True
)
def plot(shape_text: str | None, out: str) -> None:
    """Draw the robot from above: floats, both fins with their elements, body frame."""
    from amoebot.shared.plotting import plot_robot

    robot = robot_from_context()
    r = _parse_shape(shape_text) if shape_text else robot.denormalise([0.5, 0.5, 0.5])
    plot_robot(robot, r, out)
    click.echo(f"wrote {out}")
