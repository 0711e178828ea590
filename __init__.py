"""AmoeBot lab stack: firmware, pilot console, rig identification, gait library and video.

The repository root is the import package ``amoebot``; its subpackages are the folders
``firmware``, ``host``, ``sysid_rig``, ``vision`` and ``shared`` (see docs/model.md and
the README).
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("amoebot")
except PackageNotFoundError:  # running from a source tree that was never installed
    __version__ = "0+unknown"

__all__ = ["__version__"]
