"""The shared file reader: every reader names the file and what it should be, for a file
that is missing, unreadable or not text — never a traceback (shared/fileio.py)."""

from __future__ import annotations

import pytest

from amoebot.shared.errors import DescriptionError, FileFormatError
from amoebot.shared.fileio import read_file, read_json_object
from amoebot.shared.robot import load_robot
from amoebot.sysid_rig.session import read_trial


def test_text_bytes_and_missing(tmp_path):
    p = tmp_path / "a.txt"
    p.write_text("héllo\n", encoding="utf-8")
    assert read_file(p, "note") == "héllo\n"
    assert read_file(p, "note", binary=True) == "héllo\n".encode()
    with pytest.raises(FileFormatError, match=r"nope\.txt: cannot read note \("):
        read_file(tmp_path / "nope.txt", "note")


@pytest.mark.parametrize("reader, error, what", [
    (read_trial, FileFormatError, "trial"),
    (load_robot, DescriptionError, "robot description"),
    (lambda p: read_json_object(p, "coefficients file"), FileFormatError, "coefficients file"),
])
def test_a_binary_file_is_named_not_a_traceback(tmp_path, reader, error, what):
    p = tmp_path / "junk.bin"
    p.write_bytes(b"schema = 1\n\xff\xfe")
    with pytest.raises(error, match=rf"junk\.bin: not a text file \({what}\): byte 11"):
        reader(p)
