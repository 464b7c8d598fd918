"""Every published figure made from synthetic finished runs (validation/figure.py; no simulation): PNG, PDF, data
and metrics with checks; the field figures' dimensionless scalings and reference lines are the paper's."""
import math
import os
import sys
import tempfile
import unittest

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
SRC = os.environ.get("SEGFORCE_SOURCE_DIR", os.path.dirname(os.path.dirname(HERE)))
sys.path.insert(0, HERE)
sys.path.insert(0, os.path.join(SRC, "validation"))

import figure  # noqa: E402
import synthetic  # noqa: E402
from segforce.constants import G0, PHI  # noqa: E402

SIZE = "reduced"


def truth(flow):
    return {"exponential": lambda z: 0.8 + 0 * z, "parabolic": lambda z: 3 * (z - 0.5), "wall-driven": lambda z: 0 * z,
            "vertical-chute": lambda z: 2 * (z - 0.5)}.get(flow, lambda z: 1.3 + 0 * z)


class Figures(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.TemporaryDirectory()
        cls.root = cls.tmp.name
        needed = {figure.label_of(f, e): (f, e) for fig in figure.FIGURES for f, e in figure.runs_of(fig)}
        for i, (lab, (flow, extra)) in enumerate(sorted(needed.items())):
            synthetic.write(cls.root, SIZE, flow, extra, synthetic.summary(flow, truth(flow), extra=extra, seed=i))
        # every run is there: ensure_runs reuses them all and never calls the launcher
        cls.info = figure.ensure_runs(list(needed.values()), SIZE, 2, "/nonexistent", cls.root, 1)

    def test_every_figure_is_made(self):
        self.assertTrue(all(i["status"] == "reused" for i in self.info.values()), self.info)
        for fig in figure.FIGURES:
            m = figure.make(fig, SIZE, self.info, self.root)
            self.assertNotIn("error", m, fig)
            self.assertTrue(os.path.getsize(m["image"]) > 10000, fig)
            self.assertTrue(os.path.exists(os.path.splitext(m["image"])[0] + ".pdf"), fig)
            self.assertTrue(os.path.exists(os.path.join(self.root, "%s-%s" % (fig, SIZE), "metrics.json")))
            self.assertTrue(m["checks"], fig)
            self.assertEqual(m["paper_figure"], {"fig1": 1, "fig2": 4, "fig3": 5, "fig4": 6, "fig5": 7, "fig6": 8, "fig7": 9, "fig8": 10}[fig])

    def test_controlled_fields_are_scaled_with_U_and_H_natural_ones_with_g0_and_H(self):
        s, r = figure.load(self.info["linear-gravity"]["dir"])
        scale, names = figure.scaled_fields(s, r)
        U, H = s["params"]["U"], s["H"]
        self.assertAlmostEqual(scale["u"], 1 / U)
        self.assertAlmostEqual(scale["gdot"], H / U)
        self.assertAlmostEqual(scale["dgdz"], H * H / U)
        self.assertAlmostEqual(scale["p"], 1 / (s["params"]["rho"] * PHI * G0 * H))
        self.assertEqual(names["u"], "$u/U$")
        s, r = figure.load(self.info["inclined-chute"]["dir"])
        scale, names = figure.scaled_fields(s, r)
        H = s["H"]
        self.assertAlmostEqual(scale["u"], 1 / math.sqrt(G0 * H))
        self.assertAlmostEqual(scale["gdot"], math.sqrt(H / G0))
        self.assertAlmostEqual(scale["dgdz"], H * math.sqrt(H / G0))

    def test_pressure_references(self):
        ref = lambda lab: figure.pressure_reference(figure.load(self.info[lab]["dir"])[0])
        zh, p, _ = ref("linear-gravity")  # lithostatic from the applied P0 = 0.5 rho phi g0 H: 1.5 at the bottom
        self.assertAlmostEqual(p[0], 1.5)
        self.assertAlmostEqual(p[-1], 0.5)
        self.assertTrue(np.allclose(ref("exponential")[1], 0.61))  # the paper's steady pressure of the fixed gap (R = 2)
        self.assertTrue(np.allclose(ref("parabolic-R-3")[1], 0.99))
        self.assertTrue(np.allclose(ref("vertical-chute")[1], 0.89))
        self.assertAlmostEqual(ref("wall-driven-gravity")[1][0], 2.0)  # P0 = rho phi g0 H on the lid
        zh, p, _ = ref("inclined-chute")
        self.assertAlmostEqual(p[0], math.cos(math.radians(28)))
        self.assertAlmostEqual(p[-1], 0.0)


class NewRuns(unittest.TestCase):
    """A missing run is made by the flow script with the figure's options and the path asked for (a stand-in
    launcher records its command line)."""

    def test_offload_option_reaches_the_flow_script(self):
        with tempfile.TemporaryDirectory() as tmp:
            build, log = os.path.join(tmp, "build"), os.path.join(tmp, "argv")
            os.makedirs(build)
            with open(os.path.join(build, "yade-segforce"), "w") as f:
                f.write("#!/bin/sh\necho \"$@\" >> %s\n" % log)
            os.chmod(os.path.join(build, "yade-segforce"), 0o755)
            for offload, expect in ((None, None), ("cpu", "--offload cpu"), ("cuda", "--offload cuda")):
                root = os.path.join(tmp, str(offload))
                d, status, _ = figure.ensure_run(build, root, SIZE, "exponential", ["--c-l", "0.2"], 3, offload)
                self.assertEqual(status, "ran")
                self.assertEqual(d, os.path.join(root, "runs", "exponential-reduced-c-l-0.2"))
                with open(log) as f:
                    argv = f.read().splitlines()[-1]
                self.assertIn("scripts/exponential.py --size reduced --seed 3 --c-l 0.2", argv)
                self.assertTrue(argv.endswith("--out " + d), argv)
                if expect:
                    self.assertIn(" %s --out " % expect, argv)
                else:
                    self.assertNotIn("--offload", argv)


class Legs(unittest.TestCase):
    def test_beside_other_work_counts_each_runs_threads(self):
        leg = dict(started="2026-12-22T14:20:21", runs_at_once=1, cores=16, load_1min=2.2, resumed=True)
        self.assertTrue(figure.beside_other_work([leg]))  # one single-threaded run does not load 2.2 cores
        self.assertFalse(figure.beside_other_work([dict(leg, threads=2)]))  # a 2-thread run does (flow_device.sh's -j)
        self.assertTrue(figure.beside_other_work([dict(leg, threads=2, load_1min=3.0)]))
        self.assertFalse(figure.beside_other_work([dict(leg, runs_at_once=2, load_1min=2.2)]))
        self.assertIsNone(figure.beside_other_work([]))


class FinishedOnly(unittest.TestCase):
    """--finished-only: a figure from the runs that finished (paper-size runs made elsewhere and copied in), the
    others listed as not run and never started (the launcher does not exist)."""

    def test_a_figure_from_one_of_its_four_runs(self):
        with tempfile.TemporaryDirectory() as root:
            synthetic.write(root, "paper", "linear-gravity", [], synthetic.summary("linear-gravity", truth("linear-gravity"), size="paper"))
            info = figure.ensure_runs(figure.runs_of("fig3"), "paper", 2, "/nonexistent", root, 1, start=False)
            self.assertEqual(info["linear-gravity"]["status"], "reused")
            self.assertEqual(sorted(lab for lab, i in info.items() if i["status"] == "not run"), ["exponential", "exponential-gravity", "parabolic"])
            m = figure.make("fig3", "paper", info, root)
            self.assertEqual(m["not_run"], ["exponential", "parabolic", "exponential-gravity"])
            self.assertEqual([r["run"] for r in m["runs"]], ["linear-gravity"])
            self.assertTrue(m["partial"])
            self.assertTrue(m["checks_passed"], m["failures"])  # the synthetic run holds the paper's claims
            self.assertFalse(m["passed"])  # but the figure lacks three of its runs
            self.assertTrue(m["checks"])
            self.assertTrue(all(c.get("run") in (None, "linear-gravity") for c in m["checks"]), m["checks"])
            self.assertTrue(os.path.getsize(m["image"]) > 10000)
            m = figure.make("fig8", "paper", figure.ensure_runs(figure.runs_of("fig8"), "paper", 1, "/nonexistent", root, 1, start=False), root)
            self.assertFalse(m["passed"])
            self.assertIn("none of its runs has finished", m["error"])


if __name__ == "__main__":
    unittest.main(verbosity=2)
