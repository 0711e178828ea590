"""The first-order servo (sysid_rig/servo.py) against the analytic ramp response
y = t - tau (1 - exp(-t / tau)) of 1 / (1 + s tau), at rest before the ramp."""

from __future__ import annotations

import numpy as np

from amoebot.sysid_rig.servo import first_order, first_order_servo

TAU = 0.03


def ramp(t):
    t = np.asarray(t, dtype=float)
    one = np.ones((len(t), 3))
    return np.maximum(t, 0)[:, None] * one, (t > 0)[:, None] * one, np.zeros((len(t), 3))


def test_sampled_filter_is_exact_for_a_ramp():
    fs = 1000.0
    t = np.arange(-0.05, 0.5, 1 / fs)
    y = first_order(ramp(t)[0], TAU, fs)[:, 0]
    tp = np.maximum(t, 0)
    assert np.abs(y - (tp - TAU * (1 - np.exp(-tp / TAU)))).max() < 1e-12


def test_servo_shape_and_its_derivatives_follow_the_ode():
    g = first_order_servo(ramp, TAU, -0.1, 1.0)
    t = np.linspace(0.0, 0.9, 1001)
    y, yd, ydd = g(t)
    e = np.exp(-t / TAU)
    assert np.abs(y[:, 0] - (t - TAU * (1 - e))).max() < 1e-12
    assert np.abs(yd[:, 0] - (1 - e)).max() < 1e-12
    assert np.abs(ydd[1:, 0] - e[1:] / TAU).max() < 1e-9
