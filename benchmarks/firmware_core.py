"""Firmware figures (printed, never asserted): cortex-m0plus flash/RAM of the core, fuzz
executions per target, and the host binding's lock-step speed.

    python3 benchmarks/firmware_core.py [--fuzz-seconds 20]
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

from amoebot.firmware import cpp_build
from amoebot.firmware.sitl import PORT_UDP, FirmwareCore
from amoebot.shared import protocol as p

REPO = Path(__file__).resolve().parents[1]


def lockstep_speed(seconds: float = 60.0) -> float:
    """Simulated seconds per wall second with a 10 Hz pilot and a following plant."""
    core = FirmwareCore()
    core.set_measured(2300, 1800)
    core.deliver(PORT_UDP, p.encode(p.Claim(1), session=0, seq=1), 0.01, peer=1)
    sid = p.decode(core.outgoing()[0][2]).message.granted_session
    core.deliver(PORT_UDP, p.encode(p.Torque(True), session=sid, seq=2), 0.02, peer=1)
    shapes = np.tile([1.0, 1.0, 0.2], (30, 1))
    t0 = time.perf_counter()
    seq = 3
    for k in range(int(seconds * 100)):
        t = 0.03 + k * 0.01
        if k % 10 == 0:
            w = p.Window(0.0, 0.01, shapes, relative=True)
            core.deliver(PORT_UDP, p.encode(w, session=sid, seq=seq), t, peer=1)
            seq += 1
        core.advance_to(t)
        o = core.outputs()
        core.set_measured(o.left_goal_counts, o.right_goal_counts)
        core.outgoing()
    return seconds / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--fuzz-seconds", type=int, default=20)
    args = ap.parse_args()
    print(f"SITL lock-step: {lockstep_speed():.0f} x real time (100 Hz ticks + 10 Hz windows)")
    with tempfile.TemporaryDirectory() as tmp:
        bdir = Path(tmp)
        fuzz = shutil.which("clang++") is not None
        cpp_build.host_build(bdir, fuzz=fuzz, source_dir=REPO / "firmware")
        size = cpp_build.arm_size(bdir, source_dir=REPO / "firmware")
        print(f"core, arm-none-eabi-g++ -mcpu=cortex-m0plus -mthumb -Os, --gc-sections: "
              f"flash {size['flash_bytes']} B (budget {size['flash_budget']}), static RAM "
              f"{size['ram_bytes']} B (budget {size['ram_budget']})")
        for name in ("fuzz_v2", "fuzz_legacy") if fuzz else ():
            r = cpp_build.run_fuzzer(bdir, name, args.fuzz_seconds, bdir / "corpus" / name)
            print(f"{name}: {r['runs']} executions in {r['seconds']} s "
                  f"({r['runs'] / max(r['seconds'], 1e-9):.0f}/s), exit {r['returncode']}")


if __name__ == "__main__":
    main()
