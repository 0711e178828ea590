"""Joystick map: control points (PHYSICS.md §8), Voronoi selection, dead zone."""

import numpy as np
import pytest

from amoebot.shared.gaits import joystick, symmetry

NAMES = list(joystick.CONTROL_POINTS)
PTS = np.array([joystick.CONTROL_POINTS[n] for n in NAMES])


def sel(f, w, dz=joystick.DEFAULT_DEAD_ZONE):
    return joystick.select(NAMES, PTS, f, w, dz)


def test_thirteen_gaits_at_the_labs_points():
    assert sorted(NAMES) == sorted(joystick.GAIT_NAMES) and len(NAMES) == 13
    cp = joystick.CONTROL_POINTS
    assert cp["forward"] == (0, 1) and cp["backward"] == (0, -1)
    assert cp["turn_cw"] == (1, 0)          # rotation + = clockwise (thesis Fig. 4.9)
    assert cp["half_turn_ccw"] == (-0.5, 0) and cp["zero"] == (0, 0)
    assert cp["steer_forward_right"] == pytest.approx((0.71, 0.71), abs=0.003)


def test_each_control_point_selects_its_gait():
    for name, (rot, fwd) in joystick.CONTROL_POINTS.items():
        assert sel(fwd, rot) == name


def test_diagonally_opposite_gaits_are_time_reversals():
    for name, (rot, fwd) in joystick.CONTROL_POINTS.items():
        if name == "zero":
            continue
        opposite = sel(-fwd, -rot)
        src, ops = symmetry.DERIVED[name]
        osrc, oops = symmetry.DERIVED[opposite]
        assert src == osrc
        assert ("T" in ops) != ("T" in oops) and ("M" in ops) == ("M" in oops)


def test_dead_zone_voronoi_and_bad_input():
    assert sel(0.1, 0.05) == "zero"
    assert sel(0.1, 0.05, dz=0.0) == "zero"          # still the zero cell (Voronoi)
    assert sel(0.3, 0.0, dz=0.0) == "half_forward"
    assert sel(0.3, 0.0, dz=0.35) == "zero"          # a wider dead zone wins
    assert sel(0.0, 0.8) == "turn_cw" and sel(0.0, -0.8) == "turn_ccw"
    assert sel(0.6, 0.6) == "steer_forward_right"
    assert sel(5.0, 0.0) == "forward"                # clipped to the unit square
    assert sel(np.nan, 0.5) == "zero" and sel(0.5, np.inf) == "zero"   # safe state


def test_vectorised_selection_matches_scalar():
    rng = np.random.default_rng(0)
    f, w = rng.uniform(-1, 1, (2, 200))
    many = sel(f, w)
    assert many.shape == (200,)
    assert all(many[i] == sel(f[i], w[i]) for i in range(200))
