"""The C++ side in CI: CMake host build + doctest (shared vectors), the stand-in-header
type check of the sketch/HAL, the libFuzzer targets under ASan + UBSan for a bounded
time, the build-time refusal of bad WiFi passphrases, and the cortex-m0plus size report
against the budget (48 KB flash, 8 KB static RAM). Figures are printed (pytest -s) and
written to <build>/firmware_report.json."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from amoebot.firmware import cpp_build

REPO = Path(__file__).resolve().parents[2]
SRC = REPO / "firmware"
FUZZ_SECONDS = int(os.environ.get("AMOEBOT_FUZZ_SECONDS", "15"))
VECTORS = json.loads((REPO / "shared" / "vectors" / "protocol_v2.json").read_text())


def _have(*tools: str) -> bool:
    return all(shutil.which(t) for t in tools)


def _libfuzzer_ok(tmp: Path) -> bool:
    if not _have("clang++"):
        return False
    src = tmp / "probe.cpp"
    src.write_text('#include <stdint.h>\n#include <stddef.h>\nextern "C" int '
                   "LLVMFuzzerTestOneInput(const uint8_t*, size_t) { return 0; }\n")
    r = subprocess.run(["clang++", "-fsanitize=fuzzer,address,undefined", str(src), "-o",
                        str(tmp / "probe")], capture_output=True)
    return r.returncode == 0


@pytest.fixture(scope="module")
def build(tmp_path_factory):
    if not _have("cmake"):
        pytest.skip("cmake not installed (Debian: apt install cmake)")
    if not any(Path(d, "doctest", "doctest.h").exists() for d in ("/usr/include",
                                                                   "/usr/local/include")):
        pytest.skip("doctest not installed (Debian: apt install doctest-dev)")
    bdir = tmp_path_factory.mktemp("fwbuild")
    fuzz = _libfuzzer_ok(bdir)
    cpp_build.host_build(bdir, fuzz=fuzz, source_dir=SRC)
    return bdir, fuzz


@pytest.fixture(scope="module")
def report(build):
    bdir, _ = build
    data: dict = {}
    yield data
    (bdir / "firmware_report.json").write_text(json.dumps(data, indent=1))
    print("\nfirmware report:", json.dumps(data, indent=1))


def test_doctest_suite_passes(build):
    out = cpp_build.run_ctest(build[0])
    assert "100% tests passed" in out


def test_sketch_and_hal_type_check_against_stand_in_headers(build):
    objs = list(build[0].glob("CMakeFiles/standin_typecheck.dir/**/*.o"))
    names = {o.name for o in objs}
    assert any(n.startswith("amoebot_ino") for n in names)
    assert {"hal_board.cpp.o", "hal_wifi.cpp.o", "hal_actuators.cpp.o", "hal_watchdog.cpp.o"} <= names


def test_only_hal_files_include_hardware_headers():
    hw = ("Arduino.h", "WiFiNINA.h", "WiFiUdp.h", "Dynamixel", "Servo.h", "FreeRTOS")
    for f in (SRC / "amoebot" / "src" / "core").iterdir():
        text = f.read_text()
        assert not any(f"#include <{h}" in text or f'#include "{h}' in text for h in hw), f


@pytest.mark.parametrize("pw,ok", [("a-real-passphrase", True), ("short", False), ("", False),
                                   ("change-me-please", False), ("password", False)])
def test_build_refuses_bad_passphrases(tmp_path, pw, ok):
    gxx = shutil.which("g++") or shutil.which("clang++")
    if gxx is None:
        pytest.skip("no host C++ compiler")
    tu = tmp_path / "check.cpp"
    tu.write_text('#include "secrets_check.h"\nint main() { return 0; }\n')
    r = subprocess.run([gxx, "-std=c++17", "-fsyntax-only", f'-DAMB_AP_PASS="{pw}"',
                        "-DAMB_AP_SSID=\"AmoeBot\"", "-I", str(SRC / "amoebot" / "src" / "hal"),
                        str(tu)], capture_output=True, text=True)
    assert (r.returncode == 0) == ok, r.stderr
    if not ok:
        assert "passphrase" in r.stderr


def test_missing_secrets_header_is_a_clear_error(tmp_path):
    if (SRC / "amoebot" / "arduino_secrets.h").exists():
        pytest.skip("a local arduino_secrets.h exists")
    gxx = shutil.which("g++") or shutil.which("clang++")
    tu = tmp_path / "check.cpp"
    tu.write_text(f'#include "{SRC / "amoebot" / "src" / "hal" / "secrets_check.h"}"\n')
    r = subprocess.run([gxx, "-std=c++17", "-fsyntax-only", str(tu)], capture_output=True,
                       text=True)
    assert r.returncode != 0 and "arduino_secrets.example.h" in r.stderr


def test_fuzzers_run_clean(build, report):
    bdir, fuzz = build
    if not fuzz:
        pytest.skip("clang with libFuzzer (libclang-rt-14-dev) not installed")
    seeds = [bytes.fromhex(v["hex"]) for v in VECTORS["valid"] + VECTORS["invalid"]]
    # fuzz_v2 reads length-prefixed datagrams (see firmware/host/fuzz/fuzz_v2.cpp)
    v2_seeds = [bytes([len(s) & 0xFF, len(s) >> 8]) + s for s in seeds]
    legacy = json.loads((REPO / "shared" / "vectors" / "legacy.json").read_text())
    leg_seeds = [bytes.fromhex(s["send"]) for s in legacy["sequence"] + legacy["malformed"]]
    jobs = [("fuzz_v2", v2_seeds), ("fuzz_legacy", leg_seeds)]
    with ThreadPoolExecutor(2) as ex:
        results = list(ex.map(lambda j: cpp_build.run_fuzzer(
            bdir, j[0], FUZZ_SECONDS, bdir / "corpus" / j[0], j[1]), jobs))
    report["fuzz"] = {r["name"]: {"runs": r["runs"], "seconds": r["seconds"]} for r in results}
    for r in results:
        assert r["returncode"] == 0, r["log_tail"]
        assert r["runs"] > 1000


def test_cross_compiled_core_fits_the_budget(build, report):
    if not _have("arm-none-eabi-g++", "arm-none-eabi-size"):
        pytest.skip("gcc-arm-none-eabi not installed")
    size = cpp_build.arm_size(build[0], source_dir=SRC)
    report["arm_cortex_m0plus_Os"] = {k: size[k] for k in
                                      ("flash_bytes", "ram_bytes", "flash_budget", "ram_budget")}
    print(f"\ncore on cortex-m0plus -Os: flash {size['flash_bytes']} B of "
          f"{size['flash_budget']}, static RAM {size['ram_bytes']} B of {size['ram_budget']}")
    assert size["flash_bytes"] <= cpp_build.FLASH_BUDGET
    assert size["ram_bytes"] <= cpp_build.RAM_BUDGET
    # no heap, no exceptions, no RTTI, no OS: nothing but memcpy/memset and libgcc maths
    assert size["forbidden_symbols"] == []
    assert not any(s in size["undefined"] for s in ("malloc", "free", "_Znwj", "__cxa_throw"))


def test_generated_header_and_vectors_are_up_to_date():
    from amoebot.firmware import gen_config, make_vectors
    assert gen_config.main(["--check"]) == 0, "run python3 -m amoebot.firmware.gen_config"
    assert make_vectors.main(["--check"]) == 0, "run python3 -m amoebot.firmware.make_vectors"


def test_header_follows_the_robot_description(tmp_path):
    from amoebot.firmware import gen_config
    other = (REPO / "shared" / "robot.toml").read_text().replace("max_counts = 3000",
                                                                 "max_counts = 3100")
    path = tmp_path / "robot.toml"
    path.write_text(other)
    text = gen_config.current_text(str(path))
    assert "kLeftMaxCounts = 3100" in text
    assert text != gen_config.HEADER_PATH.read_text()
