"""Record a rig session: run a primitive's trials through a fin driver while logging the load cell.

For every trial: (reposition if needed), rest, explicit tare at rest (recorded, not
applied), then the trial's timeline (rest, motion, hold) while every load-cell sample is
appended to the trial's ``.part.csv`` with the commanded and measured shape at its receive
time. A finished trial is renamed atomically and ``session.json`` rewritten; a trial that
fails (the sensor goes silent) is closed as ``.incomplete.csv`` with the reason; a killed
process leaves its ``.part.csv``, which ``--resume`` marks incomplete before recording the
remaining trials.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

from amoebot.shared.errors import AmoebotError
from amoebot.shared.robot import Coefficients, Robot
from amoebot.sysid_rig.geometry import RigGeometry
from amoebot.sysid_rig.linkfin import FinLinkError
from amoebot.sysid_rig.loadcell import LoadCell, LoadCellError
from amoebot.sysid_rig.primitives import Primitive
from amoebot.sysid_rig.session import (
    TrialWriter,
    new_session_meta,
    read_session_meta,
    read_trial,
    trial_name,
    write_session_meta,
)
from amoebot.sysid_rig.simrig import SensorModel, SimBench, SimLoadCell, SimulatedFin, VirtualClock


class RecordError(AmoebotError):
    """A session that cannot be recorded or resumed as asked."""


def robot_summary(robot: Robot) -> dict[str, Any]:
    import hashlib

    text = Path(robot.source).read_bytes() if Path(robot.source).exists() else b""
    return {
        "source": robot.source,
        "sha256": hashlib.sha256(text).hexdigest(),
        "name": robot.name,
        "tape_length_m": robot.tape_length_m,
        "bend_radius_m": robot.bend_radius_m,
        "fin_elements": robot.fin_elements,
    }


def _prepare_resume(out: Path, prim: Primitive) -> dict[str, Any]:
    meta = read_session_meta(out)
    old = (meta.get("primitive") or {}).get("sha256")
    if old != prim.sha256:
        raise RecordError(
            f"{out}/session.json: primitive.sha256 differs from {prim.source}: resume needs the "
            "same primitive file"
        )
    for part in sorted(out.glob("trial_*.part.csv")):
        with open(part, "a", encoding="utf-8") as f:
            end = {"status": "incomplete", "reason": "interrupted (process killed)"}
            f.write(f"\n# end: {json.dumps(end)}\n")
        final = part.with_name(part.name.replace(".part.csv", ".incomplete.csv"))
        part.replace(final)
        t = read_trial(final)
        meta["trials"] = [e for e in meta["trials"] if e.get("index") != t.index] + [
            {"index": t.index, "direction": t.direction, "file": final.name,
             "status": "incomplete", "reason": "interrupted (process killed)",
             "samples": len(t)}
        ]
    return meta


def record_session(
    out: str | Path,
    prim: Primitive,
    loadcell: LoadCell,
    driver: Any,
    *,
    robot: Robot,
    geometry: RigGeometry,
    clock: Any,
    trials_per_direction: int | None = None,
    resume: bool = False,
    progress: bool = True,
    source: str = "amoebot rig record",
) -> dict[str, Any]:
    """Record (or resume) a session into ``out``; returns the final session metadata."""
    out = Path(out)
    schedule = prim.schedule(trials_per_direction)
    if resume:
        meta = _prepare_resume(out, prim)
    else:
        if (out / "session.json").exists():
            raise RecordError(f"{out}: a session exists already (use --resume to continue it)")
        out.mkdir(parents=True, exist_ok=True)
        meta = new_session_meta(
            rig=geometry, sensor=loadcell.describe(), primitive=prim.as_dict(),
            robot=robot_summary(robot), source=source,
            calibration={
                "tare": f"explicit, before every trial: mean of {prim.tare_s} s at rest; recorded "
                "per trial (meta.tare, N and N*m), subtracted by the fit, not by the recorder",
                "driver": driver.describe(),
            },
        )
    if hasattr(driver, "check"):
        driver.check(prim)  # can this fin play the primitive? (before anything is written)
    meta["schedule"] = schedule
    write_session_meta(out, meta)
    done = {e["index"] for e in meta["trials"] if e.get("status") == "complete"}

    clock_ = clock
    loadcell.clock = clock_
    loadcell.start()
    bar = Progress(
        TextColumn("[bold]{task.description}"), BarColumn(),
        TextColumn("{task.percentage:>3.0f}%"),
        TimeRemainingColumn(), disable=not progress, transient=False,
    )
    with bar:
        for i, direction in enumerate(schedule):
            if i in done:
                continue
            task = bar.add_task(f"trial {i + 1}/{len(schedule)} {direction}", total=prim.trial_s)
            entry = _record_trial(out, i, direction, prim, loadcell, driver, clock_, bar, task,
                                  meta)
            meta["trials"] = [e for e in meta["trials"] if e.get("index") != i] + [entry]
            meta["trials"].sort(key=lambda e: (e["index"], e["status"] != "complete"))
            write_session_meta(out, meta)
            if entry["status"] != "complete":
                loadcell.close()
                where = out / entry["file"] if entry.get("file") else out
                raise RecordError(
                    f"{where}: trial {i} ({direction}) incomplete: {entry['reason']}"
                )
    loadcell.close()
    return meta


def _record_trial(
    out: Path, i: int, direction: str, prim: Primitive, lc: LoadCell, driver: Any, clock: Any,
    bar: Progress, task: Any, meta: dict[str, Any],
) -> dict[str, Any]:
    start = prim.start_shape(direction)
    now = clock.now()
    cur = driver.measured(np.array([now]))[0]
    if abs(cur[0] - start[0]) > 1e-3 or abs(cur[1] - start[2]) > 1e-4:
        clock.sleep(driver.move_to(start))
    stats0 = lc.stats.as_dict()
    try:
        lc.read(0.0)
        clock.sleep(prim.rest_s - prim.tare_s)
        lc.read(0.0)  # drain what arrived during the rest: stale samples are not the tare's
        tare = lc.tare(prim.tare_s)
        lc.read(0.0)
    except LoadCellError as exc:
        return {"index": i, "direction": direction, "status": "incomplete",
                "file": None, "reason": f"tare failed: {exc}", "samples": 0}
    writer = TrialWriter(out, i, direction, {
        "tare": tare.tolist(), "tare_s": prim.tare_s, "primitive_sha256": prim.sha256,
        "trial_s": prim.trial_s, "start_s": prim.start_s,
    })
    t0 = driver.begin(prim, direction)
    t_first = None
    reason = None
    try:
        while True:
            blk = lc.read(0.02)
            if len(blk) == 0:
                continue
            t = blk.t_host - t0
            keep = t >= 0
            if not keep.any():
                continue
            if t_first is None:
                t_first = blk.t_sensor[keep][0]
            cmd = driver.commanded(blk.t_host[keep])
            meas = driver.measured(blk.t_host[keep])
            rows = np.column_stack([
                t[keep], blk.t_sensor[keep] - t_first, blk.seq[keep], blk.ft_seq[keep],
                blk.status[keep], blk.flag[keep], blk.ft[keep], cmd, meas,
            ])
            writer.append(rows)
            bar.update(task, completed=min(float(t[-1]), prim.trial_s))
            if t[-1] >= prim.trial_s:
                break
    except (LoadCellError, FinLinkError) as exc:
        reason = str(exc)
    except KeyboardInterrupt:
        reason = "interrupted by the user"
    stats1 = lc.stats.as_dict()
    link = {k: stats1[k] - stats0[k] for k in stats1}
    status = "complete" if reason is None else "incomplete"
    final = writer.close(status, lost=link["lost"], out_of_order=link["out_of_order"],
                         bad_lines=link["bad_lines"], **({"reason": reason} if reason else {}))
    if reason == "interrupted by the user":
        raise KeyboardInterrupt
    return {"index": i, "direction": direction, "status": status, "file": final.name,
            "samples": writer.samples, "tare": tare.tolist(), **link,
            **({"reason": reason} if reason else {})}


def simulate_session(
    out: str | Path,
    prim: Primitive,
    robot: Robot,
    coeffs: Coefficients,
    sensor: SensorModel,
    *,
    geometry: RigGeometry | None = None,
    trials_per_direction: int | None = None,
    seed: int = 0,
    progress: bool = False,
) -> dict[str, Any]:
    """A whole session on the simulated rig in virtual time (fast, deterministic)."""
    geometry = geometry or RigGeometry()
    clock = VirtualClock()
    bench = SimBench(robot, geometry, coeffs, sensor, clock, prim.sample_rate_hz, seed,
                     r0=prim.start_shape(prim.directions[0]))
    return record_session(
        out, prim, SimLoadCell(bench), SimulatedFin(bench), robot=robot, geometry=geometry,
        clock=clock, trials_per_direction=trials_per_direction, progress=progress,
        source="amoebot rig record --sim --fast",
    )


__all__ = ["RecordError", "record_session", "simulate_session", "trial_name"]
