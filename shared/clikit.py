"""Small helpers every part's CLI uses: the robot description from the root `--robot`."""

from __future__ import annotations

import click

from amoebot.shared.robot import Robot, load_robot


def robot_from_context(ctx: click.Context | None = None) -> Robot:
    """The robot description chosen by `amoebot --robot FILE` (or the shipped default)."""
    ctx = ctx or click.get_current_context()
    root = ctx.find_root()
    path = (root.obj or {}).get("robot_file") if root.obj else None
    cache = root.meta.setdefault("amoebot.robot", {})
    if path not in cache:
        cache[path] = load_robot(path)
    return cache[path]
