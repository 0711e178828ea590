"""ArUco detection through OpenCV's 5.x `cv2.aruco.ArucoDetector`.

Units: pixels (pixel-centre convention, u right, v down). An empty detection is an empty
tuple/array in OpenCV 5, never None; both are handled. Only the ids in use are accepted,
and the tracker may pass a region of interest around the predicted pose (detection cost
grows with the searched area; PITFALLS.md, opencv #26683).
"""

from __future__ import annotations

import cv2
import numpy as np

from amoebot.vision.markers import aruco_dictionary


def detector_parameters(aruco3: bool = False) -> cv2.aruco.DetectorParameters:
    p = cv2.aruco.DetectorParameters()
    # Sub-pixel corners: the pose accuracy (mm, < 1 deg) depends on them.
    p.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    p.cornerRefinementWinSize = 3
    p.cornerRefinementMaxIterations = 30
    p.cornerRefinementMinAccuracy = 0.01
    if aruco3:  # faster full-frame search (opencv_contrib #3151)
        p.useAruco3Detection = True
        p.minSideLengthCanonicalImg = 16
        p.minMarkerLengthRatioOriginalImg = 0.01
    return p


class MarkerDetector:
    """Detect markers of one dictionary, keeping only `ids` (None = any id)."""

    def __init__(self, dictionary: str, ids: list[int] | None = None, aruco3: bool = False,
                 refine: bool = True):
        self.dictionary = dictionary
        self.refine = refine
        self._cells = aruco_dictionary(dictionary).markerSize + 2
        self.ids = None if ids is None else {int(i) for i in ids}
        self._det = cv2.aruco.ArucoDetector(aruco_dictionary(dictionary),
                                            detector_parameters(aruco3))

    def detect(self, image: np.ndarray, roi: tuple[int, int, int, int] | None = None
               ) -> dict[int, np.ndarray]:
        """{id: (4, 2) corners TL, TR, BR, BL in full-image pixels}. `roi` = (x, y, w, h).
        Colour images are cropped before the grey conversion (cheap on 1080p frames)."""
        x0 = y0 = 0
        if roi is not None:
            x0, y0, w, h = roi
            H, W = image.shape[:2]
            x0, y0 = max(int(x0), 0), max(int(y0), 0)
            x1, y1 = min(int(x0 + w), W), min(int(y0 + h), H)
            if x1 - x0 < 8 or y1 - y0 < 8:
                return {}
            image = image[y0:y1, x0:x1]
        gray = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
        corners, ids, _ = self._det.detectMarkers(gray)
        if ids is None or len(ids) == 0:
            return {}
        out: dict[int, np.ndarray] = {}
        for c, i in zip(corners, np.asarray(ids).reshape(-1), strict=True):
            i = int(i)
            if self.ids is not None and i not in self.ids:
                continue
            ci = np.asarray(c, dtype=np.float64).reshape(4, 2)
            if self.refine:
                ci = refine_corners(gray, ci, self._cells)
            out[i] = ci + np.array([x0, y0])
        return out

    def rejected_count(self, image: np.ndarray) -> int:
        """Candidate squares that failed decoding (for the no-marker diagnosis)."""
        gray = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
        _, _, rejected = self._det.detectMarkers(gray)
        return len(rejected)


def refine_corners(gray: np.ndarray, corners: np.ndarray, cells: int) -> np.ndarray:
    """Sub-pixel corners from straight-line fits to the marker's four outer edges.

    OpenCV's corner refinement treats each corner alone and is biased on the L-shaped
    corner of a marker by an amount that depends on the marker's angle (about 1 deg of
    heading on a 30 px marker). Here each outer edge (black border inside, white quiet zone
    outside) is located to sub-pixel precision at many points along it, from where its
    profile crosses half-way between dark and bright; a line is fitted to each edge and
    the corners are the intersections of adjacent lines. Falls back to the input when the
    edges are not clean (glare, occlusion). `corners` (4, 2) TL, TR, BR, BL in px.
    """
    c = np.asarray(corners, dtype=np.float64).reshape(4, 2)
    side = np.linalg.norm(np.roll(c, -1, axis=0) - c, axis=1)
    if side.min() < 8:
        return c
    cell = side.mean() / cells
    reach_in = min(3.0, 0.8 * cell)
    reach_out = min(3.0, 0.8 * cell)
    n_s = int(np.clip(side.min() * 0.7, 6, 64))
    s = np.linspace(0.15, 0.85, n_s)
    offs = np.arange(-reach_in, reach_out + 1e-9, 0.25)
    p0, p1 = c, np.roll(c, -1, axis=0)
    d = (p1 - p0) / side[:, None]
    nrm = np.stack([d[:, 1], -d[:, 0]], axis=1)
    centre = c.mean(axis=0)
    mid = (p0 + p1) / 2
    flip = np.sign(np.sum(nrm * (mid - centre), axis=1))
    nrm *= flip[:, None]                                   # outward normals
    base = p0[:, None, :] + (p1 - p0)[:, None, :] * s[None, :, None]      # (4, n_s, 2)
    pts = base[:, :, None, :] + nrm[:, None, None, :] * offs[None, None, :, None]
    mx = pts[..., 0].reshape(4 * n_s, -1).astype(np.float32)
    my = pts[..., 1].reshape(4 * n_s, -1).astype(np.float32)
    # Only the marker's neighbourhood is converted to float (not a whole 1080p frame).
    px0 = max(int(np.floor(mx.min())) - 2, 0)
    py0 = max(int(np.floor(my.min())) - 2, 0)
    px1 = min(int(np.ceil(mx.max())) + 3, gray.shape[1])
    py1 = min(int(np.ceil(my.max())) + 3, gray.shape[0])
    if px1 - px0 < 4 or py1 - py0 < 4:
        return c
    g = gray[py0:py1, px0:px1].astype(np.float32)
    prof = cv2.remap(g, mx - px0, my - py0, cv2.INTER_LINEAR,
                     borderMode=cv2.BORDER_REPLICATE)
    lo = prof[:, :3].mean(axis=1, keepdims=True)
    hi = prof[:, -3:].mean(axis=1, keepdims=True)
    contrast = (hi - lo).reshape(-1)
    level = (lo + hi) / 2
    above = prof >= level
    # First crossing from inside to outside: index of the first 'above' sample.
    j = np.argmax(above, axis=1)
    j = np.clip(j, 1, prof.shape[1] - 1)
    rows = np.arange(prof.shape[0])
    a, b = prof[rows, j - 1], prof[rows, j]
    frac = np.where(b > a, (level[:, 0] - a) / np.where(b > a, b - a, 1.0), 0.5)
    o_edge = offs[j - 1] + np.clip(frac, 0.0, 1.0) * (offs[1] - offs[0])
    good = (contrast > 30) & above[:, -1] & ~above[:, 0]
    edge_pts = base.reshape(-1, 2) + nrm.repeat(n_s, axis=0) * o_edge[:, None]
    lines = []
    for k in range(4):
        sel = good[k * n_s:(k + 1) * n_s]
        if sel.sum() < max(4, n_s // 2):
            return c
        q = edge_pts[k * n_s:(k + 1) * n_s][sel]
        m = q.mean(axis=0)
        _, _, vt = np.linalg.svd(q - m)
        nk = vt[1]                                         # line: nk . p = nk . m
        lines.append((nk, float(nk @ m)))
    out = np.empty((4, 2))
    for k in range(4):
        (n1, c1), (n2, c2) = lines[k - 1], lines[k]        # corner k joins edges k-1, k
        A = np.array([n1, n2])
        if abs(np.linalg.det(A)) < 1e-6:
            return c
        out[k] = np.linalg.solve(A, [c1, c2])
    if np.max(np.linalg.norm(out - c, axis=1)) > 2.0:
        return c
    return out
