"""Constraint parsing and the bounded/constrained solver on a problem with a known answer."""

from __future__ import annotations

import numpy as np
import pytest

from amoebot.sysid_rig.solve import FitError, Problem, coeff_name, gram_blocks, parse_constraint


@pytest.mark.parametrize(
    ("text", "a", "b"),
    [
        ("4*m_x <= m_y", [4, -1, 0, 0, 0, 0], 0.0),
        ("rho_q_x <= 0.5*rho_q_y", [0, 0, 0, 0, 1, -0.5], 0.0),
        ("m_y >= 3", [0, -1, 0, 0, 0, 0], -3.0),
        ("l_x + 2e1*q_y - 3 <= 0", [0, 0, 1, 0, 0, 20], 3.0),
    ],
)
def test_parse(text, a, b):
    c = parse_constraint(text)
    assert np.allclose(c.a, a) and c.b == pytest.approx(b)


@pytest.mark.parametrize(
    ("text", "needle"),
    [("4*m_x < m_y", "needs <= or >="), ("4*m_z <= m_y", "unknown coefficient"),
     ("3 <= 4", "names no coefficient"), ("m_x m_y <= 1", "expected + or -")],
)
def test_parse_errors(text, needle):
    with pytest.raises(FitError) as err:
        parse_constraint(text)
    assert needle in str(err.value)


def test_aliases():
    assert coeff_name("m_x") == coeff_name("rho_m_x") == coeff_name("RHO_MX") == "rho_m_x"


def test_bounds_and_constraints_on_a_known_problem():
    rng = np.random.default_rng(0)
    R = rng.normal(size=(400, 6))
    truth = np.array([1.0, 3.0, 0.0, 0.0, 0.5, 100.0])
    O = R @ truth
    free = ("rho_m_x", "rho_m_y", "rho_q_x", "rho_q_y")
    prob = Problem(free, np.zeros(6))
    H, g, _, scale = gram_blocks([(R, O)], prob)
    assert np.allclose(prob.solve_gram(H.sum(0), g.sum(0), scale), truth, atol=1e-8)
    # a truth that breaks the constraint: the solution sits on it
    prob_c = Problem(free, np.zeros(6), (parse_constraint("4*m_x <= m_y"),))
    rho = prob_c.solve_gram(H.sum(0), g.sum(0), scale)
    assert 4 * rho[0] <= rho[1] + 1e-7 and 4 * rho[0] == pytest.approx(rho[1], rel=1e-5)
    # negative truth: clamped at zero
    O2 = R @ np.array([-1.0, 3.0, 0, 0, 0.5, 100.0])
    H2, g2, _, s2 = gram_blocks([(R, O2)], prob)
    assert prob.solve_gram(H2.sum(0), g2.sum(0), s2)[0] == 0.0
    with pytest.raises(FitError, match="no free"):
        Problem((), np.zeros(6))


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--order", "0"], "filter order"),
        (["--cutoff", "900"], "Nyquist"),
        (["--window", "3,1"], "leaves 0 samples"),
        (["--window", "3"], "two numbers"),
        (["--fix", "m_x"], "NAME=VALUE"),
        (["--free", "m_q"], "unknown coefficient"),
        (["--rows", "yaw"], "unknown"),
    ],
)
def test_fit_cli_rejects_bad_options(tmp_path, tiny_session, args, needle):
    from click.testing import CliRunner

    from amoebot.cli import cli

    r = CliRunner().invoke(cli, ["rig", "fit", str(tiny_session), "--out",
                                 str(tmp_path / "c.json"), *args])
    assert r.exit_code in (1, 2) and needle in r.output, r.output
    assert "Traceback" not in r.output


@pytest.fixture(scope="module")
def tiny_session(tmp_path_factory):
    from amoebot.shared.robot import load_robot
    from amoebot.sysid_rig.primitives import parse_primitive
    from amoebot.sysid_rig.record import simulate_session
    from amoebot.sysid_rig.simrig import SensorModel

    text = (
        'format = "amoebot-primitive"\nversion = 1\ntrial_s = 2.0\nstart_s = 0.4\n'
        "rest_s = 0.3\ntare_s = 0.1\ntrials_per_direction = 1\nsample_rate_hz = 1000\n"
        "[[waypoint]]\nt_s = 0\na_deg = 90\nD_m = 0.1143\n"
        "[[waypoint]]\nt_s = 0.8\na_deg = 30\nD_m = 0.1143\n"
    )
    robot = load_robot()
    s = tmp_path_factory.mktemp("tiny") / "s"
    simulate_session(s, parse_primitive(text), robot, robot.coeffs(),
                     SensorModel.preset("noiseless"))
    return s
