"""Gait library file: round trip, shipped default, corruption/version errors, CLI."""

import json
import zipfile
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from scipy.io import loadmat

from amoebot.cli import cli
from amoebot.shared.errors import FileFormatError
from amoebot.shared.gaits import joystick
from amoebot.shared.gaits.assemble import placeholder_library
from amoebot.shared.gaits.library import (
    PREDICTED_KEYS,
    default_library_path,
    load_library,
    save_library,
)
from amoebot.shared.robot import load_robot


@pytest.fixture(scope="module")
def lib_file(tmp_path_factory):
    lib = placeholder_library(load_robot(), resolution=9)
    p = tmp_path_factory.mktemp("lib") / "g.amoebot"
    save_library(p, lib)
    return p


def test_round_trip(lib_file):
    orig = placeholder_library(load_robot(), resolution=9)
    lib = load_library(lib_file)
    assert lib.names == list(joystick.GAIT_NAMES)
    for n in lib.names:
        a, b = orig.gait(n), lib.gait(n)
        assert a.control_point == b.control_point
        assert set(PREDICTED_KEYS) <= set(lib.predicted(n))
        if a.fourier is None:
            assert b.fourier is None and lib.field(n).grid is None
            continue
        np.testing.assert_allclose(b.fourier, a.fourier)
        np.testing.assert_allclose(b.pacing, a.pacing)
        np.testing.assert_allclose(lib.field(n).grid, orig.field(n).grid.astype(np.float32))
        r = load_robot().denormalise(np.random.default_rng(0).uniform(0, 1, (50, 3)))
        np.testing.assert_allclose(lib.field(n).evaluate(r), orig.field(n).evaluate(r),
                                   rtol=1e-5, atol=1e-7)
    assert lib.select(1.0, 0.0) == "forward" and lib.select(0.0, 0.0) == "zero"
    assert len(lib.sha256) == 64


def test_the_file_is_readable_without_this_package(lib_file):
    npz = np.load(lib_file, allow_pickle=False)
    meta = json.loads(bytes(npz["meta"]).decode())
    assert meta["format"] == "amoebot-gait-library" and meta["version"] == 1
    assert npz["field__forward"].dtype == np.float32
    assert npz["field__forward"].shape == (9, 9, 9, 3)
    assert "description_toml" in meta["robot"] and meta["robot"]["description_toml"]


def test_shipped_library_loads_and_is_small():
    p = default_library_path()
    assert p.stat().st_size < 4_000_000
    lib = load_library()
    assert len(lib.names) == 13
    assert lib.meta["build"]["method"] in ("optimised", "placeholder")
    grid = lib.field("forward").grid
    assert grid.dtype == np.float32 and min(grid.shape[:3]) >= 25
    assert np.abs(grid).max(axis=(0, 1, 2)) == pytest.approx(lib.speed_max, rel=1e-6)


def _rewrite(src: Path, dst: Path, edit):
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            data = edit(item.filename, zin.read(item.filename))
            if data is not None:
                zout.writestr(item, data)
    return dst


def test_corrupted_truncated_or_foreign_files_fail_clearly(lib_file, tmp_path):
    raw = lib_file.read_bytes()
    (tmp_path / "trunc.amoebot").write_bytes(raw[: len(raw) // 2])
    with pytest.raises(FileFormatError, match=r"trunc.amoebot"):
        load_library(tmp_path / "trunc.amoebot")
    (tmp_path / "text.amoebot").write_text("hello")
    with pytest.raises(FileFormatError, match="not a gait library"):
        load_library(tmp_path / "text.amoebot")
    with pytest.raises(FileFormatError, match="cannot read"):
        load_library(tmp_path / "missing.amoebot")

    def flip(name, data):
        if name == "field__forward.npy":
            b = bytearray(data)
            b[-20] ^= 0xFF
            return bytes(b)
        return data

    bad = _rewrite(lib_file, tmp_path / "flip.amoebot", flip)
    with pytest.raises(FileFormatError, match="checksum"):
        load_library(bad)
    gone = _rewrite(lib_file, tmp_path / "gone.amoebot",
                    lambda n, d: None if n == "field__turn_cw.npy" else d)
    with pytest.raises(FileFormatError, match=r"field__turn_cw.*missing"):
        load_library(gone)


def _edit_meta(lib_file, dst, fn):
    def edit(name, data):
        if name != "meta.npy":
            return data
        import io

        meta = json.loads(bytes(np.load(io.BytesIO(data))).decode())
        fn(meta)
        buf = io.BytesIO()
        np.save(buf, np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8))
        return buf.getvalue()

    return _rewrite(lib_file, dst, edit)


def test_version_and_format_mismatch(lib_file, tmp_path):
    v2 = _edit_meta(lib_file, tmp_path / "v2.amoebot", lambda m: m.update(version=2))
    with pytest.raises(FileFormatError, match=r"version 2.*rebuild"):
        load_library(v2)
    other = _edit_meta(lib_file, tmp_path / "o.amoebot", lambda m: m.update(format="x"))
    with pytest.raises(FileFormatError, match="format is 'x'"):
        load_library(other)
    nopred = _edit_meta(lib_file, tmp_path / "np.amoebot",
                        lambda m: m["gaits"][0]["predicted"].pop("period_s"))
    with pytest.raises(FileFormatError, match="period_s"):
        load_library(nopred)


def test_cli_show_json_and_export_mat(lib_file, tmp_path):
    run = CliRunner().invoke(cli, ["gaits", "show", str(lib_file), "--json"])
    assert run.exit_code == 0, run.output
    rows = json.loads(run.output)
    assert [r["name"] for r in rows] == list(joystick.GAIT_NAMES)
    assert set(rows[0]) == {"name", "control_point", "speed_m_per_s",
                            "turn_rate_rad_per_s", "period_s"}
    table = CliRunner().invoke(cli, ["gaits", "show", str(lib_file)])
    assert table.exit_code == 0 and "steer_forward_right" in table.output
    out = tmp_path / "g.mat"
    run = CliRunner().invoke(cli, ["gaits", "export-mat", str(lib_file), "--out", str(out)])
    assert run.exit_code == 0, run.output
    g = loadmat(out)["gaits"]
    assert g.shape == (1, 13)
    assert {"controlLocation", "a", "da"} <= set(g.dtype.names)
    first = g[0, 0]
    assert first["a"].shape == (729, 3) and first["da"].shape == (729, 3)
    np.testing.assert_allclose(first["controlLocation"], [[0.0, 1.0]])


def test_cli_errors_are_one_clean_line(tmp_path):
    (tmp_path / "bad.amoebot").write_bytes(b"PK\x03\x04garbage")
    run = CliRunner().invoke(cli, ["gaits", "show", str(tmp_path / "bad.amoebot")])
    assert run.exit_code == 1
    assert "bad.amoebot" in run.output and "Traceback" not in run.output
    run = CliRunner().invoke(cli, ["gaits", "build", "--quick", "--resolution", "1",
                                   "--out", str(tmp_path / "x.amoebot")])
    assert run.exit_code == 1 and "--resolution" in run.output
    (tmp_path / "c.json").write_text("{}")
    run = CliRunner().invoke(cli, ["gaits", "build", "--coeffs", str(tmp_path / "c.json"),
                                   "--out", str(tmp_path / "x.amoebot")])
    assert run.exit_code == 1 and "c.json" in run.output and "Traceback" not in run.output


def test_shipped_fields_respect_limits_and_converge_onto_their_gaits():
    lib = load_library()
    rng = np.random.default_rng(11)
    span = lib.r_max - lib.r_min
    for name in lib.names:
        g, f = lib.gait(name), lib.field(name)
        if g.is_zero:
            assert np.all(f.evaluate(lib.r_min + 0.5 * span) == 0)
            continue
        assert np.all(np.abs(f.grid) <= lib.speed_max * (1 + 1e-6))       # every node
        if name not in ("forward", "turn_ccw", "steer_forward_right"):
            continue
        r = lib.r_min + rng.uniform(0.02, 0.98, (30, 3)) * span
        dt, T = 0.05, g.predicted["period_s"]
        for _ in range(int(3 * T / dt)):                               # three periods
            r = r + dt * f.evaluate(r + 0.5 * dt * f.evaluate(r))
        dense = g.shape_hat(np.linspace(0, 2 * np.pi, 3000, endpoint=False))
        d = np.linalg.norm(((r - lib.r_min) / span)[:, None] - dense[None], axis=-1).min(1)
        assert d.max() < 0.03, (name, d.max())


def test_mirrored_gait_has_the_mirrored_field():
    """steer_forward_right = mirror(steer_forward_left): C_M(a_L, a_R, D) = P C(a_R, a_L, D)."""
    lib = load_library()
    left = lib.field("steer_forward_left").grid
    right = lib.field("steer_forward_right").grid
    mirrored = np.swapaxes(left, 0, 1)[..., [1, 0, 2]]
    close = np.isclose(right, mirrored, rtol=1e-5, atol=1e-7).all(axis=-1)
    assert close.mean() > 0.995          # nearest-point ties may break the other way


def test_a_loaded_library_saves_back_unchanged(tmp_path):
    lib = load_library()
    save_library(tmp_path / "copy.amoebot", lib)
    again = load_library(tmp_path / "copy.amoebot")
    assert again.names == lib.names and again.meta["build"] == lib.meta["build"]
    for n in lib.names:
        assert again.predicted(n) == lib.predicted(n)
        if lib.field(n).grid is not None:
            np.testing.assert_array_equal(again.field(n).grid, lib.field(n).grid)


@pytest.mark.parametrize("name", ["forward", "steer_forward_left"])
def test_flying_the_field_reproduces_the_predicted_period(name):
    """The pilot integrates the field; on the limit cycle its period must be the one the
    dynamic stage assumed (same speed law 4.69 and pacing)."""
    lib = load_library()
    g, f = lib.gait(name), lib.field(name)
    span = lib.r_max - lib.r_min
    r = lib.r_min + g.points_hat[0] * span
    dt, t, prev, laps = 0.02, 0.0, 0, []
    for _ in range(int(3.2 * g.predicted["period_s"] / dt)):
        r = r + dt * f.evaluate(r + 0.5 * dt * f.evaluate(r))
        t += dt
        i = int(np.argmin(np.linalg.norm(g.points_hat - (r - lib.r_min) / span, axis=1)))
        if i < prev - len(g.points_hat) // 2:
            laps.append(t)                       # passed the start point again
        prev = i
    assert len(laps) >= 3
    np.testing.assert_allclose(np.diff(laps), g.predicted["period_s"], rtol=0.01)
