"""End to end: `amoebot gaits build --quick --coeffs ...`, the library it writes, plots."""

import json

import numpy as np
import pytest
from click.testing import CliRunner

from amoebot.cli import cli
from amoebot.shared.coeffs_file import write_coefficients
from amoebot.shared.gaits import plots
from amoebot.shared.gaits.library import load_library
from amoebot.shared.robot import Coefficients, load_robot

ROBOT = load_robot()


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    d = tmp_path_factory.mktemp("build")
    lin = Coefficients(rho_l_y=25.0)
    write_coefficients(d / "lin.json", lin, {"model": "linear"})
    out = d / "g.amoebot"
    run = CliRunner().invoke(cli, ["gaits", "build", "--quick", "--resolution", "9",
                                   "--coeffs", str(d / "lin.json"), "--out", str(out)])
    assert run.exit_code == 0, run.output
    return load_library(out), d


def test_build_writes_a_self_describing_library(built):
    lib, _d = built
    m = lib.meta
    assert m["build"]["method"] == "optimised" and m["build"]["quick"] is True
    assert set(m["build"]["stage_seconds"]) == {"kinematic", "pacing", "predict", "fields"}
    assert m["coefficients"]["linear"]["values"]["rho_l_y"] == 25.0
    assert m["coefficients"]["linear"]["source"].endswith("lin.json")
    assert m["coefficients"]["mass_quadratic"]["source"] == "robot description"
    assert "tape_length_m" in m["robot"]["description_toml"]
    assert lib.field("forward").grid.shape == (9, 9, 9, 3)
    for name in lib.names:
        g = lib.gait(name)
        if g.is_zero:
            continue
        pts = g.shape_hat(np.linspace(0, 2 * np.pi, 500))
        assert pts.min() >= 0 and pts.max() <= 1              # inside the shape limits
        assert ROBOT and np.all(np.abs(lib.field(name).grid) <= lib.speed_max * (1 + 1e-6))
        assert lib.predicted(name)["period_s"] > 0


def test_predicted_motions_have_the_right_signs(built):
    lib, _ = built
    p = {n: lib.predicted(n) for n in lib.names}
    assert p["forward"]["speed_m_per_s"] > 0 > p["backward"]["speed_m_per_s"]
    assert p["half_forward"]["speed_m_per_s"] > 0 > p["half_backward"]["speed_m_per_s"]
    assert p["turn_ccw"]["turn_rate_rad_per_s"] > 0 > p["turn_cw"]["turn_rate_rad_per_s"]
    assert p["half_turn_ccw"]["turn_rate_rad_per_s"] > 0 > p["half_turn_cw"][
        "turn_rate_rad_per_s"]
    sfl, sfr = p["steer_forward_left"], p["steer_forward_right"]
    assert sfl["speed_m_per_s"] > 0 and sfl["turn_rate_rad_per_s"] > 0
    assert sfr["speed_m_per_s"] == pytest.approx(sfl["speed_m_per_s"], rel=1e-6)
    assert sfr["turn_rate_rad_per_s"] == pytest.approx(-sfl["turn_rate_rad_per_s"], rel=1e-6)
    sbl, sbr = p["steer_backward_left"], p["steer_backward_right"]
    assert sbl["speed_m_per_s"] < 0 and sbl["turn_rate_rad_per_s"] > 0   # CCW, + = left
    assert sbr["speed_m_per_s"] < 0 and sbr["turn_rate_rad_per_s"] < 0
    assert all(v == 0 for v in p["zero"].values())
    # joystick: CCW = left = negative rotation (rotation + = clockwise)
    assert lib.gait("turn_ccw").control_point[0] < 0


def test_show_json_lists_every_gait(built):
    lib, _ = built
    run = CliRunner().invoke(cli, ["gaits", "show", lib.path, "--json"])
    rows = json.loads(run.output)
    assert len(rows) == 13
    fwd = next(r for r in rows if r["name"] == "forward")
    assert fwd["speed_m_per_s"] == pytest.approx(lib.predicted("forward")["speed_m_per_s"])


def test_plots(built, tmp_path):
    lib, _ = built
    files = [plots.plot_joystick(lib, tmp_path / "j.png"),
             plots.plot_pacing(lib, tmp_path / "p.png"),
             plots.plot_field(lib, "forward", tmp_path / "f.png"),
             plots.plot_gait(lib, ROBOT, "steer_forward_left", tmp_path / "g.png")]
    for f in files:
        assert f.stat().st_size > 10_000


def test_coefficients_without_drag_are_refused_cleanly(tmp_path):
    write_coefficients(tmp_path / "nolin.json", Coefficients(rho_m_y=1.0), {"model": "linear"})
    run = CliRunner().invoke(cli, ["gaits", "build", "--quick", "--coeffs",
                                   str(tmp_path / "nolin.json"), "--out",
                                   str(tmp_path / "x.amoebot")])
    assert run.exit_code == 1, run.output
    assert "nolin.json" in run.output and "rho_l_y" in run.output
    assert "Traceback" not in run.output and not (tmp_path / "x.amoebot").exists()
    write_coefficients(tmp_path / "a.json", Coefficients(rho_l_y=20.0), {"model": "linear"})
    run = CliRunner().invoke(cli, ["gaits", "build", "--quick", "--coeffs",
                                   str(tmp_path / "a.json"), "--coeffs",
                                   str(tmp_path / "a.json"), "--out",
                                   str(tmp_path / "x.amoebot")])
    assert run.exit_code == 1 and "second --coeffs" in run.output
