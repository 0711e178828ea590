"""Session files: crash safety, resume, the silent sensor, and malformed input messages."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from click.testing import CliRunner

from amoebot.cli import cli
from amoebot.shared.errors import FileFormatError
from amoebot.sysid_rig.fit import FitOptions, fit_session
from amoebot.sysid_rig.geometry import RigGeometry
from amoebot.sysid_rig.loadcell import NetFTLoadCell
from amoebot.sysid_rig.rdt_server import Faults, RdtServer
from amoebot.sysid_rig.record import RecordError, record_session, simulate_session
from amoebot.sysid_rig.session import COLUMNS, read_session, read_trial
from amoebot.sysid_rig.simrig import SensorModel, SimBench, SimulatedFin, WallClock


@pytest.fixture(scope="module")
def small_session(tmp_path_factory, robot, short_prim):
    out = tmp_path_factory.mktemp("small") / "s"
    simulate_session(out, short_prim, robot, robot.coeffs(), SensorModel.preset("realistic"),
                     trials_per_direction=2, seed=3)
    return out


def test_session_layout_and_metadata(small_session):
    s = read_session(small_session)
    assert [t.index for t in s.trials] == [0, 1, 2, 3] and not s.incomplete
    assert [t.direction for t in s.trials] == ["forward", "reverse"] * 2
    meta = s.meta
    assert meta["rig"]["thrust_axis"] == "Fx" and meta["rig"]["fin_root_m"] == [0.0, 0.0]
    assert meta["units"]["Fx"] == "N" and meta["units"]["a_meas"] == "rad"
    assert meta["software"].startswith("amoebot ") and meta["primitive"]["name"] == "short_sweep"
    assert "tare" in meta["calibration"]
    t0 = s.trials[0]
    assert len(t0) >= 2000 and set(COLUMNS) <= set(t0.data)
    # the tare was measured at rest and recorded, not subtracted from the raw data
    assert np.abs(t0.tare[:3]).max() > 0.01
    assert abs(np.median(t0.data["Fx"][:300]) - t0.tare[0]) < 0.01
    assert len(s.sha256()) == 64


def test_truncated_trial_is_incomplete_and_skipped(tmp_path, small_session):
    import shutil

    d = tmp_path / "s"
    shutil.copytree(small_session, d)
    f = d / "trial_003_reverse.csv"
    text = f.read_text()
    body_end = text.rfind("# end:")
    f.write_text(text[: body_end - 40])  # cut mid-row, footer gone
    s = read_session(d)
    assert [t.index for t in s.trials] == [0, 1, 2]
    assert [t.index for t in s.incomplete] == [3]
    # a complete-looking file whose footer disagrees with its rows is an error
    g = d / "trial_002_forward.csv"
    lines = g.read_text().splitlines(keepends=True)
    g.write_text("".join(lines[:-50] + lines[-1:]))
    with pytest.raises(FileFormatError, match="truncated"):
        read_trial(g)


@pytest.mark.parametrize(
    ("edit", "needle"),
    [
        (lambda m: m.pop("rig"), "missing field 'rig'"),
        (lambda m: m["units"].update(Fx="lbf"), "units.Fx"),
        (lambda m: m["rig"].update(thrust_axis="Fq"), "rig.thrust_axis"),
        (lambda m: m["rig"].update(fin_root_m=[0.0]), "rig.fin_root_m"),
        (lambda m: m.update(format="x"), "format"),
    ],
)
def test_bad_session_metadata_names_the_field(tmp_path, small_session, edit, needle):
    import shutil

    d = tmp_path / "s"
    shutil.copytree(small_session, d)
    meta = json.loads((d / "session.json").read_text())
    edit(meta)
    (d / "session.json").write_text(json.dumps(meta))
    res = CliRunner().invoke(cli, ["rig", "fit", str(d), "--out", str(tmp_path / "c.json")])
    assert res.exit_code == 1 and needle in res.output and "Traceback" not in res.output


def _edit_trial(tmp_path, small_session, fn):
    import shutil

    d = tmp_path / "s"
    shutil.copytree(small_session, d)
    f = d / "trial_001_reverse.csv"
    f.write_text(fn(f.read_text()))
    return d


def test_nan_sample_names_trial_and_column(tmp_path, small_session, robot):
    def nan_row(text):
        lines = text.splitlines(keepends=True)
        k = 800
        parts = lines[k].split(",")
        parts[COLUMNS.index("Fy")] = "nan"
        lines[k] = ",".join(parts)
        return "".join(lines)

    d = _edit_trial(tmp_path, small_session, nan_row)
    with pytest.raises(FileFormatError, match=r"trial 1: column Fy has 1 NaN"):
        fit_session(read_session(d), robot, FitOptions(bootstrap=0))
    res = CliRunner().invoke(cli, ["rig", "fit", str(d), "--out", str(tmp_path / "c.json")])
    assert res.exit_code == 1 and "trial_001_reverse.csv" in res.output


def test_missing_column_names_it(tmp_path, small_session):
    d = _edit_trial(tmp_path, small_session, lambda t: t.replace(",a_meas,", ",a_mess,"))
    with pytest.raises(FileFormatError, match=r"missing column\(s\) \['a_meas'\]"):
        read_session(d)


def test_fit_cli_writes_coefficients_and_plots(tmp_path, small_session):
    from amoebot.shared.coeffs_file import read_coefficients

    out = tmp_path / "c.json"
    res = CliRunner().invoke(cli, ["rig", "fit", str(small_session), "--out", str(out),
                                   "--plots", str(tmp_path / "plots"), "--bootstrap", "20", "--mount", "cutoff",
                                   "--constraint", "4*m_x <= m_y"])
    assert res.exit_code == 0, res.output
    c, meta = read_coefficients(out)
    assert meta["session_sha256"] == read_session(small_session).sha256()
    assert meta["quality"]["validation"]["r2"]["thrust"] > 0.9
    assert 4 * c.rho_m_x <= c.rho_m_y + 1e-9
    assert (tmp_path / "plots" / "fig_4_6_session.png").stat().st_size > 10_000
    assert (tmp_path / "plots" / "fig_4_7_trendlines.png").stat().st_size > 10_000
    res = CliRunner().invoke(cli, ["rig", "fit", str(small_session), "--out", str(out),
                                   "--constraint", "4*m_x < m_y"])
    assert res.exit_code == 1 and "needs <= or >=" in res.output


def test_silent_load_cell_marks_the_trial_incomplete(tmp_path, robot, short_prim):
    clock = WallClock()
    bench = SimBench(robot, RigGeometry(), robot.coeffs(), SensorModel.preset("noiseless"),
                     clock, 1000.0, r0=short_prim.start_shape("forward"))
    with RdtServer(bench.ft, clock, 1000.0, faults=Faults(silent_after_s=0.8)) as srv:
        lc = NetFTLoadCell("127.0.0.1", srv.port, stall_s=0.3)
        with pytest.raises(RecordError, match=r"trial 0 \(forward\) incomplete.*no sample"):
            record_session(tmp_path / "s", short_prim, lc, SimulatedFin(bench), robot=robot,
                           geometry=RigGeometry(), clock=clock, trials_per_direction=1,
                           progress=False)
    s = read_session(tmp_path / "s")
    assert not s.trials and [t.index for t in s.incomplete] == [0]
    entry = s.meta["trials"][0]
    assert entry["status"] == "incomplete" and "no sample" in entry["reason"]


def test_kill_mid_trial_then_resume(tmp_path, short_file):
    out = tmp_path / "s"
    cmd = [sys.executable, "-m", "amoebot", "rig", "record", "--sim", "--primitive",
           str(short_file), "--trials", "1", "--out", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 60
    part = out / "trial_001_reverse.part.csv"
    try:
        while time.monotonic() < deadline:
            if part.exists() and part.stat().st_size > 20_000:
                break
            if proc.poll() is not None:
                pytest.fail(f"recorder ended early: {proc.stderr.read().decode()}")
            time.sleep(0.05)
        else:
            pytest.fail("the second trial never started")
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait(10)
    s = read_session(out)
    assert [t.index for t in s.trials] == [0] and len(s.trials[0]) > 1900
    assert [t.index for t in s.incomplete] == [1]
    assert s.meta["trials"][0]["status"] == "complete"
    res = subprocess.run([*cmd, "--resume"], capture_output=True, timeout=60)
    assert res.returncode == 0, res.stderr.decode()
    s = read_session(out)
    assert [t.index for t in s.trials] == [0, 1]
    assert (out / "trial_001_reverse.incomplete.csv").exists()
    assert [t.index for t in s.incomplete] == [1]  # kept and marked, never fitted
    status = {(e["index"], e["status"]) for e in s.meta["trials"]}
    assert (1, "complete") in status


def test_record_needs_both_robot_and_loadcell_and_refuses_existing_session(
        tmp_path, short_file, small_session):
    r = CliRunner().invoke(cli, ["rig", "record", "--primitive", str(short_file), "--out",
                                 str(tmp_path / "x"), "--loadcell", "netft://127.0.0.1"])
    assert r.exit_code == 2 and "--robot ADDRESS" in r.output
    r = CliRunner().invoke(cli, ["rig", "record", "--primitive", str(short_file), "--out",
                                 str(tmp_path / "x"), "--sim", "--robot", "127.0.0.1"])
    assert r.exit_code == 2 and "drop --loadcell and --robot" in r.output
    r = CliRunner().invoke(cli, ["rig", "record", "--sim", "--fast", "--primitive",
                                 str(short_file), "--out", str(small_session)])
    assert r.exit_code == 1 and "--resume" in r.output


def test_plot_and_online_commands(tmp_path, small_session):
    r = CliRunner().invoke(cli, ["rig", "plot", str(small_session), "--out", str(tmp_path),
                                 "--mount", "cutoff"])
    assert r.exit_code == 0, r.output
    assert (tmp_path / "fig_4_7_trendlines.png").exists()
    r = CliRunner().invoke(cli, ["rig", "online", str(small_session)])
    assert r.exit_code == 0, r.output
    assert "rho_q_y" in r.output and "alarms: none" in r.output
