"""Robot description loader: every kind of bad file gives an error naming file, key, unit."""

import re
from pathlib import Path

import numpy as np
import pytest

from amoebot.shared.errors import DescriptionError
from amoebot.shared.robot import default_robot_path, load_robot


def _variant(tmp_path: Path, old: str, new: str) -> Path:
    text = default_robot_path().read_text()
    assert old in text, old
    p = tmp_path / "robot.toml"
    p.write_text(text.replace(old, new, 1))
    return p


def test_default_description_loads_with_thesis_values(robot):
    c = robot.coeffs("mass_quadratic")
    # thesis 4.3.3 in imperial units, converted here independently
    slug_per_ft = 14.593903 / 0.3048
    lbf_s2_per_ft3 = 4.4482216 / 0.3048**3
    assert c.rho_m_x == pytest.approx(0.0206 * slug_per_ft, rel=1e-3)
    assert c.rho_m_y == pytest.approx(0.0822 * slug_per_ft, rel=1e-3)
    assert c.rho_q_y == pytest.approx(1.0952 * lbf_s2_per_ft3, rel=1e-3)
    assert robot.coeffs("linear").rho_l_y == pytest.approx(0.4451 * 4.4482216 / 0.3048**2, rel=1e-3)
    assert robot.tape_length_m == pytest.approx(0.3048)


def test_servo_and_actuator_mappings_round_trip(robot, rng):
    r = robot.r_min + rng.uniform(size=(100, 3)) * (robot.r_max - robot.r_min)
    np.testing.assert_allclose(robot.commands_to_shape(robot.shape_to_commands(r)), r, atol=1e-12)
    c = robot.shape_to_commands(r)
    assert (c[:, 0] >= robot.servo_left.min_counts - 0.5).all()
    assert (c[:, 1] <= robot.servo_right.max_counts + 0.5).all()
    assert robot.actuator.to_pulse_us(0) == 1000 and robot.actuator.to_pulse_us(1000) == 2000


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ("tape_length_m = 0.3048", "tape_length_ft = 1.0",
         r"fin\] tape_length_ft: unit suffix '_ft' is not accepted; expected fin.tape_length_m in m"),
        ("bend_radius_m = 0.0127", "bend_radius_m = -0.0127", r"fin.bend_radius_m must be positive in m"),
        ("mass_kg = 0.8", "mass_kg = \"heavy\"", r"body.mass_kg must be a number in kg"),
        ("a_max_rad = 1.99", "a_max_rad = 0.2", r"a_min_rad \(0.35\) must be below a_max_rad"),
        ("min_counts = 1700", "min_counts = 3100", r"servo.left.min_counts \(3100\) must be below"),
        ("servo_rad_per_s = 2.5", "", r"missing speed_limits.servo_rad_per_s \(in rad/s\)"),
        ("direction = 1 ", "direction = 2 ", r"servo.left.direction must be \+1 or -1"),
        ("a_max_rad = 1.99", "a_max_rad = 2.356", r"maps to .* counts on the left servo"),
        ("rho_q_y_N_s2_per_m3 = 172.04", "rho_q_y_N_s2_per_m3 = nan", r"must be finite"),
        ("schema = 1", "schema = 2", r"schema must be 1"),
        ("[actuator]", "[actuator_x]", r"missing table \[actuator\]"),
    ],
)
def test_bad_descriptions_name_file_key_and_unit(tmp_path, old, new, message):
    p = _variant(tmp_path, old, new)
    with pytest.raises(DescriptionError) as exc:
        load_robot(p)
    assert str(p) in str(exc.value)
    assert re.search(message, str(exc.value)), str(exc.value)


def test_unreadable_and_malformed_files(tmp_path):
    with pytest.raises(DescriptionError, match="cannot read"):
        load_robot(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[fin\ntape = ")
    with pytest.raises(DescriptionError, match="not valid TOML"):
        load_robot(bad)
