"""The paper's claims as checks with thresholds, figure by figure (plain Python + numpy: no YADE, no plotting).

A check turns one statement of the paper about a figure into a number, a threshold and a verdict:

    {"id": "fig3/a/signs", "figure": "fig3", "run": "linear-gravity-reduced", "flow": "a",
     "claim": "...", "value": 0, "error": None, "paper": "0 layers", "threshold": "== 0",
     "status": "pass" | "fail" | "n/a", "required": True}

status "n/a" means the data cannot decide (too few layers, a column missing): it is shown, and does not fail.
A check is required (fails the night) at the sizes in REQUIRED_AT; at other sizes it is advisory. The physics
claims are required at reduced and paper size: at smoke size (±0.5-2 error bars, two or three interior layers) they
are shown but decide nothing. The numbers the paper prints (pressures of its 50 d_l box, figure 8's -3.12) are
required at paper size only, except the set-up pressures of the fixed-gap flows, which the set-up targets at every
size. The sum rule is not a check here: it is an identity of the restoring force's bookkeeping (reported only).

Errors. "Error bar" is what the paper draws: the standard deviation of a layer's force over the averaging window
(column F_l_std). DEM-model agreement is judged in units of the combined bar sqrt(F_std^2 + sigma_model^2), as the
paper's "within the range of uncertainty". Tests of a mean (slopes, drift) use its standard error, segforce.stats'
standard_error: the column F_l_sem where the run's own series gave one (correlation in time accounted for), else the
looser F_l_std sqrt(F_l_tau/n_samples), none where neither exists (std/sqrt(n_samples) in a summary without any
F_l_tau).

Figures are this project's numbering (validation/figure.py); PAPER_FIGURE maps them to the paper's.
"""
import math
import warnings

import numpy as np

from segforce import flows, stats
from segforce.constants import G0, PHI

PAPER_FIGURE = {"fig1": 1, "fig2": 4, "fig3": 5, "fig4": 6, "fig5": 7, "fig6": 8, "fig7": 9, "fig8": 10}
REQUIRED_AT = ("reduced", "paper")
PAPER_ONLY = ("paper",)
K_SIGMA = 3.0  # a mean deviates "beyond its error" past 3 standard errors (0.3 % of noise alone)
INFO = "info"  # Checker.add(passed=INFO): reported, not judged

# The paper's printed values.
# Fixed-gap flows: the steady pressure over rho*phi*g0*H (figure 4 and 6 captions and text; figure 9 caption for g).
PAPER_P0_RATIO = {("b", 2.0): 0.61, ("b", 3.0): 0.22, ("c", 2.0): 0.73, ("c", 3.0): 0.99, ("g", 1.5): 0.89}
P0_REL_TOL = 0.15  # the set-up picks the gap for these pressures; the paper's own values carry "approximately"
# The footnote's intruder coefficients (three decimals printed).
PAPER_COEFFICIENTS = {1.5: (2.254, 0.493), 1 / 1.5: (1.176, -0.410), 2.0: (2.343, 0.625), 0.5: (0.677, -0.565),
                      3.0: (2.154, 0.588), 1 / 3.0: (0.019, -0.680)}
PAPER_LID_FLUCTUATION = 5e-4  # wall-driven flows: the lid's height varies by no more than 0.05 % once dilated
# Figure 8 (c3), exponential profile with gravity, V-shaped c_l: the lowest layer's small-particle force.
PAPER_FIG8_C3 = {"dem": -3.12, "model": -2.72}

# Agreement between DEM and model (fraction of layers within one combined bar, rms of the deviation in bars):
AGREE_WELL = (2 / 3, 1.0)      # the paper's "match quite well" (flow a)
AGREE_FAIR = (0.5, 2.0)        # "reasonable", "imperfect", "somewhat less satisfying" (b-h, R = 3, other c_l)


# ----------------------------------------------------------------------------------------------- data

def _num(v):
    return np.nan if v is None else float(v)


class RunData:
    """One run's summary.json as arrays, with what the checks ask of it."""

    def __init__(self, summary, tag=None):
        if "layers" not in summary or not summary["layers"]:
            raise ValueError("summary of run %s has no layers (did the run finish?)" % (tag or "?"))
        self.s = summary
        self.tag = tag or "%s-%s" % (summary["flow"]["name"], summary["params"]["size"])
        self.flow = summary["flow"]["id"]
        self.name = summary["flow"]["name"]
        self.params = summary["params"]
        self.R = float(self.params["R"])
        self.H = float(summary["H"])
        self.cos_theta = float(summary["cos_theta"])
        keys = summary["layers"][0].keys()
        self.rows = {k: np.array([_num(l.get(k)) for l in summary["layers"]], float) for k in keys}
        r = self.rows
        self.zh = r["z_over_H"]
        self.wall = r["touches_wall"] > 0.5
        self.interior = ~self.wall & np.isfinite(r["F_l"]) & np.isfinite(r["F_s"])

    @property
    def p(self):
        """The run's parameters as segforce.flows.Params."""
        return flows.Params.from_dict(self.params)

    @property
    def spec(self):
        return flows.FLOWS[self.name]

    def col(self, k):
        return self.rows[k] if k in self.rows else np.full(len(self.zh), np.nan)

    def has(self, k):
        return k in self.rows and np.isfinite(self.rows[k]).any()

    def se(self, k):
        """Standard error of the layer means of column k (see the module's doc)."""
        return stats.layer_standard_errors(self.s["layers"], k)[0]

    def model_usable(self, sp):
        """Layers where the model from the measured profiles is finite and, where the summary flags it, in range."""
        ok = np.isfinite(self.col("model_F_" + sp))
        if "model_in_range" in self.rows:  # the validity bound (low inertial number, gdot -> 0), when the summary has it
            ok &= self.rows["model_in_range"] > 0.5
        return ok

    def summary_value(self, *names):
        """A value the summary itself provides (top level, or under 'interior'), or None."""
        for where in (self.s, self.s.get("interior") or {}):
            for n in names:
                v = where.get(n)
                if isinstance(v, (int, float)) and math.isfinite(v):
                    return float(v)
        return None


# ------------------------------------------------------------------------------------------- statistics

def linear_fit(x, y, se):
    """Weighted least-squares line y = a + b x: (b, sigma_b). sigma_b is the larger of the formal error from the
    standard errors and the one from the scatter about the line (which the standard errors may underestimate)."""
    x, y, se = map(np.asarray, (x, y, se))
    ok = np.isfinite(x) & np.isfinite(y)
    x, y, se = x[ok], y[ok], se[ok]
    n = len(x)
    if n < 3:
        return None, None
    w = 1 / np.where(np.isfinite(se) & (se > 0), se, np.nan) ** 2
    if not np.isfinite(w).all():
        w = np.ones(n)  # no usable errors: ordinary least squares, the scatter decides
        formal = False
    else:
        formal = True
    A = np.vstack([np.ones(n), x]).T
    cov = np.linalg.inv(A.T @ (A * w[:, None]))
    a, b = cov @ (A.T @ (w * y))
    chi2 = float(np.sum(w * (y - a - b * x) ** 2))
    scale = chi2 / (n - 2)
    sigma = math.sqrt(cov[1, 1] * (max(scale, 1.0) if formal else scale))
    return float(b), sigma


def zero_crossing(z, f, downward=True):
    """Height where f changes sign, by linear interpolation between layers, scanning from the top down (downward) or
    bottom up; None if f keeps its sign."""
    ok = np.isfinite(z) & np.isfinite(f)
    z, f = np.asarray(z)[ok], np.asarray(f)[ok]
    order = np.argsort(z)[::-1] if downward else np.argsort(z)
    z, f = z[order], f[order]
    for i in range(len(z) - 1):
        if f[i] == 0:
            return float(z[i])
        if np.sign(f[i]) != np.sign(f[i + 1]) and f[i + 1] != 0:
            return float(z[i] + (z[i + 1] - z[i]) * f[i] / (f[i] - f[i + 1]))
    return None


def agreement(dem, dem_bar, model, model_bar):
    """(fraction of layers with |DEM - model| within one combined bar, rms of the deviation in bars, n)."""
    bar = np.sqrt(np.nan_to_num(dem_bar) ** 2 + np.nan_to_num(model_bar) ** 2)
    ok = np.isfinite(dem) & np.isfinite(model) & (bar > 0)
    if not ok.any():
        return None, None, 0
    z = (dem[ok] - model[ok]) / bar[ok]
    return float(np.mean(np.abs(z) <= 1)), float(np.sqrt(np.mean(z ** 2))), int(ok.sum())


# ------------------------------------------------------------------------------------------------ checks

class Checker:
    """Collects the checks of one figure."""

    def __init__(self, figure, size):
        self.figure, self.size, self.results = figure, size, []

    def add(self, cid, run, claim, value, passed, threshold, paper=None, error=None, required_at=REQUIRED_AT, note=""):
        """passed: True, False, None (the data cannot decide: 'n/a') or INFO (a number reported, never a verdict)."""
        status = "info" if passed is INFO else "n/a" if passed is None else ("pass" if passed else "fail")
        self.results.append({
            "id": "/".join([self.figure] + ([run.tag] if run is not None else []) + [cid]), "figure": self.figure, "paper_figure": PAPER_FIGURE.get(self.figure),
            "run": run.tag if run is not None else None, "flow": run.flow if run is not None else None, "claim": claim,
            "value": value, "error": error, "paper": paper, "threshold": threshold, "status": status,
            "required": self.size in required_at, "note": note})

    # --- generic claims -------------------------------------------------------------------------------

    def signs(self, run, above_l, below_s, what):
        """F_l > above_l and F_s < below_s in every interior layer."""
        r = run.rows
        n = int(run.interior.sum())
        if n == 0:
            return self.add("signs", run, what, None, None, "every interior layer", note="no interior layer")
        bad = int(np.sum(~(r["F_l"][run.interior] > above_l)) + np.sum(~(r["F_s"][run.interior] < below_s)))
        self.add("signs", run, what, bad, bad == 0, "0 violations in %d interior layers x 2 species" % n, paper="0")

    def depth_independent(self, run, mask=None, why=""):
        """Fitted slope dF/d(z/H) of each species over the interior layers within K_SIGMA of its error."""
        sel = run.interior & (True if mask is None else mask)
        for sp in ("l", "s"):
            b, sigma = linear_fit(run.zh[sel], run.rows["F_" + sp][sel], run.se("F_" + sp)[sel])
            claim = "F_%s independent of depth%s (fitted slope dF/d(z/H) within its error)" % (sp, why)
            if b is None:
                self.add("depth_independent_F_%s" % sp, run, claim, None, None, "|slope| <= %g sigma" % K_SIGMA,
                         paper="0", note="fewer than 3 layers (%d)" % int(sel.sum()))
            else:
                self.add("depth_independent_F_%s" % sp, run, claim, b, abs(b) <= K_SIGMA * sigma,
                         "|slope| <= %g sigma" % K_SIGMA, paper="0", error=sigma, note="%d layers" % int(sel.sum()))

    def agree(self, run, region, label, bounds, why="away from the walls"):
        """DEM against the model from the measured profiles in the layers of region (both species)."""
        frac_min, rms_max = bounds
        for sp in ("l", "s"):
            sel = region & run.model_usable(sp)
            frac, rms, n = agreement(run.rows["F_" + sp][sel], run.col("F_%s_std" % sp)[sel], run.rows["model_F_" + sp][sel],
                                     run.col("model_F_%s_sigma" % sp)[sel])
            claim = "DEM F_%s and the model (measured profiles) %s, %s" % (sp, label, why)
            thr = "fraction within 1 bar >= %.2f and rms <= %.1f bars" % (frac_min, rms_max)
            if n == 0:
                self.add("agreement_F_%s" % sp, run, claim, None, None, thr, note="no layer with a usable model")
                continue
            self.add("agreement_F_%s_fraction" % sp, run, claim, frac, frac >= frac_min, ">= %.2f" % frac_min,
                     note="%d layers" % n)
            self.add("agreement_F_%s_rms" % sp, run, claim + " (rms, in combined error bars)", rms, rms <= rms_max,
                     "<= %.1f" % rms_max, note="%d layers" % n)

    def phi_near(self, run, target=PHI, tol=0.03):
        phi = run.col("phi")[run.interior]
        if not np.isfinite(phi).any():
            return self.add("phi", run, "solid fraction near %g" % target, None, None, "+-%g" % tol)
        m = float(np.nanmean(phi))
        self.add("phi", run, "interior solid fraction near phi = %g" % target, m, abs(m - target) <= tol,
                 "|phi - %g| <= %g" % (target, tol), paper=target, note="layers %.3f-%.3f" % (np.nanmin(phi), np.nanmax(phi)))

    def phi_flat(self, run, tol=0.04, what="solid fraction nearly constant with depth"):
        phi = run.col("phi")[run.interior]
        phi = phi[np.isfinite(phi)]
        if len(phi) < 2:
            return self.add("phi_flat", run, what, None, None, "range <= %g" % tol, note="fewer than 2 layers")
        spread = float(phi.max() - phi.min())
        self.add("phi_flat", run, what + " (interior max - min)", spread, spread <= tol, "<= %g" % tol)

    def pressure_ratio(self, run):
        """Fixed-gap flows: the measured pressure over rho*phi*g0*H against the paper's (the set-up's target)."""
        target = PAPER_P0_RATIO.get((run.flow, round(run.R, 3)))
        ratio = run.summary_value("P0_over_rho_phi_g0_H", "p_ratio")
        source = "summary"
        if ratio is None:  # from the layers: the interior mean pressure (the depth average for the vertical chute)
            p = run.col("p")[run.interior]
            ratio = float(np.nanmean(p)) / (run.params["rho"] * PHI * G0 * run.H) if np.isfinite(p).any() else None
            source = "interior layers"
        claim = "steady pressure P0/(rho phi g0 H) of the fixed gap as the paper's"
        if target is None:
            return self.add("P0_ratio", run, claim, ratio, None, "", note="the paper gives no value at R = %g" % run.R)
        if ratio is None:
            return self.add("P0_ratio", run, claim, None, None, "+-%d %%" % (100 * P0_REL_TOL), paper=target)
        self.add("P0_ratio", run, claim, ratio, abs(ratio / target - 1) <= P0_REL_TOL,
                 "within %d %% of the paper's" % (100 * P0_REL_TOL), paper=target, note="from the " + source)

    def lid_pressure(self, run, tol=0.02):
        """A smooth lid's mean force over P0 A (a rough lid is pushed by a force engine: P0 by construction, nothing
        to check)."""
        if run.spec.walls != "smooth":
            return
        lid = run.s.get("lid") or {}
        v = lid.get("mean_pressure_over_P0")
        factor = run.spec.P0_factor
        self.add("lid_P0", run, "the lid holds the applied P0 = %g rho phi g0 H (mean lid force over P0 A)" % factor,
                 v, None if v is None else abs(v - 1) <= tol, "|ratio - 1| <= %g" % tol, paper=1.0)

    def lithostatic(self, run, tol=0.10):
        """Measured p against p = P0 + rho phi g0 cos(theta) (H - z) in the interior layers (P0 the applied overburden,
        0 for a free surface)."""
        z = run.zh * run.H
        rho = run.params["rho"]
        expected = run.p.overburden + rho * PHI * G0 * run.cos_theta * (run.H - z)
        p = run.col("p")
        sel = run.interior & np.isfinite(p)
        if not sel.any():
            return self.add("lithostatic", run, "lithostatic pressure", None, None, "")
        dev = float(np.sqrt(np.mean((p[sel] / expected[sel] - 1) ** 2)))
        self.add("lithostatic", run, "pressure follows p = P0 + rho phi g0 cos(theta) (H - z) (phi = %g; rms relative deviation)" % PHI,
                 dev, dev <= tol, "<= %g" % tol, paper=0.0)

    def cl_held(self, run, tol=0.05):
        """c_l stays at its set-up value within its fluctuation (+ tol) in every interior layer."""
        nominal = np.array([run.p.cl_at(min(1.0, max(0.0, x))) for x in run.zh])
        cl, sd = run.col("c_l"), np.nan_to_num(run.col("c_l_std"))
        sel = run.interior & np.isfinite(cl)
        if not sel.any():
            return self.add("c_l_held", run, "c_l as set up", None, None, "")
        dev = np.abs(cl - nominal)[sel] - sd[sel]
        worst = float(np.max(np.abs(cl - nominal)[sel]))
        self.add("c_l_held", run, "c_l stays at its set-up profile away from the walls (max |c_l - c_l,set-up|)", worst,
                 bool(np.all(dev <= tol)), "<= c_l_std + %g in every interior layer" % tol, paper=0.0)


def _imposed_velocity(run, z):
    """The imposed u, gdot, dgdz of a controlled flow on heights z [m]."""
    from segforce import model
    return model.imposed_profile(run.spec.velocity, z, run.params["U"], run.H, u0_over_U=run.params.get("exp_u0", 0.1))


# --------------------------------------------------------------------------------------- per figure

def controlled_fields(c, run):
    """The paper's figure 4 (ours: fig2), one controlled flow: the stabilizer holds u, the shear rate follows the
    imposed one away from the walls, the pressure is the set-up's, c_l is held, phi stays near 0.55."""
    z = run.zh * run.H
    v = _imposed_velocity(run, z)
    U = run.params["U"]
    u, g = run.col("u"), run.col("gdot")
    sel = run.interior & np.isfinite(u)
    if sel.any():
        dev = float(np.max(np.abs(u[sel] - v.u[sel]) / U))
        c.add("u_imposed", run, "measured u follows the imposed profile (max |u - u_imposed|/U, interior)", dev, dev <= 0.05, "<= 0.05")
    region = sel & np.isfinite(g)
    if run.flow == "c":  # the paper: only in the middle two-thirds of the channel
        region &= np.abs(run.zh - 0.5) <= 1 / 3
    if region.sum() >= 1:
        scale = float(np.max(np.abs(v.gdot[region])))
        dev = float(np.sqrt(np.mean((g[region] - v.gdot[region]) ** 2)) / scale)
        c.add("gdot_imposed", run, "measured shear rate follows the imposed one away from the walls (rms / max |imposed|)",
              dev, dev <= 0.25, "<= 0.25", note="%d layers" % int(region.sum()))
    if run.flow in ("a", "d"):
        c.lithostatic(run)
        c.lid_pressure(run)
    else:
        c.pressure_ratio(run)
    c.cl_held(run)
    c.phi_near(run)


def controlled_forces(c, run, R3=False):
    """Figures 5 and 6 of the paper (ours: fig3, fig4)."""
    f = run.flow
    ct = run.cos_theta
    fair = AGREE_FAIR
    if f == "a":
        c.signs(run, ct, ct, "F_l > 1 > F_s: large particles pushed up beyond their weight, small ones less than theirs")
        c.depth_independent(run)
        c.agree(run, run.interior, "match", AGREE_FAIR if R3 else AGREE_WELL)
    elif f == "b":
        c.signs(run, 0.0, 0.0, "F_l > 0 > F_s (no gravity: large pushed towards higher shear, small away)")
        # the paper's reason for depth independence is a constant (1/gdot) dgdot/dz and p: test it where the measured
        # flow has that (near the top wall the stabilized flow falls short of it)
        z = run.zh * run.H
        v = _imposed_velocity(run, z)
        with np.errstate(invalid="ignore", divide="ignore"):
            ratio = (run.col("dgdz") / run.col("gdot")) / (v.dgdz / v.gdot)
        c.depth_independent(run, np.abs(ratio - 1) < 0.2, " where the measured (1/gdot) dgdot/dz is the imposed one (within 20 %)")
        c.agree(run, run.interior, "match, imperfectly", fair)
        over = _model_overestimates(run, run.interior)
        if over is not None:
            c.add("model_overestimates", run, "the model overestimates |F - cos(theta)| (fraction of interior layers)", over, INFO, "", paper="most layers",
                  required_at=(), note="an observation of the paper, not an acceptance criterion")
    elif f == "c":
        below, above = run.interior & (run.zh < 0.45), run.interior & (run.zh > 0.55)
        r = run.rows
        if below.any() and above.any():
            bad = int(np.sum(~(r["F_l"][below] < 0)) + np.sum(~(r["F_s"][below] > 0)) + np.sum(~(r["F_l"][above] > 0)) + np.sum(~(r["F_s"][above] < 0)))
            c.add("sign_change", run, "the force changes sign at mid-height: F_l < 0 < F_s below, F_l > 0 > F_s above", bad, bad == 0,
                  "0 violations in %d interior layers" % int(below.sum() + above.sum()), paper="0")
        else:
            c.add("sign_change", run, "the force changes sign at mid-height", None, None, "", note="no interior layer on one side of z/H = 0.5")
        zc = zero_crossing(run.zh[run.interior], r["F_l"][run.interior])
        c.add("crossing_F_l", run, "F_l crosses zero at mid-height (interpolated z/H)", zc, None if zc is None else abs(zc - 0.5) <= 0.1,
              "|z/H - 0.5| <= 0.1", paper=0.5)
        away = run.interior & (np.abs(run.zh - 0.5) > 0.15)  # the singularity at gdot = 0 is where the paper expects deviations
        c.agree(run, away, "match, the model overpredicting", fair, "away from the walls and from z/H = 0.5")
    elif f == "d":
        c.signs(run, ct, ct, "F_l > 1 > F_s")
        for sp, sign, word in (("l", -1, "increases"), ("s", +1, "decreases")):
            b, sigma = linear_fit(run.zh[run.interior], run.rows["F_" + sp][run.interior], run.se("F_" + sp)[run.interior])
            c.add("trend_F_%s" % sp, run, "F_%s %s with depth (fitted slope dF/d(z/H) %s 0 beyond its error)" % (sp, word, "<" if sign < 0 else ">"),
                  b, None if b is None else sign * b > K_SIGMA * sigma, "%s %g sigma" % ("< -" if sign < 0 else ">", K_SIGMA), error=sigma)
        # the lowest sign change, found going up from the bottom layer (wall effects at the lid are no part of the claim)
        ok = np.isfinite(run.rows["F_s"]) & ~(run.wall & (run.zh > 0.5))
        zc = zero_crossing(run.zh[ok], run.rows["F_s"][ok], downward=False)
        c.add("crossing_F_s", run, "F_s changes from positive to negative with depth near z/H = 0.2 (interpolated, lowest crossing)", zc,
              None if zc is None and not np.isfinite(run.rows["F_s"]).any() else (zc is not None and abs(zc - 0.2) <= 0.15),
              "|z/H - 0.2| <= 0.15", paper=0.2, note="" if zc is not None else "no sign change")
        c.agree(run, run.interior, "match reasonably", fair)


def _model_overestimates(run, sel):
    fl, ml = run.rows["F_l"], run.col("model_F_l")
    ok = sel & np.isfinite(ml) & np.isfinite(fl)
    if not ok.any():
        return None
    return float(np.mean(np.abs(ml[ok] - run.cos_theta) > np.abs(fl[ok] - run.cos_theta)))


def natural_fields(c, run):
    """Figure 9 of the paper (ours: fig7)."""
    f = run.flow
    u, g, p = run.col("u"), run.col("gdot"), run.col("p")
    sel = run.interior & np.isfinite(u)
    if f == "e":
        if sel.sum() >= 3:
            coef = np.polyfit(run.zh[sel], u[sel], 1)
            dev = float(np.sqrt(np.mean((u[sel] - np.polyval(coef, run.zh[sel])) ** 2)) / (2 * run.params["U"]))
            c.add("u_linear", run, "velocity nearly linear with depth (rms deviation from a line / 2U, interior)", dev, dev <= 0.05, "<= 0.05")
        ps = p[sel & np.isfinite(p)]
        if len(ps) >= 2:
            var = float(np.std(ps) / np.mean(ps))
            c.add("p_constant", run, "pressure nearly constant (std/mean, interior)", var, var <= 0.10, "<= 0.10")
        _lid_steady(c, run)
        c.phi_flat(run)
    elif f == "f":
        _trend(c, run, g, "gdot_falls_downward", "shear rate lower near the bottom than near the top (lowest vs highest interior layer)", lower_smaller=True)
        sp = sel & np.isfinite(p)
        if sp.sum() >= 3:
            slope = np.polyfit(run.zh[sp] * run.H, p[sp], 1)[0] / (-run.params["rho"] * PHI * G0)
            c.add("p_gradient", run, "pressure rises linearly with depth: dp/dz / (-rho phi g0)", float(slope), abs(slope - 1) <= 0.2,
                  "within 20 % of 1", paper=1.0)
        _lid_steady(c, run)
    elif f == "g":
        lo, hi = run.interior & (run.zh < 0.4) & np.isfinite(g), run.interior & (run.zh > 0.6) & np.isfinite(g)
        if lo.any() and hi.any():
            bad = int(np.sum(~(g[lo] > 0)) + np.sum(~(g[hi] < 0)))
            c.add("gdot_sign", run, "plug flow: shear rate positive near the bottom wall, negative near the top one", bad, bad == 0, "0 violations", paper="0")
        c.pressure_ratio(run)
    elif f == "h":
        _trend(c, run, g, "gdot_rises_downward", "shear rate higher near the base than near the surface (lowest vs highest interior layer)", lower_smaller=False)
        c.lithostatic(run, tol=0.15)
        c.phi_flat(run, what="solid fraction independent of depth")


def _lid_steady(c, run):
    """(e), (f): after the bed's first dilation the paper's lid height varies by at most +-0.05 % (its 50 d_l box)."""
    lid = run.s.get("lid") or {}
    v = lid.get("relative_fluctuation")
    c.add("lid_fluctuation", run, "the lid's height steady over the window (std / mean)", v, None if v is None else v <= PAPER_LID_FLUCTUATION,
          "<= %g" % PAPER_LID_FLUCTUATION, paper=PAPER_LID_FLUCTUATION, required_at=PAPER_ONLY)


def _trend(c, run, f, cid, claim, lower_smaller):
    """|f| in the lowest interior layer against the highest one."""
    sel = run.interior & np.isfinite(f)
    if sel.sum() < 2:
        return c.add(cid, run, claim, None, None, "", note="fewer than 2 interior layers")
    z = run.zh[sel]
    lo, hi = float(np.abs(f[sel][np.argmin(z)])), float(np.abs(f[sel][np.argmax(z)]))
    ratio = lo / hi if hi > 0 else math.inf
    c.add(cid, run, claim + ": |gdot| low/high", ratio, ratio < 1 if lower_smaller else ratio > 1, "< 1" if lower_smaller else "> 1")


def natural_forces(c, run):
    """Figure 10 of the paper (ours: fig8)."""
    f = run.flow
    r = run.rows
    if f == "e":
        for sp in ("l", "s"):
            F, bar = r["F_" + sp][run.interior], run.col("F_%s_std" % sp)[run.interior]
            if len(F) == 0:
                c.add("zero_F_%s" % sp, run, "F_%s ~ 0 away from the bottom wall" % sp, None, None, "")
                continue
            frac = float(np.mean(np.abs(F) <= bar))
            c.add("zero_F_%s" % sp, run, "F_%s ~ 0 away from the bottom wall (fraction of interior layers within one error bar of 0)" % sp,
                  frac, frac >= 2 / 3, ">= 0.67", paper=0.0)
        bottom = int(np.argmin(np.where(np.isfinite(r["F_l"]), run.zh, np.inf)))
        c.add("bottom_wall_signs", run, "at the bottom wall F_l < 0 < F_s (wall effect)", [r["F_l"][bottom], r["F_s"][bottom]],
              bool(r["F_l"][bottom] < 0 < r["F_s"][bottom]), "F_l < 0 < F_s in the lowest layer")
        c.agree(run, np.isfinite(r["F_l"]), "match, also at the bottom wall", AGREE_FAIR, "in every layer")
    elif f == "f":
        _rise_fall(c, run)
        c.agree(run, run.interior & (run.zh > 0.5), "match (better in the upper part)", AGREE_FAIR, "in the upper half")
    elif f == "g":
        near = np.isfinite(r["F_l"]) & ((run.zh < 0.2) | (run.zh > 0.8))
        c.agree(run, near, "match", AGREE_FAIR, "within 0.2 H of the walls")
    elif f == "h":
        above = run.interior & (run.zh > 0.2)
        low = _model_overestimates(run, above)
        c.add("model_low", run, "the model underestimates |F - cos(theta)| above z/H = 0.2 (fraction of layers)",
              None if low is None else 1 - low, None if low is None else (1 - low) >= 0.5, ">= 0.5")
        c.agree(run, np.isfinite(r["F_l"]) & (run.zh < 0.2), "match well", AGREE_FAIR, "near the base (z/H < 0.2)")


def _rise_fall(c, run):
    """(f): going down from the lid, F_l - cos(theta) rises to a maximum inside the bed, then falls and changes sign near
    the bottom wall (F_s mirrors it); read about cos(theta), the value the two species balance about."""
    r = run.rows
    ok = np.isfinite(r["F_l"])
    z = run.zh[ok]
    order = np.argsort(z)
    z, d = z[order], (r["F_l"][ok] - run.cos_theta)[order]
    if len(z) < 3:
        return c.add("rise_fall", run, "F_l rises then falls with depth", None, None, "", note="fewer than 3 layers")
    k = int(np.argmax(d))
    c.add("rise_fall", run, "going down, F_l - cos(theta) rises to a maximum inside the bed, then falls (z/H of the maximum)",
          float(z[k]), 0 < k < len(z) - 1, "the maximum is neither the top nor the bottom layer")
    zc = zero_crossing(z, d, downward=False)  # the lowest change of sign
    c.add("sign_change_bottom", run, "F_l - cos(theta) changes sign near the bottom wall (interpolated z/H)", zc,
          zc is not None and zc <= 0.35 and d[0] < 0, "a sign change below z/H = 0.35, negative at the bottom")


# ------------------------------------------------------------------------------------------- the figures

def fig1_checks(c, runs, points, curve):
    """Figure 1: DEM interior means of flow (a) at several c_l against the tanh curves; the footnote's coefficients.
    points: [(species, c_i, F, F_std)], curve(species, c_i) -> model F."""
    for sp, ci, F, sd in points:
        m = curve(sp, ci)
        ok = abs(F - m) <= sd if np.isfinite(sd) and sd > 0 else None
        c.add("tanh_%s_c%.2f" % (sp, ci), None, "DEM depth-averaged F_%s at c_%s = %.2f on the tanh curve (within its error bar)" % (sp, sp, ci),
              F, ok, "|DEM - model| <= F_std", paper=round(float(m), 4), error=sd)
        side = F > 1 if sp == "l" else F < 1
        c.add("side_%s_c%.2f" % (sp, ci), None, "F_%s %s 1 at c_%s = %.2f" % (sp, ">" if sp == "l" else "<", sp, ci), F, bool(side),
              "> 1" if sp == "l" else "< 1", error=sd)
    from segforce import model
    for R, (g_p, k_p) in sorted(PAPER_COEFFICIENTS.items()):
        g, k = float(model.fg(R)), float(model.fk(R))
        c.add("coefficients_R%.3f" % R, None, "intruder coefficients f^g, f^k at R = %.3f as the paper's footnote" % R, [round(g, 4), round(k, 4)],
              abs(g - g_p) <= 1e-3 and abs(k - k_p) <= 1e-3, "+-0.001 (3 decimals printed, rounded or cut: f^g(3) = 2.1546 is printed 2.154)",
              paper=[g_p, k_p], required_at=("smoke", "reduced", "paper"))


def figure_checks(fig, size, runs):
    """The checks of one figure: runs is a list of RunData (fig1's points are checked by fig1_checks)."""
    c = Checker(fig, size)
    for run in runs:
        if fig in ("fig2",):
            controlled_fields(c, run)
        elif fig in ("fig3", "fig4"):
            controlled_forces(c, run, R3=(fig == "fig4"))
            if fig == "fig4" and run.flow in ("b", "c"):
                c.pressure_ratio(run)
        elif fig == "fig5":
            ct = run.cos_theta
            c.signs(run, ct, ct, "F_l > 1 > F_s at c_l = %g" % run.params["c_l"])
            c.agree(run, run.interior, "generally coincide", AGREE_FAIR)
        elif fig == "fig6":
            ct = run.cos_theta
            c.signs(run, ct, ct, "F_l > 1 > F_s with c_l %s with depth" % run.params["cl_profile"])
            c.agree(run, run.interior, "match", AGREE_FAIR)
            c.phi_flat(run)
            c.cl_held(run, tol=0.1)
        elif fig == "fig7":
            natural_fields(c, run)
        elif fig == "fig8":
            natural_forces(c, run)
    if fig == "fig6":
        _fig8_c3(c, runs)
    if fig == "fig3":
        I = [float(np.nanmax(r.col("I")[r.interior])) for r in runs if np.isfinite(r.col("I")[r.interior]).any()]
        if I:
            c.add("I_range", None, "inertial numbers from almost 0 up to nearly 0.4 over flows a-d (largest interior I)", max(I),
                  0.25 <= max(I) <= 0.6, "0.25-0.6", paper=0.4, required_at=())
    # per-run identity, reported, never a verdict
    for run in runs:
        sr = run.col("sum_rule_residual")
        if np.isfinite(sr).any():
            c.add("sum_rule", run, "sum rule c_l F_l + c_s F_s = cos(theta) (bookkeeping identity: reported only)",
                  float(np.nanmax(np.abs(sr))), INFO, "identity", required_at=())
    return c.results


def _fig8_c3(c, runs):
    """The paper's figure 8 (c3): exponential profile with gravity, V-shaped c_l; near z/H = 0 DEM F_s -3.12 and the
    model -2.72 agree within the uncertainty."""
    run = next((r for r in runs if r.flow == "d" and r.params.get("cl_profile") == "v-shaped"), None)
    if run is None:
        return
    r = run.rows
    ok = np.isfinite(r["F_s"])
    k = int(np.argmin(np.where(ok, run.zh, np.inf)))
    dem, dem_sd, mod, mod_sd = r["F_s"][k], run.col("F_s_std")[k], run.col("model_F_s")[k], run.col("model_F_s_sigma")[k]
    frac, rms, n = agreement(np.array([dem]), np.array([dem_sd]), np.array([mod]), np.array([mod_sd]))
    c.add("bottom_agreement", run, "lowest layer: DEM F_s and the model agree within the combined uncertainty (deviation in bars)", rms,
          None if n == 0 else rms <= 1, "<= 1", paper="|-3.12 - (-2.72)| within the bars")
    c.add("bottom_dem", run, "lowest layer DEM F_s as the paper's", float(dem), abs(dem - PAPER_FIG8_C3["dem"]) <= dem_sd if np.isfinite(dem_sd) else None,
          "within one error bar", paper=PAPER_FIG8_C3["dem"], error=float(dem_sd), required_at=PAPER_ONLY)
    c.add("bottom_model", run, "lowest layer model F_s as the paper's", float(mod) if np.isfinite(mod) else None,
          None if not np.isfinite(mod) else abs(mod - PAPER_FIG8_C3["model"]) <= max(mod_sd, 0.1) if np.isfinite(mod_sd) else None,
          "within its band (at least 0.1)", paper=PAPER_FIG8_C3["model"], error=float(mod_sd) if np.isfinite(mod_sd) else None,
          required_at=PAPER_ONLY)


# -------------------------------------------------------------------------------------- metrics (drift)

def run_metrics(run):
    """Numbers of one run that should not move between nights beyond their noise: {name: (value, error)}."""
    out = {}
    r, sel = run.rows, run.interior
    if not sel.any():
        return out
    n = int(sel.sum())
    for sp in ("l", "s"):
        se = run.se("F_" + sp)[sel]
        out["interior_F_" + sp] = (float(np.mean(r["F_" + sp][sel])), stats.mean_of_independent_error(se))  # NaN if a layer has none: not compared
        m = run.col("model_F_" + sp)[sel]
        if np.isfinite(m).any():
            msd = run.col("model_F_%s_sigma" % sp)[sel]
            k = np.isfinite(m)
            # the model's band is the spread of the prediction over the samples' fields, not the error of its mean: as a
            # standard error, band sqrt(tau/n), tau the longest correlation (in samples) of its inputs' series u, c_l, p
            # where the sampler kept them, else 1 (samples counted as independent: too small an error)
            ns = run.col("n_samples")[sel][k]
            with np.errstate(invalid="ignore", divide="ignore"), warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)  # a layer with no tau at all: nanmax of NaNs
                tau = np.nanmax([run.col(f + "_tau")[sel][k] for f in ("u", "c_l", "p")], axis=0)
                tau = np.where(np.isfinite(tau), np.maximum(tau, 1.0), 1.0)
                mse = np.nan_to_num(msd[k]) * np.sqrt(tau / np.where(ns > 0, ns, np.nan))
            out["interior_model_F_" + sp] = (float(np.mean(m[k])), float(np.sqrt(np.nansum(mse ** 2)) / k.sum()))
    for f in ("phi", "c_l", "p", "I"):
        v = run.col(f)[sel]
        if np.isfinite(v).any():
            # each layer's own standard error where the sampler kept the field's series (segforce.stats, as for F);
            # std/sqrt(n) for a summary without them; none where a layer has none (I has no spread: not compared)
            se = run.se(f)[sel] if run.has(f + "_std") else np.full(n, np.nan)
            err = stats.mean_of_independent_error(se)
            err = err if np.isfinite(err) else None
            out["interior_" + f] = (float(np.nanmean(v)), err)
    return out


def verdict(checks):
    """(passed, failures): a night fails on any required check whose status is 'fail'."""
    bad = [c for c in checks if c["required"] and c["status"] == "fail"]
    return not bad, bad
