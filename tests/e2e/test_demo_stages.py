"""A failing demo stage stops with a message naming the stage, its command and its input."""

import pytest

from amoebot.demo import QUICK, Demo, StageError


def test_failing_stage_names_itself_and_its_input(tmp_path):
    demo = Demo(out=tmp_path, plan=QUICK, seed=0, robot_file=None)
    with pytest.raises(StageError) as exc:
        demo.amoebot("fin-check", "model", "fin", "--a", "1.0", "--D", "0.9", inputs="shape.csv")
    msg = str(exc.value)
    assert "demo stage 'fin-check' failed" in msg and "on input shape.csv" in msg
    assert "amoebot model fin --a 1.0 --D 0.9" in msg and "no solution" in msg
    assert (tmp_path / "logs" / "fin-check.log").exists()


def test_a_passing_stage_returns_its_output(tmp_path):
    demo = Demo(out=tmp_path, plan=QUICK, seed=0, robot_file=None)
    assert "L1_m" in demo.amoebot("fin", "model", "fin", "--a", "1.0", "--D", "0.2", "--json")
