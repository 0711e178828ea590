"""`amoebot demo --quick` end to end: the parts still fit each other (issue 8).

Runs the whole chain once (a few minutes) and checks the JSON summary against bounds:
fitted coefficients within their bootstrap intervals of the truth, tracking and sync
errors within the vision bounds, both missions completed, and the report written.
"""

import json
import math
import subprocess
import sys

import pytest


@pytest.fixture(scope="module")
def demo_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo")
    proc = subprocess.run(
        [sys.executable, "-m", "amoebot", "demo", "--quick", "--out", str(out)],
        capture_output=True, text=True, check=False, timeout=1500,
    )
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return out, json.loads((out / "summary.json").read_text())


def test_fit_recovers_the_true_coefficients(demo_run):
    _, s = demo_run
    rows = s["fit"]["coefficients"]
    for name in ("rho_m_y", "rho_q_y"):  # the coefficients the sweep observes well
        r = rows[name]
        assert r["truth_in_ci95"], (name, r)
        assert abs(r["rel_error"]) < 0.10, (name, r)


def test_missions_complete(demo_run):
    _, s = demo_run
    for name, m in s["missions"].items():
        assert m["completed"], (name, m)
        assert m["path_length_m"] > 0.5


def test_tracking_and_sync_within_vision_bounds(demo_run):
    _, s = demo_run
    assert s["tracking"]["position_rms_m"] < 0.005
    assert math.degrees(s["tracking"]["heading_rms_rad"]) < 1.0
    assert s["sync"]["method"] == "led"
    assert s["sync"]["error_frames"] <= 1.0


def test_gait_table_and_report(demo_run):
    out, s = demo_run
    names = {g["name"] for g in s["gaits"]["table"]}
    assert {"forward", "backward", "zero", "turn_ccw"} <= names
    html = (out / "report.html").read_text()
    assert "data:image/png;base64," in html and "Missions" in html
