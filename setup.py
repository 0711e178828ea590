"""Build hooks that pyproject.toml cannot express (the firmware core's host binding).

``amoebot.firmware._core`` is the firmware's portable C++17 core (firmware/amoebot/src/core)
plus a C ABI (firmware/host/c_api.cpp), built as a plain shared library that
``amoebot.firmware.sitl`` loads with ctypes. It has no Python C-API code, so it needs no
build dependency beyond setuptools and a C++17 compiler; ``pip install .`` builds it.
"""

from glob import glob

from setuptools import Extension, setup
from setuptools.command.build_py import build_py


class BuildPy(build_py):
    """The repository root is the package `amoebot`: keep this build script out of it."""

    def find_package_modules(self, package, package_dir):
        modules = super().find_package_modules(package, package_dir)
        return [m for m in modules if not (package == "amoebot" and m[1] == "setup")]


CORE_SOURCES = [*sorted(glob("firmware/amoebot/src/core/*.cpp")), "firmware/host/c_api.cpp"]

setup(
    cmdclass={"build_py": BuildPy},
    ext_modules=[
        Extension(
            "amoebot.firmware._core",
            sources=CORE_SOURCES,
            depends=[*sorted(glob("firmware/amoebot/src/core/*.h")), "firmware/host/c_api.h"],
            language="c++",
            extra_compile_args=["-std=c++17", "-fno-exceptions", "-fno-rtti", "-O2"],
            py_limited_api=False,
        )
    ],
)
