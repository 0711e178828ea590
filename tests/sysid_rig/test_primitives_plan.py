"""Motion primitives (file rules, exact derivatives) and the observability planner."""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner

from amoebot.cli import cli
from amoebot.sysid_rig.geometry import RigGeometry
from amoebot.sysid_rig.plan import observability, plan_matrix
from amoebot.sysid_rig.primitives import PrimitiveError, check_feasible, parse_primitive


def _text(wps, **kw):
    head = {"trial_s": 5.0, "start_s": 1.0, "rest_s": 1.0, "tare_s": 0.2,
            "trials_per_direction": 20, "sample_rate_hz": 1000, **kw}
    s = 'format = "amoebot-primitive"\nversion = 1\nname = "t"\n'
    s += "".join(f"{k} = {v}\n" for k, v in head.items())
    for t, a, D in wps:
        s += f"[[waypoint]]\nt_s = {t}\na_deg = {a}\nD_m = {D}\n"
    return s


def test_quintic_blend_derivatives_match_finite_differences(thesis_prim):
    t = np.linspace(0.9, 2.0, 2001)
    r, rd, rdd = thesis_prim.trial_shape("forward", t)
    h = t[1] - t[0]
    assert np.allclose(np.gradient(r[:, 0], h)[1:-1], rd[1:-1, 0], atol=2e-4)
    assert np.allclose(np.gradient(rd[:, 0], h)[1:-1], rdd[1:-1, 0], atol=5e-2)
    # rest, then 90 -> 30 deg, then hold; the reverse direction is the same path backwards
    assert r[0, 0] == pytest.approx(np.pi / 2) and r[-1, 0] == pytest.approx(np.pi / 6)
    rr, _, _ = thesis_prim.trial_shape("reverse", t)
    assert rr[0, 0] == pytest.approx(np.pi / 6) and rr[-1, 0] == pytest.approx(np.pi / 2)
    assert np.all(r[:, 2] == pytest.approx(0.1143))
    assert thesis_prim.schedule()[:4] == ["forward", "reverse", "forward", "reverse"]


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        (_text([(0, 90, 0.11)]), "at least two"),
        (_text([(0, 90, 0.11), (0.8, 30, 0.11)]).replace("trial_s = 5.0\n", ""), "trial_s"),
        (_text([(0, 90, 0.11), (0.8, 30, 0.11)]).replace("a_deg = 30", "a_deg = \"30\""),
         "waypoint[1].a_deg"),
        (_text([(0, 90, 0.11), (0.8, 30, 0.11)]).replace("D_m = 0.11\n[[", "D_ft = 0.11\n[["),
         "waypoint[0].D_m"),
        (_text([(0, 90, 0.11), (0.0, 30, 0.11)]), "increase"),
        (_text([(0, 90, 0.11), (4.5, 30, 0.11)]), "longer than trial_s"),
        (_text([(0, 90, 0.11), (0.8, 30, 0.11)], tare_s=2.0), "tare_s"),
        (_text([(0, 90, 0.11), (0.8, 30, 0.11)]).replace("version = 1", "version = 3"),
         "version"),
        ("not toml [", "not valid TOML"),
    ],
)
def test_malformed_primitives(text, needle):
    with pytest.raises(PrimitiveError, match=None) as err:
        parse_primitive(text, "p.toml")
    assert needle in str(err.value)


def test_infeasible_and_too_fast_primitives(robot):
    from amoebot.sysid_rig.fit import rig_model

    m = rig_model(robot, RigGeometry())
    fast = parse_primitive(_text([(0, 90, 0.1143), (0.2, 30, 0.1143)]), "fast.toml")
    with pytest.raises(PrimitiveError, match=r"speed .* exceeds"):
        check_feasible(fast, robot, m)
    long_base = parse_primitive(_text([(0, 90, 0.31), (0.8, 30, 0.31)]), "long.toml")
    with pytest.raises(PrimitiveError, match="not a feasible fin"):
        check_feasible(long_base, robot, m)


def test_thesis_sweep_identifies_the_lateral_coefficients(robot, thesis_prim):
    R = plan_matrix(robot, thesis_prim, RigGeometry(), rate_hz=200)
    rep = observability(R, "mass_quadratic", robot.coeffs(), noise_N=0.05 / 5**0.5)
    c = {e["name"]: e for e in rep.per_coeff}
    assert rep.rank == 4
    assert not c["rho_m_y"]["weak"] and c["rho_m_y"]["confounded_with"] is None
    assert not c["rho_q_y"]["weak"] and c["rho_q_y"]["confounded_with"] is None
    # the thesis sweep barely separates the two quadratic drags (what made the lab hold
    # rho_q_x at its bound): the planner says so
    assert c["rho_q_x"]["confounded_with"] == "rho_q_y"


def test_planner_flags_a_primitive_that_cannot_identify_the_longitudinal_coefficients(
    robot,
):
    # the same sweep done slowly: accelerations and tangential speeds are too small for the
    # longitudinal coefficients, while the lateral ones stay well determined
    slow = parse_primitive(_text([(0, 90, 0.1143), (3.5, 30, 0.1143)]), "slow.toml")
    R = plan_matrix(robot, slow, RigGeometry(), rate_hz=200)
    rep = observability(R, "mass_quadratic", robot.coeffs(), noise_N=0.05 / 5**0.5)
    c = {e["name"]: e for e in rep.per_coeff}
    assert c["rho_m_x"]["weak"] and c["rho_q_x"]["weak"]
    assert not c["rho_m_y"]["weak"] and not c["rho_q_y"]["weak"]
    assert not rep.observable


def test_a_motion_without_a_fin_angle_change_leaves_zero_columns(robot):
    hold = parse_primitive(_text([(0, 60, 0.1143), (0.8, 60, 0.1143)]), "hold.toml")
    R = plan_matrix(robot, hold, RigGeometry(), rate_hz=200)
    rep = observability(R, "linear", robot.coeffs("linear"))
    assert rep.rank == 0 and all(e["weak"] for e in rep.per_coeff)
    assert any("column is zero" in n for n in rep.null_combinations)


def test_plan_cli_reports_and_strict_exit(tmp_path, short_file):
    slow = tmp_path / "slow.toml"
    slow.write_text(_text([(0, 90, 0.1143), (3.5, 30, 0.1143)]))
    res = CliRunner().invoke(cli, ["rig", "plan", "--primitive", str(slow), "--json"])
    assert res.exit_code == 0, res.output
    doc = json.loads(res.output)
    weak = {c["name"] for c in doc["coefficients"] if c["weak"]}
    assert {"rho_m_x", "rho_q_x"} <= weak and doc["observable"] is False
    res = CliRunner().invoke(cli, ["rig", "plan", "--primitive", str(slow), "--strict"])
    assert res.exit_code == 2 and "cannot identify" in res.output
    res = CliRunner().invoke(cli, ["rig", "plan", "--primitive", str(short_file),
                                   "--model", "linear"])
    assert res.exit_code == 0 and "rho_l_y" in res.output
