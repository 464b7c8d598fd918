"""The paper's own checks of its method, one command each: the flow scripts run (finished runs are reused), then a table
(interior-mean and per-layer F_l, F_s with errors, each change in units of its error), a plot, and a verdict against
the paper's claim.

    python3 validation/sensitivity.py CHECK [--size reduced|smoke|paper] [--flow FLOW] [--seed 1] [--jobs 1]
                                            [--offload cpu|cuda | --gpu] [--extra "OPTIONS"] [--out results/sensitivity]

(PYTHONPATH=python:build/python). CHECK is one of (the claims are the paper's, section 2 unless said):
    reassign     layers assigned at shear onset only (--reassign-time 0) against assigned then and re-assigned at the
                 start of averaging (the default): "less than 5 %" apart "in all cases"
    half-window  the averaging window halved, same start: the time average "differs by less than 5 %"
    kv           stabilizer gain k_v = 1e-4, 1e-3, 0.01, 0.02, 0.1 kg/s (top and bottom alike; flow b by default):
                 "k_v >= 0.01 kg/s is necessary to maintain the imposed velocity profile"
    k            restoring spring k = 50, 100, 200 N/m: results "not sensitive to k" (no number given: the 5 % of the
                 method checks above is used)
    spread       size spread +-10 % against +-20 %: "does not alter the results" (5 %, as above)
    mu           friction 0.2, 0.5, 0.8: "relatively insensitive ... except for very low friction coefficients
                 (mu <= 0.2)": 0.8 is judged against 0.5 (5 %); 0.2 is reported, the paper expecting a change
    all          every check in turn
--extra passes options to every run (e.g. a tiny box for testing the command); --offload runs new ones through the
offload's resident step (as validation/figure.py's: same physics, and the runs are interchangeable with YADE's). The default flow is (a), the paper's
base case (its F_l ~ 1.3 is far from 0, so 5 % of it is resolvable); kv defaults to flow (b), whose constant
k_v = 0.02 kg/s the paper's sweep is about. Writes OUT/<check>-<flow>-<size>/: table.txt, table.csv, result.json,
<check>.png/.pdf; the runs live in OUT/runs/ and are shared between checks.

Verdict of a 5 % claim, per species, on the interior means (results.interior_means: layers off the walls and within
the model's inertial-number range), d = |F_variant - F_reference|, s = the error of d (the runs' errors added in
quadrature), bound = 0.05 |F_reference|:
    pass          d <= bound
    fail          d - 2 s > bound (the change exceeds the bound by more than twice its error)
    inconclusive  otherwise: the change exceeds the bound but not by more than its error allows; longer runs decide
A check passes if every species and variant passes, fails if one fails, and is inconclusive otherwise. The kv check
judges the profile instead (max |u - u_imposed|/U over the interior layers within PROFILE_TOLERANCE): pass when every
gain >= 0.01 kg/s holds it and every smaller one does not; fail when a gain >= 0.01 does not; inconclusive when a
smaller gain holds it too ("necessary" not shown in that box).
Errors (segforce.stats): a layer's own standard error `F_l_sem` where the run's series gave one (correlation in time
accounted for), otherwise the looser F_l_std sqrt(F_l_tau / n_samples). The interior mean's error is the run's own
(summary.json's interior F_l_sem, from the per-sample interior means) where it has one, else its layers' combined as
independent.
"""
import argparse
import concurrent.futures
import json
import math
import os
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
SRC = os.path.dirname(HERE)
sys.path.insert(0, HERE)
sys.path.insert(0, os.path.join(SRC, "python"))
import figure  # noqa: E402

from segforce import flows, model, stats  # noqa: E402

THRESHOLD = 0.05  # the paper's "less than 5 %"
PROFILE_TOLERANCE = {"parabolic": 0.04}  # |u - u_imposed| / U a held profile stays within (the smoke tests' bounds)
PROFILE_TOLERANCE_DEFAULT = 0.02
KV_NEEDED = 0.01  # kg/s: the paper's smallest gain that holds the profile


def checks(flow, p):
    """Per check: (default flow, reference label, [(label, extra options)], claim, kind). p: the reference run's Params."""
    half = p.avg_start + 0.5 * (p.avg_end - p.avg_start)
    # the halved run must be the reference run cut short: same gap stage and steady-state window (defaults that follow
    # the averaging window are pinned to the reference's)
    same = ["--steady-window", "%r" % p.steady_window_s, "--gap-window", "%r" % p.gap_stage_window, "--gap-max", "%r" % p.gap_stage_max]
    kv = [("k_v = %g kg/s" % v, ["--kv-top", "%g" % v, "--kv-bottom", "%g" % v]) for v in (1e-4, 1e-3, 1e-2, 2e-2, 1e-1)]
    return {
        "reassign": ("linear-gravity", "re-assigned at avg_start", [("re-assigned at avg_start", []), ("shear onset only", ["--reassign-time", "0"])],
                     "layers assigned at shear onset only differ from layers re-assigned at the start of averaging by less than 5 %", "same"),
        "half-window": ("linear-gravity", "window %g-%g s" % (p.avg_start, p.avg_end),
                        [("window %g-%g s" % (p.avg_start, p.avg_end), []), ("window %g-%g s" % (p.avg_start, half), ["--avg-end", "%r" % half] + same)],
                        "halving the averaging window (same start) changes the time average by less than 5 %", "same"),
        "kv": ("exponential", "k_v = 0.02 kg/s", kv, "k_v >= 0.01 kg/s is necessary to maintain the imposed velocity profile", "kv"),
        "k": ("linear-gravity", "k = 100 N/m", [("k = %g N/m" % k, [] if k == 100 else ["--k", "%g" % k]) for k in (50, 100, 200)],
              "the forces are not sensitive to the spring constant k (judged at 5 %)", "same"),
        "spread": ("linear-gravity", "+-10 %", [("+-10 %", []), ("+-20 %", ["--spread", "0.2"])],
                   "a +-20 % size spread does not alter the forces of a +-10 % one (judged at 5 %)", "same"),
        "mu": ("linear-gravity", "mu = 0.5", [("mu = %g" % m, [] if m == 0.5 else ["--mu", "%g" % m]) for m in (0.2, 0.5, 0.8)],
               "the forces are insensitive to friction except for mu <= 0.2 (judged at 5 %; mu = 0.2 reported)", "same"),
    }


def layer_errors(layers, species):
    """Per-layer standard error of F_species (segforce.stats.standard_error: the run's own estimate, else the looser one from
    std, tau and n_samples), and how many layers had their own."""
    se, own = stats.layer_standard_errors(layers, "F_" + species)
    return se, "own standard error in %d of %d layers, std sqrt(tau/n) in %d, none in %d" % (
        int(own.sum()), len(layers), int((~own & np.isfinite(se)).sum()), int(np.isnan(se).sum()))


def interior_mask(layers):
    """The layers of results.interior_means: off the walls, finite forces, within the model's range of I."""
    return np.array([(not l["touches_wall"]) and l["F_l"] is not None and l["F_s"] is not None and bool(l.get("model_in_range", True))
                     for l in layers])


def run_stats(summary):
    """Interior means and errors, per-layer F and errors of one run."""
    layers = summary["layers"]
    inner = interior_mask(layers)
    out = {"z_over_H": [l["z_over_H"] for l in layers], "interior_layers": int(inner.sum())}
    for sp in ("l", "s"):
        F = np.array([np.nan if l["F_" + sp] is None else l["F_" + sp] for l in layers], float)
        err, how = layer_errors(layers, sp)
        out["F_" + sp] = list(F)
        out["F_%s_err" % sp] = list(err)
        out["mean_F_" + sp] = float(np.mean(F[inner])) if inner.any() else float("nan")
        # the interior mean's own standard error (from the series of per-sample interior means, which carries the
        # layers' correlation with each other) where the run has one, else its layers' combined as independent
        own = (summary.get("interior") or {}).get("F_%s_sem" % sp)
        if own is not None and math.isfinite(own):
            out["mean_F_%s_err" % sp], out["error_how_" + sp] = float(own), "the run's own standard error of the interior mean"
        else:
            out["mean_F_%s_err" % sp] = stats.mean_of_independent_error(err[inner])
            out["error_how_" + sp] = "interior layers' errors combined as independent (" + how + ")"
    return out


def verdict(delta, sigma, reference, threshold=THRESHOLD):
    """'pass', 'fail' or 'inconclusive' for a claim |change| < threshold |reference| (see the module's doc)."""
    if not all(math.isfinite(x) for x in (delta, sigma, reference)):
        return "inconclusive"
    bound = threshold * abs(reference)
    if abs(delta) <= bound:
        return "pass"
    if abs(delta) - 2 * sigma > bound:
        return "fail"
    return "inconclusive"


def combine(verdicts):
    if "fail" in verdicts:
        return "fail"
    return "pass" if verdicts and all(v == "pass" for v in verdicts) else "inconclusive"


def imposed_layer_mean(summary):
    """The imposed u averaged over each layer (what the layer's mean u should be) of a controlled flow's run."""
    p, H = summary["params"], summary["H"]
    spec = flows.FLOWS[p["flow"]]
    z = np.array([l["z"] for l in summary["layers"]])
    h = z[1] - z[0] if len(z) > 1 else H
    prof = {"linear": lambda x: model.linear_profile(x, p["U"], H), "exponential": lambda x: model.exponential_profile(x, p["U"], H, u0_over_U=p["exp_u0"]),
            "parabolic": lambda x: model.parabolic_profile(x, p["U"], H)}[spec.velocity]
    out = []
    for zc in z:
        x = np.linspace(max(0.0, zc - h / 2), min(H, zc + h / 2), 201)
        out.append(float(np.mean(prof(x).u)) if x[-1] > x[0] else float("nan"))
    return np.array(out)


def profile_deviation(summary):
    """max over interior layers of |u - u_imposed| / U."""
    inner = np.array([not l["touches_wall"] and l["u"] is not None for l in summary["layers"]])
    u = np.array([np.nan if l["u"] is None else l["u"] for l in summary["layers"]])
    dev = np.abs(u - imposed_layer_mean(summary))[inner] / summary["params"]["U"]
    return float(np.max(dev)) if len(dev) else float("nan")


def analyse(check, flow, size, variants, reference, claim, kind, summaries):
    """The check's result: rows per variant and the verdict."""
    by_label = {label: run_stats(s) for (label, _), s in zip(variants, summaries)}
    ref = by_label[reference]
    rows, verdicts = [], []
    for (label, extra), s in zip(variants, summaries):
        st = by_label[label]
        # each run's own layers: two runs of a lid flow can hold different counts (a top layer that one lid reaches)
        row = {"variant": label, "options": " ".join(extra), "run": s.get("_dir"), "interior_layers": st["interior_layers"], "z_over_H": st["z_over_H"],
               "wall_time_s": s.get("wall_time_s"), "steady": (s.get("steady") or {}).get("averaging_before_steady") is False}
        for sp in ("l", "s"):
            d = st["mean_F_" + sp] - ref["mean_F_" + sp]
            sig = math.hypot(st["mean_F_%s_err" % sp], ref["mean_F_%s_err" % sp])
            row.update({"F_" + sp: st["mean_F_" + sp], "F_%s_err" % sp: st["mean_F_%s_err" % sp], "dF_" + sp: d,
                        "dF_%s_in_errors" % sp: d / sig if sig > 0 else float("nan"),
                        "dF_%s_relative" % sp: d / abs(ref["mean_F_" + sp]) if ref["mean_F_" + sp] else float("nan"),
                        "layers_F_" + sp: st["F_" + sp], "layers_F_%s_err" % sp: st["F_%s_err" % sp]})
            if kind == "same" and label != reference and not (check == "mu" and "0.2" in label):
                v = verdict(d, sig, ref["mean_F_" + sp])
                row["verdict_F_" + sp] = v
                verdicts.append(v)
        if kind == "kv":
            row["profile_deviation"] = profile_deviation(s)
            row["kv"] = float(extra[1])
        rows.append(row)
    result = {"check": check, "flow": flow, "size": size, "claim": claim, "reference": reference, "threshold": THRESHOLD,
              "error_how": "F_l: %s; F_s: %s" % (ref["error_how_l"], ref["error_how_s"]), "rows": rows}
    if kind == "kv":
        tol = PROFILE_TOLERANCE.get(flow, PROFILE_TOLERANCE_DEFAULT)
        held = {r["kv"]: r["profile_deviation"] <= tol for r in rows}
        needed_hold = [held[k] for k in held if k >= KV_NEEDED]
        fails = [k for k in sorted(held) if k < KV_NEEDED and not held[k]]
        holds_below = [k for k in sorted(held) if k < KV_NEEDED and held[k]]
        smallest = min((k for k in held if all(held[j] for j in held if j >= k)), default=None)  # every larger gain holds too
        result["profile_tolerance"], result["smallest_gain_held"] = tol, smallest
        # the claim reproduced: the paper's gains hold the profile and every smaller one does not; a smaller one that
        # holds it too leaves "necessary" unconfirmed in this box (inconclusive); the paper's gains failing: fail
        result["verdict"] = "fail" if not all(needed_hold) else "inconclusive" if holds_below or not fails else "pass"
        fmt = lambda ks: ", ".join("%g" % k for k in ks)
        result["note"] = "k_v >= %g kg/s %s the profile within %g U" % (KV_NEEDED, "holds" if all(needed_hold) else "does NOT hold", tol)
        if fails:
            result["note"] += "; below it, it is not held at %s kg/s" % fmt(fails)
        if holds_below:
            result["note"] += "; it is held at %s kg/s too" % fmt(holds_below)
        if smallest is not None:
            result["note"] += " (from %g kg/s up every gain holds it)" % smallest
        result["note"] += (": consistent with the claim that >= %g is necessary" % KV_NEEDED if result["verdict"] == "pass" else
                           ": the claim's 'necessary' is not reproduced in this box" if all(needed_hold) else "")
    else:
        result["verdict"] = combine(verdicts)
        if check == "mu":
            r02 = next((r for r in rows if "0.2" in r["variant"]), None)
            if r02:
                result["note"] = "mu = 0.2 (where the paper expects sensitivity): F_l %+.3g (%.2g errors), F_s %+.3g from mu = 0.5" % (
                    r02["dF_l"], r02["dF_l_in_errors"], r02["dF_s"])
    return result


def table_text(result):
    lines = ["%s check, flow %s, %s size: %s" % (result["check"], result["flow"], result["size"], result["claim"]),
             "reference: %s; errors: %s; change in units of the change's error" % (result["reference"], result["error_how"])]
    head = "%-26s %15s %15s %8s %8s %7s %7s" % ("variant", "F_l (interior)", "F_s (interior)", "dF_l/err", "dF_s/err", "dF_l %", "dF_s %")
    if result["check"] == "kv":
        head += " %9s" % "max|du|/U"
    lines.append(head)
    for r in result["rows"]:
        line = "%-26s %7.3f+-%-6.3f %7.3f+-%-6.3f %8.2f %8.2f %7.1f %7.1f" % (
            r["variant"], r["F_l"], r["F_l_err"], r["F_s"], r["F_s_err"], r["dF_l_in_errors"], r["dF_s_in_errors"],
            100 * r["dF_l_relative"], 100 * r["dF_s_relative"])
        if "profile_deviation" in r:
            line += " %9.4f" % r["profile_deviation"]
        verdicts = [r[k] for k in ("verdict_F_l", "verdict_F_s") if k in r]
        if verdicts:
            line += "  " + "/".join(verdicts)
        lines.append(line)
    lines.append("per layer (z/H: F_l +- err | F_s +- err):")
    for r in result["rows"]:
        cells = ["%.2f: %.2f+-%.2f | %.2f+-%.2f" % (z, fl, el, fs, es) for z, fl, el, fs, es in
                 zip(r["z_over_H"], r["layers_F_l"], r["layers_F_l_err"], r["layers_F_s"], r["layers_F_s_err"])]
        lines.append("  %-24s %s" % (r["variant"], "; ".join(cells)))
    lines.append("verdict: %s%s" % (result["verdict"].upper(), " (" + result["note"] + ")" if result.get("note") else ""))
    return "\n".join(lines)


def write(result, out):
    os.makedirs(out, exist_ok=True)
    with open(os.path.join(out, "table.txt"), "w") as f:
        f.write(table_text(result) + "\n")
    cols = ["variant", "options", "F_l", "F_l_err", "F_s", "F_s_err", "dF_l", "dF_l_in_errors", "dF_l_relative", "dF_s", "dF_s_in_errors",
            "dF_s_relative", "profile_deviation", "verdict_F_l", "verdict_F_s", "interior_layers", "run"]
    with open(os.path.join(out, "table.csv"), "w") as f:
        f.write(",".join(cols) + "\n")
        for r in result["rows"]:
            f.write(",".join('"%s"' % r.get(c, "") if isinstance(r.get(c, ""), str) else "%.8g" % r[c] if isinstance(r.get(c), float) else str(r.get(c, ""))
                             for c in cols) + "\n")
    from segforce import results
    results.write_json(os.path.join(out, "result.json"), result)
    plot(result, os.path.join(out, result["check"]))


def plot(result, path):
    plt = figure._plt()
    panels = 3 if result["check"] == "kv" else 2
    fig, axes = plt.subplots(1, panels, figsize=(4.2 * panels, 4.2), squeeze=False)
    axes = axes[0]
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i, r in enumerate(result["rows"]):
        for ax, sp in zip(axes[:2], ("l", "s")):
            err = np.array(r["layers_F_%s_err" % sp], float)  # None (no estimate) reads as NaN: no bar there
            ax.errorbar(r["layers_F_" + sp], np.array(r["z_over_H"]) + 0.01 * (i - len(result["rows"]) / 2),
                        xerr=err if np.isfinite(err).any() else None, fmt="o-",
                        ms=4, lw=1, capsize=2, color=colours[i % len(colours)], label=r["variant"])
    for ax, sp in zip(axes[:2], ("l", "s")):
        ax.set_xlabel(r"$\hat F_%s$" % sp)
        ax.set_ylabel("z/H")
    axes[0].legend(fontsize=7)
    if result["check"] == "kv":
        kv = [r["kv"] for r in result["rows"]]
        axes[2].semilogx(kv, [r["profile_deviation"] for r in result["rows"]], "ko-")
        axes[2].axhline(result["profile_tolerance"], color="grey", ls=":")
        axes[2].axvline(KV_NEEDED, color="grey", ls="--")
        axes[2].set_xlabel(r"$k_v$ [kg/s]")
        axes[2].set_ylabel(r"max $|u - u_{imposed}|/U$ (interior)")
    fig.suptitle("%s, flow %s, %s size: %s" % (result["check"], result["flow"], result["size"], result["verdict"].upper()), fontsize=9)
    figure.save(fig, path)
    plt.close(fig)


def run_check(check, a):
    base_flow = a.flow
    probe, _ = flows.make_params(base_flow or "linear-gravity", ["--size", a.size] + a.extra)
    default_flow, reference, variants, claim, kind = checks(base_flow, probe)[check]
    flow = base_flow or default_flow
    p, _ = flows.make_params(flow, ["--size", a.size] + a.extra)
    _, reference, variants, claim, kind = checks(flow, p)[check]
    jobs = [(flow, a.extra + extra) for _, extra in variants]
    with concurrent.futures.ThreadPoolExecutor(max_workers=a.jobs) as pool:
        dirs = list(pool.map(lambda j: figure.ensure_run(a.build, a.out, a.size, j[0], j[1], a.seed, figure.offload_of(a), a.jobs)[0], jobs))
    summaries = []
    for d in dirs:
        with open(os.path.join(d, "summary.json")) as f:
            s = json.load(f)
        s["_dir"] = d
        summaries.append(s)
    result = analyse(check, flow, a.size, variants, reference, claim, kind, summaries)
    out = os.path.join(a.out, "%s-%s-%s" % (check, flow, a.size))
    write(result, out)
    print(table_text(result))
    print("wrote %s (table.txt, table.csv, result.json, %s.png/.pdf)\n" % (out, check))
    return result


def main(argv=None):
    ap = argparse.ArgumentParser(prog="validation/sensitivity.py", description=__doc__.split("\n")[0])
    ap.add_argument("check", choices=["reassign", "half-window", "kv", "k", "spread", "mu", "all"])
    ap.add_argument("--size", choices=("smoke", "reduced", "paper"), default="reduced")
    ap.add_argument("--flow", choices=sorted(flows.FLOWS), default=None, help="flow to check (default: per check, see above)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--jobs", type=int, default=1, help="runs at the same time")
    figure.add_offload_options(ap)
    ap.add_argument("--extra", default="", help="options added to every run, e.g. \"--L 4 --W 3 --H 8\"")
    ap.add_argument("--build", default=os.environ.get("SEGFORCE_BUILD_DIR", os.path.join(SRC, "build")))
    ap.add_argument("--out", default=os.path.join(SRC, "results", "sensitivity"))
    a = ap.parse_args(argv)
    a.extra = a.extra.split()
    a.out = os.path.abspath(a.out)
    names = ["reassign", "half-window", "kv", "k", "spread", "mu"] if a.check == "all" else [a.check]
    results = [run_check(n, a) for n in names]
    return 0 if all(r["verdict"] != "fail" for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
