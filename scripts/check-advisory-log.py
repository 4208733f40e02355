#!/usr/bin/env python3
"""Decodes a replay's advisory.log with cantools and compares every
TRAILER_ADVISORY frame with the row of advisory.csv at the same time.

Usage: check-advisory-log.py DBC REVIEW_DIR
Prints "N passed, M failed" and exits non-zero on any mismatch.
"""
import csv, sys
import cantools

dbc_path, review = sys.argv[1], sys.argv[2]
db = cantools.database.load_file(dbc_path, strict=True)
msg = db.get_message_by_name("TRAILER_ADVISORY")

rows = list(csv.DictReader(open(f"{review}/advisory.csv")))
frames = []
for line in open(f"{review}/advisory.log"):
    ts, iface, frame = line.split()
    ident, data = frame.split("##") if "##" in frame else frame.split("#")
    if "##" in frame:
        data = data[1:]  # FD flags nibble
    frames.append((float(ts.strip("()")), int(ident, 16), bytes.fromhex(data)))

if len(frames) != len(rows):
    print(f"0 passed, 1 failed: {len(frames)} frames but {len(rows)} rows")
    sys.exit(1)

t0 = frames[0][0]
passed = failed = 0
# csv column, DBC signal, resolution
checks = [
    ("hitch_deg", "HitchAngle", 0.01),
    ("pred_heading_change_deg", "PredTrailerHeadingChange", 0.01),
    ("jackknife_deg", "JackknifeAngle", 0.01),
    ("jackknife_margin_deg", "JackknifeMargin", 0.01),
    ("advice_steering_wheel_deg", "AdviceSteeringWheelAngle", 0.1),
    ("distance_to_jackknife_m", "DistanceToJackknife", 0.01),
]
for (ts, ident, data), row in zip(frames, rows):
    problems = []
    if ident != msg.frame_id:
        problems.append(f"id {ident:#x}")
    if abs((ts - t0) - float(row["time_s"])) > 0.0015:
        problems.append(f"time {ts - t0:.3f} vs {row['time_s']}")
    values = msg.decode(data, decode_choices=False, scaling=True)
    if int(values["WarningLevel"]) != int(row["warning_level"]):
        problems.append(f"WarningLevel {values['WarningLevel']} vs {row['warning_level']}")
    for column, signal, res in checks:
        raw_sna = {"HitchAngle": -32768, "PredTrailerHeadingChange": -32768, "JackknifeMargin": -32768,
                   "JackknifeAngle": 65535, "AdviceSteeringWheelAngle": -32768, "DistanceToJackknife": 65535}
        raw = msg.get_signal_by_name(signal)
        decoded = values[signal]
        is_sna = abs(decoded - raw_sna[signal] * raw.scale - raw.offset) < 1e-9
        cell = row[column]
        if cell == "":
            if not is_sna:
                problems.append(f"{signal} {decoded} but CSV empty")
        else:
            want = float(cell)
            lo, hi = raw.minimum, raw.maximum
            want = min(max(want, lo), hi)  # the encoder saturates at the signal's range
            if is_sna or abs(decoded - want) > res / 2 + 1e-6:
                problems.append(f"{signal} {decoded} vs CSV {cell}")
    # InputsValid bits: steering angle (0), hitch angle (8).
    iv = int(values["InputsValid"])
    if bool(iv & 1) != (row["valid_steering"] == "1"):
        problems.append(f"InputsValid bit0 {iv:#x} vs valid_steering {row['valid_steering']}")
    if bool(iv & (1 << 8)) != (row["valid_hitch"] == "1") and row["invalid"].find("hitch_status") < 0:
        problems.append(f"InputsValid bit8 {iv:#x} vs valid_hitch {row['valid_hitch']}")
    if problems:
        failed += 1
        if failed <= 10:
            print(f"t={row['time_s']}: " + "; ".join(problems))
    else:
        passed += 1
print(f"{passed} passed, {failed} failed")
sys.exit(1 if failed else 0)
