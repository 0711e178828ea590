"""`amoebot vision ...`: markers, render, calibrate, track, sync, overlay, validate.

Units on the command line: m, s, px, as each option's help says.
"""

from __future__ import annotations

from pathlib import Path

import click


def _floats(text: str, n: int | None, what: str, unit: str) -> tuple[float, ...]:
    try:
        vals = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise click.BadParameter(f"{what} must be comma-separated numbers ({unit}), "
                                 f"got {text!r}") from None
    if n is not None and len(vals) != n:
        raise click.BadParameter(f"{what} needs {n} comma-separated numbers ({unit}), "
                                 f"got {text!r}")
    return vals


@click.group()
def vision() -> None:
    """Overhead video: markers, calibration, tracking, sync with the pilot log, overlays,
    validation against the model, and synthetic video for tests."""


@vision.command()
@click.option("--out", "out_dir", required=True, type=click.Path(file_okay=False),
              help="Folder for the PNGs, markers.pdf and tank_markers.json.")
@click.option("--tank", default="1.2,0.9", show_default=True,
              help="Tank inner size W,H (m); corner markers go on its corners.")
@click.option("--dictionary", default="DICT_4X4_50", show_default=True)
@click.option("--corner-size", default=0.10, show_default=True, help="Corner marker side (m).")
@click.option("--robot-size", default=0.08, show_default=True, help="Deck marker side (m).")
@click.option("--robot-height", default=0.04, show_default=True,
              help="Deck marker height above the water (m).")
@click.option("--robot-id", default=10, show_default=True)
@click.option("--corner-ids", default="0,1,2,3", show_default=True)
@click.option("--dpi", default=300, show_default=True, help="PNG resolution (dots/inch).")
def markers(out_dir: str, tank: str, dictionary: str, corner_size: float, robot_size: float,
            robot_height: float, robot_id: int, corner_ids: str, dpi: int) -> None:
    """Printable ArUco markers (PNG at true size, one PDF page each) and a layout file."""
    from amoebot.vision.markers import default_layout, dictionary_size, write_marker_sheets

    w, h = _floats(tank, 2, "--tank", "m")
    ids = tuple(int(v) for v in _floats(corner_ids, None, "--corner-ids", "integers"))
    n = dictionary_size(dictionary)
    bad = [i for i in (*ids, robot_id) if not 0 <= i < n]
    if bad or len(set((*ids, robot_id))) != len(ids) + 1:
        raise click.BadParameter(f"marker ids must differ and lie in 0..{n - 1} for "
                                 f"{dictionary}, got corners {ids} and robot {robot_id}")
    if min(w, h, corner_size, robot_size) <= 0:
        raise click.BadParameter("--tank, --corner-size and --robot-size must be positive (m)")
    layout = default_layout((w, h), corner_size, robot_size, robot_height, dictionary,
                            ids, robot_id)
    files = write_marker_sheets(layout, out_dir, dpi)
    layout_path = str(Path(out_dir) / "tank_markers.json")
    layout.save(layout_path)
    for f in files:
        click.echo(f"wrote {f}")
    click.echo(f"wrote {layout_path}  (measure where the corner markers really are and "
               "edit x, y (m, marker centres) there)")


@vision.command("synth-run")
@click.option("--out", "out_dir", required=True, type=click.Path(file_okay=False))
@click.option("--cycles", default=3, show_default=True, help="Cycles per gait.")
@click.option("--period", default=2.0, show_default=True, help="Gait period (s).")
def synth_run(out_dir: str, cycles: int, period: float) -> None:
    """A synthetic run without the emulator: the model swims forward, turn_ccw, forward,
    steer_forward_right; writes truth.csv, pilot.jsonl (with two LED sync flashes) and
    gaits.amoebot (the shipped library with this period) into OUT."""
    from amoebot.shared.clikit import robot_from_context
    from amoebot.vision.synthetic import make_run, write_demo_library

    if cycles < 1 or period <= 0:
        raise click.BadParameter("--cycles must be >= 1 and --period positive (s)")
    run = make_run(out_dir, robot_from_context(), cycles_per_gait=cycles, period_s=period)
    lib = write_demo_library(Path(out_dir) / "gaits.amoebot", period)
    click.echo(f"wrote {run.truth_path}, {run.log_path} and {lib} "
               f"(log clock = truth clock + {run.log_lead_s} s)")


@vision.command()
@click.option("--truth", "truth_path", required=True, type=click.Path(dir_okay=False),
              help="Ground-truth pose log (CSV, amoebot truth log v1).")
@click.option("--out", required=True, type=click.Path(dir_okay=False),
              help="Video to write (.avi; lossless HuffYUV by default).")
@click.option("--tank-markers", "markers_path", type=click.Path(dir_okay=False),
              help="Marker layout (default: corner markers on the truth log's tank corners, "
                   "written next to the clip as <out>.markers.json).")
@click.option("--fps", default=30.0, show_default=True, help="Frames per second.")
@click.option("--size", default="640x480", show_default=True, help="Frame size WxH (px).")
@click.option("--camera-height", default=2.0, show_default=True, help="m above the water.")
@click.option("--distortion", default="", help="Lens distortion k1,k2,p1,p2,k3 (OpenCV).")
@click.option("--noise", default=2.0, show_default=True, help="Sensor noise (grey levels).")
@click.option("--lighting", default=0.25, show_default=True, help="Gain drop across frame.")
@click.option("--exposure", default=0.0, show_default=True, help="Motion-blur exposure (s).")
@click.option("--dropout", default=0.0, show_default=True,
              help="Fraction of frames with glare on the deck marker.")
@click.option("--occlusion", multiple=True, help="T0:T1 (s): a hand over the robot.")
@click.option("--codec", default="HFYU", show_default=True,
              help="FourCC: HFYU or FFV1 (lossless), MJPG (lossy).")
@click.option("--seed", default=0, show_default=True)
@click.option("--charuco-out", type=click.Path(dir_okay=False),
              help="Also render a ChArUco board clip through the same lens (for testing "
                   "`vision calibrate --charuco`).")
@click.option("--board", default="7,5,0.1,0.075", show_default=True,
              help="ChArUco board for --charuco-out: SQUARES_X,SQUARES_Y,SQUARE_M,MARKER_M.")
@click.option("--start", "t_start", type=float, help="First frame at this truth time (s).")
@click.option("--end", "t_end", type=float, help="Last frame at or before this time (s).")
@click.option("--quiet", is_flag=True, help="No progress bar.")
def render(truth_path: str, out: str, markers_path: str | None, fps: float, size: str,
           camera_height: float, distortion: str, noise: float, lighting: float,
           exposure: float, dropout: float, occlusion: tuple[str, ...], codec: str, seed: int,
           charuco_out: str | None, board: str, t_start: float | None, t_end: float | None,
           quiet: bool) -> None:
    """Synthetic overhead video of the robot from a ground-truth pose log."""
    from amoebot.shared.clikit import robot_from_context
    from amoebot.shared.truth_log import read_truth
    from amoebot.vision.markers import default_layout, load_tank_markers
    from amoebot.vision.render import RenderOptions, render_video

    try:
        w, h = (int(v) for v in size.lower().split("x"))
    except ValueError:
        raise click.BadParameter(f"--size must be WxH in px, got {size!r}") from None
    if w < 64 or h < 48:
        raise click.BadParameter(f"--size must be at least 64x48 px, got {size!r}")
    if fps <= 0 or noise < 0 or exposure < 0 or camera_height <= 0:
        raise click.BadParameter("--fps and --camera-height must be positive, --noise and "
                                 "--exposure not negative (s)")
    occ = [tuple(_floats(o.replace(":", ","), 2, "--occlusion", "s")) for o in occlusion]
    if any(b <= a for a, b in occ):
        raise click.BadParameter("--occlusion T0:T1 needs T1 > T0 (s)")
    if not 0 <= dropout <= 1:
        raise click.BadParameter("--dropout must be a fraction in [0, 1]")
    truth = read_truth(truth_path)
    if markers_path:
        layout = load_tank_markers(markers_path)
    else:
        layout = default_layout(truth.tank_m)
        markers_path = out + ".markers.json"
        layout.save(markers_path)
        click.echo(f"wrote {markers_path}")
    opts = RenderOptions(fps=fps, size=(w, h), camera_height_m=camera_height,
                         distortion=_floats(distortion, 5, "--distortion", "1")
                         if distortion else (), noise_sigma=noise, lighting=lighting,
                         exposure_s=exposure, dropout=dropout, occlusions=occ, codec=codec,
                         seed=seed, t_start=t_start, t_end=t_end)
    meta = render_video(truth, out, robot_from_context(), layout, opts, progress=not quiet)
    click.echo(f"wrote {out} ({meta['frames']} frames, {codec}, {w}x{h} px at {fps:g} fps) "
               f"and {out}.render.json")
    if charuco_out:
        from amoebot.vision.camera import Camera
        from amoebot.vision.render import render_charuco_clip

        b = _floats(board, 4, "--board", "count,count,m,m")
        cam = Camera.over_tank(layout.tank_m, opts.size, opts.camera_height_m, opts.tilt_m,
                               dist=opts.distortion or None)
        n = render_charuco_clip(cam, (int(b[0]), int(b[1]), b[2], b[3]), layout.dictionary,
                                charuco_out, seed=seed)
        click.echo(f"wrote {charuco_out} ({n} views of a {int(b[0])}x{int(b[1])} ChArUco "
                   f"board, {layout.dictionary})")


@vision.command()
@click.argument("source", type=click.Path(dir_okay=False))
@click.option("--tank-markers", "markers_path", required=True, type=click.Path(dir_okay=False),
              help="Marker layout (JSON from `amoebot vision markers`, positions in m).")
@click.option("--out", required=True, type=click.Path(dir_okay=False), help="calib.json")
@click.option("--charuco", type=click.Path(dir_okay=False),
              help="Clip of a ChArUco board for lens calibration (optional).")
@click.option("--board", help="ChArUco board SQUARES_X,SQUARES_Y,SQUARE_M,MARKER_M.")
@click.option("--camera-height", type=float, help="Camera height above the water (m), "
              "when the view is too straight-down to estimate it.")
@click.option("--frames", "n_frames", default=15, show_default=True,
              help="Frames of a video to use (median of detections).")
def calibrate(source: str, markers_path: str, out: str, charuco: str | None,
              board: str | None, camera_height: float | None, n_frames: int) -> None:
    """Homography image -> tank plane from the corner markers in SOURCE (video or image)."""
    from amoebot.vision.calibrate import calibrate as run
    from amoebot.vision.markers import load_tank_markers

    layout = load_tank_markers(markers_path)
    b = None
    if board:
        v = _floats(board, 4, "--board", "count,count,m,m")
        b = (int(v[0]), int(v[1]), v[2], v[3])
    if camera_height is not None and camera_height <= 0:
        raise click.BadParameter("--camera-height must be positive (m)")
    cal = run(source, layout, charuco, b, camera_height, n_frames)
    cal.save(out)
    m = cal.meta
    click.echo(f"wrote {out}: {m['inliers']}/{m['points']} corner points, reprojection "
               f"{m['reprojection_rms_px']:.2f} px rms ({m['reprojection_max_px']:.2f} max), "
               f"{m['tank_rms_mm']:.2f} mm rms on the tank plane")
    C = cal.camera_centre_m
    click.echo(f"camera centre ({C[0]:.3f}, {C[1]:.3f}) m, {C[2]:.3f} m above the water "
               f"[{m['camera_centre_method']}]; lens: {m['lens']}")
    if m["corner_ids_missing"]:
        click.echo(f"warning: corner markers {m['corner_ids_missing']} not found", err=True)


@vision.command()
@click.argument("video", type=click.Path(dir_okay=False))
@click.option("--calib", "calib_path", required=True, type=click.Path(dir_okay=False))
@click.option("--out", required=True, type=click.Path(dir_okay=False), help="track.csv")
@click.option("--max-frames", type=int, help="Stop after this many frames.")
@click.option("--mat", "mat_path", type=click.Path(dir_okay=False),
              help="Also write the track as a MATLAB .mat file.")
@click.option("--quiet", is_flag=True, help="No progress bar.")
def track(video: str, calib_path: str, out: str, max_frames: int | None,
          mat_path: str | None, quiet: bool) -> None:
    """Track the deck marker: detection -> pose -> Kalman filter -> RTS smoother."""
    from amoebot.vision.calibrate import load_calibration
    from amoebot.vision.track import track_video
    from amoebot.vision.track_file import export_track_mat, read_track

    cal = load_calibration(calib_path)
    cols, st = track_video(video, cal, out, progress=not quiet, max_frames=max_frames,
                           calib_path=calib_path)
    if mat_path:
        export_track_mat(read_track(out), mat_path)
        click.echo(f"wrote {mat_path}")
    q = list(cols["quality"])
    click.echo(f"wrote {out}: {st.frames} frames, {st.detected} detections "
               f"({q.count('gated')} gated as outliers, {q.count('predicted')} predicted)")


def _calibration_for(track_obj, calib_path: str | None):
    """--calib, else the calibration the track file names (as written, or beside it)."""
    from amoebot.shared.errors import FileFormatError
    from amoebot.vision.calibrate import load_calibration

    if calib_path:
        return load_calibration(calib_path)
    named = track_obj.meta.get("calib", "")
    for cand in (Path(named), Path(track_obj.path).parent / Path(named).name):
        if named and cand.is_file():
            return load_calibration(cand)
    raise FileFormatError(f"{track_obj.path}: names calibration {named!r}, which is not "
                          "there; give --calib")


def _sync_from_options(sync_path: str | None, offset: float | None):
    from amoebot.vision.sync import SyncResult, load_sync

    if offset is not None:
        return SyncResult("manual (--offset)", float(offset), 0.0, 1.0)
    if sync_path:
        return load_sync(sync_path)
    return None


def _xcorr(track_obj, log, robot):
    import numpy as np

    from amoebot.shared.hydro import AmoebotModel
    from amoebot.vision.logtime import predicted_motion
    from amoebot.vision.sync import sync_xcorr

    sim = predicted_motion(log, AmoebotModel(robot))
    return sync_xcorr(track_obj, sim.t, np.hypot(sim.xi[:, 0], sim.xi[:, 1]), sim.xi[:, 2])


@vision.command()
@click.argument("video", type=click.Path(dir_okay=False))
@click.option("--track", "track_path", required=True, type=click.Path(dir_okay=False))
@click.option("--log", "log_path", required=True, type=click.Path(dir_okay=False),
              help="Pilot log (JSON lines).")
@click.option("--out", required=True, type=click.Path(dir_okay=False), help="sync.json")
@click.option("--calib", "calib_path", type=click.Path(dir_okay=False),
              help="Calibration (default: the one named in the track file).")
@click.option("--led-region", help="X,Y,W,H (px): a fixed image region holding the LED.")
@click.option("--led-colour", type=click.Choice(["red", "green", "blue", "white"]),
              default="red", show_default=True, help="Colour of the deck LED.")
@click.option("--method", type=click.Choice(["auto", "led", "xcorr"]), default="auto",
              show_default=True)
@click.option("--offset", type=float, help="Manual override: t_log - t_video (s).")
@click.option("--quiet", is_flag=True, help="No progress bar.")
def sync(video: str, track_path: str, log_path: str, out: str, calib_path: str | None,
         led_region: str | None, led_colour: str, method: str, offset: float | None,
         quiet: bool) -> None:
    """Find the offset (and drift) from video time to pilot-log time."""
    from amoebot.shared.clikit import robot_from_context
    from amoebot.shared.pilot_log import read_pilot_log
    from amoebot.vision.sync import SyncError, led_signal, sync_led
    from amoebot.vision.track_file import read_track

    tr = read_track(track_path)
    log = read_pilot_log(log_path)
    res = _sync_from_options(None, offset)
    led_failure = ""
    if res is None and method in ("auto", "led"):
        region = tuple(int(v) for v in _floats(led_region, 4, "--led-region", "px")) \
            if led_region else None
        cal = _calibration_for(tr, calib_path) if region is None else None
        try:
            t, sig, how = led_signal(video, tr, cal, region,  # type: ignore[arg-type]
                                     progress=not quiet, colour=led_colour)
            res = sync_led(t, sig, log.sync["t"])
            if res.detail["pairing"].startswith("ambiguous"):
                # One flash, several sync records: let the motion say which one it was.
                hint = _xcorr(tr, log, robot_from_context())
                res = sync_led(t, sig, log.sync["t"], hint_offset=hint.offset_s)
            res.detail["led_sampling"] = how
        except SyncError as exc:
            if method == "led":
                raise
            led_failure = str(exc)
    if res is None:
        res = _xcorr(tr, log, robot_from_context())
        if led_failure:
            res.detail["led_failure"] = led_failure
    res.save(out)
    if led_failure:
        click.echo(f"LED sync failed ({led_failure}); fell back to cross-correlation")
    click.echo(res.summary())
    click.echo(f"wrote {out}")


@vision.command()
@click.argument("video", type=click.Path(dir_okay=False))
@click.option("--track", "track_path", required=True, type=click.Path(dir_okay=False))
@click.option("--log", "log_path", required=True, type=click.Path(dir_okay=False))
@click.option("--out", required=True, type=click.Path(dir_okay=False),
              help="overlay.mp4 (mp4v) or overlay.avi (MJPG): no H.264 encoder here.")
@click.option("--calib", "calib_path", type=click.Path(dir_okay=False),
              help="Calibration (default: the one named in the track file).")
@click.option("--sync", "sync_path", type=click.Path(dir_okay=False), help="sync.json")
@click.option("--offset", type=float, help="t_log - t_video (s) instead of --sync.")
@click.option("--summary", "summary_path", type=click.Path(dir_okay=False),
              help="Summary PNG of the whole path (default: <out>.png).")
@click.option("--quiet", is_flag=True)
def overlay(video: str, track_path: str, log_path: str, out: str, calib_path: str | None,
            sync_path: str | None, offset: float | None, summary_path: str | None,
            quiet: bool) -> None:
    """The trajectory on the video coloured by the commanded gait, plus a summary PNG."""
    from amoebot.shared.clikit import robot_from_context
    from amoebot.shared.pilot_log import read_pilot_log
    from amoebot.vision.overlay import summary_plot, write_overlay
    from amoebot.vision.track_file import read_track

    tr = read_track(track_path)
    log = read_pilot_log(log_path)
    cal = _calibration_for(tr, calib_path)
    res = _sync_from_options(sync_path, offset)
    if res is None:
        res = _xcorr(tr, log, robot_from_context())
        click.echo(f"no --sync/--offset: {res.summary()}")
    info = write_overlay(video, tr, log, cal, res, out, progress=not quiet)
    png = summary_path or str(Path(out).with_suffix(".png"))
    summary_plot(tr, log, res, cal.layout.tank_m, png)
    click.echo(f"wrote {out} ({info['frames']} frames, codec {info['codec']}: this OpenCV "
               "build has no H.264 encoder) and the summary {}".format(png))


def _library_coefficients(lib):
    """The mass_quadratic coefficients the gait library was built with, if it says."""
    from amoebot.shared.robot import COEFF_NAMES, Coefficients

    try:
        vals = lib.meta["coefficients"]["mass_quadratic"]["values"]
        return Coefficients(*(float(vals[n]) for n in COEFF_NAMES))
    except (KeyError, TypeError, ValueError):
        return None


@vision.command()
@click.option("--track", "track_path", required=True, type=click.Path(dir_okay=False))
@click.option("--log", "log_path", required=True, type=click.Path(dir_okay=False))
@click.option("--gaits", "gaits_path", required=True, type=click.Path(dir_okay=False),
              help="Gait library (periods and the library's predictions).")
@click.option("--sync", "sync_path", type=click.Path(dir_okay=False), help="sync.json")
@click.option("--offset", type=float, help="t_log - t_video (s) instead of --sync.")
@click.option("--coeffs", "coeffs_path", type=click.Path(dir_okay=False),
              help="Coefficients file for the model (default: the library's, else the "
                   "robot description's mass_quadratic set).")
@click.option("--shapes", "shape_source", type=click.Choice(["auto", "telemetry", "windows"]),
              default="auto", show_default=True,
              help="Drive the model with the measured shapes (telemetry) or the commanded "
                   "windows; auto = telemetry when logged at >= 5 Hz.")
@click.option("--out-dir", default=".", show_default=True, type=click.Path(file_okay=False),
              help="Where validation.csv and validation.png go.")
def validate(track_path: str, log_path: str, gaits_path: str, sync_path: str | None,
             offset: float | None, coeffs_path: str | None, shape_source: str,
             out_dir: str) -> None:
    """Tracked displacement/rotation per gait cycle vs. the model's prediction."""
    import numpy as np
    from rich.console import Console
    from rich.table import Table

    from amoebot.shared.clikit import robot_from_context
    from amoebot.shared.gaits.library import load_library
    from amoebot.shared.hydro import AmoebotModel
    from amoebot.shared.pilot_log import read_pilot_log
    from amoebot.vision.logtime import predicted_motion
    from amoebot.vision.track_file import read_track
    from amoebot.vision.validate import (
        ValidationError,
        cycles,
        plot_validation,
        summarise,
        write_cycles_csv,
    )

    robot = robot_from_context()
    tr = read_track(track_path)
    log = read_pilot_log(log_path)
    lib = load_library(gaits_path)
    model = AmoebotModel(robot)
    coeff_source = "robot description (mass_quadratic)"
    if coeffs_path:
        from amoebot.shared.coeffs_file import read_coefficients

        model = model.with_coeffs(read_coefficients(coeffs_path)[0])
        coeff_source = coeffs_path
    else:
        lib_c = _library_coefficients(lib)
        if lib_c is not None:
            model = model.with_coeffs(lib_c)
            coeff_source = f"{gaits_path} (mass_quadratic, the library's)"
    from amoebot.vision.logtime import logged_shapes

    used = logged_shapes(log, shape_source)[2]
    sim = predicted_motion(log, model, source=shape_source)
    res = _sync_from_options(sync_path, offset)
    if res is None:
        from amoebot.vision.sync import sync_xcorr

        res = sync_xcorr(tr, sim.t, np.hypot(sim.xi[:, 0], sim.xi[:, 1]), sim.xi[:, 2])
    click.echo(res.summary())
    cyc = cycles(log, lib, res.to_log(tr["t"]), tr.pose, sim.t, sim.g,
                 detected=np.isfinite(tr["det_x"]))
    if not cyc:
        raise ValidationError(f"{log_path}: no complete gait cycle inside the tracked "
                              "period (check the sync and that non-zero gaits were run)")
    rows = summarise(cyc)
    if not rows:
        raise ValidationError(f"{track_path}: every gait cycle falls in an occlusion (no "
                              "detection near its start or end)")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    write_cycles_csv(cyc, str(out / "validation.csv"))
    plot_validation(rows, cyc, str(out / "validation.png"))
    t = Table(title="per-cycle motion: tracked vs model (logged shapes) vs library")
    for h in ("gait", "cycles", "dx mm trk/mod/lib", "dy mm trk/mod/lib",
              "dθ deg trk/mod/lib", "rms err dx,dy mm / dθ deg"):
        t.add_column(h)
    for r in rows:
        f = [1000, 1000, 180 / np.pi]
        cells = [f"{r['tracked'][j] * f[j]:+.1f} / {r['model'][j] * f[j]:+.1f} / "
                 f"{r['library'][j] * f[j]:+.1f}" for j in range(3)]
        e = r["rms_error"]
        t.add_row(r["gait"], str(r["cycles"]), *cells,
                  f"{e[0] * 1000:.1f}, {e[1] * 1000:.1f} / {np.degrees(e[2]):.2f}")
    Console().print(t)
    click.echo(f"model: coefficients from {coeff_source}, driven by the {used}; wrote "
               f"{out / 'validation.csv'} and {out / 'validation.png'}")
