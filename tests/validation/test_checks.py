"""The paper's claims as checks (validation/checks.py) on synthetic runs: each claim passes on data that has it,
with noise, and fails on data with a planted violation; sizes decide which checks are required."""
import os
import sys
import unittest

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
sys.path.insert(0, os.path.join(os.environ.get("SEGFORCE_SOURCE_DIR", os.path.dirname(os.path.dirname(HERE))), "validation"))

import checks  # noqa: E402
import synthetic  # noqa: E402


def run(flow, truth_l, size="reduced", **kw):
    return checks.RunData(synthetic.summary(flow, truth_l, size=size, **kw), tag=flow)


def by_name(results, name):
    """The one check whose id ends in /name."""
    found = [c for c in results if c["id"].endswith("/" + name)]
    assert len(found) == 1, (name, [c["id"] for c in results])
    return found[0]


def statuses(results, *names):
    return [by_name(results, n)["status"] for n in names]


FLAT_A = lambda z: 1.27 + 0 * z


class LinearFlow(unittest.TestCase):
    """Flow (a): F_l > 1 > F_s, depth-independent, DEM and model agree."""

    def test_a_flow_with_the_paper_s_properties_passes(self):
        res = checks.figure_checks("fig3", "reduced", [run("linear-gravity", FLAT_A, seed=1)])
        self.assertEqual(statuses(res, "signs", "depth_independent_F_l", "depth_independent_F_s", "agreement_F_l_fraction", "agreement_F_l_rms"),
                         ["pass"] * 5)
        self.assertTrue(checks.verdict(res)[0])

    def test_a_layer_below_its_weight_fails_the_signs(self):
        r = synthetic.summary("linear-gravity", FLAT_A, seed=1)
        r["layers"][3]["F_l"] = 0.9  # an interior layer whose large particles would sink
        res = checks.figure_checks("fig3", "reduced", [checks.RunData(r, tag="linear-gravity")])
        c = by_name(res, "signs")
        self.assertEqual((c["status"], c["value"]), ("fail", 1))
        passed, failures = checks.verdict(res)
        self.assertFalse(passed)
        self.assertIn("fig3/linear-gravity/signs", [f["id"] for f in failures])

    def test_a_planted_depth_trend_fails_and_noise_does_not(self):
        trend = run("linear-gravity", lambda z: 1.27 + 0.3 * (z - 0.5), seed=2)  # 0.3 per H against a slope error of ~0.05
        res = checks.figure_checks("fig3", "reduced", [trend])
        self.assertEqual(by_name(res, "depth_independent_F_l")["status"], "fail")
        fails = 0
        for seed in range(300):  # flat truth, fresh noise: K_SIGMA = 3 lets ~0.3 % through per species
            res = checks.figure_checks("fig3", "reduced", [run("linear-gravity", FLAT_A, seed=100 + seed)])
            fails += by_name(res, "depth_independent_F_l")["status"] == "fail"
        self.assertLessEqual(fails, 6)

    def test_a_model_off_by_three_error_bars_fails_the_agreement(self):
        res = checks.figure_checks("fig3", "reduced", [run("linear-gravity", FLAT_A, seed=3, model_l=lambda z: 1.27 + 0.9 + 0 * z)])
        self.assertEqual(statuses(res, "agreement_F_l_fraction", "agreement_F_l_rms"), ["fail", "fail"])

    def test_layers_out_of_the_model_s_range_are_left_out_of_the_agreement(self):
        s = synthetic.summary("linear-gravity", FLAT_A, seed=3, model_l=lambda z: 1.27 + 0.9 * (z > 0.5))
        for l in s["layers"]:
            l["model_in_range"] = l["z_over_H"] < 0.5  # the validity column: the deviating layers are out of range
        res = checks.figure_checks("fig3", "reduced", [checks.RunData(s, tag="a")])
        self.assertEqual(statuses(res, "agreement_F_l_fraction", "agreement_F_l_rms"), ["pass", "pass"])
        self.assertIn("2 layers", by_name(res, "agreement_F_l_rms")["note"])

    def test_at_smoke_size_the_physics_is_advisory(self):
        r = synthetic.summary("linear-gravity", FLAT_A, size="smoke", seed=1)
        r["layers"][3]["F_l"] = 0.9
        res = checks.figure_checks("fig3", "smoke", [checks.RunData(r, tag="a")])
        c = by_name(res, "signs")
        self.assertEqual((c["status"], c["required"]), ("fail", False))
        self.assertTrue(checks.verdict(res)[0])

    def test_too_few_layers_cannot_decide(self):
        res = checks.figure_checks("fig3", "reduced", [run("linear-gravity", FLAT_A, n_layers=4)])  # 2 interior layers
        self.assertEqual(by_name(res, "depth_independent_F_l")["status"], "n/a")
        self.assertTrue(checks.verdict(res)[0])


class OtherControlledFlows(unittest.TestCase):
    def test_exponential_signs(self):
        ok = run("exponential", lambda z: 0.8 + 0 * z, seed=4)
        self.assertEqual(statuses(checks.figure_checks("fig3", "reduced", [ok]), "signs"), ["pass"])
        bad = run("exponential", lambda z: -0.2 + 0 * z, seed=4)  # large particles pushed down: the wrong sign
        self.assertEqual(statuses(checks.figure_checks("fig3", "reduced", [bad]), "signs"), ["fail"])

    def test_parabolic_sign_change_at_mid_height(self):
        ok = run("parabolic", lambda z: 3 * (z - 0.5), n_layers=9, seed=5)
        res = checks.figure_checks("fig3", "reduced", [ok])
        self.assertEqual(statuses(res, "sign_change", "crossing_F_l"), ["pass", "pass"])
        self.assertAlmostEqual(by_name(res, "crossing_F_l")["value"], 0.5, delta=0.02)
        shifted = run("parabolic", lambda z: 3 * (z - 0.75), n_layers=9, seed=5)  # the change a quarter of H too high
        res = checks.figure_checks("fig3", "reduced", [shifted])
        self.assertEqual(statuses(res, "sign_change", "crossing_F_l"), ["fail", "fail"])

    def test_exponential_with_gravity_small_force_crosses_zero_near_a_fifth_of_the_height(self):
        ok = run("exponential-gravity", lambda z: 2 - 1.5 * (z - 0.2), truth_s=lambda z: 1.5 * (z - 0.2), seed=6)
        res = checks.figure_checks("fig3", "reduced", [ok])
        self.assertEqual(statuses(res, "crossing_F_s", "trend_F_l", "trend_F_s", "signs"), ["pass"] * 4)
        self.assertAlmostEqual(by_name(res, "crossing_F_s")["value"], 0.2, delta=0.03)
        high = run("exponential-gravity", lambda z: 2 - 1.5 * (z - 0.6), truth_s=lambda z: 1.5 * (z - 0.6), seed=6)
        self.assertEqual(statuses(checks.figure_checks("fig3", "reduced", [high]), "crossing_F_s"), ["fail"])
        never = run("exponential-gravity", lambda z: 1.4 + 0 * z, seed=6)  # F_s positive everywhere: no crossing at all
        c = by_name(checks.figure_checks("fig3", "reduced", [never]), "crossing_F_s")
        self.assertEqual((c["status"], c["note"]), ("fail", "no sign change"))

    def test_fixed_gap_pressure_against_the_paper(self):
        ok = run("exponential", lambda z: 0.8 + 0 * z)  # synthetic p = 0.61 rho phi g0 H
        res = checks.figure_checks("fig2", "reduced", [ok])
        c = by_name(res, "P0_ratio")
        self.assertEqual((c["status"], c["paper"]), ("pass", 0.61))
        self.assertAlmostEqual(c["value"], 0.61, places=6)
        s = synthetic.summary("exponential", lambda z: 0.8 + 0 * z)
        s["P0_over_rho_phi_g0_H"] = 2.0  # a value the summary provides wins over the layers' mean: a gap far too narrow
        c = by_name(checks.figure_checks("fig2", "reduced", [checks.RunData(s, tag="b")]), "P0_ratio")
        self.assertEqual((c["status"], c["value"], c["note"]), ("fail", 2.0, "from the summary"))

    def test_flow_fields_follow_the_imposed_profiles(self):
        ok = run("linear-gravity", FLAT_A)
        res = checks.figure_checks("fig2", "reduced", [ok])
        self.assertEqual(statuses(res, "u_imposed", "gdot_imposed", "lithostatic", "lid_P0", "c_l_held", "phi"), ["pass"] * 6)
        slow = run("linear-gravity", FLAT_A, fields={"u": lambda z: 0.8 * z * 2.35, "phi": 0.62})  # 20 % slow; too dense
        res = checks.figure_checks("fig2", "reduced", [slow])
        self.assertEqual(statuses(res, "u_imposed", "phi"), ["fail", "fail"])


class NaturalFlows(unittest.TestCase):
    def test_wall_driven_zero_except_at_the_bottom_wall(self):
        truth = lambda z: np.where(z < 0.1, -1.0, 0.0)
        res = checks.figure_checks("fig8", "reduced", [run("wall-driven", truth, seed=7)])
        self.assertEqual(statuses(res, "zero_F_l", "zero_F_s", "bottom_wall_signs"), ["pass"] * 3)
        pushed = lambda z: np.where(z < 0.1, -1.0, 0.8)  # a force of 2.7 error bars in the interior
        res = checks.figure_checks("fig8", "reduced", [run("wall-driven", pushed, seed=7)])
        self.assertEqual(statuses(res, "zero_F_l", "zero_F_s"), ["fail", "fail"])

    def test_wall_driven_with_gravity_rises_then_falls_and_changes_sign_near_the_bottom(self):
        shape = lambda z: 1 + 2.0 * (z - 0.15) * (1.1 - z)
        res = checks.figure_checks("fig8", "reduced", [run("wall-driven-gravity", shape, seed=8)])
        self.assertEqual(statuses(res, "rise_fall", "sign_change_bottom"), ["pass", "pass"])
        monotone = lambda z: 1.5 + 0.5 * z
        res = checks.figure_checks("fig8", "reduced", [run("wall-driven-gravity", monotone, seed=8)])
        self.assertEqual(statuses(res, "rise_fall", "sign_change_bottom"), ["fail", "fail"])

    def test_inclined_chute_model_low_above_a_fifth(self):
        ct = np.cos(np.radians(28))
        res = checks.figure_checks("fig8", "reduced", [run("inclined-chute", lambda z: ct + 0.5 + 0 * z, model_l=lambda z: ct + 0.2 + 0 * z)])
        self.assertEqual(by_name(res, "model_low")["status"], "pass")
        res = checks.figure_checks("fig8", "reduced", [run("inclined-chute", lambda z: ct + 0.5 + 0 * z, model_l=lambda z: ct + 0.9 + 0 * z)])
        self.assertEqual(by_name(res, "model_low")["status"], "fail")

    def test_vertical_chute_agreement_near_the_walls_only(self):
        # the model far off in the plug (z/H 0.3-0.7) and on the data within 0.2 H of the walls: the claim holds
        res = checks.figure_checks("fig8", "reduced", [run("vertical-chute", lambda z: 2 * (z - 0.5), n_layers=9,
                                                           model_l=lambda z: 2 * (z - 0.5) + np.where(np.abs(z - 0.5) < 0.25, 5.0, 0.0))])
        self.assertEqual(statuses(res, "agreement_F_l_fraction", "agreement_F_l_rms"), ["pass", "pass"])


class PrintedNumbers(unittest.TestCase):
    def test_figure_8_bottom_layer_minus_3_12(self):
        def c3(fs_bottom, size):
            s = synthetic.summary("exponential-gravity", lambda z: 1.5 + 0 * z, size=size, extra=["--cl-profile", "v-shaped"], std=0.5)
            s["layers"][0].update(F_s=fs_bottom, model_F_s=-2.72, model_F_s_sigma=0.4)
            return checks.figure_checks("fig6", size, [checks.RunData(s, tag="exponential-gravity-cl-profile-v-shaped")])
        res = c3(-3.12, "paper")
        self.assertEqual(statuses(res, "bottom_dem", "bottom_model", "bottom_agreement"), ["pass"] * 3)
        res = c3(-1.0, "paper")
        self.assertEqual(statuses(res, "bottom_dem", "bottom_agreement"), ["fail", "fail"])
        res = c3(-1.0, "reduced")  # the paper's 50 d_l box only: advisory in a reduced box
        self.assertFalse(by_name(res, "bottom_dem")["required"])
        self.assertTrue(by_name(res, "bottom_agreement")["required"])

    def test_footnote_coefficients(self):
        c = checks.Checker("fig1", "smoke")
        checks.fig1_checks(c, [], [], None)
        self.assertEqual(len(c.results), 6)
        self.assertTrue(all(r["status"] == "pass" and r["required"] for r in c.results))


class Statistics(unittest.TestCase):
    def test_slope_error_is_the_scatter_when_the_errors_are_too_small(self):
        z = np.linspace(0, 1, 8)
        y = np.array([0.0, 0.5, -0.5, 0.5, -0.5, 0.5, -0.5, 0.0])
        b, sigma = checks.linear_fit(z, y, np.full(8, 1e-3))  # errors 500x smaller than the scatter
        self.assertGreater(sigma, 0.2)

    def test_zero_crossing(self):
        self.assertAlmostEqual(checks.zero_crossing(np.array([0.1, 0.3, 0.5]), np.array([-1.0, 1.0, 2.0])), 0.2)
        self.assertIsNone(checks.zero_crossing(np.array([0.1, 0.3]), np.array([1.0, 2.0])))

    def test_drift_metrics_of_the_fields_carry_their_series_error(self):
        """A field's interior mean is compared between nights with its layers' own standard errors (the sampler's
        p_sem, or p_std sqrt(p_tau/n) where it refused); a summary without them falls back to std/sqrt(n)."""
        s = synthetic.summary("linear-gravity", FLAT_A)
        old = checks.run_metrics(checks.RunData(s, tag="a"))
        inner = checks.RunData(s, tag="a").interior
        n = int(inner.sum())
        p_std = np.array([l["p_std"] for l in s["layers"]])[inner]
        self.assertAlmostEqual(old["interior_p"][1], np.sqrt(np.sum(p_std ** 2 / 100)) / n)
        for l in s["layers"]:  # correlated over 9 samples; one layer refused by stats (no sem), its tau kept
            l.update(p_sem=3 * l["p_std"] / 10, p_tau=9.0)
        s["layers"][3]["p_sem"] = None
        new = checks.run_metrics(checks.RunData(s, tag="a"))
        self.assertAlmostEqual(new["interior_p"][1], 3 * old["interior_p"][1])
        s["layers"][3]["p_tau"] = None  # neither: no error to compare with
        self.assertIsNone(checks.run_metrics(checks.RunData(s, tag="a"))["interior_p"][1])

    def test_the_model_band_becomes_an_error_with_its_inputs_correlation(self):
        """The model's interior mean is compared between nights with band sqrt(tau/n) per layer, tau the longest of its
        inputs' (u, c_l, p) correlation times where the sampler kept them; a summary without them counts samples as
        independent (band/sqrt(n))."""
        s = synthetic.summary("linear-gravity", FLAT_A)
        old = checks.run_metrics(checks.RunData(s, tag="a"))["interior_model_F_l"][1]
        for l in s["layers"]:
            l.update(u_tau=4.0, c_l_tau=16.0, p_tau=None)
        new = checks.run_metrics(checks.RunData(s, tag="a"))["interior_model_F_l"][1]
        self.assertAlmostEqual(new, 4 * old)  # sqrt(16): the longest of the two kept
        for l in s["layers"]:
            l.update(u_tau=0.5, c_l_tau=None)  # anticorrelated samples count as independent, no better
        self.assertAlmostEqual(checks.run_metrics(checks.RunData(s, tag="a"))["interior_model_F_l"][1], old)

    def test_a_summary_without_layers_is_refused(self):
        with self.assertRaisesRegex(ValueError, "no layers"):
            checks.RunData({"status": "failed", "flow": {"name": "x"}, "params": {"size": "smoke"}})


if __name__ == "__main__":
    unittest.main(verbosity=2)
