"""How the cost of one run grows with its size: particle-steps/s and wall time per simulated second against the number
of spheres, from the flow scripts themselves, on the CPU (each --threads count) and with --gpu where a device is.

Each size is a box of the paper's proportions (35 x 10 x 50 d_l) scaled to hold about N spheres, its width and
height kept >= 3 and 8 d_l and its length then set to hit N (Params.estimate_particles). Each run is short
(--duration simulated seconds after the bed has settled); the settling is left out of both measures (summary.json's
particle_steps_per_s and wall_time_s - settling_wall_time_s). A straight line through log(wall per simulated
second) against log(N) gives the exponent (1 if the cost per sphere does not change with size), with its standard
error from the scatter about the line. The CSV also gives the step's own rate, stepping_particle_steps_per_s: the wall
after settling less the driver's sampling, health checks and checkpoints (summary.json's cost): a short run samples
every --duration/8 s, 3-4x as often per simulated second as a flow's preset, so on a GPU, where a step is cheap, the
sampling is a large part of the first measure; and each row's processor (summary.json's machine; blank for a run
made before summaries recorded it).

    PYTHONPATH=python:build/python python3 validation/scaling.py [--flow linear-gravity] [--spheres 1e3,3e3,1e4,3e4,1e5,2.7e5]
        [--threads 1,2] [--cpu-path yade|offload] [--gpu] [--duration 0.02] [--jobs 1] [--out results/scaling]

Writes scaling.csv and scaling.png/.pdf into --out; runs live in --out/runs/<tag> and are reused (and resumed).
Settling a bed of 10^5 spheres takes hours on a CPU: the large sizes are for the GPU (or patience)."""
import argparse
import concurrent.futures
import math
import os
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
SRC = os.path.dirname(HERE)
sys.path.insert(0, os.path.join(SRC, "python"))
sys.path.insert(0, HERE)

from segforce.flows import PRESETS, make_params  # noqa: E402
from accuracy_cost import ensure_run  # noqa: E402

MIN_W, MIN_H = 3.0, 8.0  # d_l: the smallest box the flows accept with room for three layers


def box_for(flow, n, extra=()):
    """(L, W, H) in d_l of a box of the paper's proportions holding about n spheres."""
    paper = PRESETS["paper"]
    est = lambda L, W, H: make_params(flow, ["--size", "smoke", "--L", "%g" % L, "--W", "%g" % W, "--H", "%g" % H] + list(extra))[0].estimate_particles()
    full = est(paper["L"], paper["W"], paper["H"])
    f = (n / full) ** (1 / 3)
    W, H = max(MIN_W, round(paper["W"] * f, 2)), max(MIN_H, round(paper["H"] * f, 2))
    L0 = max(3.0, paper["L"] * f)
    L = max(3.0, round(L0 * n / est(L0, W, H), 2))  # the count is linear in L at fixed W and H
    return L, W, H


def fit_exponent(n, y):
    """(b, its standard error, a): the least-squares line log y = a + b log n (standard error NaN with fewer than 3
    points; everything NaN with fewer than 2)."""
    x, v = np.log(np.asarray(n, float)), np.log(np.asarray(y, float))
    if len(x) < 2:
        return math.nan, math.nan, math.nan
    A = np.vstack([x, np.ones_like(x)]).T
    coef = np.linalg.lstsq(A, v, rcond=None)[0]
    if len(x) < 3:
        return float(coef[0]), math.nan, float(coef[1])
    s2 = float(((v - A @ coef) ** 2).sum()) / (len(x) - 2)
    return float(coef[0]), math.sqrt(s2 / ((x - x.mean()) ** 2).sum()), float(coef[1])


def machine_of(s, device):
    """The processor a run's timing belongs to, from its summary.json: the GPU for a GPU run, else the CPU model;
    '' for a run made before summaries recorded their machine."""
    m = s.get("machine") or {}
    return (m.get("gpu") if device == "gpu" else m.get("cpu")) or ""


def main(argv=None):
    ap = argparse.ArgumentParser(prog="validation/scaling.py", description=__doc__.split("\n\n")[0])
    ap.add_argument("--flow", default="linear-gravity")
    ap.add_argument("--spheres", type=lambda s: [int(float(x)) for x in s.split(",")], default=[1000, 3000, 10000, 30000, 100000, 270000])
    ap.add_argument("--threads", type=lambda s: [int(x) for x in s.split(",")], default=[1, 2])
    ap.add_argument("--cpu-path", choices=("yade", "offload"), default="yade",
                    help="the CPU series' path: YADE's engines, or the offload's resident step on the CPU cores (--offload cpu)")
    ap.add_argument("--gpu", action="store_true", help="also a GPU series: each size with --gpu (needs a CUDA device)")
    ap.add_argument("--duration", type=float, default=0.02, help="simulated seconds after settling [s]")
    ap.add_argument("--base-args", default="", help="options added to every run (quoted)")
    ap.add_argument("--jobs", type=int, default=1, help="runs at a time (their timings then share the machine)")
    ap.add_argument("--build", default=os.environ.get("SEGFORCE_BUILD_DIR", os.path.join(SRC, "build")))
    ap.add_argument("--out", default=os.path.join(SRC, "results", "scaling"))
    ap.add_argument("--plan", nargs="?", const="all", choices=("all", "cpu", "gpu"), default=None,
                    help="print the runs (all, or those of one device) as 'tag threads flow options' and stop: for a machine "
                    "that runs the flow scripts but not this driver, e.g. the GPU machine (benchmarks/offload/plan_device.sh); "
                    "their summary.json files, put into --out/runs/<tag>, are then reused")
    a = ap.parse_args(argv)
    import shlex
    extra = shlex.split(a.base_args)
    d = a.duration
    timing = ["--avg-start", "%g" % (d / 4), "--avg-end", "%g" % d, "--sample", "%g" % (d / 8), "--restart-every", "%g" % d]
    cpu_flag = ["--offload", "cpu"] if a.cpu_path == "offload" else []
    devices = [("cpu", j, cpu_flag) for j in a.threads] + ([("gpu", 1, ["--gpu"])] if a.gpu else [])
    runs = []
    for n in a.spheres:
        L, W, H = box_for(a.flow, n, extra)
        for dev, j, flag in devices:
            args = ["--size", "smoke", "--L", "%g" % L, "--W", "%g" % W, "--H", "%g" % H] + timing + flag + extra
            tag = "%s-n%d-%s-j%d" % (a.flow, n, dev + ("-offload" if dev == "cpu" and cpu_flag else ""), j)
            runs.append(dict(n=n, box=(L, W, H), device=dev, threads=j, args=args, out=os.path.join(a.out, "runs", tag)))
    if a.plan:
        for r in runs:
            if a.plan in ("all", r["device"]):
                print(os.path.basename(r["out"]), r["threads"], a.flow, " ".join(shlex.quote(x) for x in r["args"]))
        return
    os.makedirs(a.out, exist_ok=True)
    with concurrent.futures.ThreadPoolExecutor(max_workers=a.jobs) as pool:
        done = list(pool.map(lambda r: ensure_run(a.build, r["out"], a.flow, r["args"], ["-j", str(r["threads"])], a.jobs), runs))
    lines = ["target_spheres,spheres,L,W,H,device,threads,jobs,steps,particle_steps_per_s,wall_per_simulated_s,settling_wall_s,stepping_particle_steps_per_s,machine,status"]
    series, machines = {}, set()
    for r, (s, status) in zip(runs, done):
        if not s:
            lines.append("%d,,%g,%g,%g,%s,%d,%d,,,,,,,\"%s\"" % (r["n"], *r["box"], r["device"], r["threads"], a.jobs, status))
            continue
        run_wall = s["wall_time_s"] - s["settling_wall_time_s"]
        per_sim = run_wall / s["params"]["avg_end"]
        # the step's own rate: the wall after settling less the driver's sampling, checks and checkpoints (summary's cost)
        stepping = s["particles"] * s["steps"] / s["cost"]["stepping_s"] if (s.get("cost") or {}).get("stepping_s") else float("nan")
        lines.append("%d,%d,%g,%g,%g,%s,%d,%d,%d,%.6g,%.6g,%.4g,%.6g,\"%s\",%s" % (r["n"], s["particles"], *r["box"], r["device"], r["threads"], a.jobs,
                                                                        s["steps"], s["particle_steps_per_s"], per_sim, s["settling_wall_time_s"],
                                                                        stepping, machine_of(s, r["device"]), status))
        series.setdefault((r["device"], r["threads"]), []).append((s["particles"], s["particle_steps_per_s"], per_sim, stepping))
        machines.add(machine_of(s, r["device"]))
    with open(os.path.join(a.out, "scaling.csv"), "w") as fh:
        fh.write("\n".join(lines) + "\n")
    import figure
    plt = figure._plt()
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4))
    print("\n%-12s %6s %12s" % ("series", "points", "exponent"))
    for (dev, j), pts in sorted(series.items()):
        pts.sort()
        n, rate, per_sim, stepping = zip(*pts)
        b, sb, a0 = fit_exponent(n, per_sim)
        label = "%s, %d thread%s: wall ~ N^%.2f" % (dev, j, "" if j == 1 else "s", b) + ("" if math.isnan(sb) else " +- %.2f" % sb)
        print("%-12s %6d %8.3f +- %.3f" % ("%s-j%d" % (dev, j), len(n), b, sb))
        ax1.loglog(n, rate, "o-", label="%s, %d thread%s" % (dev, j, "" if j == 1 else "s"))
        ax1.loglog(n, stepping, ":", color=ax1.lines[-1].get_color(),  # one legend entry for the dotted lines
                   label="dotted: the stepping alone (no sampling, checks, checkpoints)" if len(ax1.lines) == 1 else None)
        ax2.loglog(n, per_sim, "o", label=label)
        if len(n) >= 2:
            x = np.geomspace(min(n), max(n), 20)
            ax2.loglog(x, np.exp(a0) * x ** b, "--", lw=1, color=ax2.lines[-1].get_color())
    ax1.set_xlabel("spheres")
    ax1.set_ylabel("particle-steps per second")
    ax2.set_xlabel("spheres")
    ax2.set_ylabel("wall seconds per simulated second")
    for ax in (ax1, ax2):
        ax.legend(fontsize=7)
    fig.suptitle("flow %s, dt = t_c/50, settling left out; cpu = %s\n%s" % (a.flow, "the offload's step on the CPU cores" if cpu_flag else "YADE's engines",
                                                                            "; ".join(sorted(machines - {""})) or "machines: see the runs"), fontsize=8)
    figure.save(fig, os.path.join(a.out, "scaling"))
    print("wrote %s/scaling.csv, .png, .pdf" % a.out)


if __name__ == "__main__":
    main()
