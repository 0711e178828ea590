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
