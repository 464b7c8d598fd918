"""The standard errors and the reliability verdicts summary.json carries (segforce.results with segforce.stats), on
synthetic layers and series (plain Python, no YADE)."""
import math
import unittest

import numpy as np

from segforce import results, stats
from segforce.flows import make_params

D = 0.004  # d_l [m]


def ar1(a, n, rng):
    x = np.empty(n)
    x[0] = rng.standard_normal() / math.sqrt(1 - a * a)
    for t in range(1, n):
        x[t] = a * x[t - 1] + rng.standard_normal()
    return x * math.sqrt(1 - a * a)


def table(n_samples=400, N_l=30, N_s=240, gdot=None, flow="linear-gravity", seed=1, series=True, a=0.5):
    """layer_table of 6 layers of 2.5 d_l (plausible fields), with AR(1) series of coefficient a around 1.2 / 0.8."""
    p, _ = make_params(flow, ["--size", "smoke"])
    n = 6
    z = (np.arange(n) + 0.5) * 2.5 * D
    one = np.ones(n)
    g = 50 * one if gdot is None else np.asarray(gdot, float)
    fields = dict(z=z, samples=n_samples, u=one, u_std=0 * one, gdot=g, gdot_std=5 * one, dgdz=0 * one, p=100 * one,
                  p_std=0 * one, dpdz=-1000 * 0.6 * 9.81 * one, c_l=0.5 * one, c_l_std=0 * one, phi=0.6 * one)
    rng = np.random.default_rng(seed)
    Fl = [1.2 + 0.3 * ar1(a, n_samples, rng) for _ in range(n)]
    Fs = [0.8 + 0.3 * ar1(a, n_samples, rng) for _ in range(n)]
    Nl = N_l * one if np.isscalar(N_l) else np.asarray(N_l, float)
    for i in range(n):
        if Nl[i] == 0:
            Fl[i] = [np.nan] * n_samples
            Fs[i] = [np.nan] * n_samples
    ser = {"t": list(0.01 * np.arange(n_samples)), "F_l": [list(v) for v in Fl], "F_s": [list(v) for v in Fs]} if series else None
    mean = lambda v: np.array([np.mean(x) for x in v])
    std = lambda v: np.array([np.std(x, ddof=1) for x in v])
    forces = dict(z=z, F_l=mean(Fl), F_l_std=std(Fl), F_s=mean(Fs), F_s_std=std(Fs), N_l=Nl, N_s=N_s * one,
                  n_l=n_samples * one, sum_rule_residual=0 * one)
    rows = results.layer_table(p, n * 2.5 * D, fields, forces, 1.0, ser)
    return rows, ser


class Errors(unittest.TestCase):
    def test_each_layer_gets_its_own_series_error(self):
        rows, ser = table()
        for i in range(6):
            e = stats.mean_error(ser["F_l"][i])
            self.assertTrue(e.reliable)
            self.assertEqual(rows["F_l_sem"][i], e.sem)
            self.assertEqual(rows["F_s_tau"][i], stats.mean_error(ser["F_s"][i]).tau)
        # AR(1) with a = 0.5: SE ~ 0.3/sqrt(400) sqrt(3) = 0.026, itself uncertain by ~20 % (rel_error): within 2.5 of those
        self.assertTrue(np.all((rows["F_l_sem"] > 0.013) & (rows["F_l_sem"] < 0.039)), rows["F_l_sem"])
        self.assertTrue(np.all((rows["F_l_tau"] > 1.5) & (rows["F_l_tau"] < 5)), rows["F_l_tau"])
        # and more than the white-noise std/sqrt(n), which ignores the correlation
        self.assertTrue(np.all(rows["F_l_sem"] > rows["F_l_std"] / math.sqrt(400)))

    def test_interior_error_is_that_of_the_mean_series(self):
        rows, ser = table()
        inner = results.interior_means(rows, ser)
        layers = [i for i in range(6) if not rows["touches_wall"][i]]
        self.assertEqual(inner["layers"], len(layers))
        mean_series = np.mean([ser["F_l"][i] for i in layers], axis=0)
        self.assertAlmostEqual(inner["F_l"], mean_series.mean(), places=12)  # the interior mean is the series' mean
        self.assertEqual(inner["F_l_sem"], stats.mean_error(mean_series).sem)
        # independent layers: the interior SE is ~ the layers' over sqrt(number of layers)
        ratio = inner["F_l_sem"] / (np.sqrt(np.mean(rows["F_l_sem"][layers] ** 2)) / math.sqrt(len(layers)))
        self.assertTrue(0.6 < ratio < 1.5, ratio)
        b = stats.blocking_error(np.mean([ser["F_s"][i] for i in layers], axis=0))
        self.assertEqual(inner["F_s_sem_blocking"], b.sem if b.reliable else None)

    def test_a_short_correlated_series_gets_the_loose_error(self):
        # AR(1) of coefficient 0.9 over 100 samples: ~5 independent samples, too few for the own estimate. F_x_se is
        # then std sqrt(tau/n) of the interior mean series, and right on average over seeds (the exact SE of the mean
        # of 4 independent AR(1) layers: 0.3 sqrt((1 + a)/(1 - a) / n) / 2, to O(1/n))
        ratios = []
        for seed in range(1, 31):
            rows, ser = table(n_samples=100, a=0.9, seed=seed)
            inner = results.interior_means(rows, ser)
            layers = np.nonzero(results.interior_layers(rows)[0])[0]
            x = np.mean([ser["F_l"][i] for i in layers], axis=0)
            e = stats.mean_error(x)
            if inner["F_l_sem"] is not None:
                continue
            self.assertFalse(inner["F_l_se_own"])
            self.assertAlmostEqual(inner["F_l_se"], np.std(x, ddof=1) * math.sqrt(max(e.tau, 1) / len(x)), places=12)
            ratios.append(inner["F_l_se"] / (0.3 * math.sqrt(19 / 100) / math.sqrt(len(layers))))
        self.assertGreater(len(ratios), 20)  # refused in most seeds
        self.assertTrue(0.6 < np.mean(ratios) < 1.3, np.mean(ratios))
        # where the own estimate exists, F_x_se is it
        rows, ser = table()
        inner = results.interior_means(rows, ser)
        self.assertEqual(inner["F_l_se"], inner["F_l_sem"])
        self.assertTrue(inner["F_l_se_own"])

    def test_the_errors_of_a_finished_run_come_back_from_its_files(self):
        import json
        import os
        import tempfile
        rows, ser = table(n_samples=100, a=0.9, seed=3)
        inner = results.interior_means(rows, ser)
        with tempfile.TemporaryDirectory() as d:
            layers = [{c: (None if isinstance(rows[c][i], float) and math.isnan(rows[c][i]) else rows[c][i].item() if hasattr(rows[c][i], "item") else rows[c][i])
                       for c in results.COLUMNS} for i in range(len(rows["z"]))]
            with open(os.path.join(d, "summary.json"), "w") as fh:
                json.dump({"layers": layers}, fh)
            np.savez(os.path.join(d, "series.npz"), t=np.array(ser["t"]), F_l=np.array(ser["F_l"]), F_s=np.array(ser["F_s"]))
            back = results.interior_errors_of_run(d)
        self.assertAlmostEqual(back["F_l"][0], inner["F_l_se"], places=12)
        self.assertEqual(back["F_l"][1], inner["F_l_se_own"])
        self.assertAlmostEqual(back["F_s"][0], inner["F_s_se"], places=12)

    def test_few_samples_give_no_error_and_say_why(self):
        rows, ser = table(n_samples=7)
        self.assertTrue(np.isnan(rows["F_l_sem"]).all())
        self.assertFalse(rows["reliable"].any())
        for why in rows["reasons"]:
            self.assertTrue(any("no standard error of F_l: only 7 samples" in w for w in why), why)
        inner = results.interior_means(rows, ser)
        self.assertIsNone(inner["F_l_sem"])
        self.assertIn("only 7 samples", inner["F_l_sem_reason"])

    def test_without_series(self):
        rows, _ = table(series=False)
        self.assertTrue(np.isnan(rows["F_s_sem"]).all())
        self.assertTrue(all(any("no time series recorded" in w for w in why) for why in rows["reasons"]))
        self.assertNotIn("F_l_sem", results.interior_means(rows))


class Reliability(unittest.TestCase):
    def test_interior_layers_of_a_good_run_are_reliable(self):
        rows, _ = table()
        self.assertEqual(list(rows["reliable"]), list(~rows["touches_wall"]))
        for i in np.nonzero(rows["touches_wall"])[0]:
            self.assertIn("DEM: touches a wall or the free surface (biased; kept out of the interior means)", rows["reasons"][i])

    def test_few_or_no_spheres_of_a_species(self):
        rows, _ = table(N_l=[30, 1, 0, 9, 10, 30])
        self.assertIn("DEM: only 1 large sphere (< %d): its centre of mass jumps with single contacts" % results.MIN_SPHERES, rows["reasons"][1])
        self.assertTrue(any("one species only (N_l = 0, N_s = 240)" in w for w in rows["reasons"][2]))
        self.assertFalse(any("standard error" in w for w in rows["reasons"][2]))  # one reason, not three
        self.assertTrue(any("only 9 large spheres" in w for w in rows["reasons"][3]))
        self.assertFalse(any("large sphere" in w for w in rows["reasons"][4]))
        self.assertEqual(list(rows["reliable"][1:5]), [False, False, False, True])
        self.assertTrue(np.isnan(rows["F_l_sem"][2]))

    def test_shear_rate_through_zero(self):
        # the parabolic flow: gdot changes sign at mid-height; the layers next to it carry a small |gdot|
        rows, _ = table(gdot=[150, 90, 1.5, -2.0, -90, -150], flow="parabolic")
        for i in (2, 3):
            self.assertTrue(any(w.startswith("model: |gdot|") and "singularity" in w for w in rows["reasons"][i]), rows["reasons"][i])
        for i in (1, 4):
            self.assertFalse(any(w.startswith("model: |gdot|") for w in rows["reasons"][i]))

    def test_shear_rate_changing_sign_between_coarse_layers(self):
        # the tiny parabolic box: the zero falls between layer centres, neither |gdot| is small against the largest
        rows, _ = table(gdot=[60, 51, 11, -59, -78, -90], flow="parabolic")
        flagged = [any(w.startswith("model: |gdot|") for w in why) for why in rows["reasons"]]
        self.assertEqual(flagged, [False, False, True, True, False, False])
        self.assertIn("it changes sign next to this layer", " ".join(rows["reasons"][3]))

    def test_shear_rate_within_its_noise(self):
        # uniform |gdot| = 0.3 1/s with a per-sample std of 5 1/s over 400 samples: SE 0.25, gdot within 2 SE of 0
        rows, _ = table(gdot=[0.3] * 6)
        self.assertTrue(all(any(w.startswith("model: |gdot|") for w in why) for why in rows["reasons"]))

    def test_the_summary_lists_the_unreliable_layers(self):
        rows, _ = table(N_l=[30, 30, 3, 30, 30, 30])
        listed = [i for i, why in enumerate(rows["reasons"]) if why]
        self.assertEqual(listed, [0, 2, 5])
        self.assertEqual(results.interior_means(rows)["unreliable_layers"], 1)


if __name__ == "__main__":
    unittest.main(verbosity=2)
