"""Does a run's own standard error (segforce.stats, summary.json's F_l_sem, F_s_sem) match the scatter of F_l, F_s
between seeds? Runs one flow with N seeds (or reuses the runs), then compares, per layer and for the interior mean,
the seed-to-seed standard deviation of F (what a run's SE should estimate) with the root mean square of the runs'
own SEs, and chi^2/(N-1) = sum (F_i - mean)^2 / SE_i^2 / (N-1) (1 +- sqrt(2/(N-1)) if they agree).
Writes sem_vs_seeds.csv and prints the table.

    PYTHONPATH=python:build/python python3 validation/sem_vs_seeds.py --seeds 5 --flow linear-gravity --out results/sem_vs_seeds \\
        -- --size smoke --L 4 --W 3 --H 8 --avg-start 0.02 --avg-end 0.42 --sample 0.002
(options after -- go to the flow script; --jobs runs several seeds at a time)."""
import argparse
import concurrent.futures
import math
import os
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
SRC = os.path.dirname(HERE)
sys.path.insert(0, HERE)
import figure  # noqa: E402


def compare(values, sems):
    """values, sems: per seed (NaN where missing). The seed-to-seed standard deviation comes from every seed with a
    value; the runs' own SEs from those that give one (a run whose series is too short gives none). Returns dict:
    seeds (with a value), with_sem, mean, seed_std (+- its uncertainty as a ratio), rms_sem, ratio = seed_std/rms_sem,
    chi2_per_dof = mean over the runs with an SE of ((F_i - mean)/SE_i)^2 N/(N-1) (1 if they agree)."""
    v, e = np.asarray(values, float), np.asarray(sems, float)
    have = np.isfinite(v)
    withe = have & np.isfinite(e) & (e > 0)
    n, m = int(have.sum()), int(withe.sum())
    out = {"seeds": n, "with_sem": m, "mean": math.nan, "seed_std": math.nan, "rms_sem": math.nan, "ratio": math.nan,
           "ratio_uncertainty": math.nan, "chi2_per_dof": math.nan}
    if n >= 1:
        out["mean"] = float(v[have].mean())
    if n >= 2:
        out["seed_std"] = float(v[have].std(ddof=1))
    if m >= 1:
        out["rms_sem"] = float(np.sqrt((e[withe] ** 2).mean()))
    if n >= 2 and m >= 1:
        out["ratio"] = out["seed_std"] / out["rms_sem"]
        out["ratio_uncertainty"] = out["ratio"] / math.sqrt(2 * (n - 1))  # of a standard deviation from n values
        out["chi2_per_dof"] = float((((v[withe] - out["mean"]) / e[withe]) ** 2).mean() * n / (n - 1))
    return out


def recompute(d, s, r, skip=0):
    """The summary and rows of run d with F, SE and tau recomputed from its series.npz (first skip samples left out)."""
    from segforce import stats
    z = np.load(os.path.join(d, "series.npz"))
    inner = [i for i in range(len(r["z"])) if not r["touches_wall"][i] and np.isfinite(r["F_l"][i])]
    s = dict(s, interior=dict(s["interior"]))
    r = dict(r)
    for sp in ("l", "s"):
        v = z["F_" + sp][:, skip:]
        est = [stats.mean_error(x) for x in v]
        r["F_" + sp] = np.array([e.mean for e in est])
        r["F_%s_sem" % sp] = np.array([e.sem for e in est])
        r["F_%s_tau" % sp] = np.array([e.tau for e in est])
        e = stats.mean_error(stats.profile_mean_series(v, inner))
        nan = lambda x: None if not np.isfinite(x) else x
        s["interior"]["F_" + sp], s["interior"]["F_%s_sem" % sp], s["interior"]["F_%s_tau" % sp] = nan(e.mean), nan(e.sem), nan(e.tau)
    return s, r


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    extra = argv[argv.index("--") + 1:] if "--" in argv else []
    own = argv[:argv.index("--")] if "--" in argv else argv
    ap = argparse.ArgumentParser(prog="validation/sem_vs_seeds.py", description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--first-seed", type=int, default=1)
    ap.add_argument("--flow", default="linear-gravity")
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--from-series", action="store_true", help="recompute every SE from the runs' series.npz with this segforce.stats "
                    "(finished runs keep the SEs of the version that wrote them)")
    ap.add_argument("--skip", type=int, default=0, help="with --from-series: leave out the first SKIP samples of every series")
    ap.add_argument("--build", default=os.environ.get("SEGFORCE_BUILD_DIR", os.path.join(SRC, "build")))
    ap.add_argument("--out", default=os.path.join(SRC, "results", "sem_vs_seeds"))
    a = ap.parse_args(own)
    if a.seeds < 2:
        ap.error("--seeds must be >= 2 to have a scatter")
    size = extra[extra.index("--size") + 1] if "--size" in extra else "paper"
    seeds = list(range(a.first_seed, a.first_seed + a.seeds))
    rest = [x for i, x in enumerate(extra) if x != "--size" and (i == 0 or extra[i - 1] != "--size")]
    with concurrent.futures.ThreadPoolExecutor(max_workers=a.jobs) as pool:
        dirs = list(pool.map(lambda s: figure.ensure_run(a.build, a.out, size, a.flow, rest + ["--seed", str(s)], s, runs_at_once=a.jobs)[0], seeds))
    runs = [figure.load(d) for d in dirs]
    if a.from_series:
        runs = [recompute(d, s, r, a.skip) for d, (s, r) in zip(dirs, runs)]
    lines = ["what,seeds,with_sem,mean,seed_std,rms_sem,ratio,ratio_uncertainty,chi2_per_dof,tau_samples"]
    print("\n%-22s %5s %5s %9s %9s %9s %7s %7s %7s %7s" % ("", "seeds", "w/ SE", "mean", "seed std", "rms SE", "ratio", "+-", "chi2/dof", "tau"))
    for sp in ("l", "s"):
        items = [("interior F_%s" % sp, [s["interior"].get("F_" + sp) for s, _ in runs], [s["interior"].get("F_%s_sem" % sp) for s, _ in runs],
                  [s["interior"].get("F_%s_tau" % sp) for s, _ in runs])]
        n_layers = min(len(r["z"]) for _, r in runs)
        for l in range(n_layers):
            items.append(("layer %d F_%s" % (l, sp), [r["F_" + sp][l] for _, r in runs], [r["F_%s_sem" % sp][l] for _, r in runs],
                          [r["F_%s_tau" % sp][l] for _, r in runs]))
        for label, v, e, tau in items:
            c = compare([np.nan if x is None else x for x in v], [np.nan if x is None else x for x in e])
            t = np.nanmean([np.nan if x is None else x for x in tau]) if any(x is not None and np.isfinite(x) for x in tau) else math.nan
            print("%-22s %5d %5d %9.4f %9.4f %9.4f %7.2f %7.2f %7.2f %7.2g"
                  % (label, c["seeds"], c["with_sem"], c["mean"], c["seed_std"], c["rms_sem"], c["ratio"], c["ratio_uncertainty"], c["chi2_per_dof"], t))
            lines.append("%s,%d,%d,%.6g,%.6g,%.6g,%.4g,%.4g,%.4g,%.4g" % (label, c["seeds"], c["with_sem"], c["mean"], c["seed_std"], c["rms_sem"],
                                                                    c["ratio"], c["ratio_uncertainty"], c["chi2_per_dof"], t))
    os.makedirs(a.out, exist_ok=True)
    with open(os.path.join(a.out, "sem_vs_seeds.csv"), "w") as f:
        f.write("\n".join(lines) + "\n")
    print("seed std: the scatter of F between seeds (all seeds); rms SE: the runs' own standard errors (those that give one);\n"
          "ratio 1 +- its uncertainty (from the number of seeds) if the SE is right; tau: mean correlation time [samples]")
    print("wrote %s" % os.path.join(a.out, "sem_vs_seeds.csv"))


if __name__ == "__main__":
    main()
