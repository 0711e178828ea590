"""ATI Net F/T Raw Data Transfer (RDT) protocol: the bytes on UDP port 49152.

Request (8 bytes, big-endian ``!HHI``): header 0x1234, command, sample count (0 = stream
until told to stop). Response records (36 bytes each, big-endian): ``rdt_sequence`` (uint32,
one per record sent), ``ft_sequence`` (uint32, the sensor's internal sample counter),
``status`` (uint32, 0 = healthy), then Fx Fy Fz Tx Ty Tz as SIGNED int32 counts. Force in N
is counts / counts_per_force, torque in N*m is counts / counts_per_torque (both read from
the sensor's web page or its calibration file; 1e6 is the usual default).
"""

from __future__ import annotations

import struct

import numpy as np

RDT_PORT = 49152
RDT_HEADER = 0x1234
CMD_STOP = 0x0000
CMD_START_REALTIME = 0x0002
CMD_START_BUFFERED = 0x0003
CMD_RESET_LATCH = 0x0041
CMD_SET_BIAS = 0x0042

REQUEST = struct.Struct("!HHI")
RECORD = struct.Struct("!IIIiiiiii")
RECORD_SIZE = RECORD.size  # 36
# numpy view of a record stream: three unsigned words then six signed counts.
RECORD_DTYPE = np.dtype(
    [("rdt_seq", ">u4"), ("ft_seq", ">u4"), ("status", ">u4"), ("ft", ">i4", 6)]
)
assert RECORD_DTYPE.itemsize == RECORD_SIZE

INT32_MAX = 2**31 - 1


def pack_request(command: int, count: int = 0) -> bytes:
    return REQUEST.pack(RDT_HEADER, command, count)


def unpack_request(data: bytes) -> tuple[int, int] | None:
    """(command, count), or None when the datagram is not an RDT request."""
    if len(data) != REQUEST.size:
        return None
    header, command, count = REQUEST.unpack(data)
    if header != RDT_HEADER:
        return None
    return command, count


def pack_records(
    rdt_seq: np.ndarray, ft_seq: np.ndarray, status: np.ndarray, counts: np.ndarray
) -> list[bytes]:
    """One 36-byte datagram payload per record (vectorised packing, then split)."""
    n = len(rdt_seq)
    rec = np.zeros(n, dtype=RECORD_DTYPE)
    rec["rdt_seq"] = np.asarray(rdt_seq, dtype=np.uint64) & 0xFFFFFFFF
    rec["ft_seq"] = np.asarray(ft_seq, dtype=np.uint64) & 0xFFFFFFFF
    rec["status"] = status
    rec["ft"] = counts
    raw = rec.tobytes()
    return [raw[i * RECORD_SIZE : (i + 1) * RECORD_SIZE] for i in range(n)]


def unpack_records(data: bytes) -> np.ndarray:
    """Structured array of the whole records in ``data`` (trailing partial bytes dropped)."""
    n = len(data) // RECORD_SIZE
    return np.frombuffer(data[: n * RECORD_SIZE], dtype=RECORD_DTYPE)


def to_counts(ft: np.ndarray, counts_per_force: float, counts_per_torque: float) -> np.ndarray:
    """(n,6) SI -> (n,6) int32 counts, saturating like the sensor's ADC does."""
    scale = np.array([counts_per_force] * 3 + [counts_per_torque] * 3)
    c = np.rint(np.asarray(ft, dtype=float) * scale)
    return np.clip(c, -INT32_MAX - 1, INT32_MAX).astype(np.int32)


def from_counts(
    counts: np.ndarray, counts_per_force: float, counts_per_torque: float
) -> np.ndarray:
    scale = np.array([counts_per_force] * 3 + [counts_per_torque] * 3)
    return np.asarray(counts, dtype=float) / scale


def seq_delta(prev: int, seq: np.ndarray) -> np.ndarray:
    """Differences between successive uint32 sequence numbers, wrap-around aware (signed)."""
    s = np.concatenate([[prev], np.asarray(seq, dtype=np.int64)])
    d = np.diff(s) & 0xFFFFFFFF
    return np.where(d >= 2**31, d - 2**32, d)
