"""The coefficients file: round trip, and every malformed input names its field."""

from __future__ import annotations

import json

import numpy as np
import pytest

from amoebot.shared.coeffs_file import UNITS, read_coefficients, write_coefficients
from amoebot.shared.errors import FileFormatError
from amoebot.shared.robot import COEFF_NAMES, Coefficients, load_robot


def _write(tmp_path, **meta):
    c = Coefficients(0.9863, 3.9358, 0.0, 0.0, 0.0, 172.04)
    p = write_coefficients(tmp_path / "c.json", c, meta)
    return c, p


def test_round_trip_with_uncertainty(tmp_path):
    std = np.array([0.01, 0.02, 0, 0, 0.5, 1.5])
    ci = np.stack([np.zeros(6), np.ones(6)], axis=1)
    c, p = _write(tmp_path, model="mass_quadratic", std=std, ci95=ci,
                  quality={"nrmse": {"thrust": 0.1}}, session_sha256="ab" * 32)
    c2, meta = read_coefficients(p)
    assert c2 == c
    assert meta["model"] == "mass_quadratic"
    assert meta["std"]["rho_q_y"] == pytest.approx(1.5)
    assert meta["ci95"]["rho_m_y"] == [0.0, 1.0]
    assert meta["quality"]["nrmse"]["thrust"] == 0.1
    assert meta["session_sha256"] == "ab" * 32
    assert meta["software"].startswith("amoebot ")
    doc = json.loads(p.read_text())
    assert [doc["coefficients"][n]["unit"] for n in COEFF_NAMES] == [UNITS[n] for n in COEFF_NAMES]


def test_thesis_values_match_robot_description(tmp_path):
    robot = load_robot()
    p = write_coefficients(tmp_path / "t.json", robot.coeffs("linear"), {"model": "linear"})
    c, meta = read_coefficients(p)
    assert c == robot.coeffs("linear") and meta["std"]["rho_l_y"] is None


def test_nan_std_becomes_null(tmp_path):
    _, p = _write(tmp_path, std=[np.nan] * 6)
    assert read_coefficients(p)[1]["std"]["rho_m_x"] is None


def _mutate(tmp_path, fn):
    _, p = _write(tmp_path)
    doc = json.loads(p.read_text())
    fn(doc)
    p.write_text(json.dumps(doc))
    return p


@pytest.mark.parametrize(
    ("mutation", "needle"),
    [
        (lambda d: d["coefficients"]["rho_q_y"].update(unit="lbf*s^2/ft^3"), "rho_q_y.unit"),
        (lambda d: d["coefficients"].pop("rho_m_x"), "coefficients.rho_m_x"),
        (lambda d: d["coefficients"]["rho_l_y"].pop("value"), "rho_l_y.value"),
        (lambda d: d["coefficients"]["rho_m_y"].update(value=-1.0), "rho_m_y.value"),
        (lambda d: d["coefficients"]["rho_m_y"].update(value="3"), "rho_m_y.value"),
        (lambda d: d["coefficients"]["rho_m_y"].update(ci95=[1]), "rho_m_y.ci95"),
        (lambda d: d["coefficients"].update(rho_z=1), "rho_z"),
        (lambda d: d.update(format="other"), "format"),
        (lambda d: d.update(version=7), "version"),
        (lambda d: d.update(model="cubic"), "model"),
        (lambda d: d.pop("coefficients"), "coefficients"),
    ],
)
def test_malformed_names_field(tmp_path, mutation, needle):
    p = _mutate(tmp_path, mutation)
    with pytest.raises(FileFormatError) as err:
        read_coefficients(p)
    assert needle in str(err.value) and str(p) in str(err.value)


def test_not_json_and_missing(tmp_path):
    p = tmp_path / "x.json"
    p.write_text("{nope")
    with pytest.raises(FileFormatError, match="not valid JSON"):
        read_coefficients(p)
    with pytest.raises(FileFormatError, match="cannot read"):
        read_coefficients(tmp_path / "missing.json")


def test_writer_refuses_negative_and_bad_model(tmp_path):
    with pytest.raises(FileFormatError, match="rho_m_x"):
        write_coefficients(tmp_path / "n.json", Coefficients(-1, 0, 0, 0, 0, 0))
    with pytest.raises(FileFormatError, match="model"):
        write_coefficients(tmp_path / "n.json", Coefficients(), {"model": "x"})
    assert not list(tmp_path.iterdir())
