"""The nightly validation: the figures that fit the night's budget, the paper's claims checked on them
(validation/checks.py), drift against the history (validation/drift.py), the hard cases at reduced size
(tests/hard/test_hard.py: extreme parameters that must stay numerically stable), and a report (validation/report.py).

    python3 validation/nightly.py [--size reduced] [--figures fig3,fig8] [--budget-hours 2 --cores 2]
                                  [--ref-run-minutes 10] [--offload cpu|cuda] [--out DIR] [--history FILE] [--dry-run]

(PYTHONPATH=python:build/python). The night passes when every required check passes, no metric drifted, every
figure could be made and every hard case passed; it exits 1 otherwise (2 for bad options). It does not pass or fail on the sum rule, an identity
of the restoring force's bookkeeping. Writes into --out (default results/nightly/<date>): report.html (self-contained),
report.json, the figures and their runs; appends the night to --history (default validation/reports/history.jsonl).

The plan. Without --figures, figures are taken in PRIORITY order while the runs they add fit the budget: each run's
cost is its particle-steps relative to one reduced run of flow (a), which takes --ref-run-minutes on one worker (a core,
or the GPU with --gpu), or what the run took the last time it was made on cores free of other work (the history knows; a run's legs.jsonl
says what its wall time was measured beside, and minutes measured beside other work are kept apart); runs are packed onto --cores
workers, costliest first. At reduced size on 2 cores in 2 hours with the fast path (--offload cpu: the offload's
resident step on the CPU, 10 min a reference run) the night
covers figures 1, 2, 3, 5, 6, 7, 8 (about 1.5 h); figure 4 (R = 3: 3x the particles) is left to a weekly run
(--figures fig4). With YADE's engines (no --offload, --ref-run-minutes 60) the night covers figures 7 and 8. A
paper-size night on a GPU machine: --size paper --offload cuda (= --gpu) --cores 1 --ref-run-minutes 0.075 --budget-hours 4 (every figure, ~3 h on one H100).
--dry-run prints the plan and its estimate and stops.
"""
import argparse
import concurrent.futures
import datetime
import json
import os
import platform
import shutil
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
SRC = os.path.dirname(HERE)
sys.path.insert(0, HERE)
import checks  # noqa: E402
import drift  # noqa: E402
import figure  # noqa: E402
import report  # noqa: E402
from segforce import results as res  # noqa: E402

sys.path.insert(0, os.path.join(SRC, "tests", "hard"))
import test_hard as hard  # noqa: E402  (the hard cases: one list for CI's smoke suite and the night)

# What a night covers first: the controlled flows (the paper's main claims), the natural flows, then concentration,
# depth-varying c_l, figure 1, and R = 3 (costliest). Figures 2 and 7 cost nothing once 3 and 8 are there.
PRIORITY = ["fig3", "fig2", "fig8", "fig7", "fig6", "fig5", "fig1", "fig4"]
MARGIN = 0.9  # plan to 90 % of the budget: settling, figures and report take the rest
DEFAULT_HISTORY = os.path.join(HERE, "reports", "history.jsonl")


def git_commit():
    try:
        c = subprocess.run(["git", "-C", SRC, "rev-parse", "HEAD"], capture_output=True, text=True, check=True).stdout.strip()
        dirty = bool(subprocess.run(["git", "-C", SRC, "status", "--porcelain", "--untracked-files=no"], capture_output=True, text=True).stdout.strip())
        return c, dirty
    except (OSError, subprocess.CalledProcessError):
        return "unknown", False


def versions(figs):
    import matplotlib
    import numpy
    v = {"python": platform.python_version(), "numpy": numpy.__version__, "matplotlib": matplotlib.__version__}
    for m in figs:  # what the runs themselves recorded (segforce, YADE, YADE's Python)
        for r in m.get("runs", []):
            for k, x in (r.get("versions") or {}).items():
                v.setdefault("run " + k, x)
    return v


def measured_minutes(history, size, offload):
    """{run label: wall minutes} of the last night of this size and path (None: YADE's engines; 'cpu', 'cuda': the
    offload) that had each run, measured on cores free of other work. Nights before 2026-12-18 kept no such record
    (their minutes include runs made beside test suites, 5-10x slow) and are not used. Older entries have only "gpu":
    True meant the offload on CUDA."""
    out = {}
    for e in history:
        path = e.get("offload", "cuda" if e.get("gpu") else None)
        if e.get("size") == size and path == offload and "run_minutes_beside_other_work" in e:
            out.update({k: v for k, v in (e.get("run_minutes") or {}).items() if isinstance(v, (int, float)) and v > 0})
    return out


def makespan(costs, workers):
    """Longest-processing-time packing of run costs onto workers: the time the last one finishes."""
    load = [0.0] * max(1, workers)
    for c in sorted(costs, reverse=True):
        i = load.index(min(load))
        load[i] += c
    return max(load)


def hard_size(size, offload):
    """The size the night's hard cases run at: reduced (on a paper-size night too: their point is the numerics of
    extreme parameters, not the box), but smoke on a smoke night and on YADE's engines, where the reduced cases
    would take 2.4 h of the night's 2 (CI's tiny boxes, ~5 min of one core)."""
    return "reduced" if size != "smoke" and offload else "smoke"


def hard_label(case):
    return "hard/" + case


def plan(size, figures, budget_h, cores, ref_minutes, known, hard_cases=(), offload=None):
    """(figures, {run label: minutes}, estimated wall minutes). figures None: PRIORITY within what the budget leaves
    after the hard cases (which always run, after the figures' runs)."""
    ref = figure.estimated_cost("reduced", "linear-gravity", [])
    minutes = lambda f, e: known.get(figure.label_of(f, e)) or ref_minutes * figure.estimated_cost(size, f, e) / ref
    hard_runs = {}
    for case in hard_cases:
        flow, args = hard.case_args(case, hard_size(size, offload), offload)
        hard_runs[hard_label(case)] = known.get(hard_label(case)) or ref_minutes * figure.particle_steps(flow, args) / ref
    hard_minutes = makespan(hard_runs.values(), cores) if hard_runs else 0.0

    def runs_of(figs):
        return {figure.label_of(f, e): minutes(f, e) for fig in figs for f, e in figure.runs_of(fig)}

    if figures is None:
        figures = []
        for fig in PRIORITY:
            trial = runs_of(figures + [fig])
            if makespan(trial.values(), cores) + hard_minutes <= MARGIN * 60 * budget_h:
                figures.append(fig)
    runs = runs_of(figures)
    return figures, dict(runs, **hard_runs), makespan(runs.values(), cores) + hard_minutes


def run_hard_cases(cases, size, offload, build, out, workers):
    """Run the hard cases (tests/hard/test_hard.py: each a run that must stay finite, shallow and bounded, and its
    own outcome) at hard_size(size, offload) on the night's path, `workers` at a time, into out/<case> (fresh each night:
    they test tonight's build). One row per case: passed, wall seconds, the run's spheres, deepest and mean contact,
    unreliable layers, and the end of the test's output when it failed."""
    env = dict(os.environ, SEGFORCE_HARD_SIZE=hard_size(size, offload), SEGFORCE_HARD_OFFLOAD=offload or "", SEGFORCE_HARD_OUT=out,
               SEGFORCE_BUILD_DIR=build, SEGFORCE_SOURCE_DIR=SRC)

    def one(case):
        shutil.rmtree(os.path.join(out, case), ignore_errors=True)
        leg = figure.leg_now(workers)
        t0 = time.time()
        r = subprocess.run([sys.executable, hard.__file__, case], capture_output=True, text=True, env=env)
        row = {"case": case, "what": hard.CASES[case][2], "passed": r.returncode == 0, "seconds": round(time.time() - t0, 1),
               "dir": os.path.join(out, case), "load_1min": leg["load_1min"], "beside_other_work": figure.beside_other_work([leg])}
        try:
            with open(os.path.join(out, case, "summary.json")) as f:
                s = json.load(f)
            c = s["checks"]
            row.update(particles=s["particles"], wall_time_s=s["wall_time_s"], max_overlap_over_d_s=c["max_overlap_over_d_s"],
                       p99_overlap_over_d_s=c["p99_overlap_over_d_s"], mean_overlap_over_d_s=c["mean_overlap_over_d_s"], unreliable_layers=len(s["unreliable_layers"]), layers=len(s["layers"]))
        except (OSError, ValueError, KeyError):
            pass
        if not row["passed"]:
            row["output"] = (r.stdout + r.stderr)[-3000:]
        print("  hard case %-10s %s (%.0f s)" % (case, "pass" if row["passed"] else "FAIL", row["seconds"]), flush=True)
        return row

    os.makedirs(out, exist_ok=True)
    with concurrent.futures.ThreadPoolExecutor(max(1, workers)) as pool:
        return list(pool.map(one, cases))


def main(argv=None):
    ap = argparse.ArgumentParser(prog="validation/nightly.py", description=" ".join(__doc__.split("\n\n")[0].split()))
    ap.add_argument("--size", choices=("smoke", "reduced", "paper"), default="reduced")
    ap.add_argument("--figures", help="comma-separated figures (fig1..fig8) instead of the budget's choice")
    ap.add_argument("--budget-hours", type=float, default=2.0)
    ap.add_argument("--cores", type=int, default=2, help="workers: runs at the same time (each on one core, or one GPU)")
    ap.add_argument("--ref-run-minutes", type=float, default=10.0,
                    help="minutes a reduced run of flow (a) takes on one worker (10: the fast path; 60: plain YADE on one core)")
    figure.add_offload_options(ap)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--hard-cases", default="all",
                    help="the hard cases run after the figures (tests/hard/test_hard.py; at reduced size on a reduced or paper night with "
                         "--offload, else at smoke size): all (default), none, or a comma-separated list")
    ap.add_argument("--build", default=os.environ.get("SEGFORCE_BUILD_DIR", os.path.join(SRC, "build")))
    ap.add_argument("--out", default=None, help="default results/nightly/<date>-<size>")
    ap.add_argument("--runs", help="where the runs live (default OUT/runs; point several nights at one to reuse finished runs)")
    ap.add_argument("--history", default=os.environ.get("SEGFORCE_HISTORY", DEFAULT_HISTORY))
    ap.add_argument("--accept-drift", action="store_true", help="tonight's numbers become the reference (after a deliberate change)")
    ap.add_argument("--dry-run", action="store_true", help="print the plan and its estimate, run nothing")
    a = ap.parse_args(argv)
    if a.figures:
        figs = [f.strip() for f in a.figures.split(",") if f.strip()]
        bad = [f for f in figs if f not in figure.FIGURES]
        if bad:
            ap.error("unknown figure(s) %s; the figures are %s" % (", ".join(bad), ", ".join(figure.FIGURES)))
    else:
        figs = None
    if a.hard_cases in ("all", "none"):
        hard_cases = list(hard.CASES) if a.hard_cases == "all" else []
    else:
        hard_cases = [c.strip() for c in a.hard_cases.split(",") if c.strip()]
        bad = [c for c in hard_cases if c not in hard.CASES]
        if bad:
            ap.error("unknown hard case(s) %s; the cases are %s (or all, none)" % (", ".join(bad), ", ".join(hard.CASES)))
    if a.budget_hours <= 0 or a.cores < 1 or a.ref_run_minutes <= 0:
        ap.error("--budget-hours and --ref-run-minutes must be > 0 and --cores >= 1")
    offload = figure.offload_of(a)
    history = drift.load(a.history)
    figs, run_minutes, estimate = plan(a.size, figs, a.budget_hours, a.cores, a.ref_run_minutes, measured_minutes(history, a.size, offload),
                                       hard_cases, offload)
    print("nightly plan, %s size: %s, %d hard case(s); %d runs, estimated %.0f min on %d worker(s) (budget %.1f h)"
          % (a.size, ", ".join(figs) or "nothing fits", len(hard_cases), len(run_minutes), estimate, a.cores, a.budget_hours))
    for lab, m in sorted(run_minutes.items(), key=lambda kv: -kv[1]):
        print("  %-45s %6.1f min" % (lab, m))
    if a.dry_run:
        return 0
    if not os.access(os.path.join(a.build, "yade-segforce"), os.X_OK):
        ap.error("no launcher %s: build the project or pass --build" % os.path.join(a.build, "yade-segforce"))
    stamp = datetime.datetime.now()
    out = os.path.abspath(a.out or os.path.join(SRC, "results", "nightly", "%s-%s" % (stamp.strftime("%Y-%m-%d"), a.size)))
    root = os.path.abspath(a.runs or out)
    os.makedirs(out, exist_ok=True)

    t0 = time.time()
    needed = [run for f in figs for run in figure.runs_of(f)]
    info = figure.ensure_runs(needed, a.size, a.cores, a.build, root, a.seed, offload)
    t_runs = time.time() - t0
    hard_rows = run_hard_cases(hard_cases, a.size, offload, a.build, os.path.join(out, "hard"), a.cores) if hard_cases else []
    t_hard = time.time() - t0 - t_runs
    made, failures = [], []
    for h in hard_rows:
        if not h["passed"]:
            failures.append("hard case %s (%s) failed at %s size: see its row's output and %s" % (h["case"], h["what"], hard_size(a.size, offload), h["dir"]))
    if not figs:  # a night that checks nothing must not pass
        failures.append("no figure fits the budget (%.1f h on %d workers at %g min a reference run)" % (a.budget_hours, a.cores, a.ref_run_minutes))
    for fig in figs:
        try:
            m = figure.make(fig, a.size, info, os.path.join(out, "figures"))
        except Exception as e:  # noqa: BLE001 - a figure that cannot be made fails the night, the others are still made
            m = {"figure": fig, "paper_figure": checks.PAPER_FIGURE[fig], "size": a.size, "passed": False, "error": "%s: %s" % (type(e).__name__, e),
                 "checks": [], "runs": []}
        made.append(m)
        if m.get("error"):
            failures.append("%s could not be made: %s" % (fig, m["error"][:300]))
        for c in m.get("checks", []):
            if c["required"] and c["status"] == "fail":
                failures.append("%s: %s = %s (threshold %s; paper %s)" % (c["id"], c["claim"], report.fmt(c["value"]).replace("&plusmn;", "+-"),
                                                                           c["threshold"], c["paper"]))
    # tonight's metrics: every run once (runs are shared by figures), and the checks' values that carry an error
    metrics, run_rows = {}, {}
    for m in made:
        for r in m.get("runs", []):
            run_rows.setdefault(r["run"], dict(r, metrics=None))
            for k, v in r["metrics"].items():
                metrics["%s/%s" % (r["run"], k)] = list(v)
        for c in m.get("checks", []):
            if isinstance(c["value"], (int, float)) and isinstance(c.get("error"), (int, float)):
                metrics["check/" + c["id"]] = [c["value"], c["error"]]
    metrics = res.clean(metrics)
    found = drift.compare(history, metrics, a.size)
    for d in drift.drifted(found):
        failures.append("drift: %s = %.4g +- %.2g, the last %d nights %.4g +- %.2g (%.1f sigma > %g)" % (
            d["metric"], d["value"], d["error"], d["nights"], d["reference"], d["reference_error"], d["sigmas"], drift.Z))
    passed = not failures
    commit, dirty = git_commit()
    figs_ok = all(m.get("passed") for m in made)
    # the runs' own wall times; only those measured on cores free of other work plan later nights (a run made beside a
    # test suite took 5-10x longer), the others are kept apart
    beside = {lab: figure.beside_other_work(figure.run_conditions(info[lab]["dir"])) for lab in info}
    timed = {lab: r["wall_time_s"] / 60 for lab, r in run_rows.items() if r.get("wall_time_s")}
    minutes = {lab: m for lab, m in timed.items() if beside.get(lab) is False}
    minutes_beside = {lab: m for lab, m in timed.items() if beside.get(lab) is not False}
    for h in hard_rows:  # a failed one may have stopped early: no measure of its cost
        if h["passed"]:
            (minutes_beside if h["beside_other_work"] else minutes)[hard_label(h["case"])] = h["seconds"] / 60
    rep = {
        "passed": passed, "date": stamp.isoformat(timespec="seconds"), "commit": commit, "dirty": dirty, "size": a.size,
        "machine": res.machine(), "versions": versions(made),
        "plan": {"figures": figs, "estimated_minutes": round(estimate, 1), "budget_hours": a.budget_hours, "workers": a.cores,
                 "ref_run_minutes": a.ref_run_minutes, "offload": offload, "runs_dir": root, "history": a.history},
        "times": {"runs_s": round(t_runs, 1), "hard_cases_s": round(t_hard, 1), "total_s": round(time.time() - t0, 1)},
        "figures": made, "drift": found, "failures": failures,
        "hard_cases": {"size": hard_size(a.size, offload), "offload": offload, "cases": hard_rows},
        "runs": [{"run": lab, "status": info[lab]["status"], "dir": info[lab]["dir"], "error": info[lab]["error"],
                  "particles": run_rows.get(lab, {}).get("particles"), "samples": run_rows.get(lab, {}).get("samples"),
                  "wall_time_s": run_rows.get(lab, {}).get("wall_time_s"), "beside_other_work": beside[lab]} for lab in sorted(info)],
    }
    rep = res.clean(rep)
    report.write_json(os.path.join(out, "report.json"), rep)
    report.write_html(os.path.join(out, "report.html"), rep)
    drift.append(a.history, {"date": rep["date"], "commit": commit, "dirty": dirty, "machine": rep["machine"], "size": a.size, "gpu": offload == "cuda", "offload": offload,
                             "figures": figs, "passed": passed, "checks_passed": figs_ok, "hard_cases_passed": all(h["passed"] for h in hard_rows) if hard_rows else None, "drift_ok": not drift.drifted(found), "accepted": a.accept_drift,
                             "metrics": metrics, "run_minutes": res.clean(minutes), "run_minutes_beside_other_work": res.clean(minutes_beside), "report": os.path.join(out, "report.html")})
    print("nightly: %s, report in %s" % ("PASS" if passed else "FAIL", os.path.join(out, "report.html")))
    for f in failures:
        print("  " + f)
    return 0 if passed else 1


if __name__ == "__main__":
    sys.exit(main())
