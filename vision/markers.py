"""ArUco markers: dictionaries, the tank-marker layout file and printable marker sheets.

Units: every position and size in the layout file is in metres (tank frame: origin at one
tank corner, x along the width W, y along the height H, z up out of the water). Marker
images are written in pixels at a stated dpi so that they print at their true size.

Layout file (JSON, written by ``amoebot vision markers``, edited by the user after
measuring where the corner markers really are)::

    {"format": "amoebot-tank-markers", "version": 1,
     "units": {"position": "m", "size": "m", "height": "m"},
     "dictionary": "DICT_4X4_50", "tank_m": [W, H],
     "corners": [{"id": 0, "x": .., "y": .., "size": ..}, ...],
     "robot": {"id": 10, "size": .., "height": .., "offset": [dx, dy], "led": [lx, ly]}}

Corner markers lie flat on the tank rim (at the water plane) with the marker's top edge
toward tank +y and its left-to-right edge along tank +x. The deck marker's top edge points
to the robot's front (+x body); ``offset`` is the marker centre in the body frame and
``height`` its height above the water plane (m); ``led`` is the deck LED in the body frame.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from amoebot.shared.errors import FileFormatError
from amoebot.shared.fileio import read_json_object, write_json

FORMAT = "amoebot-tank-markers"
VERSION = 1


def aruco_dictionary(name: str) -> cv2.aruco.Dictionary:
    """The predefined ArUco dictionary called `name` (e.g. ``DICT_4X4_50``)."""
    key = name.strip().upper()
    if not key.startswith("DICT_"):
        key = "DICT_" + key
    code = getattr(cv2.aruco, key, None)
    if not isinstance(code, int):
        known = ", ".join(d for d in dir(cv2.aruco) if d.startswith("DICT_"))
        raise FileFormatError(f"unknown ArUco dictionary {name!r} (known: {known})")
    return cv2.aruco.getPredefinedDictionary(code)


def dictionary_size(name: str) -> int:
    return int(aruco_dictionary(name).bytesList.shape[0])


@dataclass(frozen=True)
class CornerMarker:
    id: int
    x: float      # centre, tank frame, m
    y: float
    size: float   # black-square side, m

    def corners_tank(self) -> np.ndarray:
        """(4, 2) ArUco corner order TL, TR, BR, BL in the tank frame (m)."""
        h = self.size / 2.0
        return np.array([[self.x - h, self.y + h], [self.x + h, self.y + h],
                         [self.x + h, self.y - h], [self.x - h, self.y - h]])


@dataclass(frozen=True)
class RobotMarker:
    id: int
    size: float                                   # m
    height: float                                 # above the water plane, m
    offset: tuple[float, float] = (0.0, 0.0)      # marker centre in the body frame, m
    led: tuple[float, float] | None = None        # deck LED in the body frame, m

    def corners_body(self) -> np.ndarray:
        """(4, 2) TL, TR, BR, BL in the body frame (m): top edge toward +x (front)."""
        h = self.size / 2.0
        c = np.array([[h, h], [h, -h], [-h, -h], [-h, h]])
        return c + np.asarray(self.offset)


@dataclass(frozen=True)
class TankMarkers:
    dictionary: str
    tank_m: tuple[float, float]
    corners: tuple[CornerMarker, ...]
    robot: RobotMarker
    source: str = field(default="", compare=False)

    def corner_ids(self) -> list[int]:
        return [c.id for c in self.corners]

    def to_json(self) -> dict[str, Any]:
        r = self.robot
        return {
            "format": FORMAT, "version": VERSION,
            "units": {"position": "m", "size": "m", "height": "m"},
            "dictionary": self.dictionary, "tank_m": list(self.tank_m),
            "corners": [{"id": c.id, "x": c.x, "y": c.y, "size": c.size} for c in self.corners],
            "robot": {"id": r.id, "size": r.size, "height": r.height,
                      "offset": list(r.offset), "led": None if r.led is None else list(r.led)},
        }

    def save(self, path: str | Path) -> None:
        write_json(path, self.to_json())


def _num(src: str, where: str, v: Any, unit: str, positive: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise FileFormatError(f"{src}: {where} must be a number in {unit}, got {v!r}")
    if positive and v <= 0:
        raise FileFormatError(f"{src}: {where} must be positive ({unit}), got {v}")
    return float(v)


def _int(src: str, where: str, v: Any, n_ids: int) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v < n_ids:
        raise FileFormatError(f"{src}: {where} must be a marker id 0..{n_ids - 1}, got {v!r}")
    return v


def _pair(src: str, where: str, v: Any) -> tuple[float, float]:
    if not isinstance(v, list | tuple) or len(v) != 2:
        raise FileFormatError(f"{src}: {where} must be [x, y] in m, got {v!r}")
    return (_num(src, where, v[0], "m"), _num(src, where, v[1], "m"))


def load_tank_markers(path: str | Path) -> TankMarkers:
    """Read and validate a tank-marker layout file (see the module docstring)."""
    return parse_tank_markers(read_json_object(path, "tank-marker file"), str(path))


def parse_tank_markers(data: Any, src: str) -> TankMarkers:
    """Validate a layout already read from JSON; `src` names it in error messages."""
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise FileFormatError(f"{src}: not a tank-marker file (format must be {FORMAT!r})")
    if data.get("version") != VERSION:
        raise FileFormatError(f"{src}: version {data.get('version')!r} not supported")
    dname = data.get("dictionary")
    if not isinstance(dname, str):
        raise FileFormatError(f"{src}: dictionary must be a name such as 'DICT_4X4_50'")
    try:
        n_ids = dictionary_size(dname)
    except FileFormatError as exc:
        raise FileFormatError(f"{src}: {exc}") from None
    tank = _pair(src, "tank_m", data.get("tank_m"))
    if tank[0] <= 0 or tank[1] <= 0:
        raise FileFormatError(f"{src}: tank_m must be positive [W, H] in m")
    corners_raw = data.get("corners")
    if not isinstance(corners_raw, list) or len(corners_raw) < 1:
        raise FileFormatError(f"{src}: corners must be a list of markers (4 recommended)")
    corners = []
    for i, c in enumerate(corners_raw):
        if not isinstance(c, dict):
            raise FileFormatError(f"{src}: corners[{i}] must be an object")
        corners.append(CornerMarker(
            id=_int(src, f"corners[{i}].id", c.get("id"), n_ids),
            x=_num(src, f"corners[{i}].x", c.get("x"), "m"),
            y=_num(src, f"corners[{i}].y", c.get("y"), "m"),
            size=_num(src, f"corners[{i}].size", c.get("size"), "m", positive=True)))
    rob = data.get("robot")
    if not isinstance(rob, dict):
        raise FileFormatError(f"{src}: robot must be an object with id, size, height (m)")
    led = rob.get("led")
    robot = RobotMarker(
        id=_int(src, "robot.id", rob.get("id"), n_ids),
        size=_num(src, "robot.size", rob.get("size"), "m", positive=True),
        height=_num(src, "robot.height", rob.get("height", 0.0), "m"),
        offset=_pair(src, "robot.offset", rob.get("offset", [0.0, 0.0])),
        led=None if led is None else _pair(src, "robot.led", led))
    ids = [c.id for c in corners] + [robot.id]
    if len(set(ids)) != len(ids):
        raise FileFormatError(f"{src}: marker ids must all differ, got {ids}")
    return TankMarkers(dictionary=dname, tank_m=tank, corners=tuple(corners), robot=robot,
                       source=src)


def default_layout(tank_m: tuple[float, float], corner_size: float = 0.10,
                   robot_size: float = 0.08, robot_height: float = 0.04,
                   dictionary: str = "DICT_4X4_50", corner_ids: tuple[int, ...] = (0, 1, 2, 3),
                   robot_id: int = 10, margin: float = 0.0) -> TankMarkers:
    """Four corner markers centred `margin` (m) outside the tank corners (on the rim)."""
    w, h = tank_m
    pos = [(-margin, -margin), (w + margin, -margin), (w + margin, h + margin),
           (-margin, h + margin)]
    corners = tuple(CornerMarker(i, x, y, corner_size)
                    for i, (x, y) in zip(corner_ids, pos, strict=True))
    robot = RobotMarker(robot_id, robot_size, robot_height, (0.0, 0.0), (-0.06, 0.0))
    return TankMarkers(dictionary, (float(w), float(h)), corners, robot)


def marker_image(dictionary: str, marker_id: int, side_px: int, border_px: int = 0) -> np.ndarray:
    """uint8 image of one marker (black square side_px) with a white quiet zone."""
    img = cv2.aruco.generateImageMarker(aruco_dictionary(dictionary), int(marker_id),
                                        int(side_px))
    if border_px:
        img = cv2.copyMakeBorder(img, border_px, border_px, border_px, border_px,
                                 cv2.BORDER_CONSTANT, value=255)
    return img


def write_marker_sheets(layout: TankMarkers, out_dir: str | Path, dpi: int = 300) -> list[str]:
    """One PNG per marker (true size at `dpi`) and one PDF with a page per marker.

    Each page carries the id and the black-square size so the print can be checked with a
    ruler; a wrong printer scale is the commonest calibration error.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.backends.backend_pdf import PdfPages

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written: list[str] = []
    items = [(f"corner_{c.id}", c.id, c.size) for c in layout.corners]
    items.append((f"robot_{layout.robot.id}", layout.robot.id, layout.robot.size))
    pdf_path = out / "markers.pdf"
    tmp_pdf = str(pdf_path) + ".tmp"
    with PdfPages(tmp_pdf) as pdf:
        for name, mid, size in items:
            side_px = max(round(size / 0.0254 * dpi), 8)
            img = marker_image(layout.dictionary, mid, side_px, border_px=side_px // 4)
            png = out / f"{name}.png"
            ok, buf = cv2.imencode(".png", img, [cv2.IMWRITE_PNG_COMPRESSION, 9])
            if not ok:
                raise FileFormatError(f"{png}: could not encode marker image")
            tmp = str(png) + ".tmp"
            Path(tmp).write_bytes(buf.tobytes())
            os.replace(tmp, png)
            written.append(str(png))
            # A4 page, marker at true size (inches) centred.
            fig = plt.figure(figsize=(8.27, 11.69))
            s_in = size / 0.0254 * 1.5  # with the quiet zone (side/4 each side)
            ax = fig.add_axes(((8.27 - s_in) / 2 / 8.27, (11.69 - s_in) / 2 / 11.69,
                               s_in / 8.27, s_in / 11.69))
            ax.imshow(img, cmap="gray", vmin=0, vmax=255, interpolation="nearest")
            ax.set_axis_off()
            fig.text(0.5, 0.08, f"{layout.dictionary} id {mid} ({name}): black square "
                     f"{size * 1000:.1f} mm - print at 100 % scale and measure",
                     ha="center", fontsize=10)
            pdf.savefig(fig)
            plt.close(fig)
    os.replace(tmp_pdf, pdf_path)
    written.append(str(pdf_path))
    return written
