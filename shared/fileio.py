"""What every file reader and writer here needs: atomic writes, JSON-safe values, and
files (and JSON files) read with errors that name the file.

A file is written to a temporary name in its own folder, flushed to disk and moved over
the target with ``os.replace``, so a reader (or a crash) never sees half a file.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Any

import numpy as np

from amoebot.shared.errors import FileFormatError


@contextmanager
def atomic_file(path: str | Path, mode: str = "w") -> Iterator[IO[Any]]:
    """Open a temporary file beside ``path`` (``mode`` "w" text UTF-8 or "wb"); on a clean
    exit it is synced and moved over ``path``, on an error it is removed."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=p.parent, prefix=f".{p.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, mode, **({} if "b" in mode else {"encoding": "utf-8"})) as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o644)  # mkstemp makes it private; data files are for sharing
        os.replace(tmp, p)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def atomic_write_text(path: str | Path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically; create the folder if needed."""
    with atomic_file(path, "w") as f:
        f.write(text)
    return Path(path)


def jsonable(x: Any) -> Any:
    """numpy scalars/arrays -> plain JSON values; NaN and infinities -> None."""
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, float) and not np.isfinite(x):
        return None
    return x


def write_json(path: str | Path, obj: Any, indent: int = 1) -> Path:
    """``obj`` as JSON (numpy values and non-finite floats converted), written atomically."""
    return atomic_write_text(path, json.dumps(jsonable(obj), indent=indent) + "\n")


def read_file(path: str | Path, what: str, error: type[Exception] = FileFormatError,
              binary: bool = False) -> Any:
    """The file's text (UTF-8) or bytes; ``error`` naming the file and ``what`` it should
    be when it cannot be read or is not text."""
    try:
        raw = Path(path).read_bytes()
    except OSError as exc:
        raise error(f"{path}: cannot read {what} ({exc.strerror})") from None
    if binary:
        return raw
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise error(f"{path}: not a text file ({what}): byte {exc.start} is not UTF-8") from None


def read_json_object(path: str | Path, what: str) -> dict[str, Any]:
    """A JSON file whose top level is an object; ``what`` names it in the errors."""
    src = str(path)
    text = read_file(path, what)
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise FileFormatError(f"{src}: not valid JSON ({exc.msg}, line {exc.lineno})") from None
    if not isinstance(doc, dict):
        raise FileFormatError(f"{src}: top level must be a JSON object")
    return doc
