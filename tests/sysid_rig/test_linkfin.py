"""The rig's fin driven through the robot link (v2 windows) of the emulated robot: the
firmware core and the servo plant must execute the primitive, the session must record what
was sent and what the robot reported, and a lost or absent robot must end cleanly."""

from __future__ import annotations

import numpy as np
import pytest

from amoebot.host.emulator import Emulator
from amoebot.host.link import RobotLink, UdpTransport
from amoebot.host.session import LockstepSim
from amoebot.sysid_rig.geometry import RigGeometry
from amoebot.sysid_rig.linkfin import FinLinkError, LinkFin
from amoebot.sysid_rig.record import RecordError, record_session
from amoebot.sysid_rig.session import read_session
from amoebot.sysid_rig.simrig import SensorModel, SimBench, SimLoadCell, WallClock


class Recorded(LinkFin):
    """Keeps each trial's start on the host clock."""

    starts: list[float]

    def begin(self, prim, direction):
        t0 = super().begin(prim, direction)
        self.starts = [*getattr(self, "starts", []), t0]
        return t0


def rig_on_emulator(robot, prim, cut_at: float | None = None):
    emu = Emulator(robot, record=True)
    sim = LockstepSim(emu)
    link = sim.link()
    fin = Recorded(link, sim.clock, robot, "emulated", virtual=True)
    if cut_at is not None:
        sim.clock.on_advance(lambda t: setattr(emu.nets[1], "cut", t >= cut_at))
    fin.connect()
    bench = SimBench(robot, RigGeometry(), robot.coeffs(), SensorModel.preset("noiseless"),
                     fin.clock, prim.sample_rate_hz, 0)
    return emu, fin, SimLoadCell(bench)


def test_the_emulated_robot_executes_the_primitive(tmp_path, robot, short_prim):
    emu, fin, lc = rig_on_emulator(robot, short_prim)
    meta = record_session(tmp_path / "s", short_prim, lc, fin, robot=robot,
                          geometry=RigGeometry(), clock=fin.clock, progress=False)
    assert [e["status"] for e in meta["trials"]] == ["complete", "complete"]
    assert meta["calibration"]["driver"]["fit_shape"] == "commanded"
    rec = emu.record
    t_emu = np.array(rec.t)
    a_plant = np.array(rec.shape)[:, 0]
    for t0, direction in zip(fin.starts, short_prim.directions, strict=True):
        path = short_prim.direction_path(direction)
        sel = (t_emu >= t0) & (t_emu <= t0 + short_prim.trial_s)
        t = t_emu[sel] - t0 - short_prim.start_s

        def miss(lag, t=t, sel=sel, path=path):
            return np.sqrt(np.mean((a_plant[sel] - path.evaluate(t - lag)[0][:, 0]) ** 2))

        lags = np.arange(0.0, 0.15, 0.002)
        errs = [miss(x) for x in lags]
        k = int(np.argmin(errs))
        # windows -> firmware -> servo goals -> a 30 ms first-order servo: the plant follows
        # the primitive's 60-degree stroke a few control periods late, within half a degree
        assert 0.01 < lags[k] < 0.1, lags[k]
        assert errs[k] < np.radians(0.5), np.degrees(errs[k])
        assert miss(0.0) > 2 * errs[k]  # the lag is real, not an artefact of the search
    s = read_session(tmp_path / "s")
    for trial, t0 in zip(s.trials, fin.starts, strict=True):
        d = trial.data
        # what was recorded as commanded is the primitive; measured is the robot's report
        path = short_prim.direction_path(trial.direction)
        assert d["a_cmd"] == pytest.approx(path.evaluate(d["t"] - short_prim.start_s)[0][:, 0],
                                           abs=2e-6)  # the CSV keeps 7 digits
        # the latest report: the plant's angle at the report's time (a control period old)
        reports = np.array(fin._tel)[:, 0]
        t_rep = reports[np.searchsorted(reports, d["t"] + t0, "right") - 1]
        plant = np.interp(t_rep, t_emu, a_plant)
        assert np.max(np.abs(d["a_meas"] - plant)) < 0.03  # rad: 10 ms at 2.6 rad/s
        assert np.all(d["t"] + t0 - t_rep < 0.1 + 1e-6)  # never older than one report
    assert fin.windows > 10 * (2 * short_prim.trial_s)  # 10 Hz throughout the trials


def test_a_lost_link_ends_the_trial_with_a_clear_reason(tmp_path, robot, short_prim):
    emu, fin, lc = rig_on_emulator(robot, short_prim, cut_at=1.5)
    with pytest.raises(RecordError, match=r"trial 0 .*link lost"):
        record_session(tmp_path / "s", short_prim, lc, fin, robot=robot,
                       geometry=RigGeometry(), clock=fin.clock, progress=False)
    s = read_session(tmp_path / "s")
    assert not s.trials and len(s.incomplete) == 1
    assert emu.t < 10.0  # it gave up, it did not wait for the robot


def test_an_absent_robot_is_named_and_not_waited_for(robot):
    clock = WallClock()
    link = RobotLink(UdpTransport("127.0.0.1", 9), clock.now)  # discard port: no robot
    fin = LinkFin(link, clock, robot, "127.0.0.1:9")
    t0 = clock.now()
    with pytest.raises(FinLinkError, match=r"127\.0\.0\.1:9: no answer within 0.5 s"):
        fin.connect(timeout_s=0.5)
    assert clock.now() - t0 < 1.5
    fin.close()


def test_rig_record_drives_a_robot_over_udp_in_real_time(tmp_path, robot, short_file,
                                                         short_prim):
    """`rig record --robot HOST:PORT --loadcell netft://HOST:PORT`: the emulated robot behind
    its real-time UDP server, a simulated Net F/T on loopback, the recorder on a thread."""
    from click.testing import CliRunner

    from amoebot.cli import cli
    from amoebot.host.server import RealtimeServer
    from amoebot.sysid_rig.rdt_server import RdtServer

    emu = Emulator(robot)
    srv = RealtimeServer(emu, udp_port=0, legacy_port=None, speed=1.0, say=lambda m: None)
    srv.start()
    clock = WallClock()
    bench = SimBench(robot, RigGeometry(), robot.coeffs(), SensorModel.preset("noiseless"),
                     clock, short_prim.sample_rate_hz, 0)
    rdt = RdtServer(bench.ft, clock, short_prim.sample_rate_hz).start()
    try:
        r = CliRunner().invoke(cli, [
            "rig", "record", "--primitive", str(short_file), "--trials", "1", "--out",
            str(tmp_path / "s"), "--robot", f"127.0.0.1:{srv.udp_port}",
            "--loadcell", f"netft://127.0.0.1:{rdt.port}?rate=1000"])
        assert r.exit_code == 0, r.output
        reached = emu.shape[0]
    finally:
        rdt.close()
        srv.stop()
    s = read_session(tmp_path / "s")
    assert [t.index for t in s.trials] == [0, 1]
    assert s.meta["calibration"]["driver"]["address"] == f"127.0.0.1:{srv.udp_port}"
    # the reverse sweep ends at 90 degrees: the robot's servo went there and stayed
    assert reached == pytest.approx(np.radians(90), abs=np.radians(1))
    rev = s.trials[1].data
    assert rev["a_meas"][-1] == pytest.approx(np.radians(90), abs=np.radians(1))
