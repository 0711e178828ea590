"""Fit the tape coefficients to a rig session (thesis §4.2.2, §4.3.2; PHYSICS.md §5).

Pipeline, per trial: sort by the sensor's sequence, put forces on the sensor clock
(mapped to the host clock by the earliest arrival), resample forces and measured shape on
one uniform grid, subtract the recorded tare, map sensor axes to (thrust, lateral, torque)
with the session's rig geometry, zero-phase Butterworth low-pass of forces and shape, shape
derivatives by central differences of the filtered shape, low-passed again (as the thesis
did), window, decimate to a rate a few times the cut-off, and project out each trial's own
force offset and slope (the gauge's drift since its tare). Then: regressor rows of the kept
channels (4.41), stacked over time and trials (4.42–4.43); a coarse search for the clock lag;
the lag and the mount's ring estimated with the coefficients by Gauss-Newton (nuisance.py),
with bounded least squares (rho >= 0, optional linear constraints) at each step; a bootstrap
over trials whose replicates re-estimate the lag and the ring; leave-trials-out validation
(NRMSE, R^2).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from scipy import optimize, signal

from amoebot.shared.errors import FileFormatError
from amoebot.shared.hydro import AmoebotModel
from amoebot.shared.regressor import regressor
from amoebot.shared.robot import COEFF_NAMES, Coefficients, Robot
from amoebot.sysid_rig.geometry import BODY_ROWS, CHANNELS, RigGeometry
from amoebot.sysid_rig.mount import find_ring, still_segments
from amoebot.sysid_rig.nuisance import MIN_GAIN, Nuisance, Sampling, initial_ring, refine
from amoebot.sysid_rig.servo import first_order
from amoebot.sysid_rig.session import Session, Trial
from amoebot.sysid_rig.solve import MODEL_FREE, FitError, Problem, parse_constraint
from amoebot.sysid_rig.uncertainty import trial_uncertainty, validate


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
    use_commanded: bool | None = None  # None: as the session's driver says (else measured)
    direction: str | None = None  # only trials of this direction
    # the commanded shape -> a first-order servo of this time constant (s); None: estimate
    # it when fitting the commanded shape with the lag searched, else 0
    servo_tau_s: float | None = 0.0
    max_servo_tau_s: float = 0.1  # the search range of the estimate
    mount: str = "model"  # model: fit the mount resonance; cutoff: cut below it; off
    bootstrap: int = 200
    bootstrap_nuisance: bool = True  # replicates re-estimate the lag and ring (else held)
    detrend: bool = True  # each trial's own force offset and slope (drift) projected out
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


def _drop_weak_ring(theta: Nuisance) -> Nuisance:
    if theta.ring is not None and theta.ring.gain < MIN_GAIN:
        return replace(theta, ring=None)
    return theta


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
    if opts.servo_tau_s > 0:
        q = first_order(q, opts.servo_tau_s, fs)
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
    if opts.use_commanded is None:
        driver = (session.meta.get("calibration") or {}).get("driver") or {}
        opts = replace(opts, use_commanded=driver.get("fit_shape") == "commanded")
    tau_search = opts.servo_tau_s is None and bool(opts.use_commanded) and opts.lag_s is None
    if opts.servo_tau_s is None:
        opts = replace(opts, servo_tau_s=0.0)
    if not (np.isfinite(opts.servo_tau_s) and 0 <= opts.servo_tau_s <= 1.0):
        raise FitError(f"servo time constant must be 0..1 s, got {opts.servo_tau_s!r}")
    if opts.servo_tau_s > 0 and not opts.use_commanded:
        raise FitError("a servo time constant models the commanded shape's servo: fit the "
                       "commanded shape (--shape commanded) or drop --servo-tau")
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
    # at the given lag, if any: then these are the final trials (no second pass below)
    prepared = [prepare_trial(t, geom, opts, grid, fs, f_sh, opts.lag_s or 0.0)
                for t in trials]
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
    level = max(float(np.std(o)) for o in obs)
    if not level > 1e-6:
        raise FitError(f"{session.path}: the {'/'.join(opts.rows)} force is flat in every trial "
                       f"(std {level:.2g} N): check the load cell's connection and which of "
                       "its channels are thrust and lateral (session.json rig)")

    def search_lag(f_c: float, Rs: list[np.ndarray], obs_: list[np.ndarray]) -> float:
        """Force-vs-shape clock offset (s) minimising the residual (cheap approximation:
        the low-passed force is shifted, which is smooth enough to interpolate). Only the
        observations move, so the regressor's Gram matrix is formed once."""
        Rf = [lowpass(R, f_c, fs, opts.order)[idx][win].reshape(-1, 6) for R in Rs]
        Ofull = [lowpass(o, f_c, fs, opts.order) for o in obs_]
        Af = [prob.reduce(R, np.zeros(len(R)))[0] for R in Rf]
        held = [R[:, prob.fixed_idx] @ prob.fixed[prob.fixed_idx] for R in Rf]
        H = sum(A.T @ A for A in Af)
        scale = np.sqrt(np.maximum(np.diag(H), 1e-300))

        def cost(shift: float) -> float:
            ys = [shifted(o, idx[win], shift).reshape(-1) - h
                  for o, h in zip(Ofull, held, strict=True)]
            g = sum(A.T @ y for A, y in zip(Af, ys, strict=True))
            x = prob.solve_gram(H, g, scale)[prob.idx]
            return float(sum(y @ y for y in ys) - 2 * g @ x + x @ H @ x)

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

    f_c = f_c0
    ring = None
    if opts.mount in ("model", "cutoff"):
        # the cantilever ring of the mount, seen while the fin is still after its motion
        ring = find_ring(still_segments([p.rd for p in prepared], obs, fs), fs)
        if ring is not None and opts.mount == "cutoff" and opts.cutoff_hz is None:
            f_c = min(f_c, 0.5 * ring.f0_hz)

    def smooth(x: np.ndarray) -> np.ndarray:
        # The SAME zero-phase filter on both sides of O = R rho, at the sensor's rate, then
        # every step-th row: unbiased however low the cut-off, although the model is
        # nonlinear in the shape (and its regressor has broadband content where tape
        # elements pass from straight to arc, which a filter on the forces alone would alias
        # into the fit).
        return lowpass(x, f_c, fs, opts.order)

    sm = Sampling(smooth, idx[win], fs, opts.detrend)
    theta = Nuisance(opts.lag_s or 0.0, ring if opts.mount == "model" else None,
                     fit_lag=opts.lag_s is None)
    if opts.lag_s is None:
        # Clock alignment (rho_m_x is sensitive to a tenth of a millisecond of it) on ten
        # trials (directions alternate, so both are in): a cheap search, then the regressor
        # at the searched lag and Gauss-Newton with the ring, so that the regressor of all
        # trials is computed once, within a few hundredths of a millisecond of the answer.
        sub = list(range(min(len(trials), 10)))
        o0 = [obs[i] for i in sub]
        R0 = regress([prepared[i] for i in sub])
        lap("regressor")
        lag0 = search_lag(f_c, R0, o0)

        def regress_sub(o: FitOptions, lag: float) -> list[np.ndarray]:
            return regress([cropped(prepare_trial(trials[i], geom, o, full_grid, fs, f_sh,
                                                  lag)) for i in sub])

        def start(R: list[np.ndarray], lag: float) -> Nuisance:
            """Where to start: the lag, and the ring from two trials (both directions)."""
            if opts.mount != "model":
                return replace(theta, lag_s=lag)
            return replace(theta, lag_s=lag,
                           ring=initial_ring(ring, R[:2], o0[:2], sm, lag, prob))

        if tau_search:
            # The servo's time constant: the profile residual over tau (a first-order lag
            # of tau delays like tau, so the pure delay left is about lag0 - tau).
            def profile(tau: float) -> float:
                o = replace(opts, servo_tau_s=float(tau))
                R = regress_sub(o, lag0 - tau)
                lin_t = refine(start(R, lag0 - tau), R, o0, sm, lag0 - tau, prob)
                return float(sum(np.sum((O - A @ lin_t.rho) ** 2)
                                 for A, O in zip(lin_t.A, lin_t.O, strict=True)))

            tau = float(optimize.minimize_scalar(
                profile, bounds=(0.0, opts.max_servo_tau_s), method="bounded",
                options={"xatol": 2e-4}).x)
            opts = replace(opts, servo_tau_s=tau)
            lag0 = lag0 - tau
        R0 = regress_sub(opts, lag0)
        theta = start(R0, lag0)
        theta = _drop_weak_ring(refine(theta, R0, o0, sm, lag0, prob).theta)
        del R0
        lap("align")
    if opts.lag_s is None:  # again at the lag (and servo time constant) found
        prepared = [cropped(prepare_trial(t, geom, opts, full_grid, fs, f_sh, theta.lag_s))
                    for t in trials]
        lap("preprocess")
    R_raw = regress(prepared)
    lap("regressor")
    if opts.mount == "model" and opts.lag_s is not None:
        theta = replace(theta, ring=initial_ring(ring, R_raw[:2], obs[:2], sm, theta.lag_s,
                                                 prob))
    lin = refine(theta, R_raw, obs, sm, theta.lag_s, prob)
    if lin.theta.ring is not None and lin.theta.ring.gain < MIN_GAIN:
        # a ring too weak to identify is not reported or carried as a nuisance
        lin = refine(_drop_weak_ring(lin.theta), R_raw, obs, sm, theta.lag_s, prob)
    del R_raw
    theta, rho = lin.theta, lin.rho
    # what is reported: the modelled ring (none if too weak), or the one cut below
    mount = theta.ring if opts.mount == "model" else ring
    lap("solve")

    unc = trial_uncertainty(lin, prob, opts.bootstrap, opts.bootstrap_nuisance, opts.seed)
    lap("bootstrap")
    val = validate(lin, prob, unc, opts.rows, opts.folds)
    K = len(lin.A)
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
                  "resonance": mount.as_dict() if mount is not None else None,
                  "still_phase_fit": ring.as_dict() if ring is not None else None},
        "lag_s": theta.lag_s,
        "lag": "estimated (force clock relative to shape clock)" if opts.lag_s is None
               else "given",
        "nuisance": unc.nuisance,
        "gauss_newton_iterations": lin.iterations,
        "window_s": [float(grid[idx][win][0]), float(grid[idx][win][-1])],
        "rows": list(opts.rows),
        "free": list(prob.free),
        "constraints": list(opts.constraints),
        "shape_source": "commanded" if opts.use_commanded else "measured",
        "servo_tau_s": opts.servo_tau_s,
        "servo_tau": "estimated (held in the bootstrap)" if tau_search else
                     ("given" if opts.servo_tau_s > 0 else "none (a pure delay)"),
        "bootstrap": opts.bootstrap,
        "bootstrap_method": unc.method,
        "interval": "95 %: the bootstrap percentile interval, extended to the leave-one-trial-"
                    "out jackknife t interval where that is wider",
        "intervals": {"bootstrap": dict(zip(COEFF_NAMES, unc.ci_boot.tolist(), strict=True)),
                      "jackknife_t": dict(zip(COEFF_NAMES, unc.ci_jack.tolist(),
                                              strict=True))},
        **val,
    }
    warnings = [f"the model explains {100 * max(r2, 0.0):.0f} % of the {row} force (R² "
                f"{r2:.2f}): check the mounting's axes and signs (a flipped channel drives "
                "coefficients to their bound 0)"
                for row, r2 in val["in_sample"]["r2"].items() if not r2 >= 0.5]
    quality["warnings"] = warnings
    lap("validate")
    return FitResult(
        coeffs=Coefficients.from_array(rho), free=prob.free, std=unc.std, ci95=unc.ci,
        boot=unc.boot,
        quality=quality, prepared=prepared, R=[A.reshape(-1, nr, 6) for A in lin.A],
        O=[O.reshape(-1, nr) for O in lin.O], t_fit=grid[idx][win], options=opts,
    )
