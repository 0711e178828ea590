"""Gait library: Fourier gaits, kinematic and pacing optimisation, control fields, joystick.

Public entry points: :func:`load_library` / :class:`GaitLibrary` (library.py) and the
``amoebot gaits`` command group (cli.py). See docs/gaits.md.
"""

from amoebot.shared.gaits.library import GaitLibrary, load_library, save_library

__all__ = ["GaitLibrary", "load_library", "save_library"]
