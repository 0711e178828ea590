"""Fit the tape coefficients to a rig session (thesis §4.2.2, §4.3.2; PHYSICS.md §5).

Pipeline, per trial: sort by the sensor's sequence, put forces on the sensor clock
(mapped to the host clock by the earliest arrival), resample forces and measured shape on
one uniform grid, subtract the recorded tare, map sensor axes to (thrust, lateral, torque)
with the session's rig geometry, zero-phase Butterworth low-pass of forces and shape, shape
derivatives by central differences of the filtered shape, low-passed again (as the thesis
did), window, decimate to a rate a few times the cut-off. Then: regressor rows of the kept
channels (4.41), stacked over time and trials (4.42–4.43), clock alignment by the lag that
minimises the residual, bounded least squares with rho >= 0 and optional linear
constraints, bootstrap over trials, leave-trials-out validation (NRMSE, R^2).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy import optimize, signal

from amoebot.shared.errors import FileFormatError
from amoebot.shared.hydro import AmoebotModel
from amoebot.shared.regressor import regressor
from amoebot.shared.robot import COEFF_NAMES, Coefficients, Robot
from amoebot.sysid_rig.geometry import BODY_ROWS, CHANNELS, RigGeometry
from amoebot.sysid_rig.mount import Mount, find_ring, still_segments
from amoebot.sysid_rig.session import Session, Trial
from amoebot.sysid_rig.solve import MODEL_FREE, FitError, Problem, gram_blocks, parse_constraint


@dataclass(frozen=True)
class FitOptions:
    model: str = "mass_quadratic"  # mass_quadratic | linear | all
    free: tuple[str, ...] | None = None  # overrides the model's free set
    fixed: dict[str, float] = field(default_factory=dict)  # values of non-free coefficients
    constraints: tuple[str, ...] = ()
    rows: tuple[str, ...] = ("thrust", "lateral")
    cutoff_hz: float | None = None  # None: min(20 Hz, 0.2 fs), lowered below a resonance
    shape_cutoff_hz: float | None = None  # None: min(50 Hz, 0.2 fs)
    order: int = 4
    window_s: tuple[float, float] | None = None  # trial-local window kept for the fit
    lag_s: float | None = None  # None: search; else force time = shape time + lag
    max_lag_s: float = 0.1
    fit_rate_hz: float | None = None  # None: min(fs, 10 x cutoff)
    use_commanded: bool = False
    direction: str | None = None  # only trials of this direction
    mount: str = "model"  # model: fit the mount resonance; cutoff: cut below it; off
    bootstrap: int = 200
    folds: int = 5
    seed: int = 0


@dataclass
class Prepared:
    """One trial on the common grid: trial-local time, shape & derivatives, forces."""

    trial: Trial
    t: np.ndarray  # (n,) s, full-rate grid
    fs: float
    r: np.ndarray  # (n, 3) a, a, D  (low-passed at the shape cut-off)
    rd: np.ndarray
    rdd: np.ndarray
    obs_raw: np.ndarray  # (n, 3) thrust, lateral, torque (N, N, N*m), tared, unfiltered


def rig_model(robot: Robot, geometry: RigGeometry, coeffs: Coefficients | None = None):
    return AmoebotModel(robot, coeffs, parts=("left_fin",), fin_root=geometry.fin_root_m)


def regressor_chunked(model, r, rd, rdd, chunk: int = 4000) -> np.ndarray:
    """(n, 3, 6) regressor in chunks (the element arrays are memory-bound beyond a few k)."""
    out = [regressor(model, r[i : i + chunk], rd[i : i + chunk], rdd[i : i + chunk])
           for i in range(0, len(r), chunk)]
    return np.concatenate(out) if out else np.zeros((0, 3, 6))


def _check_finite(trial: Trial, cols: list[str]) -> None:
    for c in cols:
        bad = ~np.isfinite(trial.data[c])
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise FileFormatError(
                f"{trial.file}: trial {trial.index}: column {c} has {int(bad.sum())} NaN/inf "
                f"sample(s), first at row {i} (t = {trial.data['t'][i]:.4f} s)"
            )


def default_cutoff(fs: float) -> float:
    return float(min(20.0, 0.2 * fs))


@functools.lru_cache(maxsize=64)
def _butter(order: int, cutoff: float, fs: float) -> np.ndarray:
    return signal.butter(order, cutoff, fs=fs, output="sos")


def lowpass(x: np.ndarray, cutoff: float, fs: float, order: int) -> np.ndarray:
    """Zero-phase Butterworth low-pass along axis 0 (forward-backward: no delay)."""
    if not 0 < cutoff < 0.5 * fs:
        raise FitError(f"cut-off {cutoff:g} Hz must lie in (0, {0.5 * fs:g}) Hz (Nyquist)")
    return signal.sosfiltfilt(_butter(int(order), float(cutoff), float(fs)), x, axis=0)


def sensor_grid(trial: Trial) -> tuple[np.ndarray, np.ndarray, float]:
    """(order of unique samples by sensor sequence, force times on the host clock, rate)."""
    d = trial.data
    order = np.argsort(d["ft_seq"], kind="stable")
    keep = np.ones(len(order), bool)
    keep[1:] = np.diff(d["ft_seq"][order]) != 0  # a duplicated record counts once
    o = order[keep]
    ts = d["t_sensor"][o]
    if np.all(np.isfinite(ts)):
        # the sensor's clock, placed on the host clock by the earliest (least delayed) arrival
        t_force = ts + np.min(d["t"][o] - ts)
    else:
        t_force = d["t"][o]
    dt = np.median(np.diff(t_force)) if len(t_force) > 1 else 0.0
    if not dt > 0:
        raise FileFormatError(f"{trial.file}: trial {trial.index}: column t does not increase")
    return o, t_force, 1.0 / dt


def prepare_trial(trial: Trial, geometry: RigGeometry, opts: FitOptions, grid: np.ndarray,
                  fs: float, shape_cutoff: float, lag_s: float = 0.0) -> Prepared:
    """Forces at the grid instants; the shape at the same instants minus ``lag_s``.

    The shape (smooth) is what gets interpolated in time, never the force (whose model
    has broadband content), so O_i = R(shape(t_i - lag)) rho stays exact.
    """
    d = trial.data
    if len(trial) < 20:
        raise FileFormatError(f"{trial.file}: trial {trial.index} has only {len(trial)} samples")
    used = [CHANNELS[k] for k, row in zip(geometry.axes(), BODY_ROWS, strict=True)
            if row in opts.rows]
    shape_cols = ["a_cmd", "D_cmd"] if opts.use_commanded else ["a_meas", "D_meas"]
    _check_finite(trial, ["t", "t_sensor", *used, *shape_cols] if np.isfinite(
        d["t_sensor"]).any() else ["t", *used, *shape_cols])
    o, t_force, _ = sensor_grid(trial)
    # put this trial's grid on its own sample instants (a fraction of a sample away from the
    # common grid): the forces are then taken as sampled, never interpolated
    grid = grid + (t_force[0] - grid[0]) % (1.0 / fs)
    raw = np.column_stack([d[c] for c in CHANNELS])[o] - trial.tare
    raw = np.nan_to_num(raw)  # channels the sensor lacks (serial cells) are not used
    body = geometry.sensor_to_body(raw)
    body = np.column_stack([np.interp(grid, t_force, body[:, k]) for k in range(3)])
    oh = np.argsort(d["t"], kind="stable")
    q = np.column_stack([np.interp(grid - lag_s, d["t"][oh], d[c][oh]) for c in shape_cols])
    qf = lowpass(q, shape_cutoff, fs, opts.order)
    dt = 1.0 / fs
    # derivatives of the filtered shape = filtered derivatives (linear filters commute)
    qd = np.gradient(qf, dt, axis=0)
    qdd = np.gradient(qd, dt, axis=0)
    r = np.column_stack([qf[:, 0], qf[:, 0], qf[:, 1]])
    rd = np.column_stack([qd[:, 0], qd[:, 0], qd[:, 1]])
    rdd = np.column_stack([qdd[:, 0], qdd[:, 0], qdd[:, 1]])
    return Prepared(trial, grid, fs, r, rd, rdd, body)


@dataclass
class FitResult:
    coeffs: Coefficients
    free: tuple[str, ...]
    std: np.ndarray  # (6,) bootstrap std (NaN for fixed)
    ci95: np.ndarray  # (6, 2)
    boot: np.ndarray  # (B, 6)
    quality: dict[str, Any]
    prepared: list[Prepared]
    R: list[np.ndarray]  # per trial (m, len(rows), 6) filtered regressor at the fit rows
    O: list[np.ndarray]  # per trial (m, len(rows)) filtered observations (lag applied)
    t_fit: np.ndarray  # (m,) trial-local times of the fit rows
    options: FitOptions


def _problem(opts: FitOptions) -> Problem:
    if opts.model not in MODEL_FREE:
        raise FitError(f"model must be one of {sorted(MODEL_FREE)}, got {opts.model!r}")
    free = tuple(opts.free) if opts.free else MODEL_FREE[opts.model]
    fixed = np.zeros(6)
    for name, v in opts.fixed.items():
        fixed[COEFF_NAMES.index(name)] = float(v)
    cons = tuple(parse_constraint(c) for c in opts.constraints)
    return Problem(tuple(n for n in COEFF_NAMES if n in free), fixed, cons)


def _nrmse_r2(y: np.ndarray, yhat: np.ndarray) -> tuple[float, float]:
    err = y - yhat
    rng = np.ptp(y)
    sst = np.sum((y - y.mean()) ** 2)
    nrmse = float(np.sqrt(np.mean(err**2)) / rng) if rng > 0 else float("nan")
    r2 = float(1 - np.sum(err**2) / sst) if sst > 0 else float("nan")
    return nrmse, r2


def shifted(x: np.ndarray, at: np.ndarray, shift: float) -> np.ndarray:
    """x (n, ...) sampled at the fractional positions at + shift (samples), by 4-point
    (cubic Lagrange) interpolation: on a low-passed signal its error is ~(f/fs)^4, where
    linear interpolation's ~(f/fs)^2 term would look like a mass (it is -h^2/8 x'')."""
    i0 = int(np.floor(shift))
    u = shift - i0
    w = (-u * (u - 1) * (u - 2) / 6, (u + 1) * (u - 1) * (u - 2) / 2,
         -(u + 1) * u * (u - 2) / 2, (u + 1) * u * (u - 1) / 6)
    n = len(x)
    return sum(wk * x[np.clip(at + i0 + m, 0, n - 1)] for wk, m in zip(w, (-1, 0, 1, 2),
                                                                        strict=True))


def fit_session(session: Session, robot: Robot, opts: FitOptions | None = None,
                progress: Any = None, timings: dict[str, float] | None = None) -> FitResult:
    """Fit ``session``'s complete trials; see the module docstring for the pipeline."""
    import time

    clock = time.perf_counter
    tm = timings if timings is not None else {}
    t_stage = clock()

    def lap(name: str) -> None:
        nonlocal t_stage
        now = clock()
        tm[name] = tm.get(name, 0.0) + now - t_stage
        t_stage = now

    opts = opts or FitOptions()
    if opts.order < 1 or opts.bootstrap < 0:
        raise FitError(f"filter order must be >= 1 and bootstrap >= 0 (got {opts.order}, "
                       f"{opts.bootstrap})")
    if opts.mount not in ("model", "cutoff", "off"):
        raise FitError(f"mount handling must be model, cutoff or off, got {opts.mount!r}")
    prob = _problem(opts)
    trials = [t for t in session.trials if opts.direction in (None, t.direction)]
    if not trials:
        raise FitError(f"{session.path}: no complete trial to fit"
                       + (f" in direction {opts.direction!r}" if opts.direction else ""))
    rows = [BODY_ROWS.index(r) for r in opts.rows]
    nr = len(rows)
    geom = session.geometry
    _, _, fs = sensor_grid(trials[0])
    t_end = min(float(np.max(t.data["t"])) for t in trials)
    grid = np.arange(0.0, t_end, 1.0 / fs)
    f_c0 = opts.cutoff_hz or default_cutoff(fs)
    # the shape only needs its measurement noise removed before differentiation; a higher
    # cut-off than the forces' keeps R(filtered shape) close to filtered R(shape)
    f_sh = opts.shape_cutoff_hz or float(min(50.0, 0.2 * fs))
    prepared = [prepare_trial(t, geom, opts, grid, fs, f_sh) for t in trials]
    # Keep the part of the trials where the fin moves, with margins for the filters' tails
    # and the mount's ring: outside it R = 0 and the forces hold noise only.
    act = np.max([np.abs(p.rd).max(1) for p in prepared], axis=0)
    moving = np.flatnonzero(act > 1e-3 * max(act.max(), 1e-300))
    if opts.window_s is None and len(moving):
        k0 = max(0, moving[0] - int(0.5 * fs))
        k1 = min(len(grid), moving[-1] + int(1.0 * fs))
        crop = slice(k0, k1)
    else:
        crop = slice(0, len(grid))

    def cropped(p: Prepared) -> Prepared:
        return Prepared(p.trial, p.t[crop], p.fs, p.r[crop], p.rd[crop], p.rdd[crop],
                        p.obs_raw[crop])

    prepared = [cropped(p) for p in prepared]
    full_grid, grid = grid, grid[crop]
    lap("preprocess")

    f_fit = opts.fit_rate_hz or min(fs, 10.0 * f_c0)
    step = max(1, int(round(fs / f_fit)))
    f_fit = fs / step
    max_lag = int(round(max(opts.max_lag_s, abs(opts.lag_s or 0.0)) * fs)) + 1
    idx = np.arange(max_lag, len(grid) - max_lag, step)
    lo_t, hi_t = opts.window_s or (grid[0], grid[-1])
    win = (grid[idx] >= lo_t) & (grid[idx] <= hi_t)
    if win.sum() < 10:
        raise FitError(f"the window {opts.window_s} s leaves {int(win.sum())} samples to fit")
    model = rig_model(robot, geom)

    def regress(preps: list[Prepared]) -> list[np.ndarray]:
        """Full-rate regressor rows; zero where the fin does not move (below 1e-6 of its
        peak rate, the filter's tails: what is dropped is far below the sensor noise)."""
        out = []
        for p in preps:
            R = np.zeros((len(grid), nr, 6))
            act = np.abs(p.rd).max(1) + np.abs(p.rdd).max(1) * 1e-2
            live = np.flatnonzero(act > 1e-6 * max(act.max(), 1e-300))
            if len(live):
                R[live] = regressor_chunked(model, p.r[live], p.rd[live], p.rdd[live])[:, rows]
            out.append(R)
            if progress is not None:
                progress()
        return out

    obs = [p.obs_raw[:, rows] for p in prepared]

    def build(f_c: float, Rs: list[np.ndarray], obs_: list[np.ndarray]):
        # The SAME zero-phase filter on both sides of O = R rho, at the sensor's rate, then
        # every step-th row: unbiased however low the cut-off, although the model is
        # nonlinear in the shape (and its regressor has broadband content where tape
        # elements pass from straight to arc, which a filter on the forces alone would alias
        # into the fit).
        Rf = [lowpass(R, f_c, fs, opts.order)[idx][win] for R in Rs]
        Of = [lowpass(o, f_c, fs, opts.order)[idx][win] for o in obs_]
        return Rf, [(R.reshape(-1, 6), O.reshape(-1)) for R, O in zip(Rf, Of, strict=True)]

    def solve(blocks):
        H, g, c, scale = gram_blocks(blocks, prob)
        rho = prob.solve_gram(H.sum(0), g.sum(0), scale)
        x = rho[prob.idx]
        return rho, float(c.sum() - 2 * g.sum(0) @ x + x @ H.sum(0) @ x), (H, g, c, scale)

    def search_lag(f_c: float, Rs: list[np.ndarray], obs_: list[np.ndarray]) -> float:
        """Force-vs-shape clock offset (s) minimising the residual (cheap approximation:
        the low-passed force is shifted, which is smooth enough to interpolate)."""
        Rf = [lowpass(R, f_c, fs, opts.order)[idx][win] for R in Rs]
        Ofull = [lowpass(o, f_c, fs, opts.order) for o in obs_]

        def cost(shift: float) -> float:
            blocks = [(R.reshape(-1, 6), shifted(o, idx[win], shift).reshape(-1))
                      for R, o in zip(Rf, Ofull, strict=True)]
            return solve(blocks)[1]

        q = max(1, int(round(0.005 * fs)))
        lim = max_lag - 1
        coarse = np.unique(np.r_[np.arange(-lim, lim + 1, q), 0])
        best = int(coarse[np.argmin([cost(s) for s in coarse])])
        fine = np.arange(max(-lim, best - q), min(lim, best + q) + 1)
        cf = [cost(s) for s in fine]
        k = int(np.argmin(cf))
        shift = float(fine[k])
        if 0 < k < len(fine) - 1:  # parabola through the three best: sub-sample lag
            c0, c1, c2 = cf[k - 1], cf[k], cf[k + 1]
            den = c0 - 2 * c1 + c2
            if den > 0:
                shift += float(np.clip(0.5 * (c0 - c2) / den, -0.5, 0.5))
        return shift / fs

    def mount_model(ring: Mount, R_base: list[np.ndarray], obs_: list[np.ndarray]
                    ) -> tuple[Mount, list[np.ndarray]]:
        # O = (R + g (R_G - R)) rho: linear in rho for a given g, and the filters are linear
        # too, so filter R and R_G once and search g in [0, 1]
        unit = Mount(ring.f0_hz, ring.zeta, 1.0, ring.fit_r2)
        R_G = [unit.filter(R, fs) for R in R_base]
        Rf0, blocks0 = build(f_c, R_base, obs_)
        RfG, _ = build(f_c, R_G, obs_)
        Ofl = [b[1] for b in blocks0]

        # Gram pieces once: (A0 + g A1)^T (A0 + g A1) = M0 + g M1 + g^2 M2 (six columns)
        A0s = [R.reshape(-1, 6) for R in Rf0]
        A1s = [RG.reshape(-1, 6) - A0 for RG, A0 in zip(RfG, A0s, strict=True)]
        M0 = sum(A.T @ A for A in A0s)
        M1 = sum(A.T @ B + B.T @ A for A, B in zip(A0s, A1s, strict=True))
        M2 = sum(B.T @ B for B in A1s)
        b0 = sum(A.T @ O for A, O in zip(A0s, Ofl, strict=True))
        b1 = sum(B.T @ O for B, O in zip(A1s, Ofl, strict=True))
        cc = sum(float(O @ O) for O in Ofl)
        fi, xi = prob.idx, prob.fixed_idx
        rf = prob.fixed[xi]

        def cost_g(gain: float) -> float:
            G = M0 + gain * M1 + gain**2 * M2
            b = b0 + gain * b1
            H = G[np.ix_(fi, fi)]
            gv = b[fi] - G[np.ix_(fi, xi)] @ rf
            c = cc - 2 * b[xi] @ rf + rf @ G[np.ix_(xi, xi)] @ rf
            scale = np.sqrt(np.maximum(np.diag(H), 1e-300))
            x = prob.solve_gram(H, gv, scale)[fi]
            return float(c - 2 * gv @ x + x @ H @ x)

        g_opt = optimize.minimize_scalar(cost_g, bounds=(0.0, 1.0), method="bounded",
                                         options={"xatol": 1e-4}).x
        m = Mount(ring.f0_hz, ring.zeta, float(g_opt), ring.fit_r2)
        return m, [R + m.gain * (RG - R) for R, RG in zip(R_base, R_G, strict=True)]

    f_c = f_c0
    mount = ring = None
    if opts.mount in ("model", "cutoff"):
        # the cantilever ring of the mount, seen while the fin is still after its motion
        ring = find_ring(still_segments([p.rd for p in prepared], obs, fs), fs)
        if ring is not None and opts.mount == "cutoff" and opts.cutoff_hz is None:
            mount = ring
            f_c = min(f_c, 0.5 * ring.f0_hz)
    # Clock alignment on every trial (the lag is one number, but m_x is sensitive to a
    # tenth of a millisecond of it), then the regressor again at that lag.
    # Clock alignment (m_x is sensitive to a tenth of a millisecond), then
    # the regressor again with the shape interpolated at that lag: the shape, not the
    # force, is what gets moved in time (shifting even the low-passed force by
    # interpolation left a 2 % bias in rho_m_x in the noiseless test).
    lag = opts.lag_s or 0.0
    if opts.lag_s is None:
        # ten trials (directions alternate, so both are in) pin the lag as well as forty
        sub = list(range(min(len(trials), 10)))
        R0 = regress([prepared[i] for i in sub])
        o0 = [obs[i] for i in sub]
        lap("regressor")
        lag = search_lag(f_c, R0, o0)
        if ring is not None and opts.mount == "model":
            # once more with the mount's ring in the model (the ring shifts the phase)
            _, R0h = mount_model(ring, R0, o0)
            lag = search_lag(f_c, R0h, o0)
        del R0
        lap("align")
    if lag != 0.0:
        prepared = [cropped(prepare_trial(t, geom, opts, full_grid, fs, f_sh, lag))
                    for t in trials]
        lap("preprocess")
    R_raw = regress(prepared)
    lap("regressor")
    if ring is not None and opts.mount == "model":
        # refine (f0, zeta) against the fit residual on a few trials (the still-phase ring
        # alone gives them to a few %), then g and the coefficients on all trials
        sub = list(range(min(len(trials), 2)))  # one trial of each direction
        Rs, Os = [R_raw[i] for i in sub], [obs[i] for i in sub]

        Rf_s, bl_s = build(f_c, Rs, Os)
        A0 = np.concatenate([R.reshape(-1, 6)[:, prob.idx] for R in Rf_s])
        y_s = np.concatenate([b[1] for b in bl_s])

        def cost_ring(p: np.ndarray) -> float:
            # O = R rho + (R_G - R) (g rho): linear in (rho, g rho), so one unconstrained
            # least squares per candidate ring is enough to rank candidates
            unit = Mount(float(p[0]), float(abs(p[1])), 1.0, ring.fit_r2)
            RGf, _ = build(f_c, [unit.filter(R, fs) for R in Rs], Os)
            A1 = np.concatenate([R.reshape(-1, 6)[:, prob.idx] for R in RGf]) - A0
            A = np.hstack([A0, A1])
            A = A / np.linalg.norm(A, axis=0).clip(1e-300)
            # normal equations (8 x 8, unit columns, a whisker of ridge): the residual only
            G = A.T @ A
            b = A.T @ y_s
            sol = np.linalg.solve(G + 1e-10 * np.eye(len(G)), b)
            return float(y_s @ y_s - b @ sol)

        f0, z0 = ring.f0_hz, ring.zeta
        p = optimize.minimize(cost_ring, [f0, z0], method="Nelder-Mead", options={
            "initial_simplex": [[f0, z0], [1.03 * f0, z0], [f0, 1.3 * z0]],
            "xatol": 2e-3, "fatol": 1e-12, "maxiter": 25}).x
        ring = Mount(float(p[0]), float(abs(p[1])), 0.0, ring.fit_r2)
        mount, R_raw = mount_model(ring, R_raw, obs)
    lag_used = lag
    Rf, blocks = build(f_c, R_raw, obs)
    rho, _, (H, g, _c, scale) = solve(blocks)
    shift = lag_used * fs
    lap("solve")

    # bootstrap over trials (resample whole trials: their noise and ringing are correlated)
    rng = np.random.default_rng(opts.seed)
    K = len(blocks)
    boot = np.empty((opts.bootstrap, 6))
    for b in range(opts.bootstrap):
        w = np.bincount(rng.integers(0, K, K), minlength=K).astype(float)
        boot[b] = prob.solve_gram(np.tensordot(w, H, 1), w @ g, scale)
    std = np.full(6, np.nan)
    ci = np.full((6, 2), np.nan)
    if opts.bootstrap > 1:
        std[prob.idx] = boot[:, prob.idx].std(axis=0, ddof=1)
        ci[prob.idx] = np.percentile(boot[:, prob.idx], [2.5, 97.5], axis=0).T
    ci[prob.fixed_idx] = prob.fixed[prob.fixed_idx, None]
    lap("bootstrap")

    # leave-trials-out validation: every trial predicted by a fit that never saw it
    folds = max(2, min(opts.folds, K)) if K > 1 else 1
    fold_of = np.arange(K) % folds
    pred: list[np.ndarray | None] = [None] * K
    for f in range(folds):
        train = fold_of != f
        if not train.any() or train.all():
            continue
        rho_f = prob.solve_gram(H[train].sum(0), g[train].sum(0), scale)
        for k in np.flatnonzero(~train):
            pred[k] = (blocks[k][0] @ rho_f).reshape(-1, nr)
    quality: dict[str, Any] = {
        "trials": K,
        "samples_per_trial": int(win.sum()),
        "sample_rate_hz": fs,
        "fit_rate_hz": f_fit,
        "filter": {
            "type": "butterworth low-pass, zero phase (sosfiltfilt), applied alike to the "
                    "forces and to the regressor columns",
            "order": opts.order,
            "cutoff_hz": f_c,
            "shape_cutoff_hz": f_sh,
            "chosen": ("user" if opts.cutoff_hz else
                       f"default min(20 Hz, 0.2 fs) = {f_c0:g} Hz"
                       + (" lowered to half the mount resonance" if f_c != f_c0 else "")),
        },
        "mount": {"handling": opts.mount,
                  "resonance": mount.as_dict() if mount is not None else None},
        "lag_s": shift / fs,
        "lag": "searched (force clock relative to shape clock)" if opts.lag_s is None
               else "given",
        "window_s": [float(grid[idx][win][0]), float(grid[idx][win][-1])],
        "rows": list(opts.rows),
        "free": list(prob.free),
        "constraints": list(opts.constraints),
        "shape_source": "commanded" if opts.use_commanded else "measured",
        "bootstrap": opts.bootstrap,
        "validation": {"method": f"leave-trials-out, {folds} folds", "nrmse": {}, "r2": {}},
        "in_sample": {"nrmse": {}, "r2": {}},
        "nrmse_definition": "RMS error / range of the measured channel",
    }
    obs = np.concatenate([b[1].reshape(-1, nr) for b in blocks])
    fit_in = np.concatenate([(b[0] @ rho).reshape(-1, nr) for b in blocks])
    have = [k for k in range(K) if pred[k] is not None]
    for j, name in enumerate(opts.rows):
        n_, r_ = _nrmse_r2(obs[:, j], fit_in[:, j])
        quality["in_sample"]["nrmse"][name], quality["in_sample"]["r2"][name] = n_, r_
        if have:
            yv = np.concatenate([blocks[k][1].reshape(-1, nr)[:, j] for k in have])
            pv = np.concatenate([pred[k][:, j] for k in have])
            n_, r_ = _nrmse_r2(yv, pv)
            quality["validation"]["nrmse"][name], quality["validation"]["r2"][name] = n_, r_
    A = np.concatenate([b[0] for b in blocks])[:, prob.idx]
    sv = np.linalg.svd(A / np.linalg.norm(A, axis=0).clip(1e-300), compute_uv=False)
    quality["condition_number"] = float(sv[0] / sv[-1]) if sv[-1] > 0 else float("inf")
    lap("validate")
    return FitResult(
        coeffs=Coefficients.from_array(rho), free=prob.free, std=std, ci95=ci, boot=boot,
        quality=quality, prepared=prepared, R=Rf,
        O=[b[1].reshape(-1, nr) for b in blocks], t_fit=grid[idx][win], options=opts,
    )
