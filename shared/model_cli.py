"""`amoebot model`: inspect the robot description and run the AmoeBot model."""

from __future__ import annotations

import click
from rich.console import Console
from rich.table import Table

from amoebot.shared.clikit import robot_from_context
from amoebot.shared.robot import description_rows


@click.group()
def model() -> None:
    """Robot description, fin geometry, dynamics simulation and pictures."""


@model.command()
def show() -> None:
    """Print the robot description as a table (SI units)."""
    robot = robot_from_context()
    table = Table(title=f"{robot.name}\n{robot.source}")
    table.add_column("key")
    table.add_column("value", justify="right")
    table.add_column("unit")
    for key, value, unit in description_rows(robot):
        table.add_row(key, value, unit)
    Console().print(table)
