"""The CPU paths side by side on the same beds, in one sitting: segforce's offload taking the whole step on the CPU
cores (OffloadEngine(device='cpu', integrate=True): the flow scripts' --offload cpu), plain YADE (its collider,
InteractionLoop and NewtonIntegrator) and LAMMPS (Debian's lmp, pair gran/hooke/history, MPI ranks = threads).

    python3 benchmarks/cpu/bench_cpu.py BED.bin [BED.bin ...] [--threads 1,2] [--rounds 3] [--out DIR]

Beds: written by offload_bench --beds (R = 3 mixtures between rough walls, the top one at U). Each code runs each bed
with each thread count `rounds` times, alternating; prints the median particle-steps/s and the ratio to LAMMPS, and
keeps every raw output in DIR (default benchmarks/cpu/runs/<date>)."""
import argparse
import json
import math
import os
import re
import statistics
import shutil
import subprocess
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
BUILD = os.environ.get("SEGFORCE_BUILD_DIR", os.path.join(ROOT, "build"))
TC, EN, MU, RHO, DT = 1.5e-4, 0.9, 0.5, 1000.0, 3e-6
sys.path.insert(0, os.path.join(ROOT, "python"))
from segforce.offload import load_bed  # noqa: E402 - after the path it needs


def lammps_data(bed, path):
    """The bed as a LAMMPS data file (atom_style sphere: id type diameter density x y z); types 1 free, 2 bottom wall,
    3 top wall. Returns the stiffnesses for the input: LAMMPS's hooke law has one kn, taken for two small spheres
    (the pairs that dominate an R = 3 bed), kn = m_eff (pi^2 + ln^2 e)/tc^2, gamma_n = -2 ln(e)/tc, kt = 2/7 kn."""
    L, x, y, z, r, kind = load_bed(bed)
    lo, hi = (z - r).min() - 1e-3, (z + r).max() + 1e-3
    with open(path, "w") as f:
        f.write("segforce benchmarks/cpu bed %s\n\n%d atoms\n3 atom types\n\n" % (os.path.basename(bed), len(r)))
        f.write("0 %.17g xlo xhi\n0 %.17g ylo yhi\n%.17g %.17g zlo zhi\n\nAtoms # sphere\n\n" % (L[0], L[1], lo, hi))
        for i in range(len(r)):
            f.write("%d %d %.17g %.17g %.17g %.17g %.17g\n" % (i + 1, kind[i] + 1, 2 * r[i], RHO, x[i] % L[0], y[i] % L[1], z[i]))
    m_small = RHO * 4 / 3 * math.pi * np.percentile(r[kind == 0], 25) ** 3
    ln = math.log(EN)
    kn = m_small / 2 * (math.pi ** 2 + ln ** 2) / TC ** 2
    gn = -2 * ln / TC
    return {"kn": kn, "kt": 2 / 7 * kn, "gn": gn, "gt": 2 / 7 * gn, "skin": float(r.min()), "n": len(r)}


def run_lammps(data, coeffs, threads, steps, log):
    cmd = ["mpirun", "--allow-run-as-root", "--oversubscribe", "-np", str(threads), "lmp", "-in", os.path.join(HERE, "lammps.in"), "-log", "none",
           "-var", "data", data, "-var", "steps", str(steps), "-var", "warm", "200", "-var", "U", "10"]
    for k in ("kn", "kt", "gn", "gt", "skin"):
        cmd += ["-var", k, "%.17g" % coeffs[k]]
    r = subprocess.run(cmd, capture_output=True, text=True, env=dict(os.environ, OMP_NUM_THREADS="1"))
    with open(log, "w") as f:
        f.write(" ".join(cmd) + "\n" + r.stdout + r.stderr)
    loops = re.findall(r"Loop time of ([0-9.eE+-]+) on (\d+) procs for (\d+) steps with (\d+) atoms", r.stdout)
    if r.returncode != 0 or len(loops) < 2:
        raise RuntimeError("lmp failed, see " + log)
    t, _, s, n = loops[-1]
    return int(n) * int(s) / float(t)


def run_yade(bed, mode, threads, out, log):
    cmd = [os.path.join(BUILD, "yade-segforce"), "-j%d" % threads, "-n", "-x", os.path.join(ROOT, "benchmarks", "offload", "bench_yade.py"), bed, out,
           "--modes", mode, "--device", "cpu"]
    cmd += ["--substeps", "1000", "--iterations", "2"] if mode == "resident" else ["--plain-steps", "30"]
    r = subprocess.run(cmd, capture_output=True, text=True, env=dict(os.environ, OMP_NUM_THREADS=str(threads)))
    with open(log, "w") as f:
        f.write(" ".join(cmd) + "\n" + r.stdout + r.stderr)
    if r.returncode != 0:
        raise RuntimeError("bench_yade failed, see " + log)
    with open(out) as f:
        return json.load(f)["modes"][mode]["particle_steps_per_s"]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("beds", nargs="+")
    ap.add_argument("--threads", default="1,2")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--codes", default="offload,lammps,plain")
    ap.add_argument("--lammps-steps", type=int, default=2000)
    ap.add_argument("--out", default=os.path.join(HERE, "runs", time.strftime("%Y%m%d-%H%M")))
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    threads = [int(t) for t in a.threads.split(",")]
    codes = a.codes.split(",")
    rates = {}
    inputs = tempfile.mkdtemp(prefix="segforce-lammps-")  # the beds converted for LAMMPS: made again from the beds, not output
    for bed in a.beds:
        tag = os.path.splitext(os.path.basename(bed))[0]
        data = os.path.join(inputs, tag + ".data")
        coeffs = lammps_data(bed, data)
        for rnd in range(a.rounds):
            for t in threads:
                for code in codes:
                    base = os.path.join(a.out, "%s-%s-j%d-r%d" % (tag, code, t, rnd))
                    if code == "lammps":
                        v = run_lammps(data, coeffs, t, a.lammps_steps, base + ".log")
                    else:
                        v = run_yade(bed, "resident" if code == "offload" else "plain", t, base + ".json", base + ".log")
                    rates.setdefault((tag, coeffs["n"], code, t), []).append(v)
                    print("%s %d spheres, %s, %d thread(s), round %d: %.3g M particle-steps/s" % (tag, coeffs["n"], code, t, rnd + 1, v / 1e6), flush=True)
    shutil.rmtree(inputs)
    rows = ["| spheres | threads | " + " | ".join(codes) + " | offload / LAMMPS |", "|---" * (3 + len(codes)) + "|"]
    table = {}
    for (tag, n, code, t), v in rates.items():
        table.setdefault((n, t), {})[code] = statistics.median(v)
    for (n, t), d in sorted(table.items()):
        ratio = d.get("offload", math.nan) / d.get("lammps", math.nan) if "lammps" in d else math.nan
        rows.append("| %d | %d | " % (n, t) + " | ".join("%.3g" % (d[c] / 1e6) if c in d else "-" for c in codes) + " | %.2f |" % ratio)
    text = "M particle-steps/s, median of %d rounds (%s)\n\n" % (a.rounds, time.strftime("%Y-%m-%d %H:%M")) + "\n".join(rows) + "\n"
    print(text)
    with open(os.path.join(a.out, "table.md"), "w") as f:
        f.write(text)
    with open(os.path.join(a.out, "rates.json"), "w") as f:
        json.dump([{"bed": k[0], "spheres": k[1], "code": k[2], "threads": k[3], "particle_steps_per_s": v} for k, v in rates.items()], f, indent=1)


if __name__ == "__main__":
    main()
