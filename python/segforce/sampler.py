"""Flow-field profiles on the restoring force's layers, time-averaged over its window with standard deviations.

Each sample (every `sample` s of the window, taken by the run driver between YADE steps) bins the flowing spheres
into the layers [z0 + j h, z0 + (j+1) h) by the volume of each sphere inside each layer (exact sphere-slab
intersections): streamwise velocity u, solid fraction phi, large-sphere fraction c_l. The pressure p = -sigma_zz
comes from YADE's getStressProfile (Love-Weber contact stress plus the kinetic stress about the sampled u(z)) plus
the contacts it does not know: with our smooth walls, and those of the offload (--offload). Shear rate and gradients are finite
differences over the layers (central inside, one-sided at the edges, as in the paper), per sample, so that their
standard deviations come out too. Python is fine here: a sample costs ~1-2 us per sphere (the layer geometry's part
O(spheres), slab_pieces), every ~3000 steps.

A wall need not fall on a layer edge (a lid rides up and down): the layer it cuts holds spheres only below it.
Its mean u belongs to its solid's centroid, not to its nominal centre, so every finite difference is taken over
the layers' solid centroids; and its stress is spread over the height its spheres occupy, not the whole layer.
Taken at nominal centres, a layer cut at 40 % of its height gave the layer below it a shear rate 24 % low and
a shear-rate gradient of the wrong sign (flow b, reduced size).
"""
import numpy as np

from segforce import model, stats

FIELDS = ("u", "phi", "c_l", "p", "gdot", "dgdz", "dpdz")
# Fields whose samples are kept as a series: the standard error of their time average then comes from their own
# correlation (segforce.stats.mean_error, as for F), not from std/sqrt(n), which counts correlated samples as
# independent (2-3x too small at a sample every ~10 ms: the nightly's drift and pressure checks read these errors).
SERIES_FIELDS = ("u", "phi", "c_l", "p")


def _gradient(f, z):
    """The paper's finite differences over the layers that hold spheres (a free surface leaves empty ones: NaN)."""
    out = np.full_like(f, np.nan)
    ok = np.isfinite(f) & np.isfinite(z)
    if ok.sum() >= 2:
        out[ok] = model.gradient(f[ok], z[ok])
    return out


def slab_pieces(z, r, edges):
    """The parts of the spheres (centres z, radii r) inside the slabs between consecutive edges, one entry per sphere
    and slab its extent [z - r, z + r] reaches: (sphere index, slab index, volume [m^3], first moment in z [m^4]),
    exact integrals of the sphere's cross-section pi (r^2 - x^2). A sphere reaches two or three of the flows' layers
    (2.5 d_l thick), so this costs a few entries per sphere where a table of every sphere by every slab costs one per
    layer: 29 layers and 2.8 s a sample at 2.7e5 spheres, half a GPU run's wall time after settling."""
    n_slabs = len(edges) - 1
    first = np.clip(np.searchsorted(edges, z - r, side="right") - 1, 0, n_slabs - 1)
    last = np.clip(np.searchsorted(edges, z + r, side="left") - 1, first, n_slabs - 1)
    parts = []
    for k in range(int((last - first).max()) + 1 if len(z) else 0):
        sphere = np.nonzero(first + k <= last)[0]
        slab = first[sphere] + k
        zs, rs = z[sphere], r[sphere]
        lo = np.clip(edges[slab] - zs, -rs, rs)  # the slab's bounds relative to the centre, within the sphere
        hi = np.clip(edges[slab + 1] - zs, -rs, rs)
        r2 = rs ** 2
        vol = np.pi * ((r2 * hi - hi ** 3 / 3) - (r2 * lo - lo ** 3 / 3))
        moment = zs * vol + np.pi * ((r2 * hi ** 2 / 2 - hi ** 4 / 4) - (r2 * lo ** 2 / 2 - lo ** 4 / 4))
        parts.append((sphere, slab, vol, moment))
    return tuple(np.concatenate([q[c] for q in parts]) if parts else np.zeros(0, int if c < 2 else float) for c in range(4))


def slab_sum(pieces, n_slabs, weight=None):
    """Per slab, the sum over the spheres' pieces in it of volume x weight[sphere] (weight: one value per sphere;
    None: the volume alone, the slab's solid volume [m^3])."""
    sphere, slab, vol, _ = pieces
    return np.bincount(slab, vol if weight is None else vol * weight[sphere], minlength=n_slabs)


def layer_means(pieces, v, large, n_slabs):
    """Per slab: solid volume [m^3], volume-weighted mean velocity (n_slabs, 3) [m/s] and large-sphere volume
    fraction c_l, from slab_pieces' pieces, the spheres' velocities v (n, 3) and their species (large: bool, n);
    NaN in an empty slab."""
    solid = slab_sum(pieces, n_slabs)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean_v = np.stack([slab_sum(pieces, n_slabs, v[:, c]) for c in range(3)], axis=1) / solid[:, None]
        cl = slab_sum(pieces, n_slabs, np.asarray(large, float)) / solid
    return solid, mean_v, cl


def layer_geometry(z, r, edges):
    """The pieces of slab_pieces and, per slab: the solid centroid [m] (NaN if empty) and the height the spheres
    occupy [m], from the lowest sphere bottom to the highest sphere top, clipped to the slab (0 if empty)."""
    n_slabs = len(edges) - 1
    pieces = slab_pieces(z, r, edges)
    sphere, slab, vol, moment = pieces
    solid = slab_sum(pieces, n_slabs)
    with np.errstate(invalid="ignore", divide="ignore"):
        centroid = np.bincount(slab, moment, minlength=n_slabs) / solid
    inside = vol > 0  # a sphere that only touches a slab's edge is not in it
    top, bottom = np.full(n_slabs, -np.inf), np.full(n_slabs, np.inf)
    np.maximum.at(top, slab[inside], (z + r)[sphere[inside]])
    np.minimum.at(bottom, slab[inside], (z - r)[sphere[inside]])
    occupied = np.where(np.isfinite(top), np.minimum(top, edges[1:]) - np.maximum(bottom, edges[:-1]), 0.0)
    return pieces, centroid, occupied


def layer_gradients(u, p, zc):
    """gdot = du/dz, dgdz, dpdz by the paper's finite differences, taken over the layers' solid centroids zc."""
    gdot = _gradient(u, zc)
    return dict(gdot=gdot, dgdz=_gradient(gdot, zc), dpdz=_gradient(p, zc))


class ProfileSampler:
    """Sums of the fields over the samples, on the layers [z0 + j h, z0 + (j + 1) h), j < n_layers: the restoring
    force's (on_layers_of), so that fields and forces share one grid."""

    def __init__(self, ids, large, z0, h, n_layers, walls=()):
        self.ids = list(ids)
        self.large = np.asarray(large, bool)
        self.edges = z0 + h * np.arange(n_layers + 1)
        self.walls = list(walls)  # labels of the SmoothWall engines, whose contacts add to the stress
        self.n = 0
        self.sums = {f: np.zeros(n_layers) for f in FIELDS}
        self.sq = {f: np.zeros(n_layers) for f in FIELDS}
        self.series = {f: [] for f in SERIES_FIELDS}  # per sample, the layers' values; None: resumed without them

    @classmethod
    def on_layers_of(cls, engine, ids, large, walls=(), top=-np.inf):
        """A sampler on the layer grid of LayerRestoringForce `engine` (fixed at its first step: make the sampler after
        that, e.g. at the first sample), with its layers and as many more as reach height `top` [m]: the force's one
        re-assignment, due with the first sample, may add a layer on top of a dilated bed, and fields are wanted there too."""
        prof = engine.profile()
        h, z0 = prof["layer_thickness"], prof["z_bottom"]
        if not (np.isfinite(h) and np.isfinite(z0)):
            raise RuntimeError("%s has not assigned its layers yet (it does at its first step): make the sampler after it" % engine.label)
        n = max(len(prof["z"]), int(np.floor((top - z0) / h)) + 1 if np.isfinite(top) else 0)
        return cls(ids, large, z0, h, n, walls)

    @property
    def centres(self):
        return 0.5 * (self.edges[1:] + self.edges[:-1])

    def sample(self):
        from yade import _utils
        from yade.wrapper import Omega
        from segforce import offload
        O = Omega()
        pos, v, r = offload.bed_state(self.ids)
        z = pos[:, 2]
        dz = self.edges[1] - self.edges[0]
        area = O.cell.hSize[0, 0] * O.cell.hSize[1, 1]
        pieces, zc, occupied = layer_geometry(z, r, self.edges)
        nz = len(self.edges) - 1
        solid, mean_v, cl = layer_means(pieces, v, self.large, nz)
        u = mean_v[:, 0]
        phi = solid / (area * dz)
        mv = np.nan_to_num(mean_v)
        stress = _utils.getStressProfile(area * dz, nz, dz, self.edges[0], list(mv[:, 0]), list(mv[:, 1]), list(mv[:, 2]))[0]
        szz = np.array([s[2, 2] for s in stress])
        for w in (e for e in O.engines if e.label in self.walls):  # looked up each time: a reload replaces the engines
            szz += np.array(w.stressProfile(area * dz, nz, dz, self.edges[0]))
        off = offload.engine()
        if off is not None:  # its contacts are not in O.interactions, which getStressProfile reads
            szz += offload.stress_profile_contact(area * dz, nz, dz, self.edges[0], engine_=off)[:, 2, 2]
        with np.errstate(invalid="ignore", divide="ignore"):
            p = -szz * dz / occupied  # the stress of a wall-cut layer lies in the part its spheres occupy
        p[solid == 0] = np.nan  # an empty layer has no pressure to speak of
        values = dict(u=u, phi=phi, c_l=cl, p=p, **layer_gradients(u, p, zc))
        for f in FIELDS:
            self.sums[f] += values[f]
            self.sq[f] += values[f] ** 2
        if self.series is not None:
            for f in SERIES_FIELDS:
                self.series[f].append(np.array(values[f], float))
        self.n += 1

    def result(self):
        """Means and standard deviations over the samples: {field: array, field + '_std': array}, plus 'z'; for
        SERIES_FIELDS also field + '_sem' and field + '_tau' (segforce.stats.mean_error of each layer's series; NaN
        where it gives none, e.g. under 20 samples, or the run resumed from a checkpoint that kept no series)."""
        out = {"z": self.centres, "samples": self.n}
        for f in FIELDS:
            m = self.sums[f] / self.n if self.n else np.full_like(self.sums[f], np.nan)
            var = (self.sq[f] - self.n * m ** 2) / (self.n - 1) if self.n > 1 else np.full_like(m, np.nan)
            out[f], out[f + "_std"] = m, np.sqrt(np.maximum(var, 0))
        nl = len(self.centres)
        for f in SERIES_FIELDS:
            est = [None] * nl
            if self.series is not None and self.series[f]:
                a = np.array(self.series[f], float)  # (samples, layers)
                est = [stats.mean_error(a[:, j]) for j in range(nl)]
            out[f + "_sem"] = np.array([e.sem if e else np.nan for e in est])
            out[f + "_tau"] = np.array([e.tau if e else np.nan for e in est])
        return out

    # checkpoints: the sums travel exactly (float64 arrays in an npz)
    def state(self):
        d = {"n": np.array(self.n), "edges": self.edges}
        for f in FIELDS:
            d["sum_" + f], d["sq_" + f] = self.sums[f], self.sq[f]
        if self.series is not None:
            for f in SERIES_FIELDS:
                d["series_" + f] = np.array(self.series[f], float).reshape(len(self.series[f]), len(self.centres))
        return d

    def restore(self, d):
        self.n = int(d["n"])
        self.edges = np.array(d["edges"])
        for f in FIELDS:
            self.sums[f], self.sq[f] = np.array(d["sum_" + f]), np.array(d["sq_" + f])
        kept = all("series_" + f in d for f in SERIES_FIELDS)  # a checkpoint written before the series were kept has none
        self.series = {f: list(np.array(d["series_" + f], float)) for f in SERIES_FIELDS} if kept else None
