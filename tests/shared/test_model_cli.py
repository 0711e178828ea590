"""`amoebot model …` commands as a user runs them: outputs, files, and clean errors."""

import json
import subprocess
import sys

import numpy as np
import pytest
from click.testing import CliRunner

from amoebot.cli import cli
from amoebot.shared.csvio import read_table
from amoebot.shared.geometry import solve_fin
from amoebot.shared.model_cli import example_shapes_path


def run(*args, ok=True):
    res = CliRunner().invoke(cli, list(args), catch_exceptions=False)
    if ok:
        assert res.exit_code == 0, res.output
    return res


def test_version_and_help():
    assert "amoebot, version" in run("--version").output
    for sub in ("model", "model fin", "model simulate", "model plot", "model show"):
        assert "Usage" in run(*sub.split(), "--help").output


def test_show_lists_units():
    out = run("model", "show").output
    assert "fin.tape_length_m" in out and "rad/s" in out


def test_fin_single_json_matches_solver():
    out = json.loads(run("model", "fin", "--a", "1.2", "--D", "0.2", "--json").output)
    s = solve_fin(1.2, 0.2, 0.3048, 0.0127)
    assert out["L1_m"] == pytest.approx(float(s.L1)) and out["b_rad"] == pytest.approx(float(s.b))


def test_fin_infeasible_single_is_a_clean_error():
    res = run("model", "fin", "--a", "1.2", "--D", "0.5", ok=False)
    assert res.exit_code == 1 and "no solution" in res.output and "Traceback" not in res.output


def test_fin_batch_csv(tmp_path):
    src = tmp_path / "in.csv"
    src.write_text("a,D\n1.0,0.2\n1.5,0.18\n1.0,0.6\n")
    out = tmp_path / "out.csv"
    run("model", "fin", "--csv", str(src), "--out", str(out))
    cols, comments = read_table(out, ["a", "D", "L1", "L2", "L3", "b", "feasible"])
    assert cols["feasible"].tolist() == [1.0, 1.0, 0.0]
    assert any("units:" in c and "L1 m" in c for c in comments)


@pytest.mark.parametrize(
    ("content", "message"),
    [("a,X\n1,2\n", "missing column"), ("a,D\n1.0,abc\n", "not a number"), ("a,D\n1.0,\n", "NaN")],
)
def test_fin_batch_bad_input(tmp_path, content, message):
    src = tmp_path / "in.csv"
    src.write_text(content)
    res = run("model", "fin", "--csv", str(src), ok=False)
    assert res.exit_code == 1 and message in res.output and str(src) in res.output


def test_simulate_example_and_modes(tmp_path):
    out = tmp_path / "free.csv"
    text = run("model", "simulate", "--out", str(out)).output
    assert "net displacement" in text
    cols, _ = read_table(out, ["t", "x", "y", "theta"])
    assert cols["x"][-1] > 0.05  # the example gait swims forward
    assert np.abs(cols["y"]).max() < 1e-9
    short = tmp_path / "short.csv"
    lines = open(example_shapes_path()).read().splitlines()
    short.write_text("\n".join(lines[:154]) + "\n")  # the first 3 s
    for mode in ("fixed", "flow", "rail"):
        o = tmp_path / f"{mode}.csv"
        out_text = run("model", "simulate", "--shapes", str(short), "--mode", mode, "--out", str(o)).output
        assert "peak constraint force" in out_text
        assert "F_x" in read_table(o, ["F_x", "F_y", "tau_z"])[0]


def test_simulate_rejects_bad_shapes(tmp_path):
    src = tmp_path / "s.csv"
    src.write_text("t,a_L,a_R,D\n0,1,1,0.2\n0.1,1,1,0.2\n0.2,1,1,0.9\n0.3,1,1,0.2\n")
    res = run("model", "simulate", "--shapes", str(src), "--out", str(tmp_path / "o.csv"), ok=False)
    assert res.exit_code == 1 and "row 4" in res.output and "no tape-fin solution" in res.output


def test_plot_writes_a_png(tmp_path):
    out = tmp_path / "robot.png"
    run("model", "plot", "--shape", "1.0,1.4,0.2", "--out", str(out))
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 20_000
    res = run("model", "plot", "--shape", "1,2", "--out", str(out), ok=False)
    assert res.exit_code == 2 and "three" in res.output


def test_bad_robot_file_is_one_clean_line(tmp_path):
    bad = tmp_path / "robot.toml"
    bad.write_text("schema = 1\n")
    proc = subprocess.run(
        [sys.executable, "-m", "amoebot", "--robot", str(bad), "model", "show"],
        capture_output=True, text=True, check=False,
    )
    assert proc.returncode == 1
    assert "missing table [fin]" in proc.stderr and "Traceback" not in proc.stderr
