#!/usr/bin/env python3
"""Writes the benchmark log: the bundled drive repeated end to end (time
shifted) with the rest of the reference bus's traffic (ENGINE_DATA,
BRAKE_DATA, BODY_STATUS, CLUSTER_INFO: messages the DBC describes and a
generic tool decodes, but trailer-advisor does not map) filling the bus to
about 4000 frames/s, like a real vehicle bus at 500 kbit/s. Deterministic."""
import random, sys

src, out, repeats = sys.argv[1], sys.argv[2], int(sys.argv[3])
foreign_per_frame = int(sys.argv[4]) if len(sys.argv) > 4 else 12
rng = random.Random(1)
lines = [l.split() for l in open(src) if l.strip()]
t_first = float(lines[0][0].strip("()"))
t_last = float(lines[-1][0].strip("()"))
span = t_last - t_first + 0.01
foreign_ids = ["0C0", "0D0", "3A0", "3B0"]
with open(out, "w") as f:
    for r in range(repeats):
        for ts, iface, frame in lines:
            t = float(ts.strip("()")) + r * span
            f.write(f"({t:.6f}) {iface} {frame}\n")
            for k in range(foreign_per_frame):
                data = "".join(f"{rng.randrange(256):02X}" for _ in range(8))
                f.write(f"({t + (k + 1) * 0.00025:.6f}) {iface} {rng.choice(foreign_ids)}#{data}\n")
