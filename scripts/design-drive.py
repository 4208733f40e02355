#!/usr/bin/env python3
"""Designs the piecewise-constant inputs of the shipped parking drives.

A simple driver model standing in for the paper's human user: every
`--hold` seconds it stops to choose, then holds speed and steering (the
paper's 1 s pauses). Reversing, it asks for a hitch angle proportional to
the trailer-heading error and steers to the equilibrium of that hitch
angle plus feedback; once the trailer heading is close it straightens.
Optionally it pulls forward once to straighten out, as the paper describes.
Prints the [[segment]] tables for the scenario file. Kinematics: eq. 5,
RK4 at 1 ms.
"""
import argparse, math

p = argparse.ArgumentParser()
p.add_argument("--L", type=float, default=2.8)
p.add_argument("--LH", type=float, default=1.05)
p.add_argument("--LT", type=float, default=2.5)
p.add_argument("--lock", type=float, default=33.0)
p.add_argument("--target", type=float, default=-90.0, help="final trailer yaw, deg")
p.add_argument("--distance", type=float, default=16.0, help="reverse distance, m")
p.add_argument("--pull-forward-at", type=float, default=-55.0, help="trailer yaw at which to pull forward once (deg), or 0")
p.add_argument("--hold", type=float, default=1.0)
p.add_argument("--k1", type=float, default=0.5)
p.add_argument("--k2", type=float, default=1.2)
p.add_argument("--max-hitch", type=float, default=25.0)
p.add_argument("--steer-rate", type=float, default=40.0, help="road-wheel rate, deg/s (the scenario's steer_rate_deg_s)")
a = p.parse_args()
D = math.pi / 180

def deriv(s, v, d):
    x, y, p1, p2 = s
    phi = p1 - p2
    t = math.tan(d)
    return (v * math.cos(p1), v * math.sin(p1), v / a.L * t, v / a.LT * (math.sin(phi) - a.LH / a.L * math.cos(phi) * t))

def rk4(s, v, d, h):
    k1 = deriv(s, v, d)
    k2 = deriv([s[i] + h / 2 * k1[i] for i in range(4)], v, d)
    k3 = deriv([s[i] + h / 2 * k2[i] for i in range(4)], v, d)
    k4 = deriv([s[i] + h * k3[i] for i in range(4)], v, d)
    return [s[i] + h / 6 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]) for i in range(4)]

def hold_steer(phi):
    return math.atan(a.L * math.sin(phi) / (a.LT + a.LH * math.cos(phi)))

def clamp(x, m):
    return max(-m, min(m, x))

s = [0.0, 0.0, 0.0, 0.0]
actual = [0.0]  # road-wheel angle reached, ramping at --steer-rate

def drive(v, target, seconds):
    global s
    step = a.steer_rate * D * 1e-3
    for _ in range(int(round(seconds * 1000))):
        actual[0] += max(-step, min(step, target - actual[0]))
        s = rk4(s, v, actual[0], 1e-3)

segs = [(1.0, 0.0, 0.0)]
travelled = 0.0
pulled = a.pull_forward_at == 0
lock = a.lock * D
prev = None
while travelled < a.distance:
    phi = s[2] - s[3]
    err = s[3] - a.target * D
    if not pulled and s[3] < a.pull_forward_at * D:
        # stop, straighten the wheel, pull forward 2 m to reduce the hitch angle
        segs.append((1.0, 0.0, 0.0))
        drive(0.0, 0.0, 1.0)
        steer = clamp(-0.8 * phi, lock)
        segs.append((2.0, 1.0, round(steer / D, 1)))
        drive(1.0, round(steer / D, 1) * D, 2.0)
        segs.append((1.0, 0.0, round(steer / D, 1)))
        drive(0.0, round(steer / D, 1) * D, 1.0)
        pulled = True
        continue
    phi_d = clamp(a.k1 * err, a.max_hitch * D)
    steer = clamp(hold_steer(phi_d) + a.k2 * (phi - phi_d), lock)
    steer_deg = round(steer / D, 1)
    if prev is not None and abs(steer_deg - prev) > 3:
        segs.append((1.0, 0.0, steer_deg))  # stop and try the new steering first
        drive(0.0, steer_deg * D, 1.0)
    segs.append((a.hold, -1.0, steer_deg))
    prev = steer_deg
    drive(-1.0, steer_deg * D, a.hold)
    travelled += a.hold
segs.append((1.0, 0.0, 0.0))
# merge equal consecutive segments
merged = []
for seg in segs:
    if merged and merged[-1][1:] == seg[1:]:
        merged[-1] = (merged[-1][0] + seg[0],) + seg[1:]
    else:
        merged.append(seg)
phi = s[2] - s[3]
hx, hy = s[0] - a.LH * math.cos(s[2]), s[1] - a.LH * math.sin(s[2])
tx, ty = hx - a.LT * math.cos(s[3]), hy - a.LT * math.sin(s[3])
print(f"# end: trailer yaw {s[3]/D:.1f} deg, hitch {phi/D:.1f} deg, trailer axle ({tx:.2f}, {ty:.2f}), hitch ({hx:.2f}, {hy:.2f})")
for d, v, st in merged:
    print(f"[[segment]]\nduration_s = {d:g}\nspeed_mps = {v:g}\nsteer_deg = {st:g}")
