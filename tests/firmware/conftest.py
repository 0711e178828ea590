"""Shared helpers for the firmware tests: a claimed, torqued emulated core."""

from __future__ import annotations

import pytest

from amoebot.firmware.sitl import PORT_UDP, FirmwareCore
from amoebot.shared import protocol as p
from amoebot.shared.robot import load_robot

PILOT = 7  # opaque peer id of the test pilot


class Pilot:
    """A minimal host: claims the session, counts its own seq, decodes replies."""

    def __init__(self, core: FirmwareCore, peer: int = PILOT, nonce: int = 0x1234) -> None:
        self.core, self.peer, self.nonce = core, peer, nonce
        self.seq = 0
        self.session = 0

    def send(self, msg, t: float, session: int | None = None, seq: int | None = None) -> None:
        if seq is None:
            self.seq += 1
            seq = self.seq
        data = p.encode(msg, session=self.session if session is None else session, seq=seq)
        self.core.deliver(PORT_UDP, data, t, peer=self.peer)

    def claim(self, t: float, takeover: bool = False) -> p.SessionReply:
        self.send(p.Claim(self.nonce, takeover), t, session=0)
        replies = [p.decode(d).message for k, peer, d in self.core.outgoing() if peer == self.peer]
        reply = [r for r in replies if isinstance(r, p.SessionReply)][-1]
        if reply.result == "granted":
            self.session = reply.granted_session
        return reply


def plant_follow(core: FirmwareCore) -> None:
    """A perfect servo plant: present position = goal."""
    o = core.outputs()
    core.set_measured(o.left_goal_counts, o.right_goal_counts)


@pytest.fixture
def robot():
    return load_robot()


@pytest.fixture
def driven():
    """(core, pilot) with the session claimed and torque on at t = 0.1 s."""
    core = FirmwareCore(0.0)
    core.set_measured(2300, 1800)
    core.advance_to(0.05)
    pilot = Pilot(core)
    assert pilot.claim(0.06).result == "granted"
    pilot.send(p.Torque(True), 0.07)
    plant_follow(core)
    core.advance_to(0.1)
    core.outgoing()
    return core, pilot


@pytest.fixture(name="plant_follow")
def _plant_follow_fixture():
    return plant_follow


@pytest.fixture(name="Pilot")
def _pilot_fixture():
    return Pilot
