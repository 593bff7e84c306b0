"""Checks the ctypes mirrors against ``aeroplant describe --json`` (read from stdin or a file).

Exit 0 when every message's type name, size, alignment and every variable's offset, element
type and count agree; exit 1 with the differences otherwise.
"""

import ctypes
import json
import sys

import aeroplant_messages as m


def main():
    text = open(sys.argv[1]).read() if len(sys.argv) > 1 else sys.stdin.read()
    d = json.loads(text)
    problems = []
    if d["layout_version"] != m.LAYOUT_VERSION:
        problems.append(f"layout version {d['layout_version']} vs mirror {m.LAYOUT_VERSION}")
    for key, cls in (("state", m.State), ("input", m.Input), ("telemetry", m.Telemetry)):
        desc = d[key]
        if desc["type_name"] != cls.type_name():
            problems.append(f"{key}: type name {desc['type_name']} vs {cls.type_name()}")
        if desc["size"] != ctypes.sizeof(cls):
            problems.append(f"{key}: size {desc['size']} vs {ctypes.sizeof(cls)}")
        if desc["align"] != ctypes.alignment(cls):
            problems.append(f"{key}: alignment {desc['align']} vs {ctypes.alignment(cls)}")
        rust = {v["name"]: (v["offset"], v["type"], v["count"]) for v in desc["variables"]}
        mirror = {n: (o, t, c) for n, o, t, c in m.flatten(cls)}
        for name in sorted(set(rust) | set(mirror)):
            if rust.get(name) != mirror.get(name):
                problems.append(f"{key}.{name}: rust {rust.get(name)} vs mirror {mirror.get(name)}")
    if problems:
        print("\n".join(problems))
        return 1
    total = sum(len(d[k]["variables"]) for k in ("state", "input", "telemetry"))
    print(f"layout ok: {total} variables in 3 messages match")
    return 0


if __name__ == "__main__":
    sys.exit(main())
