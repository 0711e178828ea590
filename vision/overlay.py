"""Overlay video and summary plot: the tracked path coloured by the commanded gait.

Units: tank m, video and log time s, image px. As in the thesis' Fig. 4.14/4.16 the path
of the robot's centre is drawn in the colour of the gait the pilot commanded at that
moment, with a legend, the time and the current gait.

Codec: this OpenCV build has no H.264 encoder, so `.mp4` is written as MPEG-4 Part 2
(fourcc mp4v) and `.avi` as Motion-JPEG (MJPG); re-encode with ffmpeg if H.264 is needed.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from amoebot.shared.errors import AmoebotError
from amoebot.vision.logtime import gait_at
from amoebot.vision.render import open_writer
from amoebot.vision.video import VideoReader

GAIT_ORDER = ("forward", "backward", "half_forward", "half_backward", "turn_ccw", "turn_cw",
              "half_turn_ccw", "half_turn_cw", "steer_forward_left", "steer_forward_right",
              "steer_backward_left", "steer_backward_right", "zero")


def gait_colours(names: list[str]) -> dict[str, tuple[int, int, int]]:
    """Stable colours (BGR 0-255) per gait name; unknown names after the known ones."""
    import matplotlib

    cmap = matplotlib.colormaps["tab20"]
    ordered = [g for g in GAIT_ORDER if g in names] + sorted(set(names) - set(GAIT_ORDER))
    out = {}
    for g in ordered:
        i = (GAIT_ORDER.index(g) if g in GAIT_ORDER else 13 + len(out)) % 20
        r, gg, b, _ = cmap(i)
        out[g] = (int(b * 255), int(gg * 255), int(r * 255))
    out[""] = (128, 128, 128)
    out["zero"] = (60, 60, 60)
    return out


def codec_for(path: str) -> str:
    ext = Path(path).suffix.lower()
    if ext == ".mp4" or ext == ".m4v" or ext == ".mov":
        return "mp4v"
    if ext == ".avi":
        return "MJPG"
    raise AmoebotError(f"{path}: write the overlay as .mp4 (mp4v) or .avi (MJPG)")


def _legend(img: np.ndarray, colours: dict[str, tuple[int, int, int]], names: list[str],
            scale: float) -> None:
    x0, y0 = int(10 * scale), int(10 * scale)
    lh = int(18 * scale)
    w = int(210 * scale)
    h = lh * (len(names) + 1)
    sub = img[y0:y0 + h, x0:x0 + w]
    sub[:] = (sub * 0.4).astype(np.uint8)
    for k, n in enumerate(names):
        y = y0 + lh * (k + 1)
        cv2.line(img, (x0 + 6, y - lh // 3), (x0 + int(30 * scale), y - lh // 3),
                 colours[n], max(int(3 * scale), 2))
        cv2.putText(img, n, (x0 + int(36 * scale), y), cv2.FONT_HERSHEY_SIMPLEX,
                    0.45 * scale, (255, 255, 255), 1, cv2.LINE_AA)


def write_overlay(video: str, track: Any, log: Any, cal: Any, sync: Any, out: str,
                  progress: bool = True) -> dict[str, Any]:
    from amoebot.vision.progress import progress_bar

    codec = codec_for(out)
    t_log = sync.to_log(track["t"])
    gaits = gait_at(log, t_log)
    names_present = [g for g in dict.fromkeys(gaits) if g]
    colours = gait_colours(list(set(names_present) | set(log.gait["gait"])))
    legend_names = [g for g in GAIT_ORDER if g in names_present] + \
        [g for g in names_present if g not in GAIT_ORDER]
    uv = cal.image_point(np.column_stack([track["x"], track["y"]]), 0.0)
    head = cal.image_point(np.column_stack([track["x"] + 0.08 * np.cos(track["theta"]),
                                            track["y"] + 0.08 * np.sin(track["theta"])]), 0.0)
    with VideoReader(video) as vr:
        scale = max(vr.size[1] / 720.0, 0.6)
        tmp = out + ".part" + Path(out).suffix
        writer = open_writer(tmp, codec, vr.fps if vr.fps > 0 else 30.0, vr.size)
        trail = np.zeros((vr.size[1], vr.size[0], 3), np.uint8)
        mask = np.zeros((vr.size[1], vr.size[0]), np.uint8)
        thick = max(int(round(3 * scale)), 2)
        n = 0
        try:
            with progress_bar("overlay", min(vr.frame_count, track.n) or None,
                              enabled=progress) as advance:
                for i, t, frame in vr.frames():
                    if i >= track.n:
                        break
                    if i > 0:
                        p0 = tuple(np.round(uv[i - 1]).astype(int))
                        p1 = tuple(np.round(uv[i]).astype(int))
                        col = colours.get(gaits[i], (128, 128, 128))
                        cv2.line(trail, p0, p1, col, thick, cv2.LINE_AA)
                        cv2.line(mask, p0, p1, 255, thick, cv2.LINE_AA)
                    cv2.copyTo(trail, mask, frame)  # in place: no full-frame boolean copy
                    c = tuple(np.round(uv[i]).astype(int))
                    cv2.arrowedLine(frame, c, tuple(np.round(head[i]).astype(int)),
                                    (255, 255, 255), thick, cv2.LINE_AA, tipLength=0.3)
                    _legend(frame, colours, legend_names, scale)
                    txt = (f"t = {t:7.2f} s   log {t_log[i]:7.2f} s   gait: "
                           f"{gaits[i] or '-'}")
                    fs = 0.55 * scale
                    (tw, th), _ = cv2.getTextSize(txt, cv2.FONT_HERSHEY_SIMPLEX, fs, 1)
                    y = vr.size[1] - int(10 * scale)
                    x0 = int(10 * scale)
                    band = frame[y - th - 6:y + 6, x0 - 4:x0 + tw + 4]
                    band[:] = (band * 0.35).astype(np.uint8)
                    cv2.putText(frame, txt, (x0, y), cv2.FONT_HERSHEY_SIMPLEX, fs,
                                (255, 255, 255), 1, cv2.LINE_AA)
                    writer.write(frame)
                    n += 1
                    advance()
        finally:
            writer.release()
    os.replace(tmp, out)
    return {"frames": n, "codec": codec, "gaits": legend_names}


def summary_plot(track: Any, log: Any, sync: Any, tank_m: tuple[float, float], out: str,
                 title: str = "") -> str:
    """PNG of the whole path in the tank, coloured by gait, with start/end and headings."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection

    t_log = sync.to_log(track["t"])
    gaits = gait_at(log, t_log)
    names = [g for g in dict.fromkeys(gaits) if g]
    colours = gait_colours(list(set(names) | set(log.gait["gait"])))
    rgb = {k: (v[2] / 255, v[1] / 255, v[0] / 255) for k, v in colours.items()}
    x, y, th = track["x"], track["y"], track["theta"]
    # Zoom on the path (the AmoeBot is slow: a run may cover only centimetres).
    pad = max(0.05, 0.2 * max(np.ptp(x), np.ptp(y)))
    xlim = (max(x.min() - pad, -0.05), min(x.max() + pad, tank_m[0] + 0.05))
    ylim = (max(y.min() - pad, -0.05), min(y.max() + pad, tank_m[1] + 0.05))
    aspect = (ylim[1] - ylim[0]) / (xlim[1] - xlim[0])
    fig, ax = plt.subplots(figsize=(9, float(np.clip(7 * aspect + 1.2, 3.0, 10.0))))
    ax.add_patch(plt.Rectangle((0, 0), tank_m[0], tank_m[1], fill=False, color="0.3"))
    seg = np.stack([np.column_stack([x[:-1], y[:-1]]), np.column_stack([x[1:], y[1:]])], 1)
    ax.add_collection(LineCollection(seg, colors=[rgb.get(g, (0.5, 0.5, 0.5))
                                                  for g in gaits[1:]], linewidths=2.5))
    step = max(len(x) // 25, 1)
    ax.quiver(x[::step], y[::step], np.cos(th[::step]), np.sin(th[::step]), color="0.2",
              scale=30, width=0.003, alpha=0.5)
    ax.plot(x[0], y[0], "o", color="green", label="start")
    ax.plot(x[-1], y[-1], "s", color="red", label="end")
    for g in [g for g in GAIT_ORDER if g in names] + [g for g in names if g not in GAIT_ORDER]:
        ax.plot([], [], color=rgb[g], lw=3, label=g)
    ax.set_aspect("equal")
    ax.set_xlim(*xlim)
    ax.set_ylim(*ylim)
    ax.set_xlabel("x (m, tank frame)")
    ax.set_ylabel("y (m)")
    dur = track["t"][-1] - track["t"][0]
    ax.set_title(title or f"tracked path, {dur:.1f} s, coloured by commanded gait")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    fig.tight_layout()
    tmp = out + ".tmp"
    fig.savefig(tmp, format="png", dpi=120)
    plt.close(fig)
    os.replace(tmp, out)
    return out
