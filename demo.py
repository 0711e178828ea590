"""`amoebot demo`: a lab day end to end on the simulated rig and the emulated robot.

rig record → plan → fit → gaits build → missions → render → calibrate → track → sync →
overlay → validate → one HTML report and a JSON summary. Every stage runs the normal
`amoebot …` command in a subprocess, so each stage's output is an ordinary file that the
normal commands open, and a failing stage names itself, its command and its input.
"""

from __future__ import annotations

import json
import math
import os
import re
import subprocess
import sys
import time
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import click
import numpy as np

from amoebot import __version__
from amoebot.demo_report import Report, table
from amoebot.shared.errors import AmoebotError
from amoebot.shared.fileio import read_json_object, write_json
from amoebot.shared.robot import COEFF_NAMES


class StageError(AmoebotError):
    """A demo stage failed; the message names the stage, its command and its output."""


@dataclass
class Plan:
    """Sizes of every stage: `--quick` shrinks them so the chain runs in CI."""

    trials: int
    bootstrap: int
    gaits_quick: bool
    mission_scale: float
    mission_timeout_s: float
    video_s: float
    video_fps: float
    video_size: str


QUICK = Plan(trials=4, bootstrap=40, gaits_quick=True, mission_scale=0.45,
             mission_timeout_s=900.0, video_s=40.0, video_fps=15.0, video_size="960x720")
FULL = Plan(trials=20, bootstrap=200, gaits_quick=False, mission_scale=1.0,
            mission_timeout_s=1800.0, video_s=120.0, video_fps=23.976, video_size="960x720")


@dataclass
class Demo:
    out: Path
    plan: Plan
    seed: int
    robot_file: str | None
    summary: dict[str, Any] = field(default_factory=dict)
    timings: dict[str, float] = field(default_factory=dict)

    def amoebot(self, stage: str, *args: str, inputs: str = "") -> str:
        """Run one `amoebot …` command; its stdout, or a StageError naming the stage."""
        cmd = [sys.executable, "-m", "amoebot"]
        if self.robot_file:
            cmd += ["--robot", self.robot_file]
        cmd += [str(a) for a in args]
        env = dict(os.environ, PYTHONUNBUFFERED="1", COLUMNS="100")
        proc = subprocess.run(cmd, capture_output=True, text=True, env=env, check=False,
                              stdin=subprocess.DEVNULL)
        log = self.out / "logs" / f"{stage}.log"
        log.parent.mkdir(parents=True, exist_ok=True)
        with log.open("a", encoding="utf-8") as fh:
            fh.write(f"$ {' '.join(cmd)}\n{proc.stdout}\n{proc.stderr}\n")
        if proc.returncode != 0:
            tail = (proc.stderr.strip() or proc.stdout.strip()).splitlines()[-8:]
            raise StageError(
                f"demo stage '{stage}' failed (exit {proc.returncode})"
                + (f" on input {inputs}" if inputs else "")
                + f"\n  command: amoebot {' '.join(str(a) for a in args)}\n  "
                + "\n  ".join(tail)
                + f"\n  full output: {log}"
            )
        return proc.stdout


def _primitive() -> Path:
    files = resources.files("amoebot.sysid_rig")
    return Path(str(files.joinpath("primitives/thesis_a_sweep.toml")))


def _read_json(path: Path, stage: str) -> dict[str, Any]:
    try:
        return read_json_object(path, f"the output of stage '{stage}'")
    except AmoebotError as exc:
        raise StageError(f"demo stage '{stage}': {exc}") from None


# -- stages -------------------------------------------------------------------------------


def stage_rig(demo: Demo) -> None:
    rig = demo.out / "rig"
    session = rig / "session"
    prim = _primitive()
    demo.amoebot("rig-record", "rig", "record", "--primitive", prim, "--trials",
                 demo.plan.trials, "--out", session, "--sim", "--fast", "--seed", demo.seed,
                 inputs=str(prim))
    plan_text = demo.amoebot("rig-plan", "rig", "plan", "--primitive", prim, "--model",
                             "mass-quadratic", "--json", inputs=str(prim))
    (rig / "plan.json").write_text(plan_text)
    demo.summary["observability"] = json.loads(plan_text)
    coeffs = rig / "coeffs.json"
    # the default --mount model: the cantilever ring is fitted with the coefficients (and
    # re-estimated in every bootstrap replicate); low-passing below it as the thesis did
    # (--mount cutoff) leaves a mass-like bias of gain * (f / f0)^2 (docs/rig.md)
    demo.amoebot("rig-fit", "rig", "fit", session, "--model", "mass-quadratic", "--out",
                 coeffs, "--plots", rig / "plots", "--bootstrap", demo.plan.bootstrap,
                 "--seed", demo.seed, inputs=str(session))
    fitted = _read_json(coeffs, "rig-fit")
    from amoebot.shared.robot import load_robot

    truth = load_robot(demo.robot_file).coeffs("mass_quadratic").as_dict()
    rows = {}
    for name in COEFF_NAMES:
        c = fitted["coefficients"][name]
        lo, hi = c.get("ci95", [math.nan, math.nan])
        rows[name] = {
            "true": truth[name],
            "fitted": c["value"],
            "ci95": [lo, hi],
            "unit": c["unit"],
            "truth_in_ci95": bool(lo - 1e-12 <= truth[name] <= hi + 1e-12),
            "rel_error": (c["value"] - truth[name]) / truth[name] if truth[name] else None,
        }
    demo.summary["fit"] = {"coefficients": rows, "quality": fitted.get("quality", {}),
                           "file": str(coeffs)}


def stage_gaits(demo: Demo) -> None:
    gdir = demo.out / "gaits"
    lib = gdir / "gaits.amoebot"
    args = ["gaits", "build", "--coeffs", demo.out / "rig" / "coeffs.json", "--out", lib,
            "--plots", gdir / "plots"]
    if demo.plan.gaits_quick:
        args.append("--quick")
    demo.amoebot("gaits-build", *args, inputs=str(demo.out / "rig" / "coeffs.json"))
    shown = json.loads(demo.amoebot("gaits-show", "gaits", "show", lib, "--json"))
    demo.summary["gaits"] = {"file": str(lib), "table": shown}


_MISSION_RE = re.compile(
    r"mission (\S+): (\w+) in ([\d.]+) s \(simulated\), path length ([\d.]+) m, (\d+) wall"
)
_WAYPOINT_RE = re.compile(r"waypoint (\d+) \(([-\d.]+), ([-\d.]+)\) m: closest ([\d.]+) m")


def stage_missions(demo: Demo) -> None:
    mdir = demo.out / "missions"
    mdir.mkdir(parents=True, exist_ok=True)
    lib = demo.out / "gaits" / "gaits.amoebot"
    results = {}
    for name in ("figure-eight", "waypoints"):
        text = demo.amoebot(
            f"mission-{name}", "mission", name, "--sim", "--gaits", lib,
            "--log", mdir / f"{name}.jsonl", "--truth-out", mdir / f"{name}-truth.csv",
            "--plot", mdir / f"{name}.png", "--scale", demo.plan.mission_scale,
            "--timeout", demo.plan.mission_timeout_s, "--seed", demo.seed, "--sync-every", 20,
            inputs=str(lib),
        )
        m = _MISSION_RE.search(text)
        if not m:
            raise StageError(f"demo stage 'mission-{name}': no result line in its output")
        results[name] = {
            "status": m.group(2),
            "completed": m.group(2) == "COMPLETED",
            "time_s": float(m.group(3)),
            "path_length_m": float(m.group(4)),
            "wall_contacts": int(m.group(5)),
            "closest_approach_m": [float(w[3]) for w in _WAYPOINT_RE.findall(text)],
            "log": str(mdir / f"{name}.jsonl"),
            "truth": str(mdir / f"{name}-truth.csv"),
        }
    demo.summary["missions"] = results


def stage_video(demo: Demo) -> None:
    vdir = demo.out / "video"
    vdir.mkdir(parents=True, exist_ok=True)
    mdir = demo.out / "missions"
    truth = mdir / "figure-eight-truth.csv"
    log = mdir / "figure-eight.jsonl"
    from amoebot.shared.truth_log import read_truth

    tr = read_truth(truth)
    t_truth = np.asarray(tr["t"])
    start = float(t_truth[0] + 1.0)
    end = float(min(t_truth[-1], start + demo.plan.video_s))
    clip = vdir / "figure-eight.avi"
    demo.amoebot("vision-render", "vision", "render", "--truth", truth, "--out", clip,
                 "--fps", demo.plan.video_fps, "--size", demo.plan.video_size, "--start",
                 start, "--end", end, "--seed", demo.seed, "--dropout", 0.05, "--quiet",
                 inputs=str(truth))
    calib = vdir / "calib.json"
    layout = Path(f"{clip}.markers.json")  # the renderer writes the corner-marker layout
    demo.amoebot("vision-calibrate", "vision", "calibrate", clip, "--tank-markers", layout,
                 "--out", calib, inputs=str(clip))
    track = vdir / "track.csv"
    demo.amoebot("vision-track", "vision", "track", clip, "--calib", calib, "--out", track,
                 "--quiet", inputs=str(clip))
    sync = vdir / "sync.json"
    demo.amoebot("vision-sync", "vision", "sync", clip, "--track", track, "--log", log,
                 "--out", sync, inputs=f"{clip} and {log}")
    demo.amoebot("vision-overlay", "vision", "overlay", clip, "--track", track, "--log", log,
                 "--sync", sync, "--out", vdir / "overlay.avi", "--summary",
                 vdir / "overlay-summary.png", "--quiet", inputs=str(clip))
    demo.amoebot("vision-validate", "vision", "validate", "--track", track, "--log", log,
                 "--gaits", demo.out / "gaits" / "gaits.amoebot", "--sync", sync, "--out-dir",
                 vdir, inputs=str(track))

    # tracking error against the emulator's ground truth: video time t_v shows truth time
    # t_first + t_v (the renderer records where its first frame is)
    from amoebot.shared.track_file import read_track

    start = float(_read_json(Path(f"{clip}.render.json"), "vision-render")["t_first"])

    trk = read_track(track)
    t_v = np.asarray(trk["t"])
    ok = np.isfinite(trk["x"]) & np.isfinite(trk["y"]) & np.isfinite(trk["theta"])
    tt = start + t_v[ok]
    x = np.interp(tt, t_truth, tr["x"])
    y = np.interp(tt, t_truth, tr["y"])
    th = np.interp(tt, t_truth, np.unwrap(tr["theta"]))
    pos_err = np.hypot(trk["x"][ok] - x, trk["y"][ok] - y)
    head_err = np.angle(np.exp(1j * (trk["theta"][ok] - th)))
    sync_res = _read_json(sync, "vision-sync")
    # on the emulator the pilot log and the truth log share the simulated clock, so the
    # true offset t_log - t_video is the truth time of the first frame
    true_offset = start
    demo.summary["tracking"] = {
        "frames": int(len(t_v)),
        "frames_tracked": int(ok.sum()),
        "position_rms_m": float(np.sqrt(np.mean(pos_err**2))),
        "heading_rms_rad": float(np.sqrt(np.mean(head_err**2))),
        "video": str(clip),
        "fps": demo.plan.video_fps,
    }
    demo.summary["sync"] = {
        "method": sync_res.get("method"),
        "offset_s": sync_res.get("offset_s"),
        "true_offset_s": true_offset,
        "error_s": abs(float(sync_res.get("offset_s", math.nan)) - true_offset),
        "error_frames": abs(float(sync_res.get("offset_s", math.nan)) - true_offset)
        * demo.plan.video_fps,
        "drift": sync_res.get("drift"),
        "confidence": sync_res.get("confidence"),
    }
    demo.summary["validation"] = _validation_rows(vdir / "validation.csv")


def _validation_rows(path: Path) -> list[dict[str, Any]]:
    """Per gait cycle: tracked, model (from the logged shapes) and library displacement."""
    import csv

    lines = [ln for ln in path.read_text(encoding="utf-8").splitlines()
             if ln.strip() and not ln.startswith("#")]
    rows = []
    for rec in csv.DictReader(lines):
        row: dict[str, Any] = {"gait": rec.pop("gait")}
        for k, v in rec.items():
            try:
                row[k] = float(v) if v != "" else None
            except ValueError:
                row[k] = v
        rows.append(row)
    return rows


STAGES = [
    ("rig: record, plan, fit", stage_rig),
    ("gaits: build the library from the fitted coefficients", stage_gaits),
    ("missions: figure-eight and waypoints on the emulated robot", stage_missions),
    ("video: render, calibrate, track, sync, overlay, validate", stage_video),
]


def write_report(demo: Demo) -> Path:
    s = demo.summary
    rep = Report("AmoeBot lab day (amoebot demo)")
    rep.paragraph(
        f"amoebot {__version__}; {'quick' if demo.plan is QUICK else 'full'} run, seed "
        f"{demo.seed}. Simulated rig and emulated robot; wall time per stage: "
        + ", ".join(f"{k} {v:.0f} s" for k, v in demo.timings.items())
    )
    if "fit" in s:
        rep.section("1. Coefficients from the constrained rig",
                    "True values: the robot description's (thesis) coefficients.")
        rows = [(n, r["true"], r["fitted"], f"{r['ci95'][0]:.4g} … {r['ci95'][1]:.4g}",
                 r["unit"], "yes" if r["truth_in_ci95"] else "NO")
                for n, r in s["fit"]["coefficients"].items()]
        rep.raw(table(["coefficient", "true", "fitted", "95 % interval", "unit", "truth inside"],
                      rows))
        rep.figures(sorted((demo.out / "rig" / "plots").glob("*.png")), "Fig. 4.6 / 4.7")
    if "gaits" in s:
        rep.section("2. Gait library")
        g = s["gaits"]["table"]
        keys = [k for k in g[0] if not isinstance(g[0][k], dict | list)] if g else []
        rep.raw(table(keys, [[row[k] for k in keys] for row in g]))
        rep.figures(sorted((demo.out / "gaits" / "plots").glob("*.png"))[:8])
    if "missions" in s:
        rep.section("3. Missions on the emulated robot")
        rep.raw(table(["mission", "status", "time (s)", "path (m)", "wall contacts"],
                      [(k, v["status"], v["time_s"], v["path_length_m"], v["wall_contacts"])
                       for k, v in s["missions"].items()]))
        rep.figures([demo.out / "missions" / f"{k}.png" for k in s["missions"]])
    if "tracking" in s:
        rep.section("4. Overhead video")
        t, y = s["tracking"], s["sync"]
        rep.paragraph(
            f"Tracking RMS error against ground truth: {t['position_rms_m'] * 1000:.1f} mm, "
            f"{math.degrees(t['heading_rms_rad']):.2f} deg over {t['frames_tracked']} of "
            f"{t['frames']} frames. Sync by {y['method']}: error {y['error_s'] * 1000:.1f} ms "
            f"({y['error_frames']:.2f} frames)."
        )
        rep.figures([demo.out / "video" / "overlay-summary.png"])
    if s.get("validation"):
        rep.section("5. Does the rig-identified model predict free swimming?",
                    "Per gait cycle in the video: displacement tracked from the video, "
                    "predicted by the model from the logged shapes, and by the gait library "
                    "(body frame at the cycle start; mm, deg).")
        rep.raw(table(
            ["gait", "cycle", "dx tracked", "dx model", "dx library", "dy tracked",
             "dy model", "dθ tracked", "dθ model"],
            [(v["gait"], int(v["cycle"]), v["tracked_dx"] * 1e3, v["model_dx"] * 1e3,
              v["library_dx"] * 1e3, v["tracked_dy"] * 1e3, v["model_dy"] * 1e3,
              math.degrees(v["tracked_dtheta"]), math.degrees(v["model_dtheta"]))
             for v in s["validation"] if v.get("tracked_dx") is not None],
        ))
        rep.figures([demo.out / "video" / "validation.png"])
    return rep.write(demo.out / "report.html", s)


@click.command()
@click.option("--out", "out_dir", type=click.Path(file_okay=False), default="amoebot-demo",
              show_default=True, help="Folder for every stage's files and the report.")
@click.option("--quick", is_flag=True, help="Shrink every stage (CI: a few minutes).")
@click.option("--seed", type=int, default=0, show_default=True)
@click.pass_context
def demo(ctx: click.Context, out_dir: str, quick: bool, seed: int) -> None:
    """Run a whole lab day on the simulated rig and emulated robot and write one report.

    Stages: rig record → plan → fit → gaits build → figure-eight and waypoint missions →
    render → calibrate → track → sync → overlay → validate. Writes OUT/report.html
    (self-contained) and OUT/summary.json.
    """
    robot_file = (ctx.find_root().obj or {}).get("robot_file")
    d = Demo(out=Path(out_dir), plan=QUICK if quick else FULL, seed=seed, robot_file=robot_file)
    d.out.mkdir(parents=True, exist_ok=True)
    t_all = time.perf_counter()
    for i, (title, fn) in enumerate(STAGES, 1):
        click.echo(f"[{i}/{len(STAGES)}] {title} …")
        t0 = time.perf_counter()
        fn(d)
        d.timings[title.split(":")[0]] = time.perf_counter() - t0
        click.echo(f"      done in {d.timings[title.split(':')[0]]:.0f} s")
        _write_summary(d)
    d.summary["wall_time_s"] = {**d.timings, "total": time.perf_counter() - t_all}
    _write_summary(d)
    report = write_report(d)
    click.echo(f"report: {report}\nsummary: {d.out / 'summary.json'}")


def _write_summary(d: Demo) -> None:
    doc = {"format": "amoebot-demo-summary", "version": 1,
           "software": f"amoebot {__version__}", **d.summary}
    write_json(d.out / "summary.json", doc, indent=2)
