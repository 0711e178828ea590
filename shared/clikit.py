"""Small helpers every part's CLI uses: the robot description from the root `--robot`, and
a robot's network address."""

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


def robot_address(text: str, option: str = "--robot") -> tuple[str, int]:
    """'192.168.4.1' or 'host:port' -> (host, port); the port defaults to protocol.toml's."""
    from amoebot.shared import protocol as proto

    host, port = text, int(proto.UDP_PORT)
    if ":" in text:
        host, p = text.rsplit(":", 1)
        if not p.isdigit() or not 0 < int(p) < 65536:
            raise click.BadParameter(f"{text!r}: the port must be a number 1..65535",
                                     param_hint=option)
        port = int(p)
    if not host:
        raise click.BadParameter(f"{text!r}: no host", param_hint=option)
    return host, port
