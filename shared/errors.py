"""Errors a user can act on. The CLI prints them as one clean message, never a traceback."""

from __future__ import annotations


class AmoebotError(Exception):
    """Base of every error whose message is meant for the user (file, field, unit)."""


class DescriptionError(AmoebotError):
    """The robot description file is missing a field, has a wrong type, unit or value."""


class InfeasibleShapeError(AmoebotError):
    """A shape (a, D) outside the region where the tape-fin geometry has a solution."""


class FileFormatError(AmoebotError):
    """A data file (CSV, JSON, NPZ, MAT) that is missing a column/field or is malformed."""
