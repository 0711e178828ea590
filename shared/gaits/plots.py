"""Gait library pictures: curves with the robot (shape space), pacing (Fig. 4.10),
control-field flows with the limit cycle (Fig. 4.11-4.12) and the joystick map (Fig. 4.9).

PNG files, SI axes (a in rad, D in mm on plots for legibility, said on the axis).
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from amoebot.shared.gaits import fourier
from amoebot.shared.gaits.library import GaitLibrary
from amoebot.shared.gaits.symmetry import BASE_GAITS
from amoebot.shared.outline import robot_outline
from amoebot.shared.robot import Robot

PHASES = (0.0, 0.5 * np.pi, np.pi, 1.5 * np.pi)


def _curve(lib: GaitLibrary, name: str, n: int = 400) -> np.ndarray:
    g = lib.gait(name)
    tau = np.linspace(0, 2 * np.pi, n)
    return lib.r_min + g.shape_hat(tau) * (lib.r_max - lib.r_min)


def plot_gait(lib: GaitLibrary, robot: Robot, name: str, path: Path) -> Path:
    """3-D gait curve in (a_L, a_R, D) and the robot from above at four phases."""
    fig = plt.figure(figsize=(11, 4.2))
    ax = fig.add_subplot(1, 5, (1, 2), projection="3d")
    r = _curve(lib, name)
    ax.plot(r[:, 0], r[:, 1], 1000 * r[:, 2], "r-", lw=2)
    for k, ph in enumerate(PHASES):
        rp = lib.r_min + lib.gait(name).shape_hat(np.array([ph]))[0] * (lib.r_max - lib.r_min)
        ax.scatter(rp[0], rp[1], 1000 * rp[2], color=f"C{k}", s=30)
    ax.set_xlabel("a_L (rad)")
    ax.set_ylabel("a_R (rad)")
    ax.set_zlabel("D (mm)")
    ax.set_xlim(lib.r_min[0], lib.r_max[0])
    ax.set_ylim(lib.r_min[1], lib.r_max[1])
    ax.set_zlim(1000 * lib.r_min[2], 1000 * lib.r_max[2])
    p = lib.predicted(name)
    ax.set_title(f"{name}\n{1000 * p['dx_per_cycle_m']:.1f} mm, "
                 f"{np.degrees(p['dtheta_per_cycle_rad']):.1f}° per {p['period_s']:.1f} s cycle",
                 fontsize=9)
    g = lib.gait(name)
    for k, ph in enumerate(PHASES):
        a = fig.add_subplot(2, 5, 3 + (k % 2) + 5 * (k // 2) + (k // 2 == 0) * 0)
        rp = lib.r_min + g.shape_hat(np.array([ph]))[0] * (lib.r_max - lib.r_min)
        out = robot_outline(robot, rp)
        for poly in out["floats"]:
            a.fill(poly[:, 0], poly[:, 1], color="0.85", ec="0.5")
        for fin in ("left_fin", "right_fin"):
            a.plot(out[fin][:, 0], out[fin][:, 1], color="goldenrod", lw=2)
        a.set_aspect("equal")
        a.set_xticks([])
        a.set_yticks([])
        a.set_title(f"τ = {ph / np.pi:.1f}π", fontsize=8, color=f"C{k}")
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return path


def plot_pacing(lib: GaitLibrary, path: Path) -> Path:
    """Pacing v(ŝ) of the five optimised gaits over normalised arclength (Fig. 4.10)."""
    fig, ax = plt.subplots(figsize=(7, 3.6))
    for name in BASE_GAITS:
        g = lib.gait(name)
        s = np.linspace(0, g.arclength_hat, 400)
        ax.plot(s / g.arclength_hat, g.pacing_at(s), label=name)
    ax.set_xlabel("normalised arclength ŝ / Ŝ")
    ax.set_ylabel("pacing v(ŝ) (1 = actuator limit)")
    ax.set_ylim(0, 1.05)
    ax.axhline(0.2, color="0.6", ls=":")
    ax.legend(fontsize=8)
    ax.set_title("Gait pacing (clipped to [0.2, 1])")
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return path


def flow_lines(lib: GaitLibrary, name: str, n_lines: int = 8, seed: int = 0,
               cycles: float = 2.0, dt: float = 0.02) -> np.ndarray:
    """Shapes integrated along the field (explicit Euler like the pilot), (steps, lines, 3)."""
    rng = np.random.default_rng(seed)
    r = lib.r_min + rng.uniform(0.05, 0.95, (n_lines, lib.r_min.size)) * (lib.r_max - lib.r_min)
    steps = int(cycles * max(lib.predicted(name)["period_s"], 1.0) / dt)
    out = np.empty((steps, n_lines, r.shape[1]))
    f = lib.field(name)
    for k in range(steps):
        out[k] = r
        r = np.clip(r + dt * f.evaluate(r), lib.r_min, lib.r_max)
    return out


def plot_field(lib: GaitLibrary, name: str, path: Path) -> Path:
    """Flows from random shapes onto the limit cycle (Fig. 4.12) and a field slice."""
    fig = plt.figure(figsize=(10, 4.5))
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    lines = flow_lines(lib, name)
    for j in range(lines.shape[1]):
        ax.plot(lines[:, j, 0], lines[:, j, 1], 1000 * lines[:, j, 2], "k-", lw=0.6)
    r = _curve(lib, name)
    ax.plot(r[:, 0], r[:, 1], 1000 * r[:, 2], "r--", lw=2)
    ax.set_xlabel("a_L (rad)")
    ax.set_ylabel("a_R (rad)")
    ax.set_zlabel("D (mm)")
    ax.set_title(f"{name}: flows onto the limit cycle", fontsize=9)
    ax2 = fig.add_subplot(1, 2, 2)
    # slice through the gait's mean a_R, quiver of (da_L, dD) in r̂ units
    aR = float(np.mean(r[:, 1]))
    n = 15
    a = np.linspace(lib.r_min[0], lib.r_max[0], n)
    D = np.linspace(lib.r_min[2], lib.r_max[2], n)
    A, DD = np.meshgrid(a, D, indexing="ij")
    pts = np.stack([A, np.full_like(A, aR), DD], -1)
    C = lib.field(name).evaluate(pts) / lib.speed_max
    ax2.quiver(A, 1000 * DD, C[..., 0], C[..., 2], np.linalg.norm(C, axis=-1),
               angles="xy", cmap="viridis")
    ax2.plot(r[:, 0], 1000 * r[:, 2], "r--", lw=1.5)
    ax2.set_xlabel("a_L (rad)")
    ax2.set_ylabel("D (mm)")
    ax2.set_title(f"field slice a_R = {aR:.2f} rad (arrows: fraction of actuator limit)",
                  fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return path


def plot_joystick(lib: GaitLibrary, path: Path) -> Path:
    """Voronoi cells of the joystick plane with the dead zone (Fig. 4.9)."""
    n = 301
    w = np.linspace(-1, 1, n)
    W, F = np.meshgrid(w, w)
    sel = lib.select(F, W)
    names = lib.names
    idx = np.vectorize(names.index)(sel)
    fig, ax = plt.subplots(figsize=(6, 6))
    ax.imshow(idx, origin="lower", extent=(-1, 1, -1, 1), cmap="tab20", vmin=0, vmax=19,
              interpolation="nearest")
    for name, (rot, fwd) in lib.control_points.items():
        ax.plot(rot, fwd, "k.")
        ax.annotate(name.replace("_", "\n", 1), (rot, fwd), fontsize=6, ha="center",
                    va="bottom", xytext=(0, 3), textcoords="offset points")
    ax.set_xlabel("rotational speed (+ = clockwise)")
    ax.set_ylabel("forward speed")
    ax.set_title("Joystick map: Voronoi cells, dead zone at the centre")
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return path


def plot_library(lib: GaitLibrary, robot: Robot, out: Path) -> list[Path]:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    files = [plot_joystick(lib, out / "joystick.png"), plot_pacing(lib, out / "pacing.png")]
    for name in lib.names:
        if lib.gait(name).is_zero:
            continue
        files.append(plot_gait(lib, robot, name, out / f"gait_{name}.png"))
    for name in BASE_GAITS:
        files.append(plot_field(lib, name, out / f"field_{name}.png"))
    return files


__all__ = ["fourier", "plot_library"]
