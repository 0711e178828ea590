"""Build hooks that pyproject.toml cannot express (the firmware core's host binding).

``amoebot.firmware._core`` is the firmware's portable C++17 core (firmware/amoebot/src/core)
plus a C ABI (firmware/host/c_api.cpp), built as a plain shared library that
``amoebot.firmware.sitl`` loads with ctypes. It has no Python C-API code, so it needs no
build dependency beyond setuptools and a C++17 compiler; ``pip install .`` builds it.
"""

from glob import glob

from setuptools import Extension, setup

CORE_SOURCES = [*sorted(glob("firmware/amoebot/src/core/*.cpp")), "firmware/host/c_api.cpp"]

setup(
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
