"""Results of a flow run: per-layer DEM forces and flow fields beside the model, as summary.json, profiles.csv
and a plot. Plain Python (numpy, matplotlib): also used to re-plot a finished run without YADE."""
import csv
import json
import math
import os
import platform
import socket
import subprocess

import numpy as np

from segforce import model, stats
from segforce.constants import G0
from segforce.sampler import SERIES_FIELDS

COLUMNS = ("z", "z_over_H", "u", "u_std", "gdot", "gdot_std", "dgdz", "p", "p_std", "dpdz", "c_l", "c_l_std", "phi", "I",
           "N_l", "N_s", "n_samples", "F_l", "F_l_std", "F_s", "F_s_std", "model_F_l", "model_F_s", "model_F_l_sigma",
           "model_F_s_sigma", "model_valid", "model_negative_A", "imposed_F_l", "imposed_F_s", "sum_rule_residual", "touches_wall",
           "model_in_range")
# The statistical error of F_l, F_s from each layer's own time series (segforce.stats; NaN where it cannot be
# trusted), their integrated autocorrelation times [samples], and whether the layer passes every rule of
# reliability() (its reasons are in summary.json's "unreliable_layers").
COLUMNS += ("F_l_sem", "F_s_sem", "F_l_tau", "F_s_tau", "reliable")
# The same for the sampled fields whose series the sampler keeps (segforce.sampler.SERIES_FIELDS), and phi's spread
FIELD_ERROR_COLUMNS = ("phi_std",) + tuple(f + k for f in SERIES_FIELDS for k in ("_sem", "_tau"))
COLUMNS += FIELD_ERROR_COLUMNS
# Fewer spheres of a species in a layer than this: its centre of mass, and so F_res, jumps with single contacts
# (the paper's layers hold hundreds; a smoke layer ~30 large and ~250 small at c_l = 0.5)
MIN_SPHERES = 10
# A layer's |gdot| below this share of the profile's largest, within 2 standard errors of 0, or of the other sign
# than a neighbour's (the zero lies within a layer spacing): the model's kinematic term (p/gdot) dgdot/dz is near its
# singularity there (the paper's flow c at mid-height; in a 3-layer box the zero falls between layer centres)
GDOT_NEAR_ZERO = 0.05


def clean(x):
    """JSON has no NaN: write null."""
    if isinstance(x, dict):
        return {k: clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple, np.ndarray)):
        return [clean(v) for v in x]
    if isinstance(x, (np.floating, float)):
        return None if not math.isfinite(float(x)) else float(x)
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x


def write_json(path, data):
    tmp = path + ".tmp"
    with open(tmp, "w") as f:
        json.dump(clean(data), f, indent=1, allow_nan=False)
    os.replace(tmp, path)


def imposed_fields(p, H, z, pressure_mean):
    """gdot, dgdz, p, dpdz of the imposed profiles of a controlled flow on heights z (the model's 'imposed' curve)."""
    spec = p.spec
    v = model.imposed_profile(spec.velocity, z, p.U, H, u0_over_U=p.exp_u0)
    if spec.gravity == "z":
        pr = model.lithostatic_pressure(z, p.overburden, H, p.rho, phi=p.phi, g=G0)
        return v.gdot, v.dgdz, pr.p, pr.dpdz
    return v.gdot, v.dgdz, np.full_like(z, pressure_mean), np.zeros_like(z)


def layer_table(p, H, fields, forces, cos_theta, series=None):
    """Per-layer rows: measured fields (sampler), DEM forces (LayerRestoringForce.profile()) and the model; with
    series (LayerRestoringForce.series()), the forces' standard errors and reliability (rows['reasons'])."""
    F = {k: np.asarray(forces[k], float) for k in ("F_l", "F_l_std", "F_s", "F_s_std", "N_l", "N_s", "n_l", "sum_rule_residual")}
    n = len(F["F_l"])
    # One grid, the restoring force's: the sampler took it at the first sample, and the force's one re-assignment (the
    # step after) may have added a layer on top (a dilated bed) or emptied the top one. Rows are the force's layers up
    # to the last one with fields or force samples; one the sampler never saw has forces and no fields (NaN); a
    # sampled layer the force no longer has is left out.
    zf, zF = np.asarray(fields["z"], float)[:n], np.asarray(forces["z"], float)
    nf = len(zf)
    if np.any(np.abs(zf - zF[:nf]) > 1e-9):
        raise ValueError("the fields' layer centres %s m are not the restoring force's %s m" % (zf, zF))
    seen = (np.arange(n) < nf) | (F["n_l"] > 0)
    n = int(np.nonzero(seen)[0].max()) + 1 if seen.any() else 0
    F = {k: v[:n] for k, v in F.items()}
    z = np.concatenate([zf, zF[nf:n]])  # the sampler's centres where it has the layer (the same to rounding)
    f = {k: np.concatenate([np.asarray(v, float)[:n], np.full(max(0, n - nf), np.nan)]) for k, v in fields.items() if k not in ("z", "samples")}
    cl = f["c_l"]
    usable = np.isfinite(f["p"]) & np.isfinite(f["gdot"]) & np.isfinite(cl) & (f["p"] >= 0)
    usable &= np.isfinite(f["dpdz"]) & np.isfinite(f["dgdz"])
    # the gradients are the sampler's (over the layers' solid centroids), not redone over the nominal centres z
    pred = model.predict_profile(z, np.where(usable, f["p"], 1.0), np.where(usable, f["gdot"], 1.0), np.clip(np.nan_to_num(cl), 0, 1),
                                 dpdz=np.where(usable, f["dpdz"], 0.0), dgdz=np.where(usable, f["dgdz"], 0.0),
                                 R=p.R, d_l=p.d_l, rho=p.rho, cos_theta=cos_theta, sigma_p=np.nan_to_num(f["p_std"]),
                                 sigma_gdot=np.nan_to_num(f["gdot_std"]), sigma_cl=np.nan_to_num(f["c_l_std"]))
    valid = np.asarray(pred.valid) & usable
    d_bar = cl * p.d_l + (1 - cl) * p.d_s
    with np.errstate(invalid="ignore", divide="ignore"):
        I = np.abs(f["gdot"]) * d_bar / np.sqrt(f["p"] / p.rho)
    rows = dict(z=z, z_over_H=z / H, u=f["u"], u_std=f["u_std"], gdot=f["gdot"], gdot_std=f["gdot_std"], dgdz=f["dgdz"], p=f["p"],
                p_std=f["p_std"], dpdz=f["dpdz"], c_l=cl, c_l_std=f["c_l_std"], phi=f["phi"], I=I, N_l=F["N_l"], N_s=F["N_s"],
                n_samples=F["n_l"], F_l=F["F_l"], F_l_std=F["F_l_std"], F_s=F["F_s"], F_s_std=F["F_s_std"],
                model_F_l=np.where(valid, pred.F_l, np.nan), model_F_s=np.where(valid, pred.F_s, np.nan),
                model_F_l_sigma=np.where(valid, pred.sigma_l, np.nan), model_F_s_sigma=np.where(valid, pred.sigma_s, np.nan),
                model_valid=valid, model_negative_A=np.asarray(pred.negative_A), sum_rule_residual=F["sum_rule_residual"])
    nan = np.full(n, np.nan)  # fields of a sampler that kept no series (or a summary re-read from an older run)
    rows.update({k: f.get(k, nan) for k in FIELD_ERROR_COLUMNS})
    if p.spec.controlled:
        gdot, dgdz, pr, dpdz = imposed_fields(p, H, z, np.nanmean(f["p"]))
        nominal_cl = np.array([p.cl_at(min(1.0, max(0.0, x))) for x in z / H])
        imp = model.predict_profile(z, pr, gdot, nominal_cl, R=p.R, d_l=p.d_l, rho=p.rho, cos_theta=cos_theta, dpdz=dpdz, dgdz=dgdz)
        ok = np.asarray(imp.valid)
        rows["imposed_F_l"], rows["imposed_F_s"] = np.where(ok, imp.F_l, np.nan), np.where(ok, imp.F_s, np.nan)
    else:
        rows["imposed_F_l"] = rows["imposed_F_s"] = np.full(n, np.nan)
    # layers touching a wall or the free surface are biased: reported, kept out of interior assertions. The layer
    # grid need not end at H: a layer whose top edge comes within d_l/2 of the top wall is biased too
    h = z[1] - z[0] if n > 1 else H
    top = H - p.d_l / 2
    if p.spec.top == "free" and np.nanmax(f["phi"], initial=0.0) > 0:
        # a free surface rises and roughens as the bed dilates: place it at the bed's dense-equivalent height
        # (solid volume over the bulk packing fraction) and keep every layer reaching within d_l of it out
        phi = np.nan_to_num(f["phi"])
        top = min(H, h * phi.sum() / phi.max()) - p.d_l
    rows["touches_wall"] = (z - h / 2 <= 1e-12) | (z + h / 2 >= top - 1e-9)
    # layers below the inertial numbers the model is valid for (model.FIT_I_MIN): kept, flagged, left out of means
    rows["model_in_range"] = np.isfinite(I) & (I >= model.FIT_I_MIN)
    rows.update(series_errors(series, n))
    rows["reasons"] = reliability(rows)
    rows["reliable"] = np.array([not r for r in rows["reasons"]])
    return rows


def series_errors(series, n):
    """F_l_sem, F_s_sem, F_l_tau, F_s_tau of n layers from LayerRestoringForce.series() (segforce.stats), with
    'sem_reasons_l', 'sem_reasons_s': why a layer's estimate is missing ('' where it is there)."""
    out = {}
    for sp in ("l", "s"):
        values = (series or {}).get("F_" + sp, [])
        est = [stats.mean_error(values[i]) if i < len(values) else None for i in range(n)]
        out["F_%s_sem" % sp] = np.array([e.sem if e else np.nan for e in est])
        out["F_%s_tau" % sp] = np.array([e.tau if e else np.nan for e in est])
        out["sem_reasons_" + sp] = [(e.reason if e else "no time series recorded") for e in est]
    return out


def reliability(rows):
    """Per layer, the reasons (strings) why its DEM forces or its model prediction should not be trusted; an empty
    list where there is none. 'DEM: ...' are about the measurement, 'model: ...' about the prediction."""
    gd = np.abs(rows["gdot"])
    gd_max = np.nanmax(gd, initial=0.0)
    sign = np.sign(rows["gdot"])
    crossing = np.zeros(len(gd), bool)  # gdot changes sign between this layer and a neighbour
    flip = np.nonzero(sign[:-1] * sign[1:] < 0)[0]
    crossing[flip] = crossing[flip + 1] = True
    out = []
    for i in range(len(rows["z"])):
        why = []
        nl, ns = rows["N_l"][i], rows["N_s"][i]
        if rows["touches_wall"][i]:
            why.append("DEM: touches a wall or the free surface (biased; kept out of the interior means)")
        if nl == 0 or ns == 0:
            why.append("DEM: holds %s (N_l = %d, N_s = %d): no restoring force, no F" % ("no sphere" if nl + ns == 0 else "one species only", nl, ns))
        else:
            for name, cnt in (("large", nl), ("small", ns)):
                if cnt < MIN_SPHERES:
                    why.append("DEM: only %d %s sphere%s (< %d): its centre of mass jumps with single contacts" % (cnt, name, "" if cnt == 1 else "s", MIN_SPHERES))
            for sp in ("l", "s"):
                if rows["sem_reasons_" + sp][i]:
                    why.append("DEM: no standard error of F_%s: %s" % (sp, rows["sem_reasons_" + sp][i]))
        if not rows["model_valid"][i]:
            why.append("model: not evaluated (a field it needs is missing, or gdot = 0)")
        else:
            n = max(rows["n_samples"][i], 1)
            se = rows["gdot_std"][i] / math.sqrt(n) if math.isfinite(rows["gdot_std"][i]) else 0.0
            if gd[i] < GDOT_NEAR_ZERO * gd_max or gd[i] < 2 * se or crossing[i]:
                why.append("model: |gdot| = %.3g 1/s is near 0 (largest %.3g 1/s%s): the kinematic term (p/gdot) dgdot/dz is near "
                           "its singularity" % (gd[i], gd_max, "; it changes sign next to this layer" if crossing[i] else ""))
            if rows["model_negative_A"][i]:
                why.append("model: A < 0, where the tanh form misses the intruder limit")
        out.append(why)
    return out


def interior_layers(rows):
    """(mask of the interior layers: off the walls, with both forces, within the model's range of I; how many were left
    out for I alone). The layers of every interior mean."""
    inner = ~rows["touches_wall"] & np.isfinite(rows["F_l"]) & np.isfinite(rows["F_s"])
    return inner & rows["model_in_range"], int((inner & ~rows["model_in_range"]).sum())


def interior_error(values, layers):
    """(mean_error's estimate, se, own) of the mean of the per-sample interior means of a force's series (values: per
    layer, per sample; layers: indices). se is mean_error's own SE where it gives one (own = True), else the looser
    std sqrt(tau/n) of stats.standard_error with the tau it measured (own = False; NaN where there is no tau either)."""
    return mean_series_error(stats.profile_mean_series(values, layers))


def mean_series_error(x):
    """interior_error's (estimate, se, own) from the series x of the per-sample interior means."""
    e = stats.mean_error(x)
    std = float(np.std(x, ddof=1)) if len(x) > 1 else math.nan
    se, own = stats.standard_error(e.sem, std, e.tau, len(x))
    return e, float(se), bool(own)


def interior_errors_of_run(run_dir):
    """{'F_l': (se, own), 'F_s': ...} of a finished run's interior means, from its summary.json and series.npz (for
    summaries written before interior_means kept F_x_se); None without a series."""
    path = os.path.join(run_dir, "series.npz")
    if not os.path.exists(path):
        return None
    with open(os.path.join(run_dir, "summary.json")) as fh:
        rows = rows_of(json.load(fh))
    z = np.load(path)
    layers = np.nonzero(interior_layers(rows)[0])[0]
    return {sp: interior_error(z[sp], layers)[1:] for sp in ("F_l", "F_s")}


def interior_means(rows, series=None):
    """Means over the interior layers; with series (LayerRestoringForce.series()), the standard errors of the DEM
    means, from the series of the per-sample interior means (which carries the layers' correlation with each other):
    F_x_sem where the series is long enough to trust (else None and the reason), F_x_se always where a tau exists
    (F_x_sem, or the looser std sqrt(tau/n): F_x_se_own false)."""
    inner, excluded = interior_layers(rows)
    if not inner.any():
        return {"layers": 0, "out_of_model_range": excluded, "I_min": model.FIT_I_MIN}
    out = {"layers": int(inner.sum()), "out_of_model_range": excluded, "I_min": model.FIT_I_MIN}
    for k in ("F_l", "F_s", "model_F_l", "model_F_s", "imposed_F_l", "imposed_F_s", "I"):
        v = rows[k][inner]
        out[k] = float(np.nanmean(v)) if np.isfinite(v).any() else None
    if "reliable" in rows:
        out["unreliable_layers"] = int((~rows["reliable"][inner]).sum())
    if series is not None:
        layers = np.nonzero(inner)[0]
        for sp in ("l", "s"):
            values = series.get("F_" + sp, [])
            x = stats.profile_mean_series(values, layers) if len(values) >= len(rows["z"]) else None
            e, se, own = mean_series_error(x) if x is not None else (None, math.nan, False)
            out["F_%s_sem" % sp] = e.sem if e and math.isfinite(e.sem) else None
            out["F_%s_se" % sp], out["F_%s_se_own" % sp] = (se if math.isfinite(se) else None), own
            out["F_%s_tau" % sp] = e.tau if e and math.isfinite(e.tau) else None
            out["F_%s_sem_reason" % sp] = e.reason if e else "no time series recorded"
            b = stats.blocking_error(x) if e else None
            out["F_%s_sem_blocking" % sp] = b.sem if b and b.reliable else None  # a cross-check of the first
    return out


def lid_summary(heights, pressure_over_P0=None):
    """The lid's height over the samples [m] (and its mean pressure over P0, smooth lids), or None without a lid."""
    if not len(heights):
        return None
    h = np.array(heights)
    out = {"mean_height": h.mean(), "std_height": h.std(), "relative_fluctuation": h.std() / h.mean(), "min_height": h.min(), "max_height": h.max()}
    if pressure_over_P0 is not None:
        out["mean_pressure_over_P0"] = pressure_over_P0
    return out


def _mean_error(rows, field, sel):
    """Standard error of the mean of `field` over the layers sel (independent layers), or None where a layer has none."""
    se = stats.standard_error(rows[field + "_sem"], rows[field + "_std"], rows[field + "_tau"], rows["n_samples"])[0][sel]
    err = stats.mean_of_independent_error(se)
    return err if math.isfinite(err) else None


def _scaled(x, factor):
    return None if x is None else x * factor


def state_summary(p, bed, rows):
    """The state the flow ran at: the interior mean pressure in units of rho phi g0 H (phi = Params.phi, H the nominal
    height: the scale the paper's P0 are given in), i.e. the sampler's time-averaged p of each layer not touching a
    wall, averaged over those layers with equal weights; their mean phi; and for the fixed-gap flows the target
    pressure of the gap stage and what that stage did."""
    inner = ~rows["touches_wall"] & np.isfinite(rows["p"])
    scale = p.rho * p.phi * G0 * p.height
    out = {"how": "mean over the layers not touching a wall of the time-averaged p (sampler), in units of rho phi g0 H "
                  "with phi = %g and the nominal H = %g m" % (p.phi, p.height),
           "layers": int(inner.sum()),
           "p_over_rho_phi_g0_H": float(np.mean(rows["p"][inner]) / scale) if inner.any() else None,
           # its error: each layer's standard error from its own series (segforce.stats.standard_error), the layers taken
           # as independent; none where a layer has none (too few samples, or a run resumed from a checkpoint without series)
           "p_error_over_rho_phi_g0_H": _scaled(_mean_error(rows, "p", inner) if inner.any() else None, 1 / scale),
           "phi_interior": float(np.nanmean(rows["phi"][inner])) if inner.any() else None,
           "target_p_over_rho_phi_g0_H": None}
    if p.spec.top == "fixed":
        P0, how = p.gap_pressure
        out.update(target_p_over_rho_phi_g0_H=P0 / scale, target_how=how, gap_stage=bed.gap_stage)
    return out


def machine(threads=None, gpu=None):
    """Where a run or a report was made: host, platform, cores, CPU model, memory; the run's threads (-j) and GPU
    (the offload's device description, for a run on the CUDA path) where given, else the GPUs nvidia-smi lists.
    Timings mean nothing without it: the same run is 2x apart between this project's VM and a GPU host's cores."""
    m = {"hostname": socket.gethostname(), "platform": platform.platform(), "cores": os.cpu_count()}
    try:
        with open("/proc/cpuinfo") as f:
            m["cpu"] = next((l.split(":", 1)[1].strip() for l in f if l.startswith("model name")), "")
        with open("/proc/meminfo") as f:
            m["memory_GiB"] = round(int(next(l for l in f if l.startswith("MemTotal")).split()[1]) / 2 ** 20, 1)
    except (OSError, StopIteration):
        pass
    if threads is not None:
        m["threads"] = threads
    if gpu is not None:
        m["gpu"] = gpu
        return m
    try:
        gpus = subprocess.run(["nvidia-smi", "-L"], capture_output=True, text=True, timeout=20)
        if gpus.returncode == 0 and gpus.stdout.strip():
            m["gpus"] = gpus.stdout.strip().splitlines()
    except (OSError, subprocess.TimeoutExpired):
        pass
    return m


def summary(p, bed, fields, forces, run_info, lid_heights, lid_pressure_over_P0=None, series=None):
    """summary.json's content and the per-layer rows of a finished run, from the sampler's fields, the restoring
    force's profile() and series() and what the driver measured of the run itself (run_info: versions, steps,
    wall times, engines, health checks, and the diagnostics of segforce.diagnostics if any)."""
    cos_theta = forces["cos_theta"]
    rows = layer_table(p, bed.H, fields, forces, cos_theta, series)
    n = len(bed.ids)
    wall, settle = run_info["wall_time_s"], run_info["settling_wall_time_s"]
    out = {
        "flow": {"id": p.spec.id, "name": p.flow, "title": p.spec.title}, "params": p.as_dict(), "changes": list(p.changes),
        "versions": run_info["versions"], "seed": p.seed, "particles": n, "steps": run_info["steps"], "wall_time_s": wall,
        "settling_wall_time_s": settle, "particle_steps_per_s": n * run_info["steps"] / (wall - settle) if wall > settle else None,
        "H": bed.H, "H_over_d_l": bed.H / p.d_l, "cos_theta": cos_theta, "samples": fields["samples"], "engines": run_info["engines"],
        "lid": lid_summary(lid_heights, lid_pressure_over_P0), "checks": {"health_checks_passed": run_info["health_checks_passed"]},
        "interior": interior_means(rows, series), "state": state_summary(p, bed, rows), "steady": run_info.get("steady"),
        "cost": run_info.get("cost"), "machine": run_info.get("machine"), "path_moves": run_info.get("path_moves") or [],
        "layers": [{c: rows[c][i] for c in COLUMNS} for i in range(len(rows["z"]))],
        "unreliable_layers": [{"layer": i, "z": rows["z"][i], "reasons": r} for i, r in enumerate(rows["reasons"]) if r],
    }
    out["checks"].update(run_info.get("diagnostics") or {})
    return out, rows


def write_run(out_dir, summary_data, rows):
    """A finished run's files: summary.json, profiles.csv and forces.png/.pdf. Returns None, or why there is no plot
    (a machine without matplotlib, e.g. the YADE bundle of a GPU machine: plot_run() draws it later elsewhere)."""
    write_json(os.path.join(out_dir, "summary.json"), summary_data)
    write_csv(os.path.join(out_dir, "profiles.csv"), rows)
    try:
        import matplotlib  # noqa: F401
    except ImportError as e:
        return "no forces.png: %s; draw it where matplotlib is: PYTHONPATH=python python3 -m segforce.results %s" % (e, out_dir)
    plot(os.path.join(out_dir, "forces.png"), rows, summary_data["cos_theta"], _title(summary_data))
    return None


def _title(s):
    prm = s["params"]
    return "flow (%s) %s, R = %g, %s size, %d spheres, %g-%g s" % (s["flow"]["id"], s["flow"]["title"], prm["R"], prm["size"], s["particles"],
                                                                   prm["avg_start"], prm["avg_end"])


def plot_run(out_dir):
    """forces.png/.pdf of a finished run, drawn again from its summary.json."""
    with open(os.path.join(out_dir, "summary.json")) as fh:
        s = json.load(fh)
    plot(os.path.join(out_dir, "forces.png"), rows_of(s), s["cos_theta"], _title(s))


def rows_of(summary_data):
    """The per-layer rows (numpy arrays by column; NaN for none) back from summary.json's layers."""
    flags = ("model_valid", "model_negative_A", "touches_wall", "model_in_range", "reliable")  # None there: false, not NaN
    return {c: np.array([bool(l.get(c)) for l in summary_data["layers"]]) if c in flags else
            np.array([np.nan if l.get(c) is None else float(l[c]) for l in summary_data["layers"]]) for c in COLUMNS}


def write_csv(path, rows):
    n = len(rows["z"])
    tmp = path + ".tmp"
    with open(tmp, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(COLUMNS)
        for i in range(n):
            w.writerow(["%.10g" % rows[c][i] if not isinstance(rows[c][i], (bool, np.bool_)) else int(rows[c][i]) for c in COLUMNS])
    os.replace(tmp, path)


def plot(path, rows, cos_theta, title):
    """F_l, F_s and I against z/H (segforce.plots: the same panels as the published figures), as PNG and PDF."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from segforce import plots

    fig, axes = plt.subplots(1, 3, figsize=(11, 4.6), sharey=True)
    handles = plots.force_panel(axes[0], rows, "l", cos_theta) + plots.force_panel(axes[1], rows, "s", cos_theta)
    plots.inertial_panel(axes[2], rows)
    axes[0].set_ylabel("z/H")
    plots.shade_below_model_range(axes, rows)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout(rect=(0, 0.08, 1, 1))
    plots.legend_below(fig, handles)
    fig.savefig(path, dpi=120)
    fig.savefig(os.path.splitext(path)[0] + ".pdf")
    plt.close(fig)


if __name__ == "__main__":  # python3 -m segforce.results RUN_DIR...: draw the runs' forces.png again
    import sys
    if len(sys.argv) < 2:
        sys.exit("usage: python3 -m segforce.results RUN_DIR...")
    for d in sys.argv[1:]:
        plot_run(d)
        print(os.path.join(d, "forces.png"))
