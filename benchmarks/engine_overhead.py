"""Cost of LayerRestoringForce + VelocityProfileStabilizer against plain YADE, on a sheared bed of ~26k spheres.

Run with two threads:   build/yade-segforce -j2 -n -x benchmarks/engine_overhead.py [--particles N] [--rounds K]
Plain and engine steps alternate in rounds on the same bed, so the ratio is measured within one run (timings of
identical runs on this machine differ by up to 1.8x between runs). Prints a table; target: ratio <= 1.05."""
import argparse
import os
import sys
import time

import numpy as np
from yade.wrapper import *  # noqa: F401,F403

from segforce.beds import sheared_bed

ap = argparse.ArgumentParser(prog="engine_overhead")
ap.add_argument("--particles", type=int, default=26000)
ap.add_argument("--steps", type=int, default=25, help="steps per timing block")
ap.add_argument("--rounds", type=int, default=16)
args = ap.parse_args(sys.argv[1:])

O = Omega()
ids, geo = sheared_bed(n=args.particles, L=21, W=10, H=50, U=2.0, seed=1)
stab = VelocityProfileStabilizer(profile="linear", U=geo["U"], H=geo["H"], zBottom=geo["zBottom"], mask=1, kvTop=0.01, kvBottom=0.03)
lrf = LayerRestoringForce(radiusThreshold=geo["radiusThreshold"], mask=1, samplePeriod=0.01)
O.engines = O.engines[:-1] + [stab, lrf] + O.engines[-1:]
O.timingEnabled = True
O.run(300, True)  # warm up: contacts form, both engines assign their spheres
for e in O.engines:
    e.execTime, e.execCount = 0, 0

rows = []
for r in range(args.rounds):
    for on in (False, True):
        stab.dead = lrf.dead = not on
        t0 = time.perf_counter()
        O.run(args.steps, True)
        rows.append((r, on, (time.perf_counter() - t0) / args.steps))
plain = np.array([t for _, on, t in rows if not on])
withe = np.array([t for _, on, t in rows if on])
ratio = withe / plain
nb = len(ids)
print("\nengine_overhead: %d spheres (+%d wall spheres), %d threads, %d steps per block, %d contacts" %
      (nb, len(O.bodies) - nb, int(os.environ.get("OMP_NUM_THREADS", "1")), args.steps, len(O.interactions)))
print("%-6s %14s %16s %8s" % ("round", "plain [ms/step]", "engines [ms/step]", "ratio"))
for i in range(args.rounds):
    print("%-6d %14.3f %16.3f %8.4f" % (i, 1e3 * plain[i], 1e3 * withe[i], ratio[i]))
q1, q3 = np.percentile(ratio, [25, 75])
print("%-6s %14.3f %16.3f %8.4f   (median; quartiles of the ratio %.4f-%.4f; plain: %.3f us per particle-step)" %
      ("median", 1e3 * np.median(plain), 1e3 * np.median(withe), np.median(ratio), q1, q3, 1e6 * np.median(plain) / nb))
# The engines' own time per step (YADE's timers), a steadier measure than the wall-clock ratio:
per = {e.__class__.__name__: e.execTime / max(1, e.execCount) for e in O.engines}
ours = per["VelocityProfileStabilizer"] + per["LayerRestoringForce"]
yade = sum(v for k, v in per.items() if k not in ("VelocityProfileStabilizer", "LayerRestoringForce"))
print("\nper step (O.timingEnabled): " + ", ".join("%s %.3f ms" % (k, 1e-6 * v) for k, v in per.items()))
print("both engines: %.3f ms = %.2f %% of plain YADE's engines (%.2f us per sphere-step)" % (1e-6 * ours, 100 * ours / yade, 1e-3 * ours / nb))
print("target: both engines add <= 5 %% -> %s" % ("met" if ours / yade <= 0.05 and np.median(ratio) <= 1.05 else "NOT met"))
