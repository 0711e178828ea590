"""RDT bytes, the Net F/T client against the simulated RDT server, and the serial cell."""

from __future__ import annotations

import os
import struct
import time

import numpy as np
import pytest

from amoebot.sysid_rig import rdt
from amoebot.sysid_rig.geometry import RigGeometry
from amoebot.sysid_rig.loadcell import (
    FLAG_GAP,
    FLAG_OUT_OF_ORDER,
    LoadCellError,
    LoadCellTimeout,
    NetFTLoadCell,
    SerialLoadCell,
    open_loadcell,
)
from amoebot.sysid_rig.rdt_server import Faults, RdtServer
from amoebot.sysid_rig.simrig import SensorModel, SimBench, SimulatedFin, WallClock


def test_request_and_record_layout():
    assert rdt.pack_request(rdt.CMD_START_REALTIME, 0) == bytes.fromhex("1234000200000000")
    assert rdt.unpack_request(b"\x12\x34\x00\x42\x00\x00\x00\x05") == (0x42, 5)
    assert rdt.unpack_request(b"\x00" * 8) is None and rdt.unpack_request(b"\x12\x34") is None
    counts = np.array([[-5, 7, -(2**31), 2**31 - 1, 0, -1]], dtype=np.int32)
    (payload,) = rdt.pack_records(np.array([2**32 - 1]), np.array([9]), np.array([0]), counts)
    assert len(payload) == 36
    fields = struct.unpack("!IIIiiiiii", payload)
    assert fields[:3] == (2**32 - 1, 9, 0) and fields[3:] == tuple(counts[0])
    rec = rdt.unpack_records(payload + b"\x01\x02")  # a trailing partial record is dropped
    assert len(rec) == 1 and list(rec["ft"][0]) == list(counts[0])


def test_counts_saturate_and_convert():
    ft = np.array([[1.5, -2.0, 3000.0, 0.01, -0.02, 0.0]])
    c = rdt.to_counts(ft, 1e6, 1e6)
    assert c[0, 2] == 2**31 - 1  # 3000 N does not fit: saturates like the ADC
    back = rdt.from_counts(c, 1e6, 1e6)
    assert back[0, 0] == pytest.approx(1.5) and back[0, 4] == pytest.approx(-0.02)


def _bench(robot, seed=0):
    clock = WallClock()
    return clock, SimBench(robot, RigGeometry(), robot.coeffs(), SensorModel.preset("realistic"),
                           clock, 1000.0, seed)


def test_netft_client_streams_from_simulated_sensor(robot, short_prim):
    clock, bench = _bench(robot)
    with RdtServer(bench.ft, clock, 1000.0) as srv:
        lc = NetFTLoadCell("127.0.0.1", srv.port, rate_hz=1000.0)
        lc.clock = clock
        lc.start()
        SimulatedFin(bench).begin(short_prim, "forward")
        blk = lc.read_for(1.5)
        lc.close()
    assert len(blk) > 1000
    assert lc.stats.lost == 0 and lc.stats.out_of_order == 0
    assert np.all(np.diff(blk.seq) == 1) and np.all(blk.flag == 0)
    # the sensor clock advances one sample per ms whatever the host's scheduling
    assert np.allclose(np.diff(blk.t_sensor), 1e-3)
    # the sweep's thrust (a few N) is in the data, at the sensor's resolution
    assert np.abs(blk.ft[:, 0] - bench.bias[0]).max() > 1.0
    assert srv.requests[0] == rdt.CMD_START_REALTIME


def test_lost_and_out_of_order_records_are_flagged(robot):
    clock, bench = _bench(robot)
    with RdtServer(bench.ft, clock, 1000.0, faults=Faults(drop_every=50, swap_every=7)) as srv:
        lc = NetFTLoadCell("127.0.0.1", srv.port, rate_hz=1000.0)
        lc.start()
        blk = lc.read_for(0.6)
        lc.close()
    assert lc.stats.lost >= 5
    assert lc.stats.out_of_order >= 1
    assert (blk.flag == FLAG_GAP).sum() >= 5 and (blk.flag == FLAG_OUT_OF_ORDER).sum() >= 1
    # nothing hidden: every received record is in the block
    assert len(blk) == lc.stats.received


def test_silent_sensor_raises_timeout(robot):
    clock, bench = _bench(robot)
    with RdtServer(bench.ft, clock, 1000.0, faults=Faults(silent_after_s=0.2)) as srv:
        lc = NetFTLoadCell("127.0.0.1", srv.port, stall_s=0.3)
        lc.start()
        with pytest.raises(LoadCellTimeout, match="no sample for"):
            for _ in range(200):
                lc.read(0.05)
        lc.close()


def test_sequence_wraparound_is_not_a_gap():
    lc = NetFTLoadCell("127.0.0.1", 9)  # never started: only the decoder is used
    n = 6
    rec = np.zeros(n, dtype=rdt.RECORD_DTYPE)
    rec["rdt_seq"] = (np.arange(n) + 2**32 - 3) % 2**32
    rec["ft_seq"] = (np.arange(n) + 2**32 - 3) % 2**32
    blk = lc._decode(rec, np.zeros(n))
    lc.close()
    assert lc.stats.lost == 0 and np.all(blk.flag == 0)
    assert np.allclose(np.diff(blk.t_sensor), 1e-3)


def test_serial_cell_through_a_pty():
    import serial

    master, slave = os.openpty()
    port = os.ttyname(slave)
    ser = serial.Serial(port, 115200, timeout=0)
    lc = SerialLoadCell(port, columns=("t_ms", "Fx", "Fy"), force_scale=0.00980665,
                        serial_obj=ser)
    lc.start()
    os.write(master, b"1000,100,200\n1001,110,-200\ngarbage\n1002,1")
    time.sleep(0.05)
    blk = lc.read(0.2)
    os.write(master, b"20,0\n")
    time.sleep(0.05)
    blk2 = lc.read(0.2)
    lc.close()
    os.close(master)
    assert len(blk) == 2 and len(blk2) == 1
    assert blk.ft[0, 0] == pytest.approx(0.980665) and blk.ft[1, 1] == pytest.approx(-1.96133)
    assert np.isnan(blk.ft[:, 2:]).all()  # channels the device does not send
    assert np.allclose(np.r_[blk.t_sensor, blk2.t_sensor], [0, 0.001, 0.002])
    assert lc.stats.bad_lines == 1


@pytest.mark.parametrize(
    ("url", "needle"),
    [
        ("http://x", "scheme"),
        ("netft://", "missing host"),
        ("netft://127.0.0.1?cpf=abc", "cpf"),
        ("netft://127.0.0.1?cpf=-1", "must be > 0"),
        ("serial:///dev/null?columns=Fx,Qq", "unknown column"),
        ("serial:///dev/null?columns=t_ms", "at least one"),
        ("serial:///nonexistent/tty", "cannot open"),
    ],
)
def test_bad_loadcell_urls(url, needle):
    with pytest.raises(LoadCellError, match=needle):
        open_loadcell(url)


def test_client_started_before_the_sensor_retries(robot):
    import socket
    import threading

    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    clock, bench = _bench(robot)
    lc = NetFTLoadCell("127.0.0.1", port, stall_s=3.0)
    lc.start()  # nobody listens yet: this request is lost
    srv = RdtServer(bench.ft, clock, 1000.0, port=port)
    threading.Timer(0.4, srv.start).start()
    try:
        blk = lc.read_for(1.2)
    finally:
        lc.close()
        time.sleep(0.5)
        srv.close()
    assert len(blk) > 300 and lc.stats.lost == 0


def test_sim_loadcell_command_serves_rdt():
    import socket
    import subprocess
    import sys

    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    proc = subprocess.Popen([sys.executable, "-m", "amoebot", "rig", "sim-loadcell", "--port",
                             str(port), "--duration", "8"], stdout=subprocess.PIPE)
    try:
        lc = open_loadcell(f"netft://127.0.0.1:{port}?rate=1000&stall=10")
        lc.start()  # repeated until the server (still importing) answers
        got = 0
        t_end = time.monotonic() + 7
        while got < 500 and time.monotonic() < t_end:
            got += len(lc.read(0.05))
        lc.close()
    finally:
        out, _ = proc.communicate(timeout=20)
    assert proc.returncode == 0 and b"RDT on udp://127.0.0.1" in out
    assert got >= 500 and lc.stats.lost == 0
