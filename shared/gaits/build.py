"""``amoebot gaits build``: the two-stage optimisation of thesis §4.3.3 and the fields of §4.3.4.

Stages (each reported to ``progress``):

1. kinematic — linear-drag model (surrogate.py), five SLSQP optimisations of
   (4.57)-(4.61) from several starts; each winner re-evaluated with the model itself and
   its step count checked (halving the step changes g by < 0.1 %).
2. pacing — mass + quadratic-drag model, five pacing optimisations (dynamic.py).
3. predict — all twelve moving gaits simulated to their limit cycle with the optimised and
   with constant maximum pacing; the five base gaits cross-checked against
   ``dynamics.simulate_free``.
4. fields — control fields (4.65)-(4.70) on the grid.

The result is a :class:`GaitLibrary` with ``build.method = "optimised"``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from amoebot.shared.dynamics import ShapeTrajectory, simulate_free
from amoebot.shared.errors import AmoebotError, InfeasibleShapeError
from amoebot.shared.gaits import (
    assemble,
    dynamic,
    fourier,
    joystick,
    kinematic,
    se2,
    symmetry,
    timing,
)
from amoebot.shared.gaits.library import GaitLibrary
from amoebot.shared.gaits.surrogate import LinearDragSurrogate, model_motility
from amoebot.shared.hydro import AmoebotModel
from amoebot.shared.robot import Coefficients, Robot

STAGES = ("kinematic", "pacing", "predict", "fields")


class BuildError(AmoebotError):
    """Inputs with which no gait library can be built (named file, field and unit)."""


@dataclass
class BuildOptions:
    resolution: int = 25
    order: int = 4
    pacing_order: int = 4
    quick: bool = False
    n_steps_kinematic: int = 64     # optimiser; results re-checked for convergence
    n_steps_dynamic: int = 48       # optimiser; predictions use n_steps_predict
    n_steps_predict: int = 96
    kin_maxiter: int = 50
    pacing_maxiter: int = 10
    pacing_starts: int = 2
    validate: bool = True

    @classmethod
    def quick_options(cls, resolution: int = 11) -> BuildOptions:
        return cls(resolution=resolution, quick=True, n_steps_kinematic=64,
                   n_steps_dynamic=48, n_steps_predict=64, kin_maxiter=15,
                   pacing_maxiter=2, pacing_starts=1, validate=False)


class Progress:
    """Minimal progress interface; the CLI passes a rich-based one."""

    def stage(self, name: str, total: int) -> None: ...

    def advance(self, n: int = 1) -> None: ...

    def note(self, text: str) -> None: ...


def _curve(rows: list[tuple[float, float, float]], order: int) -> np.ndarray:
    c = np.zeros((len(rows), fourier.n_coeffs(order)))
    for i, (m, a, b) in enumerate(rows):
        c[i, :3] = (m, a, b)
    return c


def _starts(kind: str, order: int) -> list[np.ndarray]:
    """AmoeBot starting gaits in r̂: (mean, cos, sin) per (a_L, a_R, D)."""
    C = lambda *rows: _curve(list(rows), order)  # noqa: E731
    if kind == "forward":
        return [C((.5, .3, 0), (.5, .3, 0), (.5, 0, -.3)),
                C((.5, .3, .1), (.5, .3, .1), (.5, .1, -.3)),
                C((.5, .3, 0), (.5, .3, 0), (.5, 0, .3))]
    if kind == "turn":
        return [C((.5, .3, 0), (.5, -.3, 0), (.5, 0, .3)),
                C((.5, .3, 0), (.5, 0, .3), (.5, .1, .1)),
                C((.5, .3, 0), (.5, -.3, 0), (.5, 0, -.3))]
    if kind == "steer":
        return [C((.5, .3, 0), (.5, 0, 0), (.5, 0, -.3)),
                C((.5, 0, 0), (.5, .3, 0), (.5, 0, -.3)),
                C((.5, .3, 0), (.5, .1, 0), (.5, 0, -.3))]
    raise ValueError(kind)


def _timed(times: dict[str, float], name: str, t0: float, cpu: dict[str, float],
           c0: float) -> None:
    times[name] = round(time.perf_counter() - t0, 3)
    cpu[name] = round(time.process_time() - c0, 3)   # this process only (shared machines)


def kinematic_stage(robot: Robot, lin: Coefficients, opt: BuildOptions, prog: Progress
                    ) -> dict[str, dict[str, Any]]:
    """Five kinematic optimisations -> base gait records {fourier, kinematic}."""
    sur = LinearDragSurrogate(robot, lin, n=61)
    prob = kinematic.KinematicProblem(sur.motility_and_metric, robot.r_min, robot.r_max,
                                      opt.n_steps_kinematic)
    lin_model = AmoebotModel(robot, lin)
    exact = kinematic.KinematicProblem(model_motility(lin_model), robot.r_min, robot.r_max,
                                       opt.n_steps_kinematic)
    m, K = 3, opt.order
    tied = kinematic.tied_parametrisation(m, K, [[0, 1], [2]])
    full = kinematic.full_parametrisation(m, K)
    nstart = 1 if opt.quick else 3
    shrink = kinematic.shrink_about_centre

    def run(obj, starts, par):
        return kinematic.optimise(prob, obj, starts[:nstart], par, maxiter=opt.kin_maxiter,
                                  on_start=prog.advance)

    out: dict[str, dict[str, Any]] = {}
    fwd = run(kinematic.forward_objective(), _starts("forward", K), tied)
    gx = float(fwd.g[0])
    half = run(kinematic.half_objective(0, gx, "half_forward"),
               [shrink(c, 0.7) for c in [fwd.coeffs, *_starts("forward", K)]],
               tied)
    turn = run(kinematic.turn_objective(), _starts("turn", K), full)
    gth = float(turn.g[2])
    hturn = run(kinematic.half_objective(2, gth, "half_turn"),
                [shrink(c, 0.7) for c in [turn.coeffs, *_starts("turn", K)]],
                full)
    steer = run(kinematic.steer_objective(gx, gth), _starts("steer", K), full)
    objectives = {"forward": ("eta_X = g_x/D (4.57), a_L = a_R", fwd),
                  "half_forward": ("eta_x s.t. g_x = g~_x/2 (4.58), a_L = a_R", half),
                  "turn_ccw": ("eta_Theta = g_theta/D (4.59) s.t. g_x = 0", turn),
                  "half_turn_ccw": ("eta_theta s.t. g_theta = g~_theta/2 (4.60)", hturn),
                  "steer_forward_left": ("eta_s = (g_x/g~_x + g_theta/g~_theta)/D (4.61)",
                                         steer)}
    for name, (text, res) in objectives.items():
        dense = robot.r_min + fourier.evaluate(res.coeffs, np.linspace(0, 2 * np.pi, 2048)) * (
            robot.r_max - robot.r_min)
        if not lin_model.feasible(dense).all():
            raise InfeasibleShapeError(f"optimised {name} gait leaves the fin geometry's "
                                       "feasible region inside the shape limits")
        # halving the step from n_conv to 2 n_conv changes g by < 0.1 %: report g(2 n_conv)
        n_conv, rel, g_exact, D_exact = kinematic.converged_steps(exact, res.coeffs, n0=64)
        out[name] = {
            "fourier": res.coeffs,
            "kinematic": {"objective": text, "efficiency": res.efficiency,
                          "g_surrogate": res.g, "g_per_cycle": g_exact, "cost_D": D_exact,
                          "optimiser_success": res.success, "optimiser_message": res.message,
                          "iterations": res.nit, "winning_start": res.start,
                          "n_steps": 2 * n_conv, "halving_step_rel_change": rel,
                          "feasible": True, "inside_shape_limits": True},
        }
    return out


def pacing_stage(robot: Robot, mq: AmoebotModel, base: dict[str, dict[str, Any]],
                 opt: BuildOptions, prog: Progress) -> None:
    """Five pacing optimisations (the thesis' 'need only be performed five times')."""
    sims = {n: dynamic.PhaseSimulator(mq, b["fourier"], robot.r_min, robot.r_max,
                                      robot.shape_speed_max, opt.n_steps_dynamic)
            for n, b in base.items()}
    starts_all = []
    for a1, b1 in ((0.0, 0.0), (0.0, 0.4), (0.4, 0.0)):
        c = fourier.constant_pacing(0.9, opt.pacing_order)
        c[1], c[2] = a1, b1
        starts_all.append(c)
    starts = starts_all[: opt.pacing_starts]
    weights = {"forward": (1.0, 0.0, 0.0), "half_forward": (1.0, 0.0, 0.0),
               "turn_ccw": (0.0, 0.0, 1.0), "half_turn_ccw": (0.0, 0.0, 1.0)}
    for name in ("forward", "half_forward", "turn_ccw", "half_turn_ccw", "steer_forward_left"):
        if name == "steer_forward_left":
            # (4.61) with T for D, normalised by the paced forward and turning optima.
            gx = base["forward"]["dynamic"]["g_per_cycle"][0]
            gth = base["turn_ccw"]["dynamic"]["g_per_cycle"][2]
            w = (1.0 / gx, 0.0, 1.0 / gth)
        else:
            w = weights[name]
        res = dynamic.optimise_pacing(sims[name], w, opt.pacing_order, starts,
                                      maxiter=opt.pacing_maxiter, on_start=prog.advance)
        base[name]["pacing"] = res.pacing
        base[name]["dynamic"] = {
            "weights": list(w), "objective": "weights . g_per_cycle / T",
            "g_per_cycle": res.g_cycle, "period_s": res.period, "score": res.score,
            "constant_pacing": {"g_per_cycle": res.constant_g_cycle,
                                "period_s": res.constant_period, "score": res.constant_score},
            "improvement": res.score / res.constant_score if res.constant_score else None,
            "iterations": res.nit,
        }


def _predicted(g: np.ndarray, T: float) -> dict[str, float]:
    return {"speed_m_per_s": float(g[0] / T), "turn_rate_rad_per_s": float(g[2] / T),
            "period_s": float(T), "dx_per_cycle_m": float(g[0]),
            "dy_per_cycle_m": float(g[1]), "dtheta_per_cycle_rad": float(g[2])}


def check_with_simulate_free(mq: AmoebotModel, robot: Robot, coeffs: np.ndarray,
                             pacing: np.ndarray, cycles: int = 4) -> tuple[np.ndarray, float]:
    """Last-cycle displacement of the paced gait in dynamics.simulate_free (time domain)."""
    T = float(timing.period(coeffs, pacing, robot.r_max - robot.r_min, robot.shape_speed_max))
    t, r, _ = timing.sample_cycle(coeffs, pacing, robot.r_min, robot.r_max,
                                  robot.shape_speed_max, dt=0.01, cycles=cycles + 1)
    res = simulate_free(mq, ShapeTrajectory.from_samples(t, r), t_end=cycles * T, dt=0.005)
    i0 = int(np.argmin(np.abs(res.t - (cycles - 1) * T)))
    i1 = int(np.argmin(np.abs(res.t - cycles * T)))
    return se2.compose(se2.inverse(res.g[i0]), res.g[i1]), T


def predict_stage(robot: Robot, mq: AmoebotModel, recs: dict[str, dict[str, Any]],
                  base: dict[str, dict[str, Any]], opt: BuildOptions, prog: Progress) -> None:
    const = fourier.constant_pacing(1.0, opt.pacing_order)
    for name, rec in recs.items():
        if rec["fourier"] is None:
            continue
        sim = dynamic.PhaseSimulator(mq, rec["fourier"], robot.r_min, robot.r_max,
                                     robot.shape_speed_max, opt.n_steps_predict)
        out = sim.run(np.stack([rec["pacing"], const]))
        src, ops = symmetry.DERIVED[name]
        kin = base[src]["kinematic"]
        rec["predicted"] = _predicted(out["g_cycle"][0], float(out["period"][0]))
        rec["info"]["predicted_constant_pacing"] = _predicted(out["g_cycle"][1],
                                                              float(out["period"][1]))
        rec["info"]["limit_cycle_converged"] = bool(out["converged"].all())
        rec["info"]["kinematic_g_per_cycle"] = symmetry.transform_displacement(
            kin["g_per_cycle"], ops)
        if not ops:
            rec["info"]["kinematic"] = kin
            rec["info"]["dynamic"] = base[src]["dynamic"]
            if opt.validate:
                g_sf, _ = check_with_simulate_free(mq, robot, rec["fourier"], rec["pacing"])
                rec["info"]["simulate_free_g_per_cycle"] = g_sf
        prog.advance()


def build_library(robot: Robot, lin: Coefficients | None = None,
                  mq: Coefficients | None = None, opt: BuildOptions | None = None,
                  prog: Progress | None = None, coeff_sources: dict[str, str] | None = None
                  ) -> GaitLibrary:
    """Run all stages and return the library (not yet written)."""
    opt = opt or BuildOptions()
    prog = prog or Progress()
    lin = lin or robot.coeffs("linear")
    mqc = mq or robot.coeffs("mass_quadratic")
    sources = coeff_sources or {}
    if not (lin.rho_l_x > 0 or lin.rho_l_y > 0):
        raise BuildError(f"{sources.get('linear', robot.source)}: the linear-drag model needs "
                         "rho_l_x or rho_l_y > 0 (N*s/m^2) for the kinematic stage")
    if not (mqc.rho_q_x > 0 or mqc.rho_q_y > 0 or mqc.rho_l_x > 0 or mqc.rho_l_y > 0):
        raise BuildError(f"{sources.get('mass_quadratic', robot.source)}: the dynamic model "
                         "has no drag at all (rho_q_*, rho_l_* all 0): no limit cycle exists")
    model_mq = AmoebotModel(robot, mqc)
    times: dict[str, float] = {}
    cpu: dict[str, float] = {}

    t0, c0 = time.perf_counter(), time.process_time()
    prog.stage("kinematic", 5 * (1 if opt.quick else 3))       # one step per start
    base = kinematic_stage(robot, lin, opt, prog)
    _timed(times, "kinematic", t0, cpu, c0)

    t0, c0 = time.perf_counter(), time.process_time()
    prog.stage("pacing", 5 * opt.pacing_starts)
    pacing_stage(robot, model_mq, base, opt, prog)
    _timed(times, "pacing", t0, cpu, c0)

    t0, c0 = time.perf_counter(), time.process_time()
    prog.stage("predict", 12)
    recs = assemble.derive_gaits(base)
    predict_stage(robot, model_mq, recs, base, opt, prog)
    _timed(times, "predict", t0, cpu, c0)

    t0, c0 = time.perf_counter(), time.process_time()
    prog.stage("fields", 12)
    gaits = {n: assemble.make_gait(n, recs[n], robot) for n in joystick.GAIT_NAMES}
    fields = assemble.fields_for(gaits, robot, opt.resolution, lambda _n: prog.advance())
    _timed(times, "fields", t0, cpu, c0)

    coeff_meta = {
        "linear": {"values": lin.as_dict(), "source": sources.get("linear",
                                                                  "robot description")},
        "mass_quadratic": {"values": mqc.as_dict(),
                           "source": sources.get("mass_quadratic", "robot description")},
        "units": {"rho_m_x": "kg/m", "rho_m_y": "kg/m", "rho_l_x": "N*s/m^2",
                  "rho_l_y": "N*s/m^2", "rho_q_x": "N*s^2/m^3", "rho_q_y": "N*s^2/m^3"},
    }
    build = {"method": "optimised", "quick": opt.quick, "resolution": opt.resolution,
             "fourier_order": opt.order, "pacing_order": opt.pacing_order,
             "n_steps_kinematic": opt.n_steps_kinematic,
             "n_steps_dynamic": opt.n_steps_dynamic, "stage_seconds": times,
             "stage_cpu_seconds": cpu,
             "note": "kinematic: linear-drag model (SLSQP); pacing: mass + quadratic drag "
                     "(L-BFGS-B); fields: thesis 4.65-4.70, w = 2"}
    meta = assemble.base_meta(robot, build, coeff_meta, opt.resolution)
    return GaitLibrary(meta, gaits, fields, robot.r_min.copy(), robot.r_max.copy(),
                       robot.shape_speed_max.copy())
