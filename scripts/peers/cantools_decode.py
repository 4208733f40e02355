#!/usr/bin/env python3
"""Peer for scripts/bench-replay: parse a candump log line by line and decode
every frame whose id is in the DBC with cantools, as a Python tool would.
Prints the number of lines, decoded frames and seconds."""
import sys, time
import cantools

db = cantools.database.load_file(sys.argv[1])
by_id = {}
for m in db.messages:
    key = m.frame_id | (0x80000000 if m.is_extended_frame else 0)
    by_id[key] = m
lines = decoded = 0
start = time.perf_counter()
with open(sys.argv[2]) as log:
    for line in log:
        lines += 1
        parts = line.split()
        if len(parts) < 3:
            continue
        ident, _, data = parts[2].partition("#")
        fd = data.startswith("#")
        if fd:
            data = data[2:]
        key = int(ident, 16) | (0x80000000 if len(ident) == 8 else 0)
        m = by_id.get(key)
        if m is not None:
            m.decode(bytes.fromhex(data))
            decoded += 1
elapsed = time.perf_counter() - start
print(f"{lines} {decoded} {elapsed:.3f}")
