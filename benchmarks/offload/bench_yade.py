"""The whole step inside YADE, on one bed written by offload_bench (--beds): plain YADE (InsertionSortCollider +
InteractionLoop + NewtonIntegrator on all the cores YADE was given with -j), OffloadEngine contacts-only
(state up and forces down every step) and resident (the device integrating, state back every `substeps`).
The flow: rough bottom wall at rest, rough top wall at U, gravity, LayerRestoringForce and a linear
VelocityProfileStabilizer: the effects of the R = 3 protocol.

    yade-segforce -j16 -n -x benchmarks/offload/bench_yade.py BED.bin OUT.json [--modes offload,resident,plain]
                  [--device cuda] [--steps 200] [--plain-steps 40] [--substeps 1000] [--iterations 2] [--U 10]

Prints one line per mode and writes OUT.json (seconds per step by engine, our engine's own phases, memory)."""
import argparse
import json
import math
import os
import sys
import time

import numpy as np
from segforce.offload import load_bed
from yade import utils
from yade.wrapper import (Bo1_Sphere_Aabb, ForceResetter, OffloadEngine, Ig2_Sphere_Sphere_ScGeom, InsertionSortCollider, InteractionLoop,
                          Ip2_ViscElMat_ViscElMat_ViscElPhys, LayerRestoringForce, Law2_ScGeom_ViscElPhys_Basic, NewtonIntegrator, Omega,
                          VelocityProfileStabilizer, ViscElMat)

O = Omega()
DL = 4e-3
DT = 3e-6

ap = argparse.ArgumentParser()
ap.add_argument("bed")
ap.add_argument("out")
ap.add_argument("--modes", default="offload,resident,plain")
ap.add_argument("--device", default="cuda")
ap.add_argument("--steps", type=int, default=200)
ap.add_argument("--plain-steps", type=int, default=40)
ap.add_argument("--substeps", type=int, default=1000)
ap.add_argument("--iterations", type=int, default=2)
ap.add_argument("--U", type=float, default=10.0)
ap.add_argument("--skin", type=float, default=float("nan"), help="the offload's Verlet skin [m] (nan: its default, the smallest radius)")
args = ap.parse_args(sys.argv[1:])


def build(path, U):
    L, x, y, z, r, kind = load_bed(path)
    O.reset()
    O.periodic = True
    O.cell.setBox(*L)
    mat = O.materials.append(ViscElMat(tc=1.5e-4, en=0.9, et=0.9, frictionAngle=math.atan(0.5), density=1000))
    # in spatial order (z slabs of d_l, then y, then x), as segforce.scene appends a bed: neighbours get near ids
    free_order = sorted((i for i in range(len(r)) if kind[i] == 0), key=lambda i: (math.floor(z[i] / DL), y[i], x[i]))
    free = [utils.sphere((x[i], y[i], z[i]), r[i], material=mat) for i in free_order]
    free_ids = O.bodies.append(free)
    clumps = {}
    for k in (1, 2):
        members = [utils.sphere((x[i], y[i], z[i]), r[i], material=mat) for i in range(len(r)) if kind[i] == k]
        cid, _ = O.bodies.appendClumped(members)
        O.bodies[cid].state.blockedDOFs = "xyzXYZ"
        O.bodies[cid].state.vel = (U if k == 2 else 0, 0, 0)
        clumps[k] = cid
    zb = max(z[i] + r[i] for i in range(len(r)) if kind[i] == 1)
    zt = min(z[i] - r[i] for i in range(len(r)) if kind[i] == 2)
    H = zt - zb
    for i in free_ids:
        s = O.bodies[i].state
        s.vel = (U * min(1.0, max(0.0, (s.pos[2] - zb) / H)), 0, 0)
    O.dt = DT
    lrf = LayerRestoringForce(k=100, layerThickness=2.5 * DL, zBottom=zb, radiusThreshold=1.2e-3, samplePeriod=0.01, gravityZ=-9.81, label="restoring")
    vps = VelocityProfileStabilizer(profile="linear", U=U, H=H, zBottom=zb, kvTop=0.02, kvBottom=0.02, label="stabilizer")
    return len(r), lrf, vps


def engine_times(steps):
    """Seconds per step by engine (O.timingEnabled)."""
    return {"%s:%s" % (e.__class__.__name__, e.label): e.execTime * 1e-9 / steps for e in O.engines}


def reset_engine_times():
    for e in O.engines:
        e.execTime, e.execCount = 0, 0


t0 = time.time()
n, lrf, vps = build(args.bed, args.U)
print("scene built in %.1f s" % (time.time() - t0), flush=True)
threads = int(os.environ.get("OMP_NUM_THREADS", "0")) or None
result = {"bed": os.path.basename(args.bed), "spheres": n, "cores": os.cpu_count(), "modes": {}}
try:
    from yade import config
    result["yade_threads"] = O.numThreads
except Exception:
    pass
print("bed %s: %d spheres, YADE threads %s" % (args.bed, n, result.get("yade_threads")), flush=True)
O.timingEnabled = True
gravity = (0, 0, -9.81)

for mode in args.modes.split(","):
    if mode == "offload":
        eng = OffloadEngine(device=args.device, skin=args.skin, label="contacts")
        O.engines = [ForceResetter(), eng, lrf, vps, NewtonIntegrator(damping=0, gravity=gravity, label="newton")]
        O.dt = DT
        O.run(20, True)  # warm-up: lists built, device started
        steps = args.steps
    elif mode == "resident":
        from segforce import offload
        if not any(isinstance(e, OffloadEngine) for e in O.engines):
            eng = OffloadEngine(device=args.device, skin=args.skin, label="contacts")
            O.engines = [ForceResetter(), eng, lrf, vps, NewtonIntegrator(damping=0, gravity=gravity, label="newton")]
            O.dt = DT
            O.run(2, True)
        eng = offload.make_resident(args.substeps, O=O)
        O.run(1, True)  # warm-up iteration
        steps = args.iterations
    elif mode == "plain":
        O.engines = [ForceResetter(), InsertionSortCollider([Bo1_Sphere_Aabb()], verletDist=-0.5, label="collider"),
                     InteractionLoop([Ig2_Sphere_Sphere_ScGeom()], [Ip2_ViscElMat_ViscElMat_ViscElPhys()], [Law2_ScGeom_ViscElPhys_Basic()], label="loop"),
                     lrf, vps, NewtonIntegrator(damping=0, gravity=gravity, label="newton")]
        O.dt = DT
        reset_engine_times()
        t0 = time.time()
        O.run(1, True)  # the first collider run sorts everything and creates every interaction (one thread)
        print("plain: first step %.1f s (%s)" % (time.time() - t0, ", ".join("%s %.1f s" % (k, v) for k, v in engine_times(1).items() if v > 0.05)), flush=True)
        for k in range(2):  # the collider then runs at its own pace in the timed steps
            t0 = time.time()
            O.run(1, True)
            print("plain: warm-up step %d %.1f s" % (k + 1, time.time() - t0), flush=True)
        steps = args.plain_steps
    else:
        raise SystemExit("unknown mode " + mode)
    reset_engine_times()
    if mode != "plain":
        eng.resetTimings()
    t0 = time.time()
    if mode == "plain":  # in pieces, reported as they end: its steps are long and uneven (collider runs)
        for done in range(0, steps, 5):
            O.run(min(5, steps - done), True)
            print("plain: %d steps in %.1f s" % (min(done + 5, steps), time.time() - t0), flush=True)
    else:
        O.run(steps, True)
    wall = time.time() - t0
    physical = steps * (args.substeps if mode == "resident" else 1)
    r = {"steps": physical, "iterations": steps, "wall_s": wall, "s_per_step": wall / physical, "particle_steps_per_s": n * physical / wall,
         "engines_s_per_step": {k: v * steps / physical for k, v in engine_times(steps).items()}}
    if mode != "plain":
        t = eng.timings()
        r["offload_s_per_step"] = {k: (v / physical if isinstance(v, float) else v) for k, v in t.items()}
        r["backend"] = eng.backend
        r["device_MiB"] = t.get("deviceBytes", 0) / 1048576.0
        r["contacts"] = len(eng.contacts()["id1"])
    else:
        r["contacts"] = O.interactions.countReal()
    result["modes"][mode] = r
    with open(args.out, "w") as f:  # after every mode: a call cut short by its time limit keeps what it measured
        json.dump(result, f, indent=1)
    print("%-9s %7d spheres: %.3g s/step, %.3g M particle-steps/s (%d steps)%s" % (
        mode, n, r["s_per_step"], r["particle_steps_per_s"] / 1e6, physical, "" if mode == "plain" else " on " + r["backend"]), flush=True)
    for k, v in sorted(r["engines_s_per_step"].items(), key=lambda kv: -kv[1]):
        if v > 0:
            print("   %-40s %9.3f ms/step" % (k, v * 1e3))
    if mode != "plain":
        print("   offload phases (ms/step): " + ", ".join("%s %.3f" % (k, v * 1e3) for k, v in r["offload_s_per_step"].items()
                                                      if k in ("gather", "upload", "check", "rebuild", "contacts", "integrate", "download", "scatter", "writeBack")))
    if mode == "resident":  # back to contacts-only for the next mode
        eng.integrate, eng.substeps = False, 1
        O.dt = DT
        for e in O.engines:
            if e.__class__.__name__ == "NewtonIntegrator":
                e.dead = False
