"""Turn shared/vectors/protocol_v2.json into a C++ include for the doctest suite.

    python3 vectors_to_cpp.py PROTOCOL_TOML VECTORS_JSON OUT_INC

Standard library only (runs at CMake build time, before any install). Raw values are
emitted in protocol.toml field order with repeated points flattened, the order the C++
tests read them in.
"""

import json
import sys
import tomllib


def main(toml_path: str, json_path: str, out_path: str) -> None:
    spec = tomllib.load(open(toml_path, "rb"))
    msgs = {m["name"]: m for m in spec["message"]}
    vec = json.load(open(json_path))
    lines = ["// GENERATED from shared/vectors/protocol_v2.json by vectors_to_cpp.py", ""]
    entries = []
    for i, v in enumerate(vec["valid"]):
        m = msgs[v["message"]]
        vals = []
        for f in m["fields"]:
            x = v["raw"][f["name"]]
            vals += x if isinstance(x, list) else [x]
        for pt in v["raw"].get("points", []):
            vals += [pt[f["name"]] for f in m["repeat"]["fields"]]
        lines.append(f"static const int64_t kVals{i}[] = {{{', '.join(map(str, vals)) or '0'}}};")
        entries.append(f'  {{"{v["name"]}", {int(v["direction"] == "host_to_robot")}, '
                       f'{m["id"]}, "{v["hex"]}", {v["session"]}u, {v["seq"]}u, kVals{i}, '
                       f'{len(vals)}}},')
    lines += ["static const ValidVector kValid[] = {", *entries, "};", ""]
    lines.append("static const InvalidVector kInvalid[] = {")
    reasons = spec["reasons"]["names"]
    for v in vec["invalid"]:
        lines.append(f'  {{"{v["name"]}", "{v["hex"]}", {reasons.index(v["reason"])}}},')
    lines.append("};")
    with open(out_path, "w") as fh:
        fh.write("\n".join(lines) + "\n")


if __name__ == "__main__":
    main(*sys.argv[1:4])
