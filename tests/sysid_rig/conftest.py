"""Shared fixtures: small simulated sessions, generated once per test run (virtual time)."""

from __future__ import annotations

import dataclasses
import textwrap

import pytest

from amoebot.shared.robot import Coefficients, load_robot
from amoebot.sysid_rig.primitives import example_primitive_path, load_primitive, parse_primitive
from amoebot.sysid_rig.record import simulate_session
from amoebot.sysid_rig.simrig import SensorModel

SHORT = textwrap.dedent(
    """
    format = "amoebot-primitive"
    version = 1
    name = "short_sweep"
    trial_s = 2.0
    start_s = 0.4
    rest_s = 0.3
    tare_s = 0.1
    trials_per_direction = 1
    directions = ["forward", "reverse"]
    sample_rate_hz = 1000
    [[waypoint]]
    t_s = 0.0
    a_deg = 90.0
    D_m = 0.1143
    [[waypoint]]
    t_s = 0.8
    a_deg = 30.0
    D_m = 0.1143
    """
)

OTHER = Coefficients(rho_m_x=0.6, rho_m_y=3.0, rho_q_y=120.0)


@pytest.fixture(scope="session")
def other_coeffs():
    return OTHER


@pytest.fixture(scope="session")
def robot():
    return load_robot()


@pytest.fixture(scope="session")
def thesis_prim():
    return load_primitive(example_primitive_path("thesis_a_sweep"))


@pytest.fixture(scope="session")
def short_prim():
    return parse_primitive(SHORT, "short_sweep.toml")


@pytest.fixture(scope="session")
def short_file(tmp_path_factory):
    p = tmp_path_factory.mktemp("prim") / "short_sweep.toml"
    p.write_text(SHORT)
    return p


@pytest.fixture(scope="session")
def sessions(tmp_path_factory, robot, thesis_prim):
    """Sessions of the thesis primitive: {name: path}, made lazily."""
    made = {}

    def get(name: str):
        if name not in made:
            out = tmp_path_factory.mktemp(name) / "session"
            coeffs, sensor, n = {
                "thesis_clean": (robot.coeffs(), SensorModel.preset("noiseless"), 3),
                "other_clean": (OTHER, SensorModel.preset("noiseless"), 3),
                "thesis_noisy": (robot.coeffs(), SensorModel.preset("realistic"), 10),
                "other_noisy": (OTHER, SensorModel.preset("realistic"), 10),
                "thesis_noise_only": (robot.coeffs(), dataclasses.replace(
                    SensorModel.preset("realistic"), resonance_gain=0.0), 6),
                "thesis_servo_realistic": (robot.coeffs(), dataclasses.replace(
                    SensorModel.preset("realistic"), servo_delay_s=0.01, servo_tau_s=0.03), 10),
                "thesis_servo_first_order": (robot.coeffs(), dataclasses.replace(
                    SensorModel.preset("noiseless"), servo_delay_s=0.01, servo_tau_s=0.03), 3),
            }[name]
            simulate_session(out, thesis_prim, robot, coeffs, sensor, trials_per_direction=n,
                             seed=7)
            made[name] = out
        return made[name]

    return get
