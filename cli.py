"""The ``amoebot`` command: one subcommand per workflow of the lab day.

Subcommands live with the part that owns them and are imported only when used, so that
``amoebot --help`` stays fast and a part's heavy dependencies (OpenCV, the firmware
binding) load only for its own commands.
"""

from __future__ import annotations

import importlib
import sys

import click

from amoebot import __version__
from amoebot.shared.errors import AmoebotError

# name -> "module:attribute". A part that has not landed yet is simply not listed.
SUBCOMMANDS: dict[str, str] = {
    "model": "amoebot.shared.model_cli:model",
    "flash": "amoebot.firmware.cli:flash",
    "rig": "amoebot.sysid_rig.cli:rig",
    "gaits": "amoebot.shared.gaits.cli:gaits",
    "sim": "amoebot.host.cli:sim",
    "pilot": "amoebot.host.cli:pilot",
    "mission": "amoebot.host.cli:mission",
    "log": "amoebot.host.cli:log",
    "vision": "amoebot.vision.cli:vision",
    "demo": "amoebot.demo:demo",
}


def _load(spec: str) -> click.Command | None:
    module_name, attr = spec.split(":")
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        if exc.name and module_name.startswith(exc.name):
            return None  # that part has not been written yet
        raise
    return getattr(module, attr, None)


class LazyGroup(click.Group):
    def list_commands(self, ctx: click.Context) -> list[str]:
        return [name for name, spec in SUBCOMMANDS.items() if _load(spec) is not None]

    def get_command(self, ctx: click.Context, cmd_name: str) -> click.Command | None:
        spec = SUBCOMMANDS.get(cmd_name)
        return _load(spec) if spec else None

    def invoke(self, ctx: click.Context):
        try:
            return super().invoke(ctx)
        except AmoebotError as exc:
            # Domain errors name the file, field and unit already: no traceback.
            raise click.ClickException(str(exc)) from None


@click.group(cls=LazyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="amoebot")
@click.option(
    "--robot",
    "robot_file",
    type=click.Path(exists=True, dir_okay=False),
    envvar="AMOEBOT_ROBOT",
    help="Robot description TOML (default: the one shipped with the package).",
)
@click.pass_context
def cli(ctx: click.Context, robot_file: str | None) -> None:
    """AmoeBot lab stack: flash, rig, gaits, pilot and video for the tape-fin swimmer."""
    ctx.ensure_object(dict)
    ctx.obj["robot_file"] = robot_file


def main() -> None:
    try:
        cli(prog_name="amoebot")
    except KeyboardInterrupt:
        click.echo("interrupted", err=True)
        sys.exit(130)


if __name__ == "__main__":
    main()
