#!/usr/bin/env python3
"""Writes the plant drives (drives/learn-from-scratch, hitch-stuck,
hitch-bias-step, hitch-wrong-sign, hitch-wrong-scale, trailer-swap): their
scenario files, then runs `sim` on each to make the log and the truth.

Forward, the inputs weave +-10 deg in 3 s (2 s) halves. Reversing, a
mirror-watching driver stands in for a person: every 0.5 s it picks the
road-wheel angle that holds a reference hitch angle (a +-6..7 deg weave
over the distance reversed) plus feedback on the hitch-angle error, so no
drive jackknifes (eq. 5, Euler at 1 ms, the 40 deg/s steering rate). Where
the reversing starts from the angle a forward part ended at, that part is
simulated first and its truth read back.

Usage, from a clone after `cargo build --release`:
    scripts/design-plant-drives.py [learn|stuck|bias|sign|scale|swap ...]
"""
import csv, math, os, subprocess, sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DRIVES = os.path.join(ROOT, "drives")
BIN = os.path.join(ROOT, "target", "release", "trailer-advisor")
L, LH = 2.8, 1.05  # firmware-config/default.toml


def reverse_segments(phi0, lt, duration, speed=-1.0, amp=6.0, period_m=8.0,
                     k=2.0, hold_s=0.5, delta0=0.0, clamp=15.0):
    """(duration, speed, steer) segments of a reversing driver."""
    phi, delta, s, segs = math.radians(phi0), math.radians(delta0), 0.0, []
    for _ in range(int(round(duration / hold_s))):
        ref = math.radians(amp) * math.sin(
            2 * math.pi * (s + 0.5 * abs(speed) * hold_s) / period_m)
        hold = math.atan(L * math.sin(ref) / (lt + LH * math.cos(ref)))
        cmd = max(-math.radians(clamp), min(math.radians(clamp), hold + k * (phi - ref)))
        cmd_deg = round(math.degrees(cmd), 2)
        segs.append((hold_s, speed, cmd_deg))
        for _ in range(int(hold_s / 0.001)):
            step = math.radians(40) * 0.001
            delta += max(-step, min(step, math.radians(cmd_deg) - delta))
            t = math.tan(delta)
            phi += (speed / L * t - speed / lt * (math.sin(phi) - LH / L * math.cos(phi) * t)) * 0.001
            s += abs(speed) * 0.001
    return segs


def weave(n, v, amp=10.0, half=3.0):
    return [(half, v, amp if i % 2 == 0 else -amp) for i in range(n)]


def write(name, desc, segs, plant="", extra="", hitch0=0.0, noise=(0.3, 0.1, 0.01, 7)):
    """The scenario, then `sim` on it; returns the truth rows."""
    t = (f'config = "../firmware-config/default.toml"\ndescription = "{desc}"\n\n'
         f"[start]\nx_m = 0.0\ny_m = 0.0\nheading_deg = 0.0\nhitch_deg = {hitch0}\n\n"
         f"[noise]\nsteering_wheel_deg = {noise[0]}\nhitch_deg = {noise[1]}\n"
         f"wheel_speed_mps = {noise[2]}\nseed = {noise[3]}\n\n")
    if plant:
        t += "[plant]\n" + plant + "\n"
    for d, v, s in segs:
        t += f"[[segment]]\nduration_s = {d}\nspeed_mps = {v}\nsteer_deg = {s}\n"
    if extra:
        t += "\n" + extra
    path = os.path.join(DRIVES, name)
    with open(path + ".toml", "w") as f:
        f.write(t)
    subprocess.run([BIN, "sim", path + ".toml", "--out", path + ".log"], check=True,
                   stdout=subprocess.DEVNULL)
    with open(path + ".truth.csv") as f:
        return list(csv.DictReader(f))


def learn():
    fw = [(1.0, 0.0, 0.0)] + weave(5, 2.5) + [(2.0, 2.5, 0.0), (1.0, 0.0, 0.0)]
    rs = reverse_segments(3.32, 3.5, 14.0, amp=7.0)
    segs = fw + rs + [(1.0, 0.0, 0.0), (7.0, 4.0, 0.5), (7.0, 4.0, -0.5),
                      (6.0, 4.0, 0.3), (5.0, 4.0, 0.0), (1.0, 0.0, 0.0)]
    write("learn-from-scratch",
          "Learning from scratch: the true trailer is 3.5 m long where the config says 2.5 m (the config 29 % short) and the hitch sensor reads 1.5 deg high (0.1 deg steps, 0.15 deg noise). 37.5 m forward weaving +-10 deg at 2.5 m/s, 5 m straight, 14 m reversing with +-9 deg steering, then 100 m near-straight forward at 4 m/s: the length is learnable from the first 56 m, the offset from the straight.",
          segs, plant="trailer_length_m = 3.5\nhitch_offset_deg = 1.5\nhitch_quantization_deg = 0.1\n",
          noise=(0.3, 0.15, 0.01, 13))


def stuck():
    write("hitch-stuck",
          "Hitch sensor stuck: from 12 s on it keeps sending the angle it read then, while the rig weaves forward at 1.5 m/s with +-10 deg of steering (the true hitch angle swings +-10 deg). 16.5 m of weaving before the fault, 24 m after it (2 L_T = 5 m).",
          [(1.0, 0.0, 0.0)] + weave(9, 1.5) + [(1.0, 0.0, 0.0)],
          plant="hitch_stuck_at_s = 12.0\n", noise=(0.3, 0.1, 0.01, 21))


def bias():
    write("hitch-bias-step",
          "Hitch sensor bias step: its zero jumps by +3 deg at 12 s, while the rig weaves forward at 1.5 m/s with +-10 deg of steering. 16.5 m of weaving before the step, 24 m after it (3 L_T = 7.5 m).",
          [(1.0, 0.0, 0.0)] + weave(9, 1.5) + [(1.0, 0.0, 0.0)],
          plant="hitch_bias_step_deg = 3.0\nhitch_bias_step_at_s = 12.0\n",
          noise=(0.3, 0.1, 0.01, 22))


def wrong(which):
    name, scale, seed = {"sign": ("hitch-wrong-sign", -1.0, 23),
                         "scale": ("hitch-wrong-scale", 1.5, 24)}[which]
    # The scale shows at the forward equilibrium: 12 m of steady 10 deg
    # steering (3 L_T = 7.5 m) before the reversing.
    steady = [(8.0, 1.5, 10.0)] if which == "scale" else []
    fw = [(1.0, 0.0, 0.0)] + weave(3, 1.5) + steady + [(1.0, 0.0, 0.0)]
    plant = f"hitch_scale = {scale}\n"
    rows = write(name, "tmp", fw, plant=plant, noise=(0.3, 0.1, 0.01, seed))
    rs = reverse_segments(float(rows[-1]["hitch_deg"]), 2.5, 12.0, speed=-0.8, amp=6.0, period_m=6.0)
    what = {"sign": "Hitch sensor with the wrong sign (hitch_scale = -1: it reads -phi)",
            "scale": "Hitch sensor with the wrong scale (hitch_scale = 1.5: it reads 1.5 phi)"}[which]
    circle = ", 12 m at a steady 10 deg" if steady else ""
    start = 11 + sum(x[0] for x in steady)
    write(name, what + f": 13.5 m forward weaving +-10 deg at 1.5 m/s{circle}, then 9.6 m reversing at 0.8 m/s, from {start:g} s on.",
          fw + rs + [(1.0, 0.0, 0.0)], plant=plant, noise=(0.3, 0.1, 0.01, seed))


def swap():
    fw = [(1.0, 0.0, 0.0)] + weave(4, 2.0) + [(1.0, 2.0, 0.0), (1.0, 0.0, 0.0)]
    rows = write("trailer-swap", "tmp", fw)
    rs = reverse_segments(float(rows[-1]["hitch_deg"]), 2.5, 6.0, amp=6.0, period_m=6.0)
    first = fw + rs + [(5.0, 0.0, 0.0)]
    t_swap = sum(s[0] for s in fw + rs) + 1.0
    second = weave(4, 2.0) + [(1.0, 2.0, 0.0), (1.0, 0.0, 0.0)]
    extra = (f"[[trailer_swap]]\nat_s = {t_swap}\ntrailer_length_m = 4.0\nhitch_offset_m = 1.05\n"
             "hitch_deg = 2.0\ndisconnect_s = 3.0\n")
    rows = write("trailer-swap", "tmp", first + second, extra=extra)
    rs2 = reverse_segments(float(rows[-1]["hitch_deg"]), 4.0, 8.0, amp=6.0, period_m=8.0)
    write("trailer-swap",
          f"Trailer swap mid-drive: the config's 2.5 m trailer weaves forward 26 m and reverses 6 m; the rig stops, and at {t_swap:g} s a 4.0 m trailer is hitched at 2 deg (the hitch frames stop for 3 s: a new connection); then 26 m forward weaving and 8 m reversing with it.",
          first + second + rs2 + [(1.0, 0.0, 0.0)], extra=extra, noise=(0.3, 0.1, 0.01, 25))


JOBS = {"learn": learn, "stuck": stuck, "bias": bias, "sign": lambda: wrong("sign"),
        "scale": lambda: wrong("scale"), "swap": swap}
for job in sys.argv[1:] or list(JOBS):
    JOBS[job]()
