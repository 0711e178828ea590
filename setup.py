"""Build hooks that pyproject.toml cannot express (the firmware core's host binding)."""

from setuptools import setup

setup()
