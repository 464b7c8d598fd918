#!/usr/bin/env python3
"""Throughput of the segregation-force model through its Python API (segforce.model): mixture_force and
intruder_force on 10^5 .. 10^7 points of realistic random input, best of --repeat runs, wall-clock seconds
including the Python-side validation, broadcasting and allocation. Prints a table; the target is the mixture
model over 10^7 points in under 1 s.

    /usr/bin/python3 benchmarks/model_throughput.py [--sizes 1e5 1e6 1e7] [--repeat 3]
"""

import argparse
import os
import platform
import sys
import time

import numpy as np

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
try:
    import segforce.model as model
except ImportError:  # run from a source tree built into build/
    sys.path[:0] = [os.path.join(REPO, "python"), os.path.join(REPO, "build", "python")]
    import segforce.model as model

RHO = 1000.0


def inputs(n, rng):
    """Per-point flow fields of a gravity-driven bed (R = 2) and the matching intruder forces."""
    p = rng.uniform(100.0, 5000.0, n)  # Pa
    gdot = rng.uniform(1.0, 300.0, n)  # 1/s
    dgdz = rng.uniform(-2e3, 2e3, n)  # 1/(m s)
    dpdz = -RHO * 0.55 * model.G0 * rng.uniform(0.5, 1.0, n)  # Pa/m
    cl = rng.uniform(0.0, 1.0, n)
    Fl0 = rng.uniform(-1.0, 3.0, n)
    Fs0 = rng.uniform(-2.0, 1.0, n)
    return dict(p=p, gdot=gdot, dgdz=dgdz, dpdz=dpdz, cl=cl, Fl0=Fl0, Fs0=Fs0)


def best_time(fn, repeat):
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", type=float, nargs="+", default=[1e5, 1e6, 1e7])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)

    rng = np.random.default_rng(0)
    print(f"# segforce.model throughput on {platform.machine()} ({os.cpu_count()} CPUs), numpy {np.__version__}, "
          f"best of {args.repeat}")
    print(f"{'function':<16} {'points':>10} {'seconds':>10} {'points/s':>12}")
    results = {}
    for n in (int(s) for s in args.sizes):
        x = inputs(n, rng)
        cases = {
            "mixture_force": lambda: model.mixture_force(x["Fl0"], x["Fs0"], x["cl"], 1.0),
            "intruder_force": lambda: model.intruder_force(2.0, x["dpdz"], x["p"], x["gdot"], x["dgdz"], RHO),
        }
        for name, fn in cases.items():
            t = best_time(fn, args.repeat)
            results[name, n] = t
            print(f"{name:<16} {n:>10d} {t:>10.4f} {n / t:>12.3e}")
        del x
    big = max(int(s) for s in args.sizes)
    if big >= 10**7:
        t = results["mixture_force", big]
        print(f"# mixture_force over {big:.0e} points: {t:.3f} s ({'under' if t < 1 else 'OVER'} the 1 s target)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
