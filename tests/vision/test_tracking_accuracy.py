"""Done-when bounds on a rendered clip (10 % glare dropouts, a 2 s occlusion, motion
blur, noise, lighting gradient): position RMS < 5 mm, heading RMS < 1 deg, no jump."""

from __future__ import annotations

import numpy as np

from amoebot.vision.kalman import wrap
from amoebot.vision.track_file import read_track


def test_smoothed_pose_within_bounds(clip):
    tr = read_track(clip.track)
    gt = clip.truth_at(tr["t"])
    seen = ~((tr["t"] + clip.t_first >= clip.occlusion[0]) & (tr["t"] + clip.t_first
                                                          <= clip.occlusion[1]))
    pos = np.hypot(tr["x"] - gt[:, 0], tr["y"] - gt[:, 1])
    head = np.degrees(wrap(tr["theta"] - gt[:, 2]))
    assert np.sqrt(np.mean(pos[seen] ** 2)) < 0.005
    assert np.sqrt(np.mean(head[seen] ** 2)) < 1.0
    # Through the occlusion the smoother can only bridge the gap (the robot surges to and
    # fro by a few cm each cycle, unseen): bounded, and exact again right after.
    assert pos.max() < 0.06
    assert np.abs(head).max() < 10.0
    t_truth = tr["t"] + clip.t_first
    after = (t_truth > clip.occlusion[1] + 0.3) & (t_truth < clip.occlusion[1] + 1.0)
    assert pos[after].max() < 0.003


def test_dropouts_and_occlusion_are_predicted_without_jumps(clip):
    tr = read_track(clip.track)
    q = tr["quality"]
    t_truth = tr["t"] + clip.t_first
    occ = (t_truth > clip.occlusion[0] + 0.1) & (t_truth < clip.occlusion[1] - 0.1)
    assert np.all(q[occ] == "predicted")           # the hand hides the marker
    assert np.isnan(tr["det_x"][occ]).all()
    glare = np.array(clip.render["glare_frames"])
    assert len(glare) > 0.05 * tr.n                 # about 10 % glare frames were rendered
    assert (q == "predicted").sum() >= len(set(glare) - set(np.flatnonzero(occ)))
    # No jump: frame-to-frame steps of the smoothed pose stay at the robot's own speed.
    gt = clip.truth_at(tr["t"])
    step = np.hypot(np.diff(tr["x"]), np.diff(tr["y"]))
    true_step = np.hypot(np.diff(gt[:, 0]), np.diff(gt[:, 1]))
    assert step.max() < 1.5 * true_step.max() + 0.001
    assert np.abs(np.diff(tr["theta"])).max() < 1.5 * np.abs(np.diff(gt[:, 2])).max() + 0.01
    # The filter's uncertainty grows through the occlusion and shrinks after it.
    var = tr["var_x"]
    mid = np.flatnonzero(occ)[len(np.flatnonzero(occ)) // 2]
    assert var[mid] > 3 * np.median(var[q == "detected"])


def test_raw_detections_are_accurate_and_filtered_columns_present(clip):
    tr = read_track(clip.track)
    det = np.isfinite(tr["det_x"])
    gt = clip.truth_at(tr["t"])
    e = np.hypot(tr["det_x"][det] - gt[det, 0], tr["det_y"][det] - gt[det, 1])
    assert np.sqrt(np.mean(e ** 2)) < 0.003
    for c in ("filt_x", "smooth_theta", "vx", "omega", "var_theta", "cov_xy"):
        assert np.isfinite(tr[c]).all(), c
    # The first columns are the smoothed pose.
    assert np.array_equal(tr["x"], tr["smooth_x"])
    # Velocities agree with the truth's finite differences.
    gv = np.gradient(gt[:, 0], tr["t"])
    assert np.sqrt(np.mean((tr["vx"][det] - gv[det]) ** 2)) < 0.01


def test_track_timestamps_come_from_the_file(clip):
    tr = read_track(clip.track)
    np.testing.assert_allclose(np.diff(tr["t"]), 1 / clip.fps, atol=1e-6)
    assert tr.meta["fps_header"] == "15"
    assert tr.meta["stopped"] == "end of video"
