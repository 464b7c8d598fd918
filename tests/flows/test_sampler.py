"""The sampler's layer geometry (plain Python, no YADE): exact sphere-slab volumes and moments, solid centroids,
occupied heights, and finite differences that stay right next to a wall that cuts the layer grid."""
import unittest

import numpy as np

from segforce import stats
from segforce.sampler import FIELDS, SERIES_FIELDS, ProfileSampler, layer_geometry, layer_gradients, layer_means, slab_pieces, slab_sum

D = 0.004  # d_l [m]


def bed(n=20000, gap=16.0 * D, d=D / 2, seed=3):
    """Sphere centres uniform in z between a floor at 0 and a wall at `gap` (touching neither), radii +-10 %."""
    rng = np.random.default_rng(seed)
    r = d / 2 * rng.uniform(0.9, 1.1, n)
    return rng.uniform(r, gap - r), r


class Geometry(unittest.TestCase):
    def test_volumes_and_moments_add_up_to_each_sphere(self):
        z, r = bed(n=500)
        edges = 2.5 * D * np.arange(8)  # 0 .. 17.5 d_l covers every sphere
        sphere, slab, vol, moment = slab_pieces(z, r, edges)
        np.testing.assert_allclose(np.bincount(sphere, vol, 500), 4 / 3 * np.pi * r ** 3, rtol=1e-12)
        np.testing.assert_allclose(np.bincount(sphere, moment, 500), z * 4 / 3 * np.pi * r ** 3, rtol=1e-12)

    def test_pieces_are_the_table_of_every_sphere_by_every_slab(self):
        # the table itself (the sampler's earlier form) as the oracle, on uneven slabs thinner than a sphere, with
        # spheres wholly or partly below and above the grid: the few pieces must hold all of its nonzero entries
        rng = np.random.default_rng(5)
        n = 3000
        r = D / 2 * rng.uniform(0.5, 1.1, n)
        z = rng.uniform(-2 * D, 12 * D, n)
        edges = np.sort(rng.uniform(0, 10 * D, 31))
        lo = np.clip(edges[None, :-1] - z[:, None], -r[:, None], r[:, None])
        hi = np.clip(edges[None, 1:] - z[:, None], -r[:, None], r[:, None])
        r2 = r[:, None] ** 2
        table = np.pi * ((r2 * hi - hi ** 3 / 3) - (r2 * lo - lo ** 3 / 3))
        moments = z[:, None] * table + np.pi * ((r2 * hi ** 2 / 2 - hi ** 4 / 4) - (r2 * lo ** 2 / 2 - lo ** 4 / 4))
        sphere, slab, vol, moment = slab_pieces(z, r, edges)
        self.assertEqual(len(set(zip(sphere, slab))), len(sphere))  # no piece twice
        got, got_m = np.zeros_like(table), np.zeros_like(table)
        got[sphere, slab], got_m[sphere, slab] = vol, moment
        np.testing.assert_allclose(got, table, rtol=1e-12, atol=1e-12 * table.max())
        np.testing.assert_allclose(got_m, moments, rtol=1e-12, atol=1e-12 * np.abs(moments).max())
        self.assertGreater((table > 0).sum(), 2 * n)  # the slabs are thin: most spheres span several
        w = rng.normal(size=n)
        np.testing.assert_allclose(slab_sum((sphere, slab, vol, moment), 30, w), table.T @ w, rtol=1e-9, atol=1e-9 * np.abs(table.T @ w).max())
        # the sampled fields: volume-weighted mean velocity and the large spheres' volume fraction, as from the table
        v, large = rng.normal(size=(n, 3)), r > D / 2 * 0.8
        solid, mean_v, cl = layer_means((sphere, slab, vol, moment), v, large, 30)
        full = table.sum(axis=0) > 0
        np.testing.assert_allclose(solid, table.sum(axis=0), rtol=1e-12, atol=1e-12 * table.max())
        np.testing.assert_allclose(mean_v[full], (table.T @ v)[full] / table.sum(axis=0)[full, None], rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(cl[full], table[large].sum(axis=0)[full] / table.sum(axis=0)[full], rtol=1e-12)
        self.assertTrue(np.all(np.isnan(cl[~full])))
        _, _, occ = layer_geometry(z, r, edges)
        inside = table > 0
        top = np.where(inside, (z + r)[:, None], -np.inf).max(axis=0)
        bottom = np.where(inside, (z - r)[:, None], np.inf).min(axis=0)
        np.testing.assert_allclose(occ, np.where(inside.any(axis=0), np.minimum(top, edges[1:]) - np.maximum(bottom, edges[:-1]), 0.0))

    def test_a_half_sphere_has_its_centroid_three_eighths_of_the_radius_off_the_cut(self):
        _, zc, occ = layer_geometry(np.array([0.0]), np.array([1.0]), np.array([-1.0, 0.0, 1.0]))
        np.testing.assert_allclose(zc, [-3 / 8, 3 / 8], rtol=1e-12)
        np.testing.assert_allclose(occ, [1.0, 1.0])

    def test_a_wall_cut_layer_is_occupied_only_below_the_wall_and_an_empty_one_not_at_all(self):
        z, r = bed()
        edges = 2.5 * D * np.arange(9)  # 0 .. 20 d_l over a 16 d_l gap: layer 6 is cut, layer 7 is empty
        _, zc, occ = layer_geometry(z, r, edges)
        np.testing.assert_allclose(occ[1:6], 2.5 * D, rtol=1e-9)
        self.assertAlmostEqual(occ[0] / D, 2.5, delta=0.01)  # the lowest sphere need not touch the floor
        self.assertAlmostEqual(occ[6] / D, 1.0, delta=0.01)
        self.assertEqual(occ[7], 0.0)
        self.assertTrue(np.isnan(zc[7]))
        self.assertTrue(15 * D < zc[6] < 15.5 * D)  # below the layer's nominal centre at 16.25 d_l

    def test_shear_rate_next_to_a_cut_layer_follows_the_flow(self):
        # flow (b)'s situation: a convex u(z) whose shear rate grows upwards; the layer grid ends past the wall
        gap = 16.0 * D
        z, r = bed(gap=gap)
        edges = 2.5 * D * np.arange(8)
        lam = gap / 3
        u = np.expm1(z / lam)  # du/dz = exp(z/lam)/lam, d2u/dz2 = exp(z/lam)/lam^2
        pieces, zc, occ = layer_geometry(z, r, edges)
        mean_u = slab_sum(pieces, 7, u) / slab_sum(pieces, 7)
        p = np.linspace(900.0, 400.0, 7)  # any finite profile: dpdz is checked for shape only
        g = layer_gradients(mean_u, p, zc)
        centre = 13.75 * D  # the layer below the cut one
        self.assertAlmostEqual(g["gdot"][5] / (np.exp(centre / lam) / lam), 1.0, delta=0.05)
        self.assertGreater(g["dgdz"][5], 0.0)
        self.assertGreater(g["dgdz"][4], 0.0)
        # over the nominal centres the same data give a shear rate far too low there: the test sees the difference
        nominal = layer_gradients(mean_u, p, 0.5 * (edges[1:] + edges[:-1]))
        self.assertLess(nominal["gdot"][5] / (np.exp(centre / lam) / lam), 0.9)
        self.assertTrue(np.all(np.isfinite(g["dpdz"])))

    def test_empty_layers_are_skipped_by_the_differences(self):
        u = np.array([0.0, 1.0, 2.0, np.nan])
        zc = np.array([0.5, 1.5, 2.5, np.nan])
        g = layer_gradients(u, np.array([3.0, 2.0, 1.0, np.nan]), zc)
        np.testing.assert_allclose(g["gdot"][:3], 1.0)
        np.testing.assert_allclose(g["dpdz"][:3], -1.0)
        self.assertTrue(np.isnan(g["gdot"][3]))



def fed_sampler(samples, layers=3, a=0.8, seed=2):
    """A sampler fed AR(1) series of coefficient a (tau = 9 samples) in every field and layer, as sample() adds them."""
    rng = np.random.default_rng(seed)
    s = ProfileSampler(range(5), [True] * 5, 0.0, 0.01, layers)
    x = np.zeros(layers)
    for _ in range(samples):
        x = a * x + rng.normal(size=layers)
        for f in FIELDS:
            s.sums[f] += 1 + x
            s.sq[f] += (1 + x) ** 2
        for f in SERIES_FIELDS:
            s.series[f].append(1 + x)
        s.n += 1
    return s


class FieldErrors(unittest.TestCase):
    def test_each_field_has_the_error_of_its_own_correlated_series(self):
        s = fed_sampler(2000)
        r = s.result()
        series = np.array(s.series["p"])
        for j in range(3):
            self.assertEqual(r["p_sem"][j], stats.mean_error(series[:, j]).sem)
        # correlated samples: the error is sqrt(tau) = 3x std/sqrt(n), within the estimate's own noise
        ratio = r["p_sem"] / (r["p_std"] / np.sqrt(s.n))
        self.assertTrue(np.all((ratio > 2.3) & (ratio < 3.7)), ratio)
        self.assertTrue(np.all((r["p_tau"] > 6) & (r["p_tau"] < 13)), r["p_tau"])

    def test_series_survive_a_checkpoint_and_an_old_one_gives_no_error(self):
        s = fed_sampler(300)
        d = {k: np.array(v) for k, v in s.state().items()}
        back = ProfileSampler(range(5), [True] * 5, 0.0, 1.0, 0)
        back.restore(d)
        for f in SERIES_FIELDS:
            np.testing.assert_array_equal(back.result()[f + "_sem"], s.result()[f + "_sem"])
        old = {k: v for k, v in d.items() if not k.startswith("series_")}  # written before the series were kept
        back.restore(old)
        r = back.result()
        self.assertTrue(np.isnan(r["p_sem"]).all() and np.isnan(r["p_tau"]).all())
        np.testing.assert_array_equal(r["p"], s.result()["p"])  # the means are still there

if __name__ == "__main__":
    unittest.main(verbosity=2)
