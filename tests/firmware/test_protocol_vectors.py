"""The Python and the C++ v2 codecs against the same shared test vectors."""

from __future__ import annotations

import json
import math
import struct
from importlib import resources

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from amoebot.firmware.sitl import decode_with_firmware
from amoebot.shared import protocol as p

VEC = json.loads(resources.files("amoebot.shared").joinpath("vectors/protocol_v2.json")
                 .read_text())
VALID = {v["name"]: v for v in VEC["valid"]}
INVALID = {v["name"]: v for v in VEC["invalid"]}


def _flat_raw(v: dict) -> list[int]:
    """Raw fields in protocol.toml order, points flattened (what the C API emits)."""
    m = next(m for m in p.spec()["message"] if m["name"] == v["message"])
    out = [v["raw"][f["name"]] for f in m["fields"]]
    for pt in v["raw"].get("points", []):
        out += [pt[f["name"]] for f in m["repeat"]["fields"]]
    return out


@pytest.mark.parametrize("name", sorted(VALID))
def test_python_decodes_valid_vector(name):
    v = VALID[name]
    data = bytes.fromhex(v["hex"])
    pkt = p.decode(data)
    assert (pkt.session, pkt.seq) == (v["session"], v["seq"])
    assert pkt.type == p.message_id(v["message"])
    payload = data[p.HEADER_SIZE:-p.CRC_SIZE]
    assert p.decode_payload(v["message"], payload) == v["raw"]
    msg = pkt.message
    for key, want in v["fields"].items():
        got = getattr(msg, key)
        if key == "shapes":
            np.testing.assert_allclose(got, want, atol=1e-12)
        elif key == "rejected":
            assert {k: n for k, n in got.items() if n} == want
        elif key == "flags" and isinstance(want, list):
            assert list(got) == want
        elif isinstance(want, float):
            assert got == pytest.approx(want, abs=1e-9)
        elif isinstance(want, list):
            np.testing.assert_allclose(got, want, atol=1e-12)
        else:
            assert got == want
    # and the dataclass encodes back to the identical bytes
    assert p.encode(msg, session=v["session"], seq=v["seq"]) == data


@pytest.mark.parametrize("name", sorted(k for k, v in VALID.items()
                                        if v["direction"] == "host_to_robot"))
def test_firmware_decodes_valid_vector(name):
    v = VALID[name]
    status, got = decode_with_firmware(bytes.fromhex(v["hex"]))
    assert status == "ok"
    assert got["type"] == p.message_id(v["message"])
    assert (got["session"], got["seq"]) == (v["session"], v["seq"])
    assert got["values"] == _flat_raw(v)


@pytest.mark.parametrize("name", sorted(INVALID))
def test_invalid_vector_rejected_with_reason(name):
    v = INVALID[name]
    data = bytes.fromhex(v["hex"])
    assert decode_with_firmware(data) == (v["reason"], {})
    if v["layer"] == "codec":
        with pytest.raises(p.ProtocolError) as exc:
            p.decode(data)
        assert exc.value.reason == v["reason"]
        assert v["reason"] in str(exc.value)
    else:  # wire-valid, outside the robot's limits: only the firmware refuses it
        p.decode(data)


def test_crc_is_zlib_crc32_check_value():
    assert p.crc32(b"123456789") == 0xCBF43926  # CRC-32/IEEE check value


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_encoder_refuses_non_finite_shapes(bad):
    shapes = np.full((3, 3), 1.0)
    shapes[1, 2] = bad
    with pytest.raises(p.ProtocolError, match="out_of_range"):
        p.encode(p.Window(0.0, 0.01, shapes), session=1, seq=1)


def test_encoder_refuses_out_of_range_values():
    with pytest.raises(p.ProtocolError, match="out_of_range"):
        p.encode(p.Window(0.0, 0.001, np.ones((2, 3))), session=1, seq=1)  # period < 5 ms
    with pytest.raises(p.ProtocolError, match="out_of_range"):
        p.encode(p.Window(0.0, 0.01, np.full((2, 3), 4.0)), session=1, seq=1)  # > i16
    with pytest.raises(p.ProtocolError, match="out_of_range"):
        p.encode(p.Window(0.0, 0.01, np.ones((41, 3))), session=1, seq=1)
    with pytest.raises(p.ProtocolError, match="bad_length"):
        p.Window(0.0, 0.01, np.ones((4, 2)))
    with pytest.raises(p.ProtocolError, match="out_of_range"):
        p.encode(p.Torque(True), session=-1, seq=1)
    with pytest.raises(p.ProtocolError, match="out_of_range"):
        p.encode(p.Ping(math.nan), session=0, seq=1)


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 40), st.floats(0.35, 1.99), st.floats(0.1524, 0.2515),
       st.integers(5000, 100000), st.integers(0, 2**40), st.booleans())
def test_window_round_trip_through_both_codecs(n, a, d, period_us, start_us, rel):
    shapes = np.column_stack([np.linspace(a, 0.35, n), np.full(n, a), np.full(n, d)])
    w = p.Window(start_us * 1e-6, period_us * 1e-6, shapes, relative=rel)
    data = p.encode(w, session=9, seq=3)
    back = p.decode(data).message
    np.testing.assert_allclose(back.shapes, shapes, atol=0.5e-4 + 1e-12)
    assert back.relative == rel and round(back.start * 1e6) == start_us
    status, got = decode_with_firmware(data)
    assert status == "ok"
    assert got["values"][:4] == [start_us, period_us, int(rel), n]


def test_horizon_of_a_pilot_window_exceeds_its_send_period():
    w = p.Window.from_raw(VALID["window_absolute_30"]["raw"])
    assert w.horizon == pytest.approx(0.3) and w.horizon > p.spec()["timing"][
        "telemetry_period_s"]


def _frame(mtype: int, payload: bytes, session: int = 5, seq: int = 9) -> bytes:
    body = struct.pack("<HBBIIH", p.MAGIC, p.VERSION, mtype, session, seq, len(payload))
    return body + payload + struct.pack("<I", p.crc32(body + payload))


@settings(max_examples=400, deadline=None)
@given(st.sampled_from([1, 2, 3, 4, 5, 6, 0x81, 0x82, 0x99]), st.binary(max_size=270))
def test_python_and_firmware_agree_on_any_well_framed_payload(mtype, payload):
    """Differential test: the two decoders give the same verdict for arbitrary payloads
    behind a correct header and CRC (the firmware alone also checks the shape limits)."""
    data = _frame(mtype, payload)
    try:
        p.decode(data)
        py = "ok"
    except p.ProtocolError as exc:
        py = exc.reason
    fw, _ = decode_with_firmware(data)
    if mtype >= 0x80:  # robot -> host types are never accepted by the robot
        assert fw == "unknown_type"
    elif py == "ok" and fw == "out_of_range":
        w = p.decode(data).message
        assert isinstance(w, p.Window)
        lo, hi = np.array([0.35, 0.35, 0.1524]), np.array([1.99, 1.99, 0.2515])
        assert np.any((w.shapes < lo - 1e-4) | (w.shapes > hi + 1e-4))
    else:
        assert fw == py


@settings(max_examples=200, deadline=None)
@given(st.binary(max_size=320))
def test_random_bytes_raise_only_protocol_errors(data):
    try:
        p.decode(data)
    except p.ProtocolError as exc:
        assert exc.reason in p.REASONS
    assert decode_with_firmware(data)[0] in (*p.REASONS, "ok")
