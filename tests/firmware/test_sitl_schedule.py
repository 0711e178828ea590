"""Drive the real firmware core through the binding with a lossy, reordering, duplicating
packet schedule: the fins never play a stale setpoint and hold within 300 ms of the last
valid window. The expectation is computed here independently from the protocol rules."""

from __future__ import annotations

import numpy as np
import pytest

from amoebot.shared import protocol as p

PERIOD = 0.01
FAILSAFE = p.spec()["timing"]["failsafe_timeout_s"]


def _window(k: int, t_send: float) -> p.Window:
    """Window k: 300 ms of a slow sweep, offset by 2 mrad * k so its source is visible."""
    start = t_send + 0.02
    t = start + PERIOD * np.arange(30)
    shapes = np.column_stack([1.0 + 0.2 * np.sin(t) + 0.002 * k,
                              1.3 - 0.1 * np.sin(0.7 * t) - 0.002 * k,
                              0.2 + 0.01 * np.sin(0.3 * t)])
    # what the robot receives (quantised on the wire)
    return p.decode(p.encode(p.Window(start, PERIOD, shapes), session=1, seq=1)).message


def _schedule(rng: np.random.Generator, n: int, t0: float):
    """(arrival time, seq, window) events: 30 % lost, 20 % duplicated, some late."""
    events = []
    for k in range(1, n + 1):
        t_send = t0 + 0.1 * k
        w = _window(k, t_send)
        copies = 0 if rng.random() < 0.3 else (2 if rng.random() < 0.2 else 1)
        for _ in range(copies):
            late = rng.random() < 0.15
            delay = rng.uniform(0.12, 0.26) if late else rng.uniform(0.003, 0.04)
            events.append((round(t_send + delay + 0.000137, 6), k, w))
    return sorted(events, key=lambda e: e[0])


def _expected_target(accepted, t, hold):
    """Newest accepted window started by te = min(t, last accept + failsafe), interpolated."""
    if not accepted:
        return hold, 0
    te = min(t, accepted[-1][0] + FAILSAFE)
    started = [(seq, w) for (ta, seq, w) in accepted if w.start <= te + 1e-9]
    if not started:
        return hold, 0
    seq, w = max(started, key=lambda s: s[0])
    times = w.times()
    if te >= times[-1]:
        return w.shapes[-1], seq
    return np.array([np.interp(te, times, w.shapes[:, i]) for i in range(3)]), seq


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_lossy_schedule_never_plays_stale_and_holds(driven, seed, plant_follow, robot):
    core, pilot = driven
    rng = np.random.default_rng(seed)
    events = _schedule(rng, n=40, t0=0.1)
    hold = core.outputs().target
    accepted: list[tuple[float, int, p.Window]] = []
    best_seq = 0
    rejected_expected = {"duplicate": 0, "stale": 0, "expired": 0}
    ticks = np.round(np.arange(0.11, 6.0, PERIOD), 6)
    ei = 0
    last_src = 0
    last_cmd = core.outputs().commanded
    speed = robot.shape_speed_max
    for t in ticks:
        while ei < len(events) and events[ei][0] < t:
            ta, seq, w = events[ei]
            pilot.send(w, ta, seq=seq)
            if seq == best_seq:
                rejected_expected["duplicate"] += 1
            elif seq < best_seq:
                rejected_expected["stale"] += 1
            elif w.times()[-1] < ta:
                rejected_expected["expired"] += 1
            else:
                best_seq = seq
                accepted.append((ta, seq, w))
            ei += 1
        core.advance_to(t)
        out = core.outputs()
        want, want_seq = _expected_target(accepted, t, hold)
        np.testing.assert_allclose(out.target, want, atol=2e-6, err_msg=f"t={t}")
        assert out.source_seq == want_seq, f"t={t}: playing seq {out.source_seq}, want {want_seq}"
        assert out.source_seq >= last_src, "an older window came back"
        last_src = out.source_seq
        # the commanded shape never moves faster than the actuators can
        step = np.abs(out.commanded - last_cmd)
        assert np.all(step <= speed * PERIOD * (1 + 1e-5) + 1e-7), f"t={t}: step {step}"
        last_cmd = out.commanded
        t_last = accepted[-1][0] if accepted else None
        if t_last is not None and t >= t_last + FAILSAFE:
            assert "failsafe" in out.flags
            held = _expected_target(accepted, t_last + FAILSAFE, hold)[0]
            np.testing.assert_allclose(out.target, held, atol=2e-6)
        plant_follow(core)
    assert ei == len(events)
    counters = core.counters()
    for reason, n in rejected_expected.items():
        assert counters[f"rejected_{reason}"] == n
    assert sum(rejected_expected.values()) > 0  # the schedule did exercise the drops
    # the link went quiet after the last window: the robot ends in the failsafe hold
    assert "failsafe" in core.outputs().flags


def test_one_or_two_lost_windows_do_not_stall_the_fins(driven, plant_follow):
    core, pilot = driven
    t_send = [0.2, 0.3, 0.4, 0.5, 0.6]
    wins = [_window(k, t) for k, t in enumerate(t_send, start=1)]
    arrivals = {1: 0.205, 4: 0.505}  # windows 2, 3 and 5 are lost
    moving = []
    for t in np.round(np.arange(0.21, 0.80, PERIOD), 6):
        for k, ta in arrivals.items():
            if t - PERIOD < ta < t:
                pilot.send(wins[k - 1], ta, seq=k)
        core.advance_to(t)
        plant_follow(core)
        if t > 0.22:
            moving.append(core.outputs().target[0])
    # the setpoint keeps moving every tick through the 200 ms gap and on to the end of
    # window 4's horizon (0.52 + 0.29 s)
    assert np.all(np.abs(np.diff(moving)) > 1e-5)
    assert "failsafe" not in core.outputs().flags
