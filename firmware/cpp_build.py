"""Drive the firmware's C++ builds from Python (tests, benchmarks, by hand).

    python3 -m amoebot.firmware.cpp_build [--fuzz-seconds 20] [--build-dir build/firmware]

* host build (CMake): doctest unit tests over the shared vectors, the stand-in-header type
  check of the sketch and HAL, and (with clang) the libFuzzer targets under ASan + UBSan;
* a cross-compile of the core with Debian's ``arm-none-eabi-g++ -mcpu=cortex-m0plus
  -mthumb -Os`` linked with ``--gc-sections``, whose flash (text + data) and static RAM
  (data + bss) figures it prints; budget 48 KB flash, 8 KB RAM (ROBOT.md memory budget);
* a no-heap / no-exceptions check of the core's objects (their undefined symbols).

Needs the firmware sources (a checkout of the repository); ``source_dir`` defaults to the
folder this file is in.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

FIRMWARE_DIR = Path(__file__).resolve().parent
FLASH_BUDGET = 48 * 1024
RAM_BUDGET = 8 * 1024
ARM_FLAGS = ["-mcpu=cortex-m0plus", "-mthumb", "-Os", "-std=c++17", "-fno-exceptions",
             "-fno-rtti", "-ffunction-sections", "-fdata-sections", "-Wall", "-Wextra",
             "-Werror", "-fno-threadsafe-statics"]
# Symbols the core may need from the toolchain: memory copies and libgcc's arithmetic.
_ALLOWED_UNDEFINED = re.compile(r"^(memcpy|memset|memmove|__aeabi_\w+|__gnu_\w+)$")


class BuildError(RuntimeError):
    pass


def _run(cmd: list[str], cwd: Path | None = None, timeout: float = 600) -> str:
    proc = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=timeout)
    if proc.returncode != 0:
        raise BuildError(f"{' '.join(cmd)} failed ({proc.returncode}):\n{proc.stdout}\n"
                         f"{proc.stderr}")
    return proc.stdout + proc.stderr


def host_build(build_dir: Path, fuzz: bool, source_dir: Path = FIRMWARE_DIR) -> None:
    """Configure and build the CMake host targets (fuzzers only with ``fuzz``)."""
    cfg = ["cmake", "-S", str(source_dir), "-B", str(build_dir), "-DCMAKE_BUILD_TYPE=Release",
           f"-DAMB_FUZZ={'ON' if fuzz else 'OFF'}"]
    if fuzz:
        cfg.append("-DCMAKE_CXX_COMPILER=clang++")
    _run(cfg)
    _run(["cmake", "--build", str(build_dir), "-j", str(os.cpu_count() or 2)])


def run_ctest(build_dir: Path) -> str:
    return _run(["ctest", "--test-dir", str(build_dir), "--output-on-failure"])


def run_fuzzer(build_dir: Path, name: str, seconds: int, corpus: Path,
               seeds: list[bytes] = ()) -> dict:
    """Run one libFuzzer target for ``seconds``; returns runs and the exit status."""
    corpus.mkdir(parents=True, exist_ok=True)
    for i, s in enumerate(seeds):
        (corpus / f"seed{i:03d}").write_bytes(s)
    t0 = time.monotonic()
    proc = subprocess.run([str(build_dir / name), f"-max_total_time={seconds}",
                           "-print_final_stats=1", "-rss_limit_mb=1024", str(corpus)],
                          capture_output=True, text=True, timeout=seconds + 120)
    out = proc.stdout + proc.stderr
    m = re.search(r"stat::number_of_executed_units:\s*(\d+)", out) or \
        re.search(r"Done (\d+) runs", out)
    return {"name": name, "returncode": proc.returncode, "runs": int(m.group(1)) if m else 0,
            "seconds": round(time.monotonic() - t0, 1), "log_tail": out[-3000:]}


def arm_size(build_dir: Path, source_dir: Path = FIRMWARE_DIR) -> dict:
    """Cross-compile and link the core for the SAMD21; flash/RAM figures in bytes."""
    gxx = shutil.which("arm-none-eabi-g++")
    if gxx is None:
        raise BuildError("arm-none-eabi-g++ not found (Debian: apt install gcc-arm-none-eabi "
                         "libnewlib-arm-none-eabi libstdc++-arm-none-eabi-newlib)")
    out = build_dir / "arm"
    out.mkdir(parents=True, exist_ok=True)
    core = source_dir / "amoebot" / "src" / "core"
    objs = []
    for src in sorted(core.glob("*.cpp")):
        obj = out / (src.stem + ".o")
        _run([gxx, *ARM_FLAGS, "-c", str(src), "-o", str(obj)])
        objs.append(obj)
    entry = out / "size_entry.o"
    _run([gxx, *ARM_FLAGS, "-I", str(core), "-c",
          str(source_dir / "host" / "arm" / "size_entry.cpp"), "-o", str(entry)])
    elf = out / "core.elf"
    _run([gxx, "-mcpu=cortex-m0plus", "-mthumb", "-Os", "-nostartfiles", "--specs=nano.specs",
          "-Wl,--gc-sections", "-Wl,-e,amb_size_entry", *map(str, objs), str(entry),
          "-o", str(elf), "-lc", "-lgcc"])
    text = _run(["arm-none-eabi-size", "-A", str(elf)])
    sec = {}
    for line in text.splitlines():
        parts = line.split()
        if len(parts) >= 2 and parts[0].startswith(".") and parts[1].isdigit():
            sec[parts[0]] = int(parts[1])
    flash = sum(v for k, v in sec.items() if k in (".text", ".rodata", ".data", ".init_array",
                                                   ".ARM.exidx", ".init", ".fini"))
    ram = sec.get(".data", 0) + sec.get(".bss", 0)
    undefined: set[str] = set()
    defined: set[str] = set()
    for obj in objs:
        for line in _run(["arm-none-eabi-nm", str(obj)]).splitlines():
            parts = line.split()
            if len(parts) == 2 and parts[0] == "U":
                undefined.add(parts[1])
            elif len(parts) == 3:
                defined.add(parts[2])
    undefined -= defined  # what the core needs from outside itself
    forbidden = sorted(s for s in undefined if not _ALLOWED_UNDEFINED.match(s))
    return {"flash_bytes": flash, "ram_bytes": ram, "sections": sec,
            "flash_budget": FLASH_BUDGET, "ram_budget": RAM_BUDGET,
            "undefined": sorted(undefined), "forbidden_symbols": forbidden}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--build-dir", default="build/firmware")
    ap.add_argument("--fuzz-seconds", type=int, default=0)
    args = ap.parse_args(argv)
    bdir = Path(args.build_dir).resolve()
    fuzz = args.fuzz_seconds > 0 and shutil.which("clang++") is not None
    host_build(bdir, fuzz)
    print(run_ctest(bdir).strip().splitlines()[-1])
    for name in ("fuzz_v2", "fuzz_legacy") if fuzz else ():
        r = run_fuzzer(bdir, name, args.fuzz_seconds, bdir / "corpus" / name)
        print(f"{name}: {r['runs']} executions in {r['seconds']} s, exit {r['returncode']}")
    size = arm_size(bdir)
    print(f"core on cortex-m0plus -Os: flash {size['flash_bytes']} B of {FLASH_BUDGET}, "
          f"static RAM {size['ram_bytes']} B of {RAM_BUDGET}; needs from outside: "
          + (", ".join(size["undefined"]) or "nothing"))
    if size["forbidden_symbols"]:
        print("FORBIDDEN: " + ", ".join(size["forbidden_symbols"]))
    ok = (size["flash_bytes"] <= FLASH_BUDGET and size["ram_bytes"] <= RAM_BUDGET
          and not size["forbidden_symbols"])
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
