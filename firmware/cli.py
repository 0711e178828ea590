"""`amoebot flash`: compile the sketch and upload it to the MKR WiFi 1010."""

from __future__ import annotations

import tempfile
from pathlib import Path

import click

from amoebot.firmware import flash as fl


@click.command("flash")
@click.option("--port", default="auto", show_default=True,
              help="Serial port of the board (/dev/ttyACM0, COM3) or 'auto' (by USB id).")
@click.option("--binary", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Upload this .bin instead of compiling the sketch.")
@click.option("--dry-run", is_flag=True, help="Print every command it would run; run none.")
@click.option("--sketch", type=click.Path(file_okay=False, path_type=Path),
              default=fl.SKETCH_DIR, show_default=True, help="Sketch folder (with sketch.yaml).")
@click.option("--build-dir", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="arduino-cli output folder (default: a temporary folder).")
@click.option("--bootloader-timeout", type=click.FloatRange(0.0, 120.0), default=10.0,
              show_default=True, help="Seconds to wait for the bootloader's port.")
def flash(port: str, binary: Path | None, dry_run: bool, sketch: Path, build_dir: Path | None,
          bootloader_timeout: float) -> None:
    """Compile (arduino-cli --profile) and upload (1200-baud reset, bossac) the firmware.

    \b
    amoebot flash                          compile and upload to the board found by USB id
    amoebot flash --port /dev/ttyACM0      a given port
    amoebot flash --binary amoebot.ino.bin upload a prebuilt image
    amoebot flash --dry-run                print the commands only
    """
    with tempfile.TemporaryDirectory(prefix="amoebot-flash-") as tmp:
        bdir = build_dir or Path(tmp)
        plan = fl.plan(port, binary, sketch, bdir, strict=not dry_run)
        if dry_run:
            for step in plan.describe():
                click.echo(step)
            return
        if binary is not None and not binary.is_file():
            raise fl.FlashError(f"--binary {binary}: file not found")
        used = fl.execute(plan, click.echo, bootloader_timeout)
        size = plan.binary.stat().st_size
        click.echo(f"flashed {plan.binary.name} ({size} bytes) to the board on {used}")
