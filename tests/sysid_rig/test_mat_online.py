"""Legacy .mat import/export round trip (lab units) and the online estimator."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.io
from click.testing import CliRunner

from amoebot.cli import cli
from amoebot.shared.coeffs_file import read_coefficients
from amoebot.shared.errors import FileFormatError
from amoebot.sysid_rig.fit import regressor_chunked, rig_model
from amoebot.sysid_rig.geometry import RigGeometry
from amoebot.sysid_rig.matfile import FT_M, LBF_N, import_mat, read_legacy_mat
from amoebot.sysid_rig.online import OnlineEstimator, project
from amoebot.sysid_rig.plan import plan_matrix


def _legacy_file(path, robot, prim, n_trials=4, noise_lbf=0.002, seed=0):
    """The lab's layout built the lab's way: thesis coefficients, lbf, ft, 5 s at 1 kHz."""
    rng = np.random.default_rng(seed)
    model = rig_model(robot, RigGeometry())
    t = np.arange(5000) / 1000.0
    cells = np.empty((1, 2), dtype=object)
    for d, direction in enumerate(("forward", "reverse")):
        r, rd, rdd = prim.trial_shape(direction, t)
        F = regressor_chunked(model, r, rd, rdd) @ robot.coeffs().as_array()
        st = {k: np.zeros((n_trials, 5000)) for k in ("Time", "Alpha", "BaseLength", "Fx", "Fy")}
        for k in range(n_trials):
            st["Time"][k] = t
            st["Alpha"][k] = r[:, 0]
            st["BaseLength"][k] = r[:, 2] / FT_M
            st["Fx"][k] = F[:, 0] / LBF_N + rng.normal(0, noise_lbf, 5000)
            st["Fy"][k] = F[:, 1] / LBF_N + rng.normal(0, noise_lbf, 5000)
        cells[0, d] = st
    scipy.io.savemat(path, {"loadCellData": cells})
    return path


def test_legacy_import_fit_export_round_trip(tmp_path, robot, thesis_prim):
    mat = _legacy_file(tmp_path / "loadCellTest_boxed.mat", robot, thesis_prim)
    session = tmp_path / "imported"
    r = CliRunner().invoke(cli, ["rig", "import-mat", str(mat), "--out", str(session)])
    assert r.exit_code == 0, r.output
    # the lab's own fit: direction 1, 0.75-2.75 s, lateral coefficients and 4 m_x <= m_y
    out = tmp_path / "c.json"
    r = CliRunner().invoke(cli, [
        "rig", "fit", str(session), "--out", str(out), "--direction", "forward",
        "--window", "0.75,2.75", "--free", "m_x,m_y,q_y", "--constraint", "4*m_x <= m_y",
        "--bootstrap", "20", "--mount", "off"])
    assert r.exit_code == 0, r.output
    c, _ = read_coefficients(out)
    thesis = robot.coeffs()
    assert c.rho_m_y == pytest.approx(thesis.rho_m_y, rel=0.05)
    assert c.rho_q_y == pytest.approx(thesis.rho_q_y, rel=0.05)
    assert 4 * c.rho_m_x <= c.rho_m_y + 1e-9 and c.rho_q_x == 0.0
    back = tmp_path / "back.mat"
    r = CliRunner().invoke(cli, ["rig", "export-mat", str(session), "--out", str(back)])
    assert r.exit_code == 0, r.output
    a, b = read_legacy_mat(mat), read_legacy_mat(back)
    for d in range(2):
        for k in ("Time", "Alpha", "BaseLength", "Fx", "Fy"):
            assert np.allclose(a[d][k], b[d][k], rtol=1e-7, atol=1e-9), (d, k)


def test_flip_and_newton_units(tmp_path, robot, thesis_prim):
    mat = _legacy_file(tmp_path / "x.mat", robot, thesis_prim, n_trials=1, noise_lbf=0)
    s_lbf = import_mat(mat, tmp_path / "a")
    s_n = import_mat(mat, tmp_path / "b", force_unit="N", flip_thrust=True)
    from amoebot.sysid_rig.session import read_session

    ta, tb = read_session(s_lbf).trials[0], read_session(s_n).trials[0]
    assert np.allclose(ta.data["Fx"], tb.data["Fx"] * LBF_N)
    assert read_session(s_n).geometry.thrust_sign == -1
    assert np.allclose(ta.data["D_meas"], 0.1143)


@pytest.mark.parametrize(
    ("build", "needle"),
    [
        (lambda: {"other": np.zeros(3)}, "missing variable 'loadCellData'"),
        (lambda: {"loadCellData": _cells(drop="Fy")}, "missing field 'Fy'"),
        (lambda: {"loadCellData": _cells(nan=True)}, "NaN/inf at trial 2"),
        (lambda: {"loadCellData": _cells(short=True)}, "trials x samples"),
    ],
)
def test_malformed_legacy_files(tmp_path, build, needle):
    p = tmp_path / "bad.mat"
    scipy.io.savemat(p, build())
    with pytest.raises(FileFormatError, match=None) as err:
        read_legacy_mat(p)
    assert needle in str(err.value)
    r = CliRunner().invoke(cli, ["rig", "import-mat", str(p), "--out", str(tmp_path / "s")])
    assert r.exit_code == 1 and needle in r.output and "Traceback" not in r.output


def _cells(drop=None, nan=False, short=False):
    cells = np.empty((1, 2), dtype=object)
    for d in range(2):
        st = {k: np.ones((3, 50)) for k in ("Time", "Alpha", "BaseLength", "Fx", "Fy")}
        if drop:
            st.pop(drop)
        if nan:
            st["Fx"][1, 7] = np.nan
        if short:
            st["Fy"] = np.ones((3, 49))
        cells[0, d] = st
    return cells


def test_projection_lands_on_the_hyperplane_and_stays_nonnegative():
    rng = np.random.default_rng(1)
    for _ in range(200):
        rho = np.abs(rng.normal(size=4))
        R = rng.normal(size=4)
        f = float(rng.normal())
        new = project(rho, R, f)
        assert np.all(new >= 0)
        if np.any(new > 0):
            # on the hyperplane within the positive set (4.48), unless nothing is left
            assert R @ new == pytest.approx(f, abs=1e-9) or np.all(new[R * np.sign(f) > 0] == 0)
    # the unconstrained step is the textbook projection (4.46)
    rho, R, f = np.array([1.0, 1.0]), np.array([1.0, 2.0]), 4.0
    assert np.allclose(project(rho, R, f), rho - (R @ rho - f) / (R @ R) * R)


def test_online_estimator_converges_and_detects_a_step(robot, thesis_prim):
    R = plan_matrix(robot, thesis_prim, RigGeometry(), rate_hz=100).reshape(-1, 2, 6)
    R = R[np.abs(R).max((1, 2)) > 1e-6]  # the informative (moving) rows of one cycle
    Rs = np.concatenate([R] * 16)
    rho = robot.coeffs().as_array()
    step_at = len(Rs) // 2 + 7
    rho2 = rho.copy()
    rho2[5] *= 1.3  # the lateral quadratic drag jumps by 30 % (a torn fin, say)
    F = np.einsum("nij,j->ni", Rs, rho)
    F[step_at:] = np.einsum("nij,j->ni", Rs[step_at:], rho2)
    F += np.random.default_rng(0).normal(0, 0.02, F.shape)
    free = np.array([1, 1, 0, 0, 1, 1], bool)
    est = OnlineEstimator(rho0=np.array([0.5, 2, 0, 0, 0, 100.0]), free=free,
                          P0=np.array([1, 4, 0, 0, 100, 1e4]),
                          q=np.array([1e-8, 1e-7, 0, 0, 1e-4, 1e-2]), r=0.02**2, window=10)
    for k in range(step_at):
        est.update(Rs[k], F[k])
    assert est.rho[1] == pytest.approx(rho[1], rel=0.02)
    assert est.rho[5] == pytest.approx(rho[5], rel=0.02)
    assert not est.alarms  # no false alarm over 8 cycles of clean data
    for k in range(step_at, len(Rs)):
        est.update(Rs[k], F[k])
    assert est.alarms, "the step was not detected"
    delay = est.alarms[0].index - 1 - step_at
    assert 0 <= delay <= 12  # stated: within 12 updates (0.12 s at 100 Hz) of the step
    assert est.rho[5] == pytest.approx(rho2[5], rel=0.03)  # and it re-converged
    assert np.all(est.rho >= 0)
