"""What accuracy costs: flow (a) at smoke size, measured, for the time step and the length of the averaging window.

For each setting two seeds run; the statistical error of the interior-mean F_l is estimated from their difference
(|F1 - F2|/sqrt(2) estimates one run's standard error), the time-step error from the difference to the finest time
step. Writes accuracy_cost.csv, accuracy_cost.png/.pdf (error against wall time) and prints the table.

    PYTHONPATH=python:build/python python3 validation/accuracy_cost.py [--jobs 2] [--out results/accuracy_cost]"""
import argparse
import os
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
SRC = os.path.dirname(HERE)
sys.path.insert(0, HERE)
import figure  # noqa: E402

TC = 1.5e-4
BASE = ["--size", "smoke", "--restart-every", "1e9"]
SETTINGS = [("dt = tc/20", ["--dt", "%.3g" % (TC / 20), "--avg-end", "0.15"]),
            ("dt = tc/50", ["--dt", "%.3g" % (TC / 50), "--avg-end", "0.15"]),
            ("dt = tc/100", ["--dt", "%.3g" % (TC / 100), "--avg-end", "0.15"]),
            ("window 0.05 s", ["--avg-end", "0.10"]),
            ("window 0.2 s", ["--avg-end", "0.25"]),
            ("window 0.4 s", ["--avg-end", "0.45"])]


def main(argv=None):
    ap = argparse.ArgumentParser(prog="validation/accuracy_cost.py")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--build", default=os.environ.get("SEGFORCE_BUILD_DIR", os.path.join(SRC, "build")))
    ap.add_argument("--out", default=os.path.join(SRC, "results", "accuracy_cost"))
    a = ap.parse_args(argv)
    os.makedirs(a.out, exist_ok=True)
    import concurrent.futures
    jobs = [(label, extra, seed) for label, extra in SETTINGS for seed in (1, 2)]
    with concurrent.futures.ThreadPoolExecutor(max_workers=a.jobs) as pool:
        dirs = list(pool.map(lambda j: figure.ensure_run(a.build, a.out, "smoke", "linear-gravity", BASE + j[1] + ["--seed", str(j[2])], j[2])[0], jobs))
    res = {}
    for (label, extra, seed), d in zip(jobs, dirs):
        s, r = figure.load(d)
        res.setdefault(label, []).append((s["interior"]["F_l"], s["interior"]["F_s"], s["wall_time_s"], s["particle_steps_per_s"], s["interior"]["imposed_F_l"]))
    ref = np.mean([x[0] for x in res["dt = tc/100"]])
    lines = ["setting,F_l_seed1,F_l_seed2,F_l_mean,statistical_error,dt_error_vs_finest,wall_time_s_per_run,particle_steps_per_s,model_imposed_F_l"]
    print("\n%-14s %9s %9s %9s %11s %11s %10s" % ("setting", "F_l s1", "F_l s2", "mean", "stat. err", "vs tc/100", "wall [s]"))
    table = []
    for label, _ in SETTINGS:
        v = res[label]
        f1, f2 = v[0][0], v[1][0]
        stat = abs(f1 - f2) / np.sqrt(2)
        wall = np.mean([x[2] for x in v])
        dterr = abs(0.5 * (f1 + f2) - ref) if label.startswith("dt") else float("nan")
        table.append((label, stat, dterr, wall))
        print("%-14s %9.4f %9.4f %9.4f %11.4f %11.4f %10.1f" % (label, f1, f2, 0.5 * (f1 + f2), stat, dterr, wall))
        lines.append("%s,%.6f,%.6f,%.6f,%.6f,%.6f,%.2f,%.4g,%.6f" % (label, f1, f2, 0.5 * (f1 + f2), stat, dterr, wall, np.mean([x[3] for x in v]), v[0][4]))
    with open(os.path.join(a.out, "accuracy_cost.csv"), "w") as f:
        f.write("\n".join(lines) + "\n")
    plt = figure._plt()
    fig, ax = plt.subplots(figsize=(5.5, 4))
    for label, stat, dterr, wall in table:
        ax.loglog(wall, max(stat, 1e-4), "o", color="tab:blue" if label.startswith("window") else "tab:orange")
        ax.annotate(label, (wall, max(stat, 1e-4)), fontsize=7, xytext=(3, 3), textcoords="offset points")
    ax.set_xlabel("wall time per run [s] (2 cores shared by %d jobs)" % a.jobs)
    ax.set_ylabel(r"statistical error of interior $\hat F_l$")
    ax.set_title("flow (a), smoke box: accuracy against cost", fontsize=9)
    figure.save(fig, os.path.join(a.out, "accuracy_cost"))
    print("wrote %s/accuracy_cost.csv, .png, .pdf" % a.out)


if __name__ == "__main__":
    main()
