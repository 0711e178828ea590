"""Pictures of the robot (matplotlib, Agg backend: works without a screen)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from amoebot.shared.hydro import AmoebotModel
from amoebot.shared.outline import robot_outline
from amoebot.shared.robot import Robot


def draw_robot(ax, robot: Robot, r, elements: bool = True) -> None:
    """Draw floats, fins (and their hydrodynamic elements) and the body frame on ``ax``."""
    r = np.asarray(r, dtype=float)
    outline = robot_outline(robot, r)
    for poly in outline["floats"]:
        ax.fill(poly[:, 0], poly[:, 1], color="#e8e4d8", ec="#8a8370", lw=1.0, zorder=1)
    for name, colour in (("left_fin", "#d9a400"), ("right_fin", "#c46f00")):
        pts = outline[name]
        ax.plot(pts[:, 0], pts[:, 1], color=colour, lw=2.5, zorder=3, label=name.replace("_", " "))
    spine = outline["spine"]
    for fin in spine:
        ax.plot(fin[:, 0], fin[:, 1], "k--", lw=0.8, zorder=2)
        ax.plot(fin[:, 0], fin[:, 1], "ko", ms=3, zorder=4)
    if elements:
        model = AmoebotModel(robot)
        el = model.elements(r)
        t = np.stack([np.cos(el.psi), np.sin(el.psi)], -1) * (el.ell[:, None] / 2)
        for p, h in zip(el.pos, t, strict=True):
            ax.plot([p[0] - h[0], p[0] + h[0]], [p[1] - h[1], p[1] + h[1]], color="#2060a0",
                    lw=0.8, zorder=5)
        ax.plot(el.pos[:, 0], el.pos[:, 1], ".", color="#2060a0", ms=2, zorder=5,
                label=f"{len(el.ell)} hydrodynamic elements")
    L = 0.06
    ax.annotate("", (L, 0), (0, 0), arrowprops={"arrowstyle": "->", "color": "crimson"})
    ax.annotate("", (0, L), (0, 0), arrowprops={"arrowstyle": "->", "color": "green"})
    ax.text(L, -0.012, "x (front)", color="crimson", fontsize=8)
    ax.text(0.004, L, "y", color="green", fontsize=8)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")


def plot_robot(robot: Robot, r, out: str | Path) -> Path:
    """Save a top view of the robot at shape r = (a_L, a_R, D) to ``out`` (PNG, PDF, SVG)."""
    fig, ax = plt.subplots(figsize=(6.5, 5.0), dpi=120)
    draw_robot(ax, robot, r)
    ax.set_title(
        f"AmoeBot from above: a_L = {r[0]:.3f} rad, a_R = {r[1]:.3f} rad, D = {r[2]:.4f} m",
        fontsize=10,
    )
    ax.legend(loc="lower left", fontsize=7)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    out = Path(out)
    fig.savefig(out)
    plt.close(fig)
    return out
