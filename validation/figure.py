"""One command per published figure: runs the flows a figure needs (through build/yade-segforce), then writes
its data (CSV), the figure (PNG + PDF) and metrics with the paper's claims checked (JSON; validation/checks.py)
into results/figures/<fig>-<size>/.

    python3 validation/figure.py fig3 --size reduced [--jobs 2] [--offload cpu|cuda] [--out DIR] [--build DIR]
    python3 validation/figure.py all --size reduced

(with PYTHONPATH=python:build/python). Finished runs with the same options are reused, so figures that share flows
(2 and 3, 7 and 8, flow a at c_l = 0.5 in 1 and 3) cost them once; --offload cpu|cuda (--gpu = --offload cuda) runs
new ones through the offload's resident step, on the CPU cores or the GPU: the same physics as YADE's engines (the
reduced group's flow_reduced_offload_* compares the two per layer), so offload and YADE runs are interchangeable; a
reused run keeps the path it was made with (summary.json's params.offload). Figures, with the paper's numbers:
    fig1  (paper 1)  F^g against c_i at R = 2: intruder limits, tanh curves, DEM points of flow (a) at c_l = 0.2, 0.5, 0.8
    fig2  (paper 4)  flow fields of flows a-d at R = 2 (u/U, gdot H/U, dgdot/dz H^2/U, p/(rho phi g0 H), c_l and phi)
    fig3  (paper 5)  F_l, F_s and I of flows a-d at R = 2;   fig4 (paper 6) the same at R = 3
    fig5  (paper 7)  flow (d) at c_l = 0.2 and 0.8;          fig6 (paper 8) depth-varying c_l in flows (a) and (d)
    fig7  (paper 9)  flow fields of flows e-h at R = 1.5 (scaled with g0 and H);  fig8 (paper 10) their F_l, F_s and I
"""
import argparse
import concurrent.futures
import json
import math
import os
import subprocess
import sys
import textwrap
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
SRC = os.path.dirname(HERE)
sys.path.insert(0, os.path.join(SRC, "python"))
sys.path.insert(0, HERE)

import checks  # noqa: E402
from segforce import model, plots  # noqa: E402
from segforce import results as res  # noqa: E402
from segforce.checkpoint import has_checkpoint  # noqa: E402
from segforce.constants import G0, PHI  # noqa: E402
from segforce.flows import FLOWS, Params, make_params  # noqa: E402

CONTROLLED = ["linear-gravity", "exponential", "parabolic", "exponential-gravity"]
NATURAL = ["wall-driven", "wall-driven-gravity", "vertical-chute", "inclined-chute"]
FIGURES = ["fig%d" % i for i in range(1, 9)]
COLUMN_TITLES = {"a": "(a) linear, g", "b": "(b) exponential, g = 0", "c": "(c) parabolic, g = 0", "d": "(d) exponential, g",
                 "e": "(e) wall-driven, g = 0", "f": "(f) wall-driven, g", "g": "(g) vertical chute", "h": "(h) inclined chute"}


def runs_of(fig):
    """(flow, extra options) pairs each figure needs."""
    return {
        "fig1": [("linear-gravity", ["--c-l", "0.2"]), ("linear-gravity", []), ("linear-gravity", ["--c-l", "0.8"])],
        "fig2": [(f, []) for f in CONTROLLED],
        "fig3": [(f, []) for f in CONTROLLED],
        "fig4": [(f, ["--R", "3"]) for f in CONTROLLED],
        "fig5": [("exponential-gravity", ["--c-l", c]) for c in ("0.2", "0.8")],
        "fig6": [(f, ["--cl-profile", prof]) for f in ("linear-gravity", "exponential-gravity") for prof in ("increasing", "decreasing", "v-shaped")],
        "fig7": [(f, []) for f in NATURAL],
        "fig8": [(f, []) for f in NATURAL],
    }[fig]


def label_of(flow, extra):
    """A run's name without its size: the key of its checks and of its metrics in the history."""
    return "-".join([flow] + [a.lstrip("-") for a in extra])


def run_dir(root, size, flow, extra):
    tag = "-".join([flow, size] + [a.lstrip("-") for a in extra])
    return os.path.join(root, "runs", tag)


def particle_steps(flow, args):
    """Particle-steps of a run of flow with these options (its bed's particles times its steps): the measure of its cost."""
    p, _ = make_params(flow, list(args))
    return p.estimate_particles() * p.duration / p.time_step


def estimated_cost(size, flow, extra):
    """particle_steps of a run at a size preset."""
    return particle_steps(flow, ["--size", size] + list(extra))


def finished_summary(out):
    """The summary of the run in out if it has finished (its summary.json has layers), else None."""
    summ = os.path.join(out, "summary.json")
    if not os.path.exists(summ):
        return None
    with open(summ) as f:
        s = json.load(f)
    return s if "layers" in s else None


def add_offload_options(ap):
    """The validation drivers' choice of path for the runs they make: --offload cpu|cuda, --gpu = --offload cuda."""
    ap.add_argument("--offload", choices=("cpu", "cuda"), default=None,
                    help="new runs take the offload's resident step on the CPU cores (the fast CPU path) or the GPU "
                         "(the flow scripts' --offload); default: YADE's engines")
    ap.add_argument("--gpu", action="store_true", help="the same as --offload cuda")


def offload_of(a):
    """The path of new runs from add_offload_options' arguments: None (YADE's engines), 'cpu' or 'cuda'."""
    return "cuda" if a.gpu else a.offload


def ensure_run(build, root, size, flow, extra, seed, offload=None, runs_at_once=1):
    """Run one flow unless a finished run with these options is there (or resume an interrupted one).
    Returns (directory, 'reused' | 'ran', wall seconds)."""
    out = run_dir(root, size, flow, extra)
    if finished_summary(out):
        return out, "reused", 0.0
    t0 = time.time()
    args = ["--size", size, "--seed", str(seed)] + list(extra) + (["--offload", offload] if offload else [])
    rc, tail = start_or_resume(build, out, flow, args, runs_at_once=runs_at_once)
    if rc != 0:
        raise RuntimeError("%s %s failed (exit %d):\n%s" % (flow, " ".join(extra), rc, tail))
    return out, "ran", time.time() - t0


LEGS = "legs.jsonl"  # in a run's directory: one line per start or resume by a driver, the conditions its wall time had


def start_or_resume(build, out, flow, args, launcher=(), runs_at_once=1):
    """Start flow's script with args into out, or resume it there from its checkpoint where an earlier attempt was
    interrupted: (exit code, the output's tail). Each leg's conditions go into out/legs.jsonl first (how many runs
    the driver ran at once, this one included, and the load on the cores as it started), because a wall time
    measured beside other work is no measure of the code (see run_conditions)."""
    cmd = [os.path.join(build, "yade-segforce")] + list(launcher) + ["-n", "-x", os.path.join(SRC, "scripts", flow + ".py")]
    resume = has_checkpoint(out)
    cmd += ["--resume", out] if resume else list(args) + ["--out", out]
    os.makedirs(out, exist_ok=True)
    with open(os.path.join(out, LEGS), "a") as f:
        f.write(json.dumps(dict(leg_now(runs_at_once), resumed=resume)) + "\n")
    return run_logged(cmd, out)


def leg_now(runs_at_once):
    """The conditions a run starts under now (one leg of run_conditions): the driver's runs at once, the cores, their
    1-minute load."""
    return dict(started=time.strftime("%Y-%m-%dT%H:%M:%S"), runs_at_once=int(runs_at_once), cores=os.cpu_count(),
                load_1min=round(os.getloadavg()[0], 2))


def run_conditions(out):
    """The legs a driver recorded for the run in out (start_or_resume), oldest first; [] where none was (a run made
    by hand, or before drivers kept them)."""
    path = os.path.join(out, LEGS)
    if not os.path.exists(path):
        return []
    with open(path) as f:
        return [json.loads(line) for line in f if line.strip()]


def beside_other_work(legs):
    """Whether a run's wall time was measured beside work other than its driver's own runs: True where a leg started
    with the cores' 1-minute load above what the driver's runs explain, runs_at_once + 0.5 (runs_at_once, not
    runs_at_once - 1: the average lags, and a run starts as the one it replaces ends, so two runs at a time start
    at a load of ~2), times the threads of each (a leg's "threads", 1 where not recorded: figure.py's runs take one;
    a GPU machine's leg records its -j); None where no leg was recorded. A rough test: it catches a test suite or a
    second driver on a 2-core machine (a load of 3-4), not a short burst."""
    if not legs:
        return None
    return any(leg["load_1min"] > leg["runs_at_once"] * leg.get("threads", 1) + 0.5 for leg in legs)


def run_logged(cmd, out):
    """Run a flow's command with its console output appended to out/console.txt: (exit code, the output's last 3000
    characters). A file, not a pipe, so that a run outlives the driver that started it (through a pipe it would die
    at its next progress line once the driver is gone, without a checkpoint); Ctrl-C in a terminal still reaches it
    (same process group), and it checkpoints as on any SIGINT."""
    os.makedirs(out, exist_ok=True)
    path = os.path.join(out, "console.txt")
    with open(path, "ab") as fh:
        start = fh.tell()
        rc = subprocess.run(cmd, stdout=fh, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL).returncode
    with open(path, "rb") as fh:
        fh.seek(start)
        return rc, fh.read().decode(errors="replace")[-3000:]


def ensure_runs(needed, size, jobs, build, root, seed, offload=None, start=True):
    """Every distinct (flow, extra) of needed, the costliest first so that `jobs` workers finish together.
    Returns {label: {"dir", "status", "wall_s", "error"}}; a failed run is recorded, not raised. start=False starts
    nothing: a run not finished under root has the status 'not run'."""
    distinct = {}
    for flow, extra in needed:
        distinct.setdefault(label_of(flow, extra), (flow, list(extra)))
    order = sorted(distinct.items(), key=lambda kv: -estimated_cost(size, *kv[1]))
    out = {}

    def one(item):
        lab, (flow, extra) = item
        if not start and not finished_summary(run_dir(root, size, flow, extra)):
            return lab, {"dir": run_dir(root, size, flow, extra), "status": "not run", "wall_s": None, "error": None}
        try:
            d, status, wall = ensure_run(build, root, size, flow, extra, seed, offload, runs_at_once=jobs)
            return lab, {"dir": d, "status": status, "wall_s": wall, "error": None}
        except Exception as e:  # noqa: BLE001 - a run that fails is reported with its figure, the others go on
            return lab, {"dir": run_dir(root, size, flow, extra), "status": "failed", "wall_s": None, "error": str(e)}

    with concurrent.futures.ThreadPoolExecutor(max_workers=max(1, jobs)) as pool:
        for lab, info in pool.map(one, order):
            out[lab] = info
    return out


def load(out):
    """(summary, per-layer arrays) of a finished run: every column its layers carry."""
    with open(os.path.join(out, "summary.json")) as f:
        s = json.load(f)
    keys = list(res.COLUMNS) + [k for k in s["layers"][0] if k not in res.COLUMNS]
    rows = {k: np.array([np.nan if l.get(k) is None else l[k] for l in s["layers"]], float) for k in keys}
    return s, rows


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def finish(fig, path, title, handles, ncol):
    """Title (wrapped to the figure's width), one legend below the panels, and the files: a narrow figure (a
    partial one of a single column) keeps its title and legend inside its width."""
    fig.suptitle("\n".join(textwrap.wrap(title, max(30, int(fig.get_figwidth() * 14)))), fontsize=10)
    save(fig, path, legend_rows=plots.legend_below(fig, handles, ncol=ncol))


def save(fig, path, legend_rows=1):
    """The panels laid out above a legend of legend_rows (~0.16 in each; tight_layout makes room for the title
    itself), then PNG and PDF."""
    height = fig.get_figheight()
    fig.tight_layout(rect=(0, min(0.3, (0.16 * legend_rows + 0.1) / height), 1, 1 - 0.05 / height))
    fig.savefig(path + ".png", dpi=110)
    fig.savefig(path + ".pdf")
    _plt().close(fig)


# ------------------------------------------------------------------------------------------- fields

def scaled_fields(s, r):
    """The paper's dimensionless fields: controlled flows with U and H (u/U, gdot H/U, dgdot/dz H^2/U), natural
    flows with g0 and H (u/sqrt(g0 H), gdot sqrt(H/g0), dgdot/dz H sqrt(H/g0)), the pressure over rho phi g0 H."""
    H, p = s["H"], s["params"]
    controlled = FLOWS[p["flow"]].controlled
    V = p["U"] if controlled else math.sqrt(G0 * H)  # the velocity scale
    P = p["rho"] * PHI * G0 * H
    scale = {"u": 1 / V, "gdot": H / V, "dgdz": H * H / V, "p": 1 / P}
    names = {"u": r"$u/U$" if controlled else r"$u/\sqrt{g_0H}$",
             "gdot": r"$\dot\gamma H/U$" if controlled else r"$\dot\gamma\sqrt{H/g_0}$",
             "dgdz": r"$(\partial\dot\gamma/\partial z)H^2/U$" if controlled else r"$(\partial\dot\gamma/\partial z)H\sqrt{H/g_0}$",
             "p": r"$p/\rho\phi g_0H$"}
    return scale, names


def pressure_reference(s):
    """(z/H, p/(rho phi g0 H), label) of the reference line of a flow's pressure panel: the lithostatic line with the
    applied P0 (a, d, f; the inclined chute's from its free surface), the applied P0 (e), or the paper's steady
    pressure of a fixed gap (b, c, g)."""
    flow = FLOWS[s["params"]["flow"]]
    zh = np.linspace(0, 1, 51)
    P0 = Params.from_dict(s["params"]).overburden / (s["params"]["rho"] * PHI * G0 * s["H"])  # applied, 0 without a lid
    if flow.id in ("a", "d", "f"):
        return zh, P0 + (1 - zh), r"$P_0+\rho\phi g_0(H-z)$"
    if flow.id == "h":
        return zh, s["cos_theta"] * (1 - zh), r"$\rho\phi g_0\cos\theta\,(H-z)$"
    if flow.id == "e":
        return zh, np.full_like(zh, P0), r"applied $P_0$"
    target = checks.PAPER_P0_RATIO.get((flow.id, round(float(s["params"]["R"]), 3)))
    if target is None:
        return None
    return zh, np.full_like(zh, target), "paper's steady $P_0$"


def field_figure(path, runs, title):
    """The paper's figures 4 and 9: per run a column of u, gdot, dgdot/dz, p and (c_l, phi), scaled; imposed
    profiles (controlled flows) and pressure references as lines, c_l = 0.5 and phi = 0.55 marked."""
    plt = _plt()
    n = len(runs)
    fig, axes = plt.subplots(5, n, figsize=(2.7 * n + 0.6, 12.5), squeeze=False, sharey=True)
    handles = []
    for j, (label, (s, r)) in enumerate(runs):
        zh, H, p = r["z_over_H"], s["H"], s["params"]
        scale, names = scaled_fields(s, r)
        spec = FLOWS[p["flow"]]
        for i, f in enumerate(("u", "gdot", "dgdz", "p")):
            ax = axes[i][j]
            err = r.get(f + "_std")
            h = ax.errorbar(r[f] * scale[f], zh, xerr=None if err is None else err * scale[f], fmt="o", ms=3.5, mfc="white",
                            color="k", lw=0.8, capsize=1.5)
            if i == 0:
                handles.append((h, "DEM"))
            ax.set_xlabel(names[f])
        if spec.controlled:
            z = np.linspace(0, H, 101)
            v = model.imposed_profile(spec.velocity, z, p["U"], H, u0_over_U=p["exp_u0"])
            for i, (f, arr) in enumerate((("u", v.u), ("gdot", v.gdot), ("dgdz", v.dgdz))):
                h = axes[i][j].plot(arr * scale[f], z / H, "-", color="tab:blue", lw=1.2)[0]
            handles.append((h, "imposed profile"))
        ref = pressure_reference(s)
        if ref is not None:
            h = axes[3][j].plot(ref[1], ref[0], "-", color="0.4", lw=1.2)[0]
            handles.append((h, "pressure reference: " + ref[2]))
        ax = axes[4][j]
        h1 = ax.errorbar(r["c_l"], zh, xerr=r["c_l_std"], fmt="s", ms=3.5, color="tab:purple", mfc="white", lw=0.8, capsize=1.5)
        h2 = ax.plot(r["phi"], zh, "o", ms=3.5, color="k")[0]
        ax.axvline(p["c_l"], color="tab:purple", lw=1, ls="-")
        ax.axvline(PHI, color="k", lw=1, ls="-")
        handles += [(h1, r"$c_l$"), (h2, r"$\phi$")]
        vals = np.concatenate([r["c_l"], r["phi"], [p["c_l"], PHI]])
        vals = vals[np.isfinite(vals)]
        ax.set_xlim(min(0.4, vals.min() - 0.03), max(0.65, vals.max() + 0.03))
        ax.set_xlabel(r"$c_l$, $\phi$")
        axes[0][j].set_title(COLUMN_TITLES[spec.id], fontsize=9)
    for i, letter in enumerate("abcde"):
        axes[i][0].set_ylabel("(%s)   z/H" % letter)
    for ax in axes.flat:
        ax.set_ylim(0, 1)
        ax.tick_params(labelsize=7)
    finish(fig, path, title, handles, ncol=6)


# ------------------------------------------------------------------------------------------- forces

def force_figure(path, runs, title, imposed=True):
    """The paper's figures 5, 6 and 10: per run a column of F_l, F_s and I (segforce.plots' panels). imposed=False
    for the natural flows, which have no imposed profile to predict from."""
    plt = _plt()
    n = len(runs)
    fig, axes = plt.subplots(3, n, figsize=(2.9 * n + 0.6, 8.4), squeeze=False, sharey=True)
    handles = []
    for j, (label, (s, r)) in enumerate(runs):
        handles += plots.force_panel(axes[0][j], r, "l", s["cos_theta"], imposed=imposed)
        handles += plots.force_panel(axes[1][j], r, "s", s["cos_theta"], imposed=imposed)
        plots.inertial_panel(axes[2][j], r)
        if "model_in_range" in r:
            plots.shade_below_model_range([axes[0][j], axes[1][j], axes[2][j]], r)
        axes[0][j].set_title(COLUMN_TITLES[s["flow"]["id"]], fontsize=9)
    for i, letter in enumerate("abc"):
        axes[i][0].set_ylabel("(%s)   z/H" % letter)
    for ax in axes.flat:
        ax.tick_params(labelsize=7)
    finish(fig, path, title, handles, ncol=5)


def concentration_figure(path, runs, title):
    """The paper's figure 7: flow (d) at c_l = 0.2 and 0.8, both species in one panel per run."""
    plt = _plt()
    fig, axes = plt.subplots(1, len(runs), figsize=(4.2 * len(runs), 4.8), squeeze=False, sharey=True)
    handles = []
    for j, (label, (s, r)) in enumerate(runs):
        ax = axes[0][j]
        handles += plots.force_panel(ax, r, "ls", s["cos_theta"])
        ax.set_title("(%s) $c_l$ = %g" % ("ab"[j], s["params"]["c_l"]), fontsize=9)
        ax.set_xlabel(r"$\hat F_l$, $\hat F_s$")
    axes[0][0].set_ylabel("z/H")
    finish(fig, path, title, handles, ncol=3)


def varying_figure(path, runs, title):
    """The paper's figure 8: row (a) c_l (both flows, with the set-up profile) and phi; rows (b), (c) both species'
    forces for flows (a) and (d), model from the measured profiles only (no imposed c_l(z) counterpart)."""
    plt = _plt()
    profiles = ("increasing", "decreasing", "v-shaped")
    fig, axes = plt.subplots(3, 3, figsize=(10.5, 10), squeeze=False, sharey=True)
    handles = []
    for j, prof in enumerate(profiles):
        ax = axes[0][j]
        for label, (s, r) in runs:
            p = s["params"]
            if p["cl_profile"] != prof:
                continue
            row = 1 if s["flow"]["id"] == "a" else 2
            handles += plots.force_panel(axes[row][j], r, "ls", s["cos_theta"], imposed=False)
            mk = "s" if row == 1 else "D"
            h = ax.errorbar(r["c_l"], r["z_over_H"], xerr=r["c_l_std"], fmt=mk, ms=3.5, mfc="white", color="tab:purple", lw=0.8, capsize=1.5)
            handles.append((h, r"$c_l$, flow (%s)" % s["flow"]["id"]))
            h = ax.plot(r["phi"], r["z_over_H"], mk, ms=3.5, color="k")[0]
            handles.append((h, r"$\phi$, flow (%s)" % s["flow"]["id"]))
            zh = np.linspace(0, 1, 51)
            set_up = Params.from_dict(p)
            h = ax.plot([set_up.cl_at(x) for x in zh], zh, "--", color="tab:purple", lw=1)[0]
            handles.append((h, r"$c_l$ set up"))
        ax.axvline(PHI, color="k", lw=1)
        ax.set_xlim(0, 1)
        ax.set_xlabel(r"$c_l$, $\phi$")
        ax.set_title("(a%d) $c_l$ %s with depth" % (j + 1, {"increasing": "increasing", "decreasing": "decreasing", "v-shaped": "V-shaped"}[prof]), fontsize=9)
        axes[1][j].set_title("(b%d) linear profile, g" % (j + 1), fontsize=9)
        axes[2][j].set_title("(c%d) exponential profile, g" % (j + 1), fontsize=9)
        for row in (1, 2):
            axes[row][j].set_xlabel(r"$\hat F_l$, $\hat F_s$")
    for i in range(3):
        axes[i][0].set_ylabel("z/H")
    for ax in axes.flat:
        ax.set_ylim(0, 1)
        ax.tick_params(labelsize=7)
    finish(fig, path, title, handles, ncol=5)


# ------------------------------------------------------------------------------------------- figure 1

def fig1_points(runs):
    """Depth-averaged DEM points (species, c_i, F, F_std) of flow (a) runs: the interior means, the mean bar."""
    points = []
    for label, (s, r) in runs:
        inner = (r["touches_wall"] == 0) & np.isfinite(r["F_l"])
        if not inner.any():
            continue
        cl = float(np.nanmean(r["c_l"][inner]))
        points.append(("l", cl, float(np.mean(r["F_l"][inner])), float(np.mean(r["F_l_std"][inner]))))
        points.append(("s", 1 - cl, float(np.mean(r["F_s"][inner])), float(np.mean(r["F_s_std"][inner]))))
    return points


def fig_tanh_with_dem(runs, out):
    """Figure 1: the model curves of validation/fig_tanh.py plus the DEM points; returns (points, curve)."""
    import fig_tanh
    points = fig1_points(runs)
    dem = os.path.join(out, "dem_points.csv")
    with open(dem, "w") as f:
        f.write("species,c_i,F_hat,F_hat_std\n")
        for row in points:
            f.write("%s,%.6f,%.6f,%.6f\n" % row)
    r = subprocess.run([sys.executable, os.path.join(HERE, "fig_tanh.py"), "--out", out, "--dem", dem], capture_output=True, text=True)
    if r.returncode != 0:
        raise RuntimeError(r.stdout + r.stderr)
    s = runs[0][1][0]
    p = s["params"]
    F_l0, F_s0 = fig_tanh.intruder_limits(p["R"], 100.0, p["d_l"], p["rho"], PHI, 50 * p["d_l"])

    def curve(sp, ci):
        cl = ci if sp == "l" else 1 - ci
        F_l, F_s = model.mixture_force(F_l0, F_s0, cl, 1.0)
        return float(F_l if sp == "l" else F_s)
    return points, curve


# ------------------------------------------------------------------------------------------- a figure

def make(fig, size, runs_info, root):
    """Make one figure from its runs (runs_info: ensure_runs' answer, holding at least this figure's runs): data,
    plot, checks and metrics.json in root/<fig>-<size>/. Returns the metrics."""
    t0 = time.time()
    out = os.path.join(root, "%s-%s" % (fig, size))
    os.makedirs(out, exist_ok=True)
    needed = runs_of(fig)
    infos = [(label_of(f, e), runs_info[label_of(f, e)]) for f, e in needed]
    not_run = [lab for lab, i in infos if i["status"] == "not run"]
    infos = [(lab, i) for lab, i in infos if i["status"] != "not run"]
    failed = [(lab, i["error"]) for lab, i in infos if i["status"] == "failed"]
    metrics = {"figure": fig, "paper_figure": checks.PAPER_FIGURE[fig], "size": size, "out": out, "not_run": not_run}
    if not infos:
        metrics.update(passed=False, error="none of its runs has finished under %s: %s" % (root, ", ".join(not_run)), checks=[], runs=[])
        res.write_json(os.path.join(out, "metrics.json"), metrics)
        print("%s: FAIL, %s" % (fig, metrics["error"]), file=sys.stderr)
        return metrics
    if failed:
        metrics.update(passed=False, error="runs failed: " + "; ".join("%s: %s" % (lab, err[-400:]) for lab, err in failed), checks=[], runs=[])
        res.write_json(os.path.join(out, "metrics.json"), metrics)
        print("%s: FAIL, %s" % (fig, metrics["error"]), file=sys.stderr)
        return metrics
    loaded = [(lab, load(i["dir"])) for lab, i in infos]
    title = "%s (paper's figure %d), %s size" % (fig, checks.PAPER_FIGURE[fig], size) + (", %d of %d runs (not run: %s)" % (
        len(infos), len(needed), ", ".join(not_run)) if not_run else "")
    if fig == "fig1":
        points, curve = fig_tanh_with_dem(loaded, out)
        image = os.path.join(out, "fig_tanh")
    else:
        image = os.path.join(out, fig)
        if fig in ("fig2", "fig7"):
            field_figure(image, loaded, title)
        elif fig in ("fig3", "fig4"):
            force_figure(image, loaded, title)
        elif fig == "fig8":
            force_figure(image, loaded, title, imposed=False)
        elif fig == "fig5":
            concentration_figure(image, loaded, title)
        elif fig == "fig6":
            varying_figure(image, loaded, title)
    for (lab, info), (_, (s, r)) in zip(infos, loaded):  # the data behind the figure, run by run
        res.write_csv(os.path.join(out, os.path.basename(info["dir"]) + ".csv"), r)
    data = [checks.RunData(s, tag=lab) for lab, (s, r) in loaded]
    if fig == "fig1":
        c = checks.Checker(fig, size)
        checks.fig1_checks(c, data, points, curve)
        found = c.results
    else:
        found = checks.figure_checks(fig, size, data)
    checks_passed, failures = checks.verdict(found)
    passed = checks_passed and not not_run  # a figure short of some of its runs does not pass as a whole
    metrics.update({
        "passed": passed, "checks_passed": checks_passed, "partial": bool(not_run), "failures": [f["id"] for f in failures],
        "checks": found, "image": image + ".png",
        "wall_time_s": time.time() - t0,
        "runs": [{"run": lab, "dir": info["dir"], "status": info["status"], "particles": s["particles"], "samples": s["samples"],
                  "wall_time_s": s["wall_time_s"], "versions": s.get("versions"), "metrics": checks.run_metrics(d)}
                 for (lab, info), (_, (s, r)), d in zip(infos, loaded, data)],
    })
    res.write_json(os.path.join(out, "metrics.json"), metrics)
    n_req = sum(1 for f in found if f["required"] and f["status"] != "n/a")
    print("%s: %s (%d required checks, %d failed; %d advisory) -> %s" % (
          fig, ("PARTIAL: its checks %s for the runs that finished (not run: %s)" % ("pass" if checks_passed else "FAIL", ", ".join(not_run)))
          if not_run else "PASS" if passed else "FAIL", n_req, len(failures),
          sum(1 for f in found if not f["required"]), out))
    return metrics


def main(argv=None):
    ap = argparse.ArgumentParser(prog="validation/figure.py", description=" ".join(__doc__.split("\n\n")[0].split()))
    ap.add_argument("figure", choices=FIGURES + ["all"])
    ap.add_argument("--size", choices=("smoke", "reduced", "paper"), default="reduced")
    ap.add_argument("--jobs", type=int, default=2, help="flows run at the same time")
    ap.add_argument("--seed", type=int, default=1)
    add_offload_options(ap)
    ap.add_argument("--build", default=os.environ.get("SEGFORCE_BUILD_DIR", os.path.join(SRC, "build")),
                    help="build directory holding yade-segforce (default $SEGFORCE_BUILD_DIR or build/)")
    ap.add_argument("--out", default=os.path.join(SRC, "results", "figures"))
    ap.add_argument("--finished-only", action="store_true",
                    help="start no run: draw and check each figure with its runs that have finished under --out (e.g. "
                         "paper-size runs made on a GPU machine and copied into --out/runs/), the others listed as not run")
    a = ap.parse_args(argv)
    if not a.finished_only and not os.access(os.path.join(a.build, "yade-segforce"), os.X_OK):
        ap.error("no launcher %s: build the project or pass --build" % os.path.join(a.build, "yade-segforce"))
    figs = FIGURES if a.figure == "all" else [a.figure]
    info = ensure_runs([run for f in figs for run in runs_of(f)], a.size, a.jobs, a.build, a.out, a.seed, offload_of(a),
                       start=not a.finished_only)
    made = [make(f, a.size, info, a.out) for f in figs]
    return 0 if all(m["passed"] for m in made) else 1


if __name__ == "__main__":
    sys.exit(main())
