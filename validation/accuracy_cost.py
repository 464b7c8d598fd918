"""What accuracy costs: a map of error against wall time, one knob at a time from a base preset.

For each flow (default: (a) linear-gravity and (b) exponential, at R = 2) the base preset runs once, then each knob
is moved alone: footprint L x W, height H, time step (t_c/10 ... t_c/100), spin-up (avg_start, the window's length
kept), the layers' re-assignment ahead of the window, window length, sample period, layer thickness, spring constant
k, threads (-j) and the path (YADE's engines, the offload on the CPU cores, on the GPU where a CUDA device is
present). Every run reports its wall time and particle-steps/s (summary.json) and the error of its interior F_l, F_s
split in two:
    statistical  the run's own standard error (segforce.stats, from its time series: no second seed)
    bias         its interior mean minus that of a reference run, larger and longer than the base (by default
                 2x the footprint and 3x the window; --reference-args), given with its uncertainty
                 sqrt(SE^2 + SE_ref^2); total = sqrt(SE^2 + bias^2) is what one such run is off by, typically.
                 --reference-run DIR takes a flow's reference from a finished run instead (e.g. the paper's box,
                 made by validation/figure.py or on a GPU machine): a reference should be as tall as the paper's
                 box, since the box's height biases F by ~0.1 (validation/reports/2026-12-22-accuracy-cost-a-H/). A row
                 whose run is the reference itself (a preset given as the same directory) has no bias: it says so.
The presets themselves (--presets; smoke and reduced by default, paper where its run exists) are marked on the plot;
--preset-run PRESET=DIR takes a preset's finished run from DIR instead (a paper-size run made elsewhere, e.g. by
validation/figure.py or on a GPU machine); a run moved between paths (--resume DIR --gpu) has a wall time that spans
both machines, and its row says so.
--seeds N repeats the base and every knob setting (not the reference, nor the presets) with seeds 1..N (their packings): its row is then the mean over
the seeds, SE = sd/sqrt(N) from their scatter (the honest error bar: at reduced size one run's own SE understates the
seed-to-seed spread), the bias that mean's, and the total error what one run of that setting is off by, typically:
sqrt(sd^2 + bias^2).

Writes into --out: accuracy_cost.csv, accuracy_cost.md (a README-ready table), accuracy_cost.png/.pdf (total
error of F_l against wall time, the Pareto front of the cheapest runs at each accuracy, the presets marked).
Runs live in --out/runs/<flow>/<tag>: a finished one is reused, an interrupted one resumed from its checkpoint, so
the map can be stopped and continued; --jobs runs several at a time (their wall times then share the cores: the
CSV's jobs column says how many ran at once, from the legs each run recorded; blank where a run recorded none).

    PYTHONPATH=python:build/python python3 validation/accuracy_cost.py [--base reduced] [--offload cpu|cuda | --gpu]
        [--flows linear-gravity,exponential] [--knobs dt,window,...] [--values dt=20,50 --values k=30,300] [--seeds 3] [--jobs 2]
        [--out results/accuracy_cost]

--offload / --gpu is the path of every run (base, knobs, reference, presets), as for the other validation drivers;
the path knob then compares the base with the other paths.

Knob values (--values KNOB=v1,v2,...): footprint = factors on L and W; H = heights [d_l]; dt = divisors of t_c;
spin_up = avg_start [s]; reassign = how long before the window the layers are re-assigned [s] (the paper:
0, and the restoring force's response to the new layers is averaged in); window = window lengths [s]; sample = periods [s]; layer = thicknesses [d_l]; k = [N/m];
threads = thread counts; path = yade, cpu, cuda (cuda by default only where nvidia-smi finds a device). Each value
equal to the base's is the base run itself. --base-args adds options to every run (e.g. a tiny box for a test of
this script), but not the path (--offload)."""
import argparse
import concurrent.futures
import math
import os
import shlex
import shutil
import subprocess
import sys


HERE = os.path.dirname(os.path.abspath(__file__))
SRC = os.path.dirname(HERE)
sys.path.insert(0, os.path.join(SRC, "python"))
sys.path.insert(0, HERE)

import figure  # noqa: E402
from segforce import results as res  # noqa: E402
from segforce.flows import make_params  # noqa: E402

KNOBS = ("footprint", "H", "dt", "spin_up", "reassign", "window", "sample", "layer", "k", "threads", "path")
# the paths a run can take: (flow options, label); the name is figure.offload_of's (None: YADE's engines)
PATHS = {"yade": ([], "YADE's engines"), "cpu": (["--offload", "cpu"], "the offload on the CPU cores"),
         "cuda": (["--offload", "cuda"], "the offload on the GPU")}
FLOWS = ("linear-gravity", "exponential")


def default_values(base):
    """Knob values around the base Params (flow a's): each knob's list, in the units of the module doc."""
    win = base.avg_end - base.avg_start
    return {"footprint": [0.6, 1.5], "H": [round(0.75 * base.H, 3), round(1.5 * base.H, 3)], "dt": [10, 20, 100],
            "spin_up": [round(0.5 * base.avg_start, 6), round(2 * base.avg_start, 6)],
            "reassign": [round(0.02 * win, 6), round(min(base.avg_start, 0.1 * win), 6)], "window": [round(0.5 * win, 6), round(2 * win, 6)],
            "sample": [0.002, 0.005, 0.02], "layer": [2.0, 3.5], "k": [30.0, 300.0, 1000.0], "threads": [2],
            "path": ["yade", "cpu"] + (["cuda"] if gpu_present() else [])}


def setting(knob, v, base):
    """(label, flow options, launcher options) of knob at value v."""
    win = base.avg_end - base.avg_start
    if knob == "footprint":
        return "L x W = %g x %g d_l" % (base.L * v, base.W * v), ["--L", "%g" % (base.L * v), "--W", "%g" % (base.W * v)], []
    if knob == "H":
        return "H = %g d_l (U scaled with H^1.5)" % v, ["--H", "%g" % v], []
    if knob == "dt":
        return "dt = t_c/%g" % v, ["--dt", "%.6g" % (base.tc / v)], []
    if knob == "spin_up":
        return "spin-up %g s" % v, ["--avg-start", "%g" % v, "--avg-end", "%g" % (v + win)], []
    if knob == "reassign":
        return "layers re-assigned %g s before the window" % v, ["--reassign-time", "%g" % (base.avg_start - v)], []
    if knob == "window":
        return "window %g s" % v, ["--avg-end", "%g" % (base.avg_start + v)], []
    if knob == "sample":
        return "sample every %g s" % v, ["--sample", "%g" % v], []
    if knob == "layer":
        return "layers %g d_l" % v, ["--layer", "%g" % v], []
    if knob == "k":
        return "k = %g N/m" % v, ["--k", "%g" % v], []
    if knob == "threads":
        return "%d threads" % v, [], ["-j", "%d" % v]
    raise ValueError("unknown knob %s; the knobs: %s" % (knob, ", ".join(KNOBS)))


def is_base(knob, v, base):
    """Whether knob = v is the base preset's own setting (that point is the base run)."""
    same = {"footprint": v == 1, "H": v == base.H, "dt": abs(base.tc / v - base.time_step) < 1e-12 * base.time_step,
            "spin_up": v == base.avg_start, "reassign": v == 0, "window": abs(v - (base.avg_end - base.avg_start)) < 1e-12, "sample": v == base.sample,
            "layer": v == base.layer, "k": v == base.k, "threads": v == 1}
    return same[knob]


def gpu_present():
    nvsmi = shutil.which("nvidia-smi")
    if not nvsmi:
        return False
    return subprocess.run([nvsmi, "-L"], capture_output=True).returncode == 0


def tag_of(args, launcher):
    return "-".join([a.lstrip("-") for a in launcher + args]) or "base"


def ensure_run(build, out, flow, args, launcher=(), runs_at_once=1):
    """Run flow with args into out unless it finished there already; resume it if it was interrupted. Returns
    (summary dict or None, 'reused' | 'ran' | 'refused: why')."""
    s = figure.finished_summary(out)
    if s:
        return s, "reused"
    rc, tail = figure.start_or_resume(build, out, flow, args, launcher, runs_at_once)
    if rc == 2:  # refused before it started (bad parameters, --gpu without a device)
        return None, "refused: " + (tail.strip().splitlines() or ["exit 2"])[-1]
    if rc != 0:
        raise RuntimeError("%s %s failed:\n%s" % (flow, " ".join(args), tail))
    s = figure.finished_summary(out)
    if not s:
        raise RuntimeError("%s %s exited 0 without a finished summary.json in %s:\n%s" % (flow, " ".join(args), out, tail))
    return s, "ran"


def measured_beside(outs):
    """(jobs, beside_other_work) of a row from the legs its runs in outs recorded (figure.run_conditions): the most
    runs that ran at once in any leg, and whether any was measured beside other work; (None, None) where a run
    recorded none."""
    legs = [figure.run_conditions(o) for o in outs]
    if not outs or not all(legs):
        return None, None
    return max(leg["runs_at_once"] for ls in legs for leg in ls), any(figure.beside_other_work(ls) for ls in legs)


PATH_OPTIONS = ("--offload", "--offload-mode", "--gpu")  # the path's options of a flow command line: not in --base-args


def plan(a):
    """The runs of the map: dicts with flow, knob, label, args, launcher, role ('base', 'knob', 'reference', 'preset').
    Every run takes the base's path (a.path, PATHS' name) but the path knob's, which takes the others."""
    runs = []
    extra = shlex.split(a.base_args)
    path = PATHS[a.path][0]
    for flow in a.flows:
        base_args = ["--size", a.base] + path + extra
        base, _ = make_params(flow, base_args)
        values = default_values(base)
        for item in a.values:
            knob, _, vs = item.partition("=")
            if knob not in KNOBS:
                raise SystemExit("--values %s: unknown knob; the knobs: %s" % (item, ", ".join(KNOBS)))
            if knob == "path":
                values[knob] = [v for v in vs.split(",") if v]
                if not set(values[knob]) <= set(PATHS):
                    raise SystemExit("--values %s: the paths are %s" % (item, ", ".join(PATHS)))
            else:
                values[knob] = [float(v) for v in vs.split(",") if v]
        runs.append(dict(flow=flow, knob="base", label="base (%s, %s%s)" % (a.base, PATHS[a.path][1], " + " + a.base_args if a.base_args else ""),
                         args=base_args, launcher=[], role="base"))
        for knob in a.knobs:
            for v in values[knob]:
                if knob == "path":
                    if v != a.path:
                        runs.append(dict(flow=flow, knob=knob, label=PATHS[v][1], args=["--size", a.base] + PATHS[v][0] + extra, launcher=[], role="knob"))
                    continue
                if is_base(knob, v, base):
                    continue
                label, args, launcher = setting(knob, v, base)
                runs.append(dict(flow=flow, knob=knob, label=label, args=base_args + args, launcher=launcher, role="knob"))
        if flow in a.reference_runs:  # made elsewhere (reference_runs): read, never run here
            d, size = a.reference_runs[flow]
            runs.append(dict(flow=flow, knob="reference", label="reference (the %s run in %s)" % (size, os.path.relpath(d, SRC)),
                             args=["--size", size], launcher=[], role="reference", only_if_done=True, given_out=d))
        else:
            ref = shlex.split(a.reference_args) if a.reference_args is not None else \
                ["--L", "%g" % (2 * base.L), "--W", "%g" % (2 * base.W), "--avg-end", "%g" % (base.avg_start + 3 * (base.avg_end - base.avg_start))]
            runs.append(dict(flow=flow, knob="reference", label="reference (%s)" % " ".join(ref), args=base_args + ref, launcher=[], role="reference"))
        for preset in a.presets:
            if preset == a.base and not extra:
                continue  # the base run is that preset
            given = a.preset_dirs.get((flow, "preset " + preset))  # --preset-run's: read, never run here
            runs.append(dict(flow=flow, knob="preset", label="preset %s" % preset, args=["--size", preset] + path, launcher=[], role="preset",
                             only_if_done=(preset == "paper" or given is not None), given_out=given))
    seeded = []
    for r in runs:  # seed 1 is the flows' default: its run is the one a single-seed map made
        seeds = range(1, a.seeds + 1) if r["role"] in ("base", "knob") else [1]
        seeded += [dict(r, seed=k, args=r["args"] + (["--seed", str(k)] if k > 1 else [])) for k in seeds]
    return seeded


def interior_se(s, run_dir):
    """{'l': (SE, own), 's': ...} of a summary's interior F: the run's own SE where its series gives one (own), else the
    looser std sqrt(tau/n) (segforce.stats.standard_error; the map marks it '~'), from summary.json (F_x_se) or, for a
    summary older than that key, from the run's series.npz; (None, False) where neither exists."""
    if s is None:
        return {"l": (None, False), "s": (None, False)}
    i = s["interior"]
    if "F_l_se" in i:
        return {sp: (i["F_%s_se" % sp], bool(i.get("F_%s_se_own" % sp))) for sp in ("l", "s")}
    e = res.interior_errors_of_run(run_dir) if run_dir else None
    if not e:
        return {sp: (i.get("F_%s_sem" % sp), i.get("F_%s_sem" % sp) is not None) for sp in ("l", "s")}
    return {sp: ((v[0] if math.isfinite(v[0]) else None), v[1]) for sp, v in (("l", e["F_l"]), ("s", e["F_s"]))}


def measure(run, summaries, ref):
    """The CSV row of one setting (its runs' summaries, one per seed, and their directories run["outs"]) against the
    reference's summary ref (or None). One seed: its own SE (interior_se). Several: their mean, SE = sd/sqrt(n)."""
    s = summaries[0]
    n = len(summaries)
    mean = lambda xs: sum(xs) / len(xs) if xs else None
    row = dict(flow=run["flow"], knob=run["knob"], setting=run["label"], seeds=n, particles=s["particles"], steps=s["steps"],
               wall_time_s=mean([x["wall_time_s"] for x in summaries]), settling_wall_time_s=mean([x["settling_wall_time_s"] for x in summaries]),
               particle_steps_per_s=mean([x["particle_steps_per_s"] for x in summaries if x["particle_steps_per_s"]]),
               threads=int(run["launcher"][1]) if run["launcher"][:1] == ["-j"] else 1)
    theirs = interior_se(ref, run.get("ref_out"))
    mine = None  # the first seed's own SEs, read only where one seed gives the row
    for sp in ("l", "s"):
        Fs = [x["interior"].get("F_" + sp) for x in summaries if x["interior"].get("F_" + sp) is not None]
        if len(Fs) > 1:
            F = mean(Fs)
            sd = math.sqrt(sum((f - F) ** 2 for f in Fs) / (len(Fs) - 1))
            se, own, spread = sd / math.sqrt(len(Fs)), True, sd
        else:
            mine = mine or interior_se(s, run["outs"][0])
            F, (se, own), spread = s["interior"].get("F_" + sp), mine[sp], None
        row["F_" + sp], row["F_%s_sem" % sp], row["F_%s_sem_own" % sp], row["F_%s_seed_sd" % sp] = F, se, own, spread
        rF, rse = (ref["interior"].get("F_" + sp), theirs[sp][0]) if ref else (None, None)
        bias = F - rF if F is not None and rF is not None and not run["is_reference"] else None  # no bias against itself
        row["F_%s_bias" % sp] = bias
        row["F_%s_bias_sigma" % sp] = math.hypot(se, rse) if se is not None and rse is not None and bias is not None else None
        one_run = spread if spread is not None else se  # what one run scatters by
        row["F_%s_error" % sp] = math.hypot(one_run, bias) if one_run is not None and bias is not None else se if run["is_reference"] else None
        # without its own SE (a series too short to trust) a run is still off by about its bias at least
        row["F_%s_error_floor" % sp] = abs(bias) if row["F_%s_error" % sp] is None and bias is not None else None
    return row


COLS = ("flow", "knob", "setting", "seeds", "particles", "steps", "wall_time_s", "settling_wall_time_s", "particle_steps_per_s", "threads", "jobs",
        "beside_other_work", "F_l", "F_l_sem", "F_l_sem_own", "F_l_seed_sd", "F_l_bias", "F_l_bias_sigma", "F_l_error", "F_l_error_floor", "F_s", "F_s_sem", "F_s_sem_own", "F_s_seed_sd", "F_s_bias", "F_s_bias_sigma",
        "F_s_error", "F_s_error_floor", "status")


def pareto(rows, key="F_l_error"):
    """Indices of the rows on the front: no other row is both cheaper and more accurate."""
    pts = [(r["wall_time_s"], r[key], k) for k, r in enumerate(rows) if r.get(key) is not None and r.get("wall_time_s")]
    front, best = [], math.inf
    for wall, err, k in sorted(pts):
        if err < best:
            front.append(k)
            best = err
    return front


def se_of(r, sp):
    """A row's SE of F_sp as the table prints it: '~' before a loose one; over n seeds, '(n seeds, sd x)' after."""
    txt = ("" if r.get("F_%s_sem_own" % sp) or r.get("F_%s_sem" % sp) is None else "~") + _fmt(r.get("F_%s_sem" % sp))
    if (r.get("seeds") or 1) > 1 and r.get("F_%s_seed_sd" % sp) is not None:
        txt += " (%d seeds, sd %s)" % (r["seeds"], _fmt(r["F_%s_seed_sd" % sp]))
    return txt


def _fmt(x, f="%.3f"):
    return "n/a" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f % x


def write_outputs(out, rows, ref_rows):
    with open(os.path.join(out, "accuracy_cost.csv"), "w") as fh:
        fh.write(",".join(COLS) + "\n")
        for r in rows:
            fh.write(",".join('"%s"' % r.get(c, "") if c in ("setting", "status") else "" if r.get(c) is None else
                              ("%.6g" % r[c] if isinstance(r[c], float) else str(r[c])) for c in COLS) + "\n")
    md = ["| flow | knob | setting | spheres | wall [s] | M particle-steps/s | F̂_l ± SE | bias vs reference | total error F̂_l | F̂_s ± SE |",
          "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        if r.get("wall_time_s") is None:
            md.append("| %s | %s | %s | | | | %s | | | |" % (r["flow"], r["knob"], r["setting"], r.get("status", "")))
            continue
        total = _fmt(r["F_l_error"]) if r["F_l_error"] is not None else ">= " + _fmt(r["F_l_error_floor"]) if r["F_l_error_floor"] is not None else "n/a"
        md.append("| %s | %s | %s | %d | %.0f%s | %s | %s ± %s | %s ± %s | %s | %s ± %s |"
                  % (r["flow"], r["knob"], r["setting"], r["particles"], r["wall_time_s"], "*" if r.get("beside_other_work") else "", _fmt(r["particle_steps_per_s"] and r["particle_steps_per_s"] / 1e6, "%.2f"),
                     _fmt(r["F_l"]), se_of(r, "l"), _fmt(r["F_l_bias"]), _fmt(r["F_l_bias_sigma"]), total, _fmt(r["F_s"]), se_of(r, "s")))
    md.append("")
    md.append("SE: the run's own standard error of its interior mean (segforce.stats); ~: the series is too short to trust that "
              "(fewer than 20 independent samples), so the looser std sqrt(tau/n), right on average and +-40 % from run to run. "
              "Over several seeds: the mean, SE = sd/sqrt(n) of the seeds, and the total error sqrt(sd^2 + bias^2) of one run; "
              "wall time per run; *: measured beside other work (figure.beside_other_work: the cores' load above the map's own runs).")
    with open(os.path.join(out, "accuracy_cost.md"), "w") as fh:
        fh.write("\n".join(md) + "\n")
    plt = figure._plt()
    flows = sorted(set(r["flow"] for r in rows))
    fig, axes = plt.subplots(1, len(flows), figsize=(5.5 * len(flows), 4.2), squeeze=False)
    for ax, flow in zip(axes[0], flows):
        mine = [r for r in rows if r["flow"] == flow and r.get("F_l_error") is not None and r.get("wall_time_s")]
        floors = [r for r in rows if r["flow"] == flow and r.get("F_l_error_floor") and r.get("wall_time_s")]
        for r in mine + floors:
            style = {"base": ("s", "k"), "reference": ("D", "tab:green"), "preset": ("*", "tab:red")}.get(r["knob"], ("o", "tab:blue"))
            err = r["F_l_error"] if r.get("F_l_error") is not None else r["F_l_error_floor"]
            ax.loglog(r["wall_time_s"], err, style[0], color=style[1], ms=10 if style[0] == "*" else 6,
                      mfc=style[1] if r.get("F_l_error") is not None else "none")  # open: |bias| only, the run has no SE
            short = r["knob"] if r["knob"] in ("base", "reference") else r["setting"]
            ax.annotate(short, (r["wall_time_s"], err), fontsize=6, xytext=(3, 3), textcoords="offset points", annotation_clip=True)
        front = [mine[k] for k in pareto(mine)]
        if front:
            ax.loglog([r["wall_time_s"] for r in front], [r["F_l_error"] for r in front], "-", color="grey", lw=1, label="Pareto front")
            ax.legend(fontsize=7)
        ax.set_xlabel("wall time per run [s]")
        ax.set_ylabel(r"error of interior $\hat F_l$")
        ax.set_title("flow %s: $\\sqrt{SE^2 + bias^2}$ (SE: own, or std$\\sqrt{\\tau/n}$ where the series is short; open: |bias|, no SE)\n%s" % (flow, ref_rows.get(flow, {}).get("setting", "no reference")),
                     fontsize=7)
    figure.save(fig, os.path.join(out, "accuracy_cost"))


def preset_runs(ap, a):
    """--preset-run's {(flow, 'preset <name>'): directory}, each checked: a finished run of one of the map's flows at
    that preset's size."""
    given = {}
    for item in a.preset_run:
        preset, _, d = item.partition("=")
        s = figure.finished_summary(d) if d else None
        if s is None:
            ap.error("--preset-run %s: no finished run in %r (its summary.json with layers)" % (item, d))
        size, flow = s["params"].get("size"), s["flow"]["name"]
        if preset not in a.presets or size != preset:
            ap.error("--preset-run %s: the run in %s is at size %s; give it as %s=DIR, with %s among --presets" % (item, d, size, size, size))
        if preset == a.base and not a.base_args:
            ap.error("--preset-run %s: the %s preset is the base here, whose run the map makes itself (out/runs/); give it a "
                     "directory only as another --base's preset" % (item, preset))
        if flow not in a.flows:
            ap.error("--preset-run %s: the run is of flow %s, not among --flows (%s)" % (item, flow, ",".join(a.flows)))
        given[(flow, "preset " + preset)] = os.path.abspath(d)
    return given


# what a reference run must share with the base: the physics (spheres, material, driving, concentration), not the box,
# the time step or the windows; U is not compared, since the presets scale it with the height (U ~ H^1.5 keeps I)
SAME_PHYSICS = ("d_l", "R", "spread", "rho", "tc", "en", "mu", "phi", "c_l", "cl_profile", "cl_min", "cl_max", "theta", "P0",
                "kv_top", "kv_bottom", "exp_u0")


def _same(x, y):
    """Parameter values equal, None (a summary's unset) and NaN (Params' unset) counting as one."""
    unset = lambda v: v is None or (isinstance(v, float) and math.isnan(v))
    return (unset(x) and unset(y)) or x == y


def reference_runs(ap, a):
    """--reference-run's {flow: (directory, size)}, each checked: a finished run of one of the map's flows with the
    base's physics (SAME_PHYSICS), at most one per flow, not beside --reference-args."""
    given = {}
    for d in a.reference_run:
        s = figure.finished_summary(d)
        if s is None:
            ap.error("--reference-run %s: no finished run there (its summary.json with layers)" % d)
        flow = s["flow"]["name"]
        if flow not in a.flows:
            ap.error("--reference-run %s: the run is of flow %s, not among --flows (%s)" % (d, flow, ",".join(a.flows)))
        if flow in given:
            ap.error("--reference-run %s: flow %s has a reference already (%s)" % (d, flow, given[flow][0]))
        base, _ = make_params(flow, ["--size", a.base] + shlex.split(a.base_args))
        differ = [k for k in SAME_PHYSICS if not _same(s["params"].get(k), getattr(base, k))]
        if differ:
            ap.error("--reference-run %s: its physics is not the base's (%s): a bias against it would measure that" %
                     (d, ", ".join("%s %s against %s" % (k, s["params"].get(k), getattr(base, k)) for k in differ)))
        given[flow] = (os.path.abspath(d), s["params"].get("size"))
    if given and a.reference_args is not None:
        ap.error("--reference-run and --reference-args: one reference per flow (the run given, or one made with the args)")
    return given


def main(argv=None):
    ap = argparse.ArgumentParser(prog="validation/accuracy_cost.py", description=__doc__.split("\n\n")[0])
    ap.add_argument("--base", default="reduced", choices=("smoke", "reduced", "paper"), help="the preset the knobs move from")
    ap.add_argument("--base-args", default="", help="options added to every run (quoted), e.g. a tiny box")
    ap.add_argument("--flows", type=lambda s: s.split(","), default=list(FLOWS))
    ap.add_argument("--knobs", type=lambda s: s.split(","), default=list(KNOBS))
    ap.add_argument("--values", action="append", default=[], metavar="KNOB=V1,V2", help="knob values (module doc); repeatable")
    ap.add_argument("--reference-args", default=None, help="options of the reference run on top of the base (default: 2x L and W, 3x window)")
    ap.add_argument("--reference-run", action="append", default=[], metavar="DIR",
                    help="a flow's reference taken from a finished run in DIR (its flow says which; the base's physics); repeatable")
    ap.add_argument("--presets", type=lambda s: [x for x in s.split(",") if x], default=["smoke", "reduced", "paper"],
                    help="presets to mark (paper only where its run exists already); '' for none")
    ap.add_argument("--preset-run", action="append", default=[], metavar="PRESET=DIR",
                    help="a preset's finished run, taken from DIR (its flow and size say which row); repeatable")
    figure.add_offload_options(ap)
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--seeds", type=int, default=1, help="seeds per setting (1..N) of the base and the knobs; the reference and presets run once")
    ap.add_argument("--dry-run", action="store_true", help="print the runs and stop")
    ap.add_argument("--build", default=os.environ.get("SEGFORCE_BUILD_DIR", os.path.join(SRC, "build")))
    ap.add_argument("--out", default=os.path.join(SRC, "results", "accuracy_cost"))
    a = ap.parse_args(argv)
    if any(x in PATH_OPTIONS for x in shlex.split(a.base_args)):
        ap.error("--base-args: give the runs' path with --offload cpu|cuda (or --gpu), not in --base-args")
    if "--seed" in shlex.split(a.base_args):
        ap.error("--base-args: the seeds are --seeds N's (1..N), not a --seed in --base-args")
    a.path = figure.offload_of(a) or "yade"
    if a.seeds < 1 or a.jobs < 1:
        ap.error("--seeds and --jobs must be >= 1")
    for k in a.knobs:
        if k not in KNOBS:
            ap.error("unknown knob %s; the knobs: %s" % (k, ", ".join(KNOBS)))
    a.preset_dirs = preset_runs(ap, a)
    a.reference_runs = reference_runs(ap, a)
    runs = plan(a)
    for r in runs:
        r["out"] = r.get("given_out") or os.path.join(a.out, "runs", r["flow"], tag_of(r["args"], r["launcher"]))
    if a.dry_run:
        for r in runs:
            print("%-16s %-10s %-40s %s" % (r["flow"], r["knob"], r["label"] + (" seed %d" % r["seed"] if a.seeds > 1 else ""),
                                            "read from " + r["out"] if r.get("only_if_done") else " ".join(r["launcher"] + r["args"])))
        return
    os.makedirs(a.out, exist_ok=True)

    def go(r):
        if r.get("only_if_done") and not os.path.exists(os.path.join(r["out"], "summary.json")):
            return None, "not run (a paper-size run takes days on a CPU: run it once with --out %s)" % r["out"]
        return ensure_run(a.build, r["out"], r["flow"], r["args"], r["launcher"], a.jobs)

    # costliest first (particle-steps), so that with --jobs > 1 no long run starts last and leaves the others' cores idle
    order = sorted(range(len(runs)), key=lambda i: -figure.particle_steps(runs[i]["flow"], runs[i]["args"]))
    with concurrent.futures.ThreadPoolExecutor(max_workers=a.jobs) as pool:
        started = dict(zip(order, pool.map(go, [runs[i] for i in order])))
    done = [started[i] for i in range(len(runs))]
    refs = {r["flow"]: s for r, (s, _) in zip(runs, done) if r["role"] == "reference" and s}
    ref_dirs = {r["flow"]: r["out"] for r in runs if r["role"] == "reference"}
    settings = {}  # (flow, label) -> [(run, summary, status)], a setting's seeds in order
    for r, (s, status) in zip(runs, done):
        settings.setdefault((r["flow"], r["label"]), []).append((r, s, status))
    rows, ref_rows = [], {}
    for group in settings.values():
        r = dict(group[0][0], ref_out=ref_dirs.get(group[0][0]["flow"]), outs=[g[0]["out"] for g in group if g[1]])
        r["is_reference"] = r["role"] == "reference" or r["ref_out"] in r["outs"]  # the reference's run, or a row reading it
        summaries = [g[1] for g in group if g[1]]
        row = measure(r, summaries, refs.get(r["flow"])) if summaries else dict(flow=r["flow"], knob=r["knob"], setting=r["label"])
        row["status"] = "; ".join(sorted(set(g[2] for g in group)))
        if len(summaries) < len(group):  # say so where a seed is missing: the row is then over fewer
            row["status"] += " (%d of %d seeds)" % (len(summaries), len(group))
        if r["is_reference"] and r["role"] != "reference":
            row["status"] += "; the reference's own run: no bias"
        row["jobs"], row["beside_other_work"] = measured_beside(r["outs"])
        moves = [m for x in summaries for m in x.get("path_moves", [])]
        if moves:  # its wall time is the sum of its legs on each machine
            row["status"] += "; moved " + ", ".join("%s -> %s %s" % (m["from"], m["to"], "at t = %.3g s" % m["t"] if m.get("t") is not None else
                                                               "in the gap stage") for m in moves) + \
                ": the wall time spans both machines"
        rows.append(row)
        if r["role"] == "reference":
            ref_rows[r["flow"]] = row
    write_outputs(a.out, rows, ref_rows)
    print(open(os.path.join(a.out, "accuracy_cost.md")).read())
    print("wrote %s/accuracy_cost.csv, .md, .png, .pdf" % a.out)


if __name__ == "__main__":
    main()
