"""The force panels of a run, drawn once for every plot that shows them: a run's forces.png (segforce.results) and
the published figures (validation/figure.py). Plain Python + matplotlib (imported by the caller: these functions
draw on axes they are given).

A force panel shows, against z/H, for one or both species: the DEM forces with their error bars (the standard
deviation over the window), the model from the measured profiles (solid, in the species' colour) with its
uncertainty band, the model from the imposed profiles (black dashed; controlled flows with uniform c_l only), and the
value the two species balance about (cos(theta), dotted).
"""
import numpy as np

from segforce import model

COLOURS = {"l": "tab:blue", "s": "tab:red"}
MARKERS = {"l": "o", "s": "^"}
NAMES = {"l": "large", "s": "small"}


def force_panel(ax, rows, species, cos_theta, imposed=True):
    """Draw the forces of `species` ('l', 's' or 'ls': both on one axis) of per-layer `rows` (arrays by column, as
    segforce.results.layer_table) on ax. imposed=False leaves out the model from the imposed profiles (the natural
    flows have none, and depth-varying c_l has no imposed counterpart). The x-range frames the DEM points: the
    model's kinematic term diverges where gdot -> 0 (mid-height of c, e, g) and would squash them; the panel says so
    where the model leaves the frame. Returns [(handle, label)] for a legend."""
    zh = rows["z_over_H"]
    shown = (zh >= 0) & (zh <= 1)  # a sliver layer above the lid (joined at the re-assignment) is off the panel
    handles = []
    frame, bars = [cos_theta], []
    for sp in species:
        colour = COLOURS[sp]
        m, sig = rows["model_F_" + sp], rows["model_F_%s_sigma" % sp]
        ax.fill_betweenx(zh, m - sig, m + sig, color=colour, alpha=0.2, lw=0)
        h = ax.plot(m, zh, "-", color=colour)[0]
        handles.append((h, "model, measured profiles (%s)" % NAMES[sp]))
        if imposed and np.isfinite(rows["imposed_F_" + sp]).any():
            h = ax.plot(rows["imposed_F_" + sp], zh, "k--", lw=1)[0]
            handles.append((h, "model, imposed profiles"))
        F, sd = rows["F_" + sp], rows["F_%s_std" % sp]
        h = ax.errorbar(F, zh, xerr=sd, fmt=MARKERS[sp], color=colour, mfc="white", capsize=2, ms=4, lw=1)
        handles.append((h, "DEM (%s)" % NAMES[sp]))
        frame += list(F[shown])
        bars += list(sd[shown])
    ax.axvline(cos_theta, color="grey", ls=":", lw=1)
    frame = np.array(frame, float)
    frame = frame[np.isfinite(frame)]  # cos_theta keeps it non-empty
    bars = np.array(bars, float)
    bar = float(np.median(bars[np.isfinite(bars)])) if np.isfinite(bars).any() else 0.0
    # framed on the DEM points and a typical error bar: one layer of few particles with a huge bar (the paper
    # truncates such a point too) does not squash the others
    lo, hi = frame.min(), frame.max()
    lo, hi = lo - 0.15 * (hi - lo) - bar - 0.1, hi + 0.15 * (hi - lo) + bar + 0.1
    ax.set_xlim(lo, hi)
    if any(np.any((rows["model_F_" + sp] < lo) | (rows["model_F_" + sp] > hi)) for sp in species):  # NaN compares False
        ax.text(0.02, 0.02, "model off scale", transform=ax.transAxes, fontsize=7, color="0.3")
    ax.set_ylim(0, 1)
    ax.set_xlabel(" , ".join(r"$\hat F_%s$" % sp for sp in species))
    return handles


def inertial_panel(ax, rows):
    """The inertial number I = gdot d_bar / sqrt(p/rho) against z/H."""
    ax.plot(rows["I"], rows["z_over_H"], "ko-", mfc="white", ms=4, lw=1)
    ax.set_xlim(left=0)
    ax.set_ylim(0, 1)
    ax.set_xlabel("$I$")


def legend_below(fig, handles, ncol=4):
    """One legend for the whole figure, below the panels (outside the data), in at most ncol columns and no more
    than the figure's width holds (~2.4 in an entry); returns its rows."""
    seen, hs, ls = set(), [], []
    for h, l in handles:
        if l not in seen:
            seen.add(l)
            hs.append(h)
            ls.append(l)
    ncol = max(1, min(ncol, len(ls), int(fig.get_figwidth() / 2.4)))
    fig.legend(hs, ls, loc="lower center", ncol=ncol, fontsize=7, frameon=False)
    return -(-len(ls) // ncol)


def shade_below_model_range(axes, rows):
    """Grey bands over the layers whose I is below the model's range (column model_in_range false)."""
    zh = np.asarray(rows["z_over_H"], float)
    h = zh[1] - zh[0] if len(zh) > 1 else 1.0
    for z in zh[~np.asarray(rows["model_in_range"], bool)]:
        for ax in axes:
            ax.axhspan(z - h / 2, z + h / 2, color="0.85", zorder=0, lw=0)
    if (~np.asarray(rows["model_in_range"], bool)).any():
        axes[-1].axvline(model.FIT_I_MIN, color="0.6", ls=":", lw=1)
        axes[-1].text(0.98, 0.02, "grey: I < %g, below the model's range" % model.FIT_I_MIN, transform=axes[-1].transAxes,
                      ha="right", fontsize=7, color="0.4")
