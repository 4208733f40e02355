#!/usr/bin/env python3
"""Reference decoder for the CAN tests: Python cantools, independent of the
Rust code.

  cantools-decode.py --check DBC...      load each DBC strictly, print a summary
  cantools-decode.py < request.json      decode frames, print JSON

Request: {"dbc": PATH, "strip_bare_cm": bool, "choices": bool?,
          "frames": [{"id": INT, "extended": BOOL, "data": HEX,
                      "e2e": {"kind": "crc8_sae_j1850"|"crc8h2f", "data_id": INT,
                              "crc_byte": INT}?}]}
Reply: [{"message": NAME, "signals": {NAME: VALUE}, "choices": {NAME: TEXT}?,
         "crc": INT?}, ...]
(signals as raw-scaled numbers; with "choices", also the VAL_ name of every
signal whose value has one). `strip_bare_cm` removes
`CM_ <id> "..."` lines, which cantools rejects (opendbc's Hyundai file).
The CRC is computed bit by bit here, not with a library, so it checks the
Rust crate-based implementation independently.
"""
import json
import re
import sys
import tempfile

import cantools

BARE_CM = re.compile(r'^\s*CM_\s+\d+\s+"')


def strip_bare_cm(text):
    out, in_comment = [], False
    for line in text.splitlines(keepends=True):
        if in_comment or BARE_CM.match(line):
            in_comment = not line.rstrip().endswith('";')
            out.append("\n")
        else:
            out.append(line)
    return "".join(out)


def load(path, strip):
    if not strip:
        return cantools.database.load_file(path, strict=True)
    with open(path, encoding="cp1252") as f:
        text = strip_bare_cm(f.read())
    with tempfile.NamedTemporaryFile("w", suffix=".dbc", encoding="cp1252") as tmp:
        tmp.write(text)
        tmp.flush()
        return cantools.database.load_file(tmp.name, strict=True)


def crc8(poly, data):
    crc = 0xFF
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = ((crc << 1) ^ poly) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
    return crc ^ 0xFF


POLY = {"crc8_sae_j1850": 0x1D, "crc8h2f": 0x2F}


def e2e_crc(e2e, data):
    body = bytes([e2e["data_id"] & 0xFF, e2e["data_id"] >> 8])
    body += bytes(b for i, b in enumerate(data) if i != e2e["crc_byte"])
    return crc8(POLY[e2e["kind"]], body)


def main():
    if len(sys.argv) > 1 and sys.argv[1] == "--check":
        for path in sys.argv[2:]:
            db = load(path, False)
            print(f"{path}: {len(db.messages)} messages load with cantools "
                  f"{cantools.__version__} (strict)")
            for m in db.messages:
                kind = "extended" if m.is_extended_frame else "standard"
                print(f"  {m.name:<20} 0x{m.frame_id:X} {kind} {'FD' if m.is_fd else 'classical'}"
                      f" {m.length} bytes, cycle {m.cycle_time} ms, {len(m.signals)} signals")
        return
    request = json.load(sys.stdin)
    db = load(request["dbc"], request.get("strip_bare_cm", False))
    out = []
    for frame in request["frames"]:
        data = bytes.fromhex(frame["data"])
        message = db.get_message_by_frame_id(frame["id"])
        if message.is_extended_frame != frame["extended"]:
            raise SystemExit(f"frame 0x{frame['id']:X}: extended flag differs from the DBC")
        signals = message.decode(data, decode_choices=False, scaling=True)
        reply = {"message": message.name,
                 "signals": {k: float(v) for k, v in signals.items()}}
        if request.get("choices", False):
            named = message.decode(data, decode_choices=True, scaling=True)
            reply["choices"] = {k: str(v) for k, v in named.items()
                                if not isinstance(v, (int, float))}
        if "e2e" in frame:
            reply["crc"] = e2e_crc(frame["e2e"], data)
        out.append(reply)
    json.dump(out, sys.stdout)


if __name__ == "__main__":
    main()
