"""Synchronise video time with pilot-log time.

Units: s. The result maps video time to log time: t_log = offset + (1 + drift) t_video
(offset s, drift dimensionless; the video clock runs at (1 + drift) log seconds/second).

Methods, in order of preference:
1. LED: the firmware flashes the `[led_sync]` pattern of `shared/protocol.toml` (bits,
   bit_period_s) when the pilot logs a `sync` record. The LED's brightness is sampled per
   frame (at the deck LED's body-frame position from the marker file, following the
   track; or in a given image region; or, with neither, at the deck pixel whose on/off
   sequence best matches the pattern), scaled between its off and on levels, and
   matched against the pattern as seen through the (estimated) exposure by normalised
   correlation over candidate start times; the centre of the best plateau is the start.
   One event gives the offset, two or more also the drift. The offset includes the
   pilot-to-LED latency (link + firmware tick), a few tens of ms.
2. Cross-correlation: the tracked speed and yaw rate against those the model predicts
   from the logged commands (shared.dynamics), best lag by normalised correlation.
3. Manual: --offset SECONDS.
The result states the method and a confidence (the correlation at the optimum, and for
cross-correlation how much the best peak stands out).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np

from amoebot.shared import protocol as proto
from amoebot.shared.errors import AmoebotError, FileFormatError
from amoebot.shared.fileio import read_json_object, write_json

FORMAT = "amoebot-vision-sync"
VERSION = 1


class SyncError(AmoebotError):
    """Video and log could not be matched."""


def led_pattern() -> tuple[np.ndarray, float]:
    """(bits, bit_period_s) of the firmware's sync flash, from shared/protocol.toml."""
    return np.asarray(proto.LED_SYNC_BITS, dtype=float), float(proto.LED_SYNC_BIT_PERIOD_S)


@dataclass
class SyncResult:
    method: str
    offset_s: float
    drift: float = 0.0
    confidence: float = 0.0
    detail: dict[str, Any] = field(default_factory=dict)

    def to_log(self, t_video: Any) -> np.ndarray:
        return self.offset_s + (1.0 + self.drift) * np.asarray(t_video, dtype=float)

    def to_video(self, t_log: Any) -> np.ndarray:
        return (np.asarray(t_log, dtype=float) - self.offset_s) / (1.0 + self.drift)

    def to_json(self) -> dict[str, Any]:
        return {"format": FORMAT, "version": VERSION,
                "units": {"offset_s": "s", "drift": "1"},
                "relation": "t_log = offset_s + (1 + drift) * t_video",
                "method": self.method, "offset_s": self.offset_s, "drift": self.drift,
                "confidence": self.confidence, **self.detail}

    def save(self, path: str) -> None:
        write_json(path, self.to_json())

    def summary(self) -> str:
        return (f"sync by {self.method}: t_log = {self.offset_s:+.4f} s + "
                f"(1 {self.drift:+.2e}) t_video, confidence {self.confidence:.2f}")


def load_sync(path: str) -> SyncResult:

    d = read_json_object(path, "sync file")
    if d.get("format") != FORMAT:
        raise FileFormatError(f"{path}: not a sync file (format must be {FORMAT!r})")
    try:
        return SyncResult(str(d["method"]), float(d["offset_s"]), float(d.get("drift", 0.0)),
                          float(d.get("confidence", 0.0)))
    except (KeyError, TypeError, ValueError) as exc:
        raise FileFormatError(f"{path}: missing or bad field {exc} (offset_s in s)") from None


# ----------------------------------------------------------------------------- LED


LED_COLOURS = ("red", "green", "blue", "white")


def _led_channel(frame: np.ndarray, colour: str) -> np.ndarray:
    """Colour excess (grey levels) that lights up when an LED of `colour` is on: e.g. red
    R - (G + B) / 2, so a red LED stands out from white and grey surroundings; white is
    plain brightness."""
    f = frame.astype(np.float32)
    if colour == "white":
        return f.mean(axis=2)
    k = {"blue": 0, "green": 1, "red": 2}[colour]
    others = [c for c in range(3) if c != k]
    return f[..., k] - 0.5 * (f[..., others[0]] + f[..., others[1]])


def led_signal(video: str, track: Any, cal: Any, region: tuple[int, int, int, int] | None
               = None, progress: bool = False, colour: str = "red"
               ) -> tuple[np.ndarray, np.ndarray, str]:
    """(t video s, brightness per frame, how it was sampled). Brightness is the LED's
    colour excess (see `_led_channel`, grey levels)."""
    if colour not in LED_COLOURS:
        raise SyncError(f"LED colour must be one of {', '.join(LED_COLOURS)}, not {colour!r}")
    from amoebot.vision.progress import progress_bar
    from amoebot.vision.video import VideoReader

    rm = cal.layout.robot if cal is not None else None
    how = ""
    if region is None:
        if track is None or cal is None:
            raise SyncError("LED sync needs --led-region or a track and its calibration")
        if rm.led is not None:
            g = np.linspace(-0.006, 0.006, 5)
            body = np.array(np.meshgrid(g, g)).reshape(2, -1).T + np.asarray(rm.led)
            how = f"deck LED at body ({rm.led[0]:.3f}, {rm.led[1]:.3f}) m, following the track"
        else:
            g = np.linspace(-0.12, 0.12, 25)
            body = np.array(np.meshgrid(g, g)).reshape(2, -1).T + np.asarray(rm.offset)
            how = "automatic search over the deck (pixel of largest red-excess variation)"
    ts, vals = [], []
    with VideoReader(video) as vr, progress_bar("LED", vr.frame_count or None,
                                                  enabled=progress) as advance:
        for i, t, frame in vr.frames():
            # the colour excess of the pixels sampled only (a 1080p frame costs ~10 ms)
            if region is not None:
                x, y, w, h = region
                patch = _led_channel(frame[y:y + h, x:x + w], colour)
                if patch.size == 0:
                    raise SyncError(f"--led-region {region} lies outside the "
                                    f"{frame.shape[1]}x{frame.shape[0]} px frame")
                vals.append(np.array([float(np.percentile(patch, 90))]))
            else:
                k = min(i, track.n - 1)
                th = track["theta"][k]
                c, s = np.cos(th), np.sin(th)
                xy = body @ np.array([[c, s], [-s, c]]) + [track["x"][k], track["y"][k]]
                uv = cal.image_point(xy, rm.height).astype(np.float32)
                H, W = frame.shape[:2]
                x0 = max(int(np.floor(uv[:, 0].min())) - 2, 0)
                y0 = max(int(np.floor(uv[:, 1].min())) - 2, 0)
                x1 = min(int(np.ceil(uv[:, 0].max())) + 3, W)
                y1 = min(int(np.ceil(uv[:, 1].max())) + 3, H)
                if x1 <= x0 or y1 <= y0:  # the points are all off the frame
                    vals.append(np.zeros(len(uv)))
                else:
                    red = _led_channel(frame[y0:y1, x0:x1], colour)
                    v = cv2.remap(red, uv[:, 0:1] - x0, uv[:, 1:2] - y0, cv2.INTER_LINEAR,
                                  borderMode=cv2.BORDER_CONSTANT, borderValue=0)
                    vals.append(v.reshape(-1))
            ts.append(t)
            advance()
    V = np.array(vals)
    if region is None and rm.led is None:
        # Fins sweeping across the deck also vary a lot: among the most varying pixels,
        # take the one whose on/off sequence best matches the sync pattern.
        bits, period = led_pattern()
        tt = np.array(ts)
        best, j = -2.0, int(np.argmax(V.std(axis=0)))
        first = tt <= tt[0] + 120.0          # the first flash is at the start of a run
        for cand in np.flatnonzero(V.std(axis=0) > 5.0):
            ev = find_pattern(tt[first], _binarise(V[first, cand])[0], bits, period,
                              step=0.01, min_score=-1.0, max_events=1)
            if ev and ev[0][1] > best:
                best, j = ev[0][1], int(cand)
        sig = V[:, j]
        how += f" (body {body[j][0]:.3f}, {body[j][1]:.3f} m)"
    else:
        sig = V.max(axis=1) if region is None else V[:, 0]
    return np.array(ts), sig, how


def _binarise(sig: np.ndarray) -> tuple[np.ndarray, float]:
    """Otsu's split into off/on classes (the LED may be on in only a few % of the
    frames); returns the signal scaled by the two classes' means and their contrast
    (grey levels)."""
    x = np.sort(np.asarray(sig, dtype=float))
    n = len(x)
    if n < 4 or x[-1] - x[0] < 1e-9:
        return np.zeros(len(sig)), 0.0
    c = np.cumsum(x)
    k = np.arange(1, n)
    m0 = c[:-1] / k
    m1 = (c[-1] - c[:-1]) / (n - k)
    between = k * (n - k) * (m1 - m0) ** 2
    j = int(np.argmax(between))
    # Scaled to 0 (off) .. 1 (on) rather than thresholded: a frame whose exposure spans a
    # bit edge is partly lit, and that fraction still carries timing information.
    level = (np.asarray(sig, dtype=float) - m0[j]) / max(m1[j] - m0[j], 1e-9)
    return np.clip(level, 0.0, 1.0), float(m1[j] - m0[j])


def _lit_fraction(tau: np.ndarray, bits: np.ndarray, period: float, exposure: float
                  ) -> np.ndarray:
    """Fraction of an exposure of `exposure` s centred at tau (s after the pattern start)
    during which the LED is on (exposure 0: the state at tau)."""
    if exposure <= 0:
        k = np.floor(tau / period).astype(int)
        inside = (k >= 0) & (k < len(bits))
        return np.where(inside, bits[np.clip(k, 0, len(bits) - 1)], 0.0)
    # F(tau) = on-time in [0, tau]: piecewise linear through the cumulative bits.
    knots = np.arange(len(bits) + 1) * period
    cum = np.concatenate([[0.0], np.cumsum(bits) * period])

    def F(x: np.ndarray) -> np.ndarray:
        return np.interp(x, knots, cum, left=0.0, right=cum[-1])

    return (F(tau + exposure / 2) - F(tau - exposure / 2)) / exposure


def find_pattern(t: np.ndarray, on: np.ndarray, bits: np.ndarray, period: float,
                 step: float = 0.001, min_score: float = 0.8, max_events: int = 50,
                 exposure: float = 0.0) -> list[tuple[float, float]]:
    """Start times (video s) of the pattern in the LED signal (0 off .. 1 on), with their
    scores (Pearson correlation of the frames inside the pattern with the pattern as seen
    through an exposure of `exposure` s), best first."""
    T = len(bits) * period
    dt = float(np.median(np.diff(t)))
    cands = np.arange(t[0] - 0.5 * dt, t[-1] - T + dt, step)
    if len(cands) == 0:
        return []
    n_in = int(np.ceil(T / dt)) + 2
    scores = np.full(len(cands), -1.0)
    for c0 in range(0, len(cands), 4096):   # chunks keep memory small on long videos
        cs = cands[c0:c0 + 4096]
        i0 = np.searchsorted(t, cs)
        idx = i0[:, None] + np.arange(n_in)[None, :]
        valid = idx < len(t)
        idx = np.minimum(idx, len(t) - 1)
        tau = t[idx] - cs[:, None]
        valid &= (tau >= 0) & (tau < T)
        tmpl = _lit_fraction(tau, bits, period, exposure)
        x = np.where(valid, on[idx], 0.0)
        y = np.where(valid, tmpl, 0.0)
        n = valid.sum(axis=1)
        mx = x.sum(axis=1) / np.maximum(n, 1)
        my = y.sum(axis=1) / np.maximum(n, 1)
        cov = (np.where(valid, (x - mx[:, None]) * (y - my[:, None]), 0)).sum(axis=1)
        vx = (np.where(valid, (x - mx[:, None]) ** 2, 0)).sum(axis=1)
        vy = (np.where(valid, (y - my[:, None]) ** 2, 0)).sum(axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            r = cov / np.sqrt(vx * vy)
        scores[c0:c0 + 4096] = np.where(np.isfinite(r), r, -1.0)
    events = []
    s = scores.copy()
    while len(events) < max_events:
        k = int(np.argmax(s))
        best = s[k]
        if best < min_score:
            break
        # the plateau of equal score around k: its centre is the best estimate
        lo = k
        while lo > 0 and scores[lo - 1] >= best - 1e-9:
            lo -= 1
        hi = k
        while hi + 1 < len(scores) and scores[hi + 1] >= best - 1e-9:
            hi += 1
        events.append((float((cands[lo] + cands[hi]) / 2), float(best)))
        s[np.abs(cands - cands[k]) < T] = -1.0
    return events


def _pair_events(tv: np.ndarray, tl: np.ndarray, hint_offset: float | None,
                 span: tuple[float, float], T: float) -> tuple[np.ndarray, np.ndarray, str]:
    """Pair flashes seen in the video (tv) with sync records of the log (tl).

    The camera may start after the first flash or stop before the last, so every index
    shift is tried. A pairing is judged, in order, by: how many logged flashes it puts
    inside the video (span, with the pattern length T to spare) without them being seen
    (none, if it is right), how many pairs it makes, how close its clock rate is to 1,
    and the fit residual. Periodic flashes leave shifts that are equally good; then the
    cross-correlation estimate `hint_offset` decides, and without it the result says it
    is ambiguous."""
    tv, tl = np.sort(tv), np.sort(tl)
    cands = []
    for shift in range(-(len(tv) - 1), len(tl)):
        k = np.arange(len(tv)) + shift
        ok = (k >= 0) & (k < len(tl))
        if not ok.any():
            continue
        a_v, a_l = tv[ok], tl[k[ok]]
        if ok.sum() >= 2 and a_v[-1] - a_v[0] > 1.0:
            b, a = np.polyfit(a_v, a_l, 1)
        else:
            b, a = 1.0, float(np.mean(a_l - a_v))
        if abs(b - 1) > 5e-3:          # 0.5 %: no camera clock is that far off
            continue
        res = float(np.max(np.abs(a_l - (a + b * a_v))))
        if res > 0.2:                  # the spacings do not match
            continue
        in_video = (tl - a) / b
        unseen = int(np.sum((in_video > span[0] + T) & (in_video < span[1] - T))) \
            - int(ok.sum())
        cands.append(((max(unseen, 0), -int(ok.sum())), abs(b - 1), res, a, a_v, a_l, shift))
    if not cands:
        return tv[:1], tl[:1], "flash spacing does not match the log's; used the first"
    cands.sort(key=lambda c: (c[0], c[1] > 2e-4, c[2]))
    best = cands[0]
    tied = [c for c in cands if c[0] == best[0]]
    if len(tied) > 1:
        if hint_offset is None:
            return best[4], best[5], (f"ambiguous: {len(tied)} pairings fit equally "
                                      "(periodic flashes); took the first")
        best = min(tied, key=lambda c: abs(c[3] - hint_offset))
        return best[4], best[5], (f"{len(best[4])} flashes paired (index shift {best[6]}), "
                                  "chosen with the cross-correlation estimate")
    return best[4], best[5], f"{len(best[4])} flashes paired (index shift {best[6]})"


def sync_led(t: np.ndarray, sig: np.ndarray, t_log_events: np.ndarray,
             bits: np.ndarray | None = None, period: float | None = None,
             hint_offset: float | None = None) -> SyncResult:
    if bits is None or period is None:
        bits, period = led_pattern()
    on, contrast = _binarise(sig)
    if contrast < 10:
        raise SyncError(f"the LED signal hardly changes (contrast {contrast:.1f} grey levels): "
                        "LED not in view, region wrong, or no sync flash in this video")
    # The exposure time is unknown: try a few fractions of the frame interval and keep the
    # one that explains the partly lit frames at bit edges best.
    dt = float(np.median(np.diff(t)))
    events, exposure = [], 0.0
    for e in (0.0, 0.25 * dt, 0.5 * dt, 0.75 * dt, dt):
        ev = find_pattern(t, on, bits, period, exposure=e)
        if ev and (not events or max(x[1] for x in ev) > max(x[1] for x in events) + 1e-6):
            events, exposure = ev, e
    events = sorted(events)
    if not events:
        raise SyncError("no LED sync pattern found in the video")
    if len(t_log_events) == 0:
        raise SyncError("the log has no sync record to match the LED flashes with")
    tv_all = np.array([e[0] for e in events])
    tv, tl, pairing = _pair_events(tv_all, np.asarray(t_log_events, dtype=float),
                                   hint_offset, (float(t[0]), float(t[-1])),
                                   len(bits) * period)
    n = len(tv)
    if n >= 2 and tv[-1] - tv[0] > 1.0:
        b, a = np.polyfit(tv, tl, 1)
        drift = b - 1.0
        offset = a
    else:
        drift, offset = 0.0, float(np.mean(tl - tv))
    resid = tl - (offset + (1 + drift) * tv)
    score = {e[0]: e[1] for e in events}
    conf = float(min(score[v] for v in tv))
    if pairing.startswith("ambiguous"):
        conf *= 0.5
    return SyncResult("led", float(offset), float(drift), conf, {
        "led_events_video_s": tv.tolist(), "sync_events_log_s": tl.tolist(),
        "residual_s": resid.tolist(), "events_found_video": len(events),
        "events_in_log": len(t_log_events), "pairing": pairing,
        "exposure_s": exposure,
        "pattern": {"bits": bits.astype(int).tolist(), "bit_period_s": period}})


# ---------------------------------------------------------------- cross-correlation


def _norm(x: np.ndarray) -> np.ndarray:
    x = x - np.mean(x)
    s = np.std(x)
    return x / s if s > 0 else x * 0


def sync_xcorr(track: Any, pred_t: np.ndarray, pred_speed: np.ndarray,
               pred_omega: np.ndarray, max_lag_s: float | None = None, fs: float = 20.0
               ) -> SyncResult:
    """Offset that best aligns the tracked speed and yaw rate with the predicted ones."""
    tv = track["t"]
    speed_v = np.hypot(track["vx"], track["vy"])
    omega_v = track["omega"]
    dur_v, dur_p = tv[-1] - tv[0], pred_t[-1] - pred_t[0]
    if dur_v < 2.0 or dur_p < 2.0:
        raise SyncError("cross-correlation needs at least 2 s of track and of log")
    gv = np.arange(tv[0], tv[-1], 1 / fs)
    gp = np.arange(pred_t[0], pred_t[-1], 1 / fs)
    a_s, a_w = _norm(np.interp(gv, tv, speed_v)), _norm(np.interp(gv, tv, omega_v))
    b_s, b_w = _norm(np.interp(gp, pred_t, pred_speed)), _norm(np.interp(gp, pred_t,
                                                                           pred_omega))
    # offset = t_log - t_video; lag L (samples): video sample i <-> log sample i + L
    full_s = np.correlate(b_s, a_s, mode="full")
    full_w = np.correlate(b_w, a_w, mode="full")
    lags = np.arange(-(len(a_s) - 1), len(b_s))
    overlap = np.minimum(len(a_s), len(b_s) - lags) - np.maximum(0, -lags)
    ok = overlap >= max(0.5 * min(len(a_s), len(b_s)), fs * 2)
    offs = gp[0] - gv[0] + lags / fs
    if max_lag_s is not None:
        ok &= np.abs(offs) <= max_lag_s
    if not ok.any():
        raise SyncError("no admissible lag for the cross-correlation")
    score = np.where(ok, (full_s + full_w) / (2 * np.maximum(overlap, 1)), -np.inf)
    k = int(np.argmax(score))
    best = score[k]
    # parabolic refinement of the peak
    off = offs[k]
    if 0 < k < len(score) - 1 and np.isfinite(score[k - 1]) and np.isfinite(score[k + 1]):
        den = score[k - 1] - 2 * best + score[k + 1]
        if den < 0:
            off += 0.5 * (score[k - 1] - score[k + 1]) / den / fs
    away = np.abs(offs - offs[k]) > 1.0
    second = float(np.max(score[ok & away])) if np.any(ok & away) else -1.0
    conf = float(np.clip(best, 0, 1) * np.clip((best - second) / max(best, 1e-9) * 2, 0, 1))
    return SyncResult("cross-correlation", float(off), 0.0, conf, {
        "peak_correlation": float(best), "second_peak": second,
        "signals": "tracked speed and yaw rate vs. model prediction from the logged windows"})
