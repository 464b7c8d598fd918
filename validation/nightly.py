"""The nightly validation suite at reduced size: the physics test group (ctest -L reduced) and the figures whose
flows fit a night on 2 cores (1, 2, 3, 7, 8; --all adds 4, 5, 6), then a pass/fail report with the plots.

    python3 validation/nightly.py [--jobs 2] [--all] [--out results/nightly/<date>]
                                  [--size smoke] [--reduced-runs DIR --reuse]

(PYTHONPATH=python:build/python). Writes report.md and report.html; exits 1 if anything failed. --size smoke makes
the figures at smoke size (minutes: a check of the suite itself, not of the physics); --reduced-runs DIR --reuse
re-checks finished physics runs in DIR (as SEGFORCE_REDUCED_REUSE=1) instead of running them again."""
import argparse
import datetime
import html
import json
import os
import re
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
SRC = os.path.dirname(HERE)
sys.path.insert(0, HERE)
import figure  # noqa: E402

NIGHT = ["fig1", "fig2", "fig3", "fig7", "fig8"]
MORE = ["fig4", "fig5", "fig6"]


def physics_group(build, jobs, out, runs, reuse):
    t0 = time.time()
    env = dict(os.environ, SEGFORCE_REDUCED_OUT=runs, SEGFORCE_REDUCED_REUSE="1" if reuse else "0")
    r = subprocess.run(["ctest", "--test-dir", build, "-L", "reduced", "-j", str(jobs), "--output-on-failure"], capture_output=True, text=True, env=env)
    with open(os.path.join(out, "ctest-reduced.log"), "w") as f:
        f.write(r.stdout + r.stderr)
    tests = re.findall(r"Test\s+#\d+: (\S+) \.+\s*(\*\*\*Failed|Passed|\*\*\*Timeout|Failed)", r.stdout)
    return [(name, status.strip("*") == "Passed") for name, status in tests], time.time() - t0


def main(argv=None):
    ap = argparse.ArgumentParser(prog="validation/nightly.py")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--all", action="store_true", help="also figures 4-6 (R = 3, c_l = 0.2/0.8, depth-varying c_l)")
    ap.add_argument("--build", default=os.environ.get("SEGFORCE_BUILD_DIR", os.path.join(SRC, "build")))
    ap.add_argument("--out", default=os.path.join(SRC, "results", "nightly", datetime.date.today().isoformat()))
    ap.add_argument("--size", choices=["reduced", "smoke"], default="reduced", help="size of the figures' runs")
    ap.add_argument("--reduced-runs", help="where the physics group's runs live (default OUT/reduced-tests)")
    ap.add_argument("--reuse", action="store_true", help="re-check finished physics runs instead of running them again")
    a = ap.parse_args(argv)
    a.out = os.path.abspath(a.out)  # ctest runs the tests in its own directories
    runs = os.path.abspath(a.reduced_runs or os.path.join(a.out, "reduced-tests"))
    os.makedirs(runs, exist_ok=True)
    os.makedirs(a.out, exist_ok=True)
    rows, ok = [], True
    tests, secs = physics_group(a.build, a.jobs, a.out, runs, a.reuse)
    for name, passed in tests:
        rows.append(("physics test", name, passed, ""))
        ok &= passed
    if not tests:
        rows.append(("physics test", "ctest -L reduced", False, "no tests ran: see ctest-reduced.log"))
        ok = False
    figs = NIGHT + (MORE if a.all else [])
    for fig in figs:
        try:
            m = figure.make(fig, a.size, a.jobs, a.build, os.path.join(a.out, "figures"), 1)
            worst = max((r.get("max_abs_sum_rule_residual") or 0) for r in m.get("runs", []))
            rows.append(("figure", fig, worst < 1e-9, "max |sum-rule residual| %.1e; %s" % (worst, "; ".join(
                "%s: rms(DEM-model) F_l %.3f = %.1f x the DEM's error bar (F_l_std)" % (r["run"], r["rms_dem_minus_model_F_l"], r["rms_dem_minus_model_F_l"] / (r["mean_dem_std_F_l"] or float("nan"))) for r in m["runs"] if "rms_dem_minus_model_F_l" in r))))
            ok &= worst < 1e-9
        except Exception as e:  # a figure that cannot be made is a failure, not a crash of the suite
            rows.append(("figure", fig, False, str(e)[:500]))
            ok = False
    md = ["# segforce nightly validation, %s" % datetime.datetime.now().strftime("%Y-%m-%d %H:%M"), "",
          "Overall: **%s**; physics group %.0f min%s; figures at %s size" % ("PASS" if ok else "FAIL", secs / 60, " (finished runs re-checked)" if a.reuse else "", a.size), "",
          "| kind | item | result | notes |", "|---|---|---|---|"]
    md += ["| %s | %s | %s | %s |" % (k, n, "pass" if p else "FAIL", note.replace("|", "/")) for k, n, p, note in rows]
    md.append("")
    pngs = [(fig, os.path.join("figures", "%s-%s" % (fig, a.size), ("fig_tanh" if fig == "fig1" else fig) + ".png")) for fig in figs]
    pngs = [(fig, png) for fig, png in pngs if os.path.exists(os.path.join(a.out, png))]
    for fig, png in pngs:
        md += ["## %s" % fig, "", "![%s](%s)" % (fig, png), ""]
    with open(os.path.join(a.out, "report.md"), "w") as f:
        f.write("\n".join(md))
    body = "".join("<tr><td>%s</td><td>%s</td><td style='color:%s'>%s</td><td>%s</td></tr>" % (k, html.escape(n), "green" if p else "red",
                   "pass" if p else "FAIL", html.escape(note)) for k, n, p, note in rows)
    imgs = "".join("<h2>%s</h2><img src='%s' style='max-width:100%%'>" % (fig, html.escape(png)) for fig, png in pngs)
    with open(os.path.join(a.out, "report.html"), "w") as f:
        f.write("<html><body><h1>segforce nightly: %s</h1><table border=1>%s</table>%s</body></html>" % ("PASS" if ok else "FAIL", body, imgs))
    print("nightly: %s, report in %s" % ("PASS" if ok else "FAIL", a.out))
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()
