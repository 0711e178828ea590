"""``amoebot gaits``: build, inspect, export and plot the gait library."""

from __future__ import annotations

import json
from pathlib import Path

import click
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from amoebot.shared.clikit import robot_from_context
from amoebot.shared.errors import AmoebotError, FileFormatError
from amoebot.shared.fileio import jsonable
from amoebot.shared.gaits.library import load_library, save_library

LIB_ARG = click.argument("library", required=False, type=click.Path(dir_okay=False))


class _RichProgress:
    """build.Progress on a rich progress bar, one task per stage."""

    def __init__(self, progress: Progress) -> None:
        self.p = progress
        self.task = None

    def stage(self, name: str, total: int) -> None:
        if self.task is not None:
            self.p.update(self.task, completed=self.p.tasks[self.task].total)
        self.task = self.p.add_task(name, total=total)

    def advance(self, n: int = 1) -> None:
        if self.task is not None:
            self.p.advance(self.task, n)

    def note(self, text: str) -> None:
        self.p.console.print(text)

    def finish(self) -> None:
        if self.task is not None:
            self.p.update(self.task, completed=self.p.tasks[self.task].total)


def _read_coeffs(paths: tuple[str, ...]):
    from amoebot.shared.coeffs_file import read_coefficients

    out, sources = {}, {}
    for p in paths:
        coeffs, meta = read_coefficients(p)
        model = meta.get("model", "mass_quadratic")
        if model in out:
            raise FileFormatError(f"{p}: a second --coeffs file for model {model!r} "
                                  f"(already given by {sources[model]})")
        out[model], sources[model] = coeffs, str(p)
    return out, sources


class GaitsError(AmoebotError):
    """A gaits command given something it cannot use."""


@click.group()
def gaits() -> None:
    """Gait library: optimise the thirteen gaits, their pacing and control fields."""


@gaits.command()
@click.option("--coeffs", "coeff_files", multiple=True, type=click.Path(dir_okay=False),
              help="Coefficients file (amoebot-coefficients v1, from `amoebot rig fit`); "
                   "its 'model' (linear or mass_quadratic) replaces that set of the robot "
                   "description. Repeat for both models.")
@click.option("--out", "out", default="gaits.amoebot", show_default=True,
              type=click.Path(dir_okay=False), help="Library file to write.")
@click.option("--plots", "plots", default=None, type=click.Path(file_okay=False),
              help="Also write the gait plots to this folder.")
@click.option("--resolution", default=None, type=int,
              help="Control-field grid points per shape axis [default: 25, quick: 11].")
@click.option("--quick", is_flag=True,
              help="Few iterations and a coarse grid (< 60 s; for demos and CI).")
def build(coeff_files: tuple[str, ...], out: str, plots: str | None, resolution: int | None,
          quick: bool) -> None:
    """Optimise the gait library and write it (progress per stage)."""
    from amoebot.shared.gaits.build import BuildOptions, build_library

    robot = robot_from_context()
    if resolution is not None and resolution < 2:
        raise GaitsError(f"--resolution must be at least 2 grid points per axis, got "
                         f"{resolution}")
    coeffs, sources = _read_coeffs(coeff_files)
    opt = BuildOptions.quick_options() if quick else BuildOptions()
    if resolution is not None:
        opt.resolution = resolution
    console = Console(stderr=True)
    with Progress(TextColumn("{task.description:<10}"), BarColumn(),
                  TextColumn("{task.completed}/{task.total}"), TimeElapsedColumn(),
                  console=console) as p:
        prog = _RichProgress(p)
        lib = build_library(robot, coeffs.get("linear"), coeffs.get("mass_quadratic"),
                            opt, prog, sources)
        prog.finish()
    sha = save_library(out, lib)
    secs = lib.meta["build"]["stage_seconds"]
    console.print(f"wrote {out} (sha256 {sha[:12]}); stage seconds: "
                  + ", ".join(f"{k} {v:.1f}" for k, v in secs.items()))
    if plots:
        from amoebot.shared.gaits.plots import plot_library

        files = plot_library(load_library(out), robot, Path(plots))
        console.print(f"wrote {len(files)} plots to {plots}")


def _rows(lib) -> list[dict]:
    rows = []
    for name in lib.names:
        g, p = lib.gait(name), lib.predicted(name)
        rows.append({"name": name,
                     "control_point": {"rotation": g.control_point[0],
                                       "forward": g.control_point[1]},
                     "speed_m_per_s": p["speed_m_per_s"],
                     "turn_rate_rad_per_s": p["turn_rate_rad_per_s"],
                     "period_s": p["period_s"]})
    return rows


@gaits.command()
@LIB_ARG
@click.option("--json", "as_json", is_flag=True, help="Print a JSON list instead of a table.")
def show(library: str | None, as_json: bool) -> None:
    """Every gait's control point, predicted speed, turn rate (CCW +) and period.

    LIBRARY defaults to the library shipped with the package.
    """
    lib = load_library(library)
    rows = _rows(lib)
    if as_json:
        click.echo(json.dumps(jsonable(rows), indent=1))
        return
    b = lib.meta.get("build", {})
    t = Table(title=f"{lib.path}\nbuilt: {b.get('method')}"
                    + (" (quick)" if b.get("quick") else ""))
    for col, just in (("gait", "left"), ("rotation (+cw)", "right"), ("forward", "right"),
                      ("speed mm/s", "right"), ("turn rate rad/s (ccw +)", "right"),
                      ("period s", "right")):
        t.add_column(col, justify=just, no_wrap=(col == "gait"))
    for r in rows:
        cp = r["control_point"]
        t.add_row(r["name"], f"{cp['rotation']:+.2f}", f"{cp['forward']:+.2f}",
                  f"{1000 * r['speed_m_per_s']:+.2f}", f"{r['turn_rate_rad_per_s']:+.4f}",
                  f"{r['period_s']:.2f}")
    Console().print(t)
    if b.get("method") == "placeholder":
        Console().print("[yellow]placeholder library: not optimised[/yellow]")


@gaits.command("export-mat")
@LIB_ARG
@click.option("--out", "out", required=True, type=click.Path(dir_okay=False),
              help="MATLAB .mat file to write.")
def export_mat(library: str | None, out: str) -> None:
    """Write the library as the MATLAB struct array the lab's pilot used.

    Variable `gaits` (1x13 struct): name, controlLocation [rotation forward] (rotation +
    clockwise), a (N^3 x 3 grid shapes: rad, rad, m), da (N^3 x 3 control velocities:
    rad/s, rad/s, m/s), gridAxes, fourier, pacing; variable `units`.
    """
    from amoebot.shared.gaits.matexport import export_mat as _export

    lib = load_library(library)
    _export(lib, out)
    click.echo(f"wrote {out} ({len(lib.names)} gaits)")


@gaits.command()
@LIB_ARG
@click.option("--out", "out", required=True, type=click.Path(file_okay=False),
              help="Folder for the PNG files.")
def plot(library: str | None, out: str) -> None:
    """Gait curves with the robot, pacing (Fig. 4.10), fields (4.11-4.12), joystick (4.9)."""
    from amoebot.shared.gaits.plots import plot_library

    lib = load_library(library)
    files = plot_library(lib, robot_from_context(), Path(out))
    for f in files:
        click.echo(str(f))
