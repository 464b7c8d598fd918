#!/usr/bin/env python3
"""Model part of the paper's first figure: gravity-induced segregation force F^g_i against the concentration c_i
of species i, at R = d_l/d_s = 2 in uniform shear (gdot = 100 1/s, so the kinematic term vanishes) under a
lithostatic pressure gradient.

Plotted: the intruder limits F^g_{l,0}, F^g_{s,0} at c_i = 0 (intruder model) and the two tanh curves of the
mixture model, large species F^_l(c_l) and small species F^_s(c_s); both reach 1 (the weight) at c_i = 1.
DEM points are overlaid with --dem FILE, a CSV with columns species (l or s), c_i, F_hat and optionally
F_hat_std (error bar), e.g. the depth-averaged forces of flow (a) at several c_l.

Writes fig_tanh.csv (long format: source, species, c_i, F_hat, F_hat_std; source is model, intruder_limit or
dem), fig_tanh.png and fig_tanh.pdf into --out, and prints one metrics line.

    /usr/bin/python3 validation/fig_tanh.py [--out results/fig_tanh] [--dem dem_points.csv]
"""

import argparse
import csv
import os
import sys

import numpy as np

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
try:
    import segforce.model as model
except ImportError:  # run from a source tree built into build/: find the package and the compiled module there
    sys.path[:0] = [os.path.join(REPO, "python"), os.path.join(REPO, "build", "python")]
    import segforce.model as model

SPECIES = {"l": "large", "s": "small"}
COLORS = {"l": "tab:blue", "s": "tab:red"}
MARKERS = {"l": "o", "s": "^"}


def intruder_limits(R, gdot, d_l, rho, phi, H):
    """Gravity-induced intruder forces (F^g_{l,0}, F^g_{s,0}) in the uniform shear of flow (a), mid-depth."""
    z = 0.5 * H
    P0 = 0.5 * rho * phi * model.G0 * H  # the paper's overburden; p does not enter the gravity term
    litho = model.lithostatic_pressure(z, P0, H, rho, phi)
    shear = model.linear_profile(z, gdot * H, H)  # gdot = U/H, dgdz = 0
    large = model.intruder_force_terms(R, litho.dpdz, litho.p, shear.gdot, shear.dgdz, rho)
    small = model.intruder_force_terms(1 / R, litho.dpdz, litho.p, shear.gdot, shear.dgdz, rho)
    return float(large.gravity), float(small.gravity)


def mixture_curves(F_l0, F_s0, n):
    """c_i grid and the tanh model's F^_l at c_l = c_i and F^_s at c_s = c_i (gravity along -z: cos_theta = 1)."""
    c = np.linspace(0.0, 1.0, n)
    F_l, _ = model.mixture_force(F_l0, F_s0, c, 1.0)
    _, F_s = model.mixture_force(F_l0, F_s0, 1.0 - c, 1.0)
    return c, F_l, F_s


def load_dem_points(path):
    """Rows (species 'l'/'s', c_i, F_hat, F_hat_std or nan) of a DEM CSV."""
    rows = []
    with open(path, newline="") as f:
        for row in csv.DictReader(f):
            species = row["species"].strip().lower()[:1]
            if species not in SPECIES:
                raise ValueError(f"{path}: species must be l/large or s/small (got {row['species']!r})")
            std = row.get("F_hat_std", "") or "nan"
            rows.append((species, float(row["c_i"]), float(row["F_hat"]), float(std)))
    return rows


def write_csv(path, c, F_l, F_s, F_l0, F_s0, dem):
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["source", "species", "c_i", "F_hat", "F_hat_std"])
        w.writerow(["intruder_limit", "l", 0.0, repr(F_l0), ""])
        w.writerow(["intruder_limit", "s", 0.0, repr(F_s0), ""])
        for ci, fl in zip(c, F_l):
            w.writerow(["model", "l", repr(float(ci)), repr(float(fl)), ""])
        for ci, fs in zip(c, F_s):
            w.writerow(["model", "s", repr(float(ci)), repr(float(fs)), ""])
        for species, ci, F, std in dem:
            w.writerow(["dem", species, ci, F, "" if np.isnan(std) else std])


def plot(path_stem, R, gdot, c, F_l, F_s, F_l0, F_s0, dem):
    fig, ax = plt.subplots(figsize=(6.6, 3.6))
    ax.axhline(1.0, color="0.5", ls=":", lw=1)
    ax.plot(c, F_l, color=COLORS["l"], label=r"large, tanh model")
    ax.plot(c, F_s, color=COLORS["s"], label=r"small, tanh model")
    for species, F0 in (("l", F_l0), ("s", F_s0)):
        ax.plot([0.0], [F0], "o", color=COLORS[species], ms=8, clip_on=False,
                label=rf"{SPECIES[species]}, intruder limit $\hat F^g_{{{species},0}}$")
    for species in SPECIES:
        pts = [(ci, F, std) for s, ci, F, std in dem if s == species]
        if pts:
            ci, F, std = map(np.array, zip(*pts))
            ax.errorbar(ci, F, yerr=np.where(np.isnan(std), 0, std), fmt=MARKERS[species], mfc="none",
                        color=COLORS[species], capsize=2, label=f"{SPECIES[species]}, DEM")
    ax.set_xlim(0, 1)
    ax.set_xlabel(r"$c_i$")
    ax.set_ylabel(r"$\hat F^g_i = F^g_i / m_i g_0$")
    ax.set_title(rf"$R = {R:g}$, uniform shear $\dot\gamma = {gdot:g}\,\mathrm{{s^{{-1}}}}$", fontsize=10)
    # outside the axes: inside, it covered the DEM points at low c_i
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0), frameon=False, markerscale=0.8)
    fig.tight_layout()
    for ext in ("png", "pdf"):
        fig.savefig(f"{path_stem}.{ext}", dpi=200)
    plt.close(fig)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default=os.path.join(REPO, "results", "fig_tanh"), help="output directory")
    ap.add_argument("--dem", help="CSV of DEM points to overlay (species, c_i, F_hat[, F_hat_std])")
    ap.add_argument("--R", type=float, default=2.0, help="size ratio d_l/d_s")
    ap.add_argument("--gdot", type=float, default=100.0, help="shear rate [1/s]")
    ap.add_argument("--d-l", type=float, default=4e-3, help="large diameter [m]")
    ap.add_argument("--rho", type=float, default=1000.0, help="particle density [kg/m^3]")
    ap.add_argument("--phi", type=float, default=model.PHI, help="solid fraction of the lithostatic pressure")
    ap.add_argument("--points", type=int, default=201, help="points per tanh curve")
    args = ap.parse_args(argv)

    H = 50 * args.d_l  # the paper's gap height; only the lithostatic gradient matters here
    F_l0, F_s0 = intruder_limits(args.R, args.gdot, args.d_l, args.rho, args.phi, H)
    c, F_l, F_s = mixture_curves(F_l0, F_s0, args.points)
    dem = load_dem_points(args.dem) if args.dem else []

    os.makedirs(args.out, exist_ok=True)
    stem = os.path.join(args.out, "fig_tanh")
    write_csv(stem + ".csv", c, F_l, F_s, F_l0, F_s0, dem)
    plot(stem, args.R, args.gdot, c, F_l, F_s, F_l0, F_s0, dem)

    # Sum rule on the curves: at c_l = c, the small species has c_s = 1 - c, i.e. F_s[::-1].
    sum_rule = np.max(np.abs(c * F_l + (1 - c) * F_s[::-1] - 1.0))
    A = (1.0 - F_s0) / (F_l0 - 1.0)
    line = (f"fig_tanh: R={args.R:g} gdot={args.gdot:g}/s F_l0^g={F_l0:.4f} F_s0^g={F_s0:.4f} A={A:.3f} "
            f"F_l(c_l=0.5)={np.interp(0.5, c, F_l):.4f} F_s(c_s=0.5)={np.interp(0.5, c, F_s):.4f} "
            f"max|sum rule - 1|={sum_rule:.1e}")
    if dem:
        dev = [F - np.interp(ci, c, F_l if s == "l" else F_s) for s, ci, F, _ in dem]
        line += f" dem_points={len(dem)} rms(dem-model)={np.sqrt(np.mean(np.square(dev))):.4f}"
    print(line)
    print(f"wrote {stem}.csv, {stem}.png, {stem}.pdf")
    return 0


if __name__ == "__main__":
    sys.exit(main())
