"""Video input with the file's own timestamps, and a clear stop on truncated files.

Units: t in s from the first frame (the container's presentation times, read through
OpenCV's FFmpeg backend), never assumed from a nominal frame rate; sizes in px.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np

from amoebot.shared.errors import AmoebotError

IMAGE_SUFFIXES = {".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff"}


class VideoError(AmoebotError):
    """A video that cannot be opened, or that ends before its header says it should."""


def is_image(path: str | Path) -> bool:
    return Path(path).suffix.lower() in IMAGE_SUFFIXES


class VideoReader:
    def __init__(self, path: str | Path):
        self.path = str(path)
        if not Path(self.path).is_file():
            raise VideoError(f"{self.path}: no such video file")
        self._cap = cv2.VideoCapture(self.path, cv2.CAP_FFMPEG)
        if not self._cap.isOpened():
            raise VideoError(f"{self.path}: OpenCV/FFmpeg cannot open this video "
                             "(unknown container or codec?)")
        self.fps = float(self._cap.get(cv2.CAP_PROP_FPS) or 0.0)
        self.frame_count = int(self._cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0)
        self.size = (int(self._cap.get(cv2.CAP_PROP_FRAME_WIDTH)),
                     int(self._cap.get(cv2.CAP_PROP_FRAME_HEIGHT)))
        self.codec = int(self._cap.get(cv2.CAP_PROP_FOURCC) or 0).to_bytes(4, "little").decode(
            "latin-1").strip("\x00")
        self.frames_read = 0
        self.stop_reason = ""

    @property
    def duration_s(self) -> float:
        return self.frame_count / self.fps if self.fps > 0 else float("nan")

    def frames(self, max_frames: int | None = None, step: int = 1
               ) -> Iterator[tuple[int, float, np.ndarray]]:
        """(index, t s, BGR frame). Sets `stop_reason` to "" at a clean end, or a sentence
        when the stream ends early (truncated or corrupt)."""
        last_t = -np.inf
        i = 0
        while max_frames is None or i < max_frames:
            ok, frame = self._cap.read()
            if not ok or frame is None:
                expected = self.frame_count
                # Some containers only estimate the count (duration x mean rate): call it
                # truncated only when the stream also stops well before the duration.
                short_in_time = self.fps <= 0 or last_t < (expected - 2) / self.fps
                if max_frames is None and expected > 0 and i < expected - 1 and short_in_time:
                    self.stop_reason = (
                        f"{self.path}: the video ends at frame {i} of the {expected} its "
                        f"header announces (t = {max(last_t, 0):.3f} s): truncated or corrupt")
                break
            t = self._cap.get(cv2.CAP_PROP_POS_MSEC) / 1000.0
            if not np.isfinite(t) or (i > 0 and t <= last_t):
                if self.fps <= 0:
                    raise VideoError(f"{self.path}: no frame timestamps and no frame rate")
                t = i / self.fps  # the backend gave no usable timestamp for this frame
            last_t = t
            self.frames_read = i + 1
            if i % step == 0:
                yield i, t, frame
            i += 1

    def close(self) -> None:
        self._cap.release()

    def __enter__(self) -> VideoReader:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
