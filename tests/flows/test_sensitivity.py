"""validation/sensitivity.py: the verdict rule on made-up numbers (plain Python), and one check run end to end on two
tiny runs of flow (a): its table, plot and result exist and hold finite numbers, and the two runs differ in what the
check varies."""
import json
import math
import os
import subprocess
import sys
import tempfile
import unittest

import numpy as np

SRC = os.environ["SEGFORCE_SOURCE_DIR"]
sys.path.insert(0, os.path.join(SRC, "validation"))
import sensitivity  # noqa: E402

TINY = "--L 4 --W 3 --H 8 --avg-start 0.01 --avg-end 0.04 --sample 0.001 --restart-every 1e9"  # 30 samples: enough for an error


class Verdict(unittest.TestCase):
    def test_the_five_percent_rule(self):
        self.assertEqual(sensitivity.verdict(0.04, 0.5, 1.0), "pass")          # within 5 %, however noisy
        self.assertEqual(sensitivity.verdict(-0.2, 0.05, 1.0), "fail")         # 20 %, 4 errors away from the bound
        self.assertEqual(sensitivity.verdict(0.2, 0.1, 1.0), "inconclusive")   # beyond 5 % but within its error of it
        self.assertEqual(sensitivity.verdict(0.1, 0.01, -1.3), "fail")         # relative to |reference|
        self.assertEqual(sensitivity.verdict(float("nan"), 0.1, 1.0), "inconclusive")
        self.assertEqual(sensitivity.combine(["pass", "inconclusive"]), "inconclusive")
        self.assertEqual(sensitivity.combine(["pass", "fail", "inconclusive"]), "fail")
        self.assertEqual(sensitivity.combine(["pass", "pass"]), "pass")


def made_up_run(flow, kv, u_error):
    """A summary of flow b (exponential) whose layers' mean u is the imposed layer average times (1 + u_error)."""
    H, U = 0.06, 3.29
    z = (np.arange(6) + 0.5) * 0.01
    layers = [dict(z=zc, z_over_H=zc / H, touches_wall=i in (0, 5), model_in_range=True, F_l=0.8 + 0.01 * i, F_s=-0.8, F_l_std=0.5,
                   F_s_std=0.5, n_samples=100, u=0.0) for i, zc in enumerate(z)]
    s = {"params": {"flow": flow, "U": U, "exp_u0": 0.1, "kv_top": kv}, "H": H, "layers": layers, "wall_time_s": 1.0}
    for l, u in zip(layers, sensitivity.imposed_layer_mean(s)):
        l["u"] = u * (1 + u_error)
    return s


class KvCheck(unittest.TestCase):
    def test_profile_held_from_the_papers_gain_up(self):
        p = sensitivity.flows.make_params("exponential", ["--size", "reduced"])[0]
        _, reference, variants, claim, kind = sensitivity.checks("exponential", p)["kv"]
        kvs = [float(extra[1]) for _, extra in variants]
        # held (0 deviation) from 0.01 kg/s up, 10 % off below: the paper's claim, reproduced
        runs = [made_up_run("exponential", kv, 0.0 if kv >= 0.01 else 0.1) for kv in kvs]
        res = sensitivity.analyse("kv", "exponential", "reduced", variants, reference, claim, kind, runs)
        self.assertEqual(res["verdict"], "pass")
        self.assertIn("consistent with the claim", res["note"])
        self.assertAlmostEqual(res["rows"][3]["profile_deviation"], 0, places=12)
        self.assertGreater(res["rows"][0]["profile_deviation"], 0.05)
        self.assertEqual(res["smallest_gain_held"], 0.01)
        # held from 1e-3 up: 0.01 suffices but is not shown necessary (what the reduced box gave)
        runs = [made_up_run("exponential", kv, 0.0 if kv >= 1e-3 else 0.1) for kv in kvs]
        res = sensitivity.analyse("kv", "exponential", "reduced", variants, reference, claim, kind, runs)
        self.assertEqual(res["verdict"], "inconclusive")
        self.assertIn("held at 0.001 kg/s too", res["note"])
        self.assertEqual(res["smallest_gain_held"], 1e-3)
        # the paper's own gain not holding it: fail
        runs = [made_up_run("exponential", kv, 0.0 if kv >= 0.05 else 0.1) for kv in kvs]
        self.assertEqual(sensitivity.analyse("kv", "exponential", "reduced", variants, reference, claim, kind, runs)["verdict"], "fail")


class LayerCounts(unittest.TestCase):
    def test_runs_with_different_layer_counts(self):
        """Two runs of a lid flow may hold different numbers of layers (one lid reaching a further layer): the table
        and the plot take each run's own layers, and the verdict its interior."""
        p = sensitivity.flows.make_params("linear-gravity", ["--size", "reduced"])[0]
        _, reference, variants, claim, kind = sensitivity.checks("linear-gravity", p)["reassign"]
        runs = [made_up_run("linear-gravity", 0.02, 0.0), made_up_run("linear-gravity", 0.02, 0.0)]
        top = dict(runs[0]["layers"][-1], z_over_H=1.08, touches_wall=True, F_l=None, F_s=None)
        runs[0]["layers"].append(top)
        res = sensitivity.analyse("reassign", "linear-gravity", "reduced", variants, reference, claim, kind, runs)
        self.assertEqual([len(r["z_over_H"]) for r in res["rows"]], [7, 6])
        self.assertEqual(res["verdict"], "pass")  # the same interior layers
        self.assertEqual(len(sensitivity.table_text(res).splitlines()[-2].split(";")), 6)
        with tempfile.TemporaryDirectory() as out:
            sensitivity.write(res, out)
            self.assertGreater(os.path.getsize(os.path.join(out, "reassign.png")), 5000)


class TooFewSamples(unittest.TestCase):
    def test_runs_without_error_estimates_give_a_plot_and_no_verdict(self):
        """Runs too short for an error (stats gave no sem and no tau: the summary says why) have no error bars, and the
        check says inconclusive instead of judging a difference it cannot weigh (the plot once crashed on them)."""
        p = sensitivity.flows.make_params("linear-gravity", ["--size", "reduced"])[0]
        _, reference, variants, claim, kind = sensitivity.checks("linear-gravity", p)["reassign"]
        runs = [made_up_run("linear-gravity", 0.02, 0.0), made_up_run("linear-gravity", 0.02, 0.0)]
        runs[1]["layers"] = [dict(l, F_l=l["F_l"] + 1.0) for l in runs[1]["layers"]]  # far apart, yet no error to weigh it
        for r in runs:
            for l in r["layers"]:
                l.update(F_l_sem=None, F_s_sem=None, F_l_tau=None, F_s_tau=None)
        res = sensitivity.analyse("reassign", "linear-gravity", "reduced", variants, reference, claim, kind, runs)
        self.assertTrue(all(math.isnan(e) for e in res["rows"][0]["layers_F_l_err"]))
        self.assertEqual(res["verdict"], "inconclusive")
        with tempfile.TemporaryDirectory() as out:
            sensitivity.write(res, out)
            self.assertGreater(os.path.getsize(os.path.join(out, "reassign.png")), 5000)


class TinyCheck(unittest.TestCase):
    def test_reassign_check_on_two_tiny_runs(self):
        with tempfile.TemporaryDirectory() as out:
            r = subprocess.run([sys.executable, os.path.join(SRC, "validation", "sensitivity.py"), "reassign", "--size", "smoke",
                                "--extra", TINY, "--out", out], capture_output=True, text=True, timeout=1500)
            self.assertIn(r.returncode, (0, 1), r.stdout[-3000:] + r.stderr[-3000:])  # 1: the check failed, still a result
            d = os.path.join(out, "reassign-linear-gravity-smoke")
            for f in ("table.txt", "table.csv", "result.json", "reassign.png", "reassign.pdf"):
                self.assertGreater(os.path.getsize(os.path.join(d, f)), 0, f)
            with open(os.path.join(d, "result.json")) as f:
                res = json.load(f)
            self.assertIn(res["verdict"], ("pass", "fail", "inconclusive"))
            self.assertEqual([row["variant"] for row in res["rows"]], ["re-assigned at avg_start", "shear onset only"])
            for row in res["rows"]:
                for k in ("F_l", "F_l_err", "F_s", "F_s_err"):
                    self.assertTrue(math.isfinite(row[k]), (row["variant"], k, row[k]))
                self.assertGreater(row["interior_layers"], 0)
            variant = res["rows"][1]
            self.assertTrue(math.isfinite(variant["dF_l_in_errors"]))
            self.assertIn(variant["verdict_F_l"], ("pass", "fail", "inconclusive"))
            # the runs are what the check says: the variant kept the layers of shear onset
            params = [json.load(open(os.path.join(row["run"], "summary.json")))["params"]["reassign_time"] for row in res["rows"]]
            self.assertEqual(params, [None, 0.0])
            self.assertIn("verdict:", r.stdout)
            self.assertIn("shear onset only", open(os.path.join(d, "table.txt")).read())


if __name__ == "__main__":
    unittest.main(verbosity=2)
