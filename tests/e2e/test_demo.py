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
    for name, r in rows.items():
        assert r["truth_in_ci95"], (name, r)
    for name in ("rho_m_y", "rho_q_y"):  # the coefficients the sweep observes well
        assert abs(rows[name]["rel_error"]) < 0.02, (name, rows[name])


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


def test_tracked_cycles_match_the_model_prediction(demo_run):
    """The thesis' claim on the emulator: rig-identified coefficients predict free swimming.

    Tolerance: each tracked displacement per gait cycle within 15 % of the magnitude the
    model predicts from the logged shapes (tracking noise and the cycle cut at gait
    transitions make up the rest)."""
    _, s = demo_run
    cycles = [v for v in s["validation"] if v.get("tracked_dx") is not None]
    assert cycles, "the video covers no complete gait cycle"
    checked = 0
    for v in cycles:
        pred = math.hypot(v["model_dx"], v["model_dy"])
        if pred < 0.02:
            continue
        err = math.hypot(v["tracked_dx"] - v["model_dx"], v["tracked_dy"] - v["model_dy"])
        assert err < 0.15 * pred, v
        checked += 1
    assert checked >= 1
