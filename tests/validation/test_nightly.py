"""The nightly end to end on synthetic finished runs (no simulation: a launcher that fails if called stands in for
YADE): figures made and checked, a self-contained HTML report and a JSON summary, the night appended to the history;
a night with a planted regression exits non-zero and names the check and the drifted metric, and one whose hard case
fails names the case. One night runs a real hard case at smoke size with the project's build (seconds)."""
import json
import os
import re
import stat
import sys
import tempfile
import unittest


HERE = os.path.dirname(os.path.abspath(__file__))
SRC = os.environ.get("SEGFORCE_SOURCE_DIR", os.path.dirname(os.path.dirname(HERE)))
sys.path.insert(0, HERE)
sys.path.insert(0, os.path.join(SRC, "validation"))

import nightly  # noqa: E402
import synthetic  # noqa: E402

# fig3's four flows, each with what the paper reports (a: F_l > 1 > F_s, flat; b: F_l > 0 > F_s, flat; c: the sign
# change at mid-height; d: F_s crossing zero near z/H = 0.2)
TRUTH = {"linear-gravity": dict(truth_l=lambda z: 1.27 + 0 * z),
         "exponential": dict(truth_l=lambda z: 0.8 + 0 * z),
         "parabolic": dict(truth_l=lambda z: 3 * (z - 0.5), n_layers=9),
         "exponential-gravity": dict(truth_l=lambda z: 2 - 1.5 * (z - 0.2), truth_s=lambda z: 1.5 * (z - 0.2))}


def write_runs(root, seed, shift=0.0, size="reduced"):
    for i, (flow, kw) in enumerate(TRUTH.items()):
        s = synthetic.summary(flow, seed=seed + i, size=size, **kw)
        if flow == "exponential" and shift:
            for l in s["layers"]:
                l["F_l"] += shift
        synthetic.write(root, size, flow, [], s)


class Nightly(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.TemporaryDirectory()
        cls.build = os.path.join(cls.tmp.name, "build")
        os.makedirs(cls.build)
        launcher = os.path.join(cls.build, "yade-segforce")
        with open(launcher, "w") as f:
            f.write("#!/bin/sh\necho 'the test launcher was called: the runs should have been reused' >&2\nexit 99\n")
        os.chmod(launcher, stat.S_IRWXU)
        cls.history = os.path.join(cls.tmp.name, "history.jsonl")

    def night(self, name, seed, shift=0.0, hard="none", size="reduced", build=None):
        runs = os.path.join(self.tmp.name, name)
        write_runs(runs, seed, shift, size)
        out = os.path.join(self.tmp.name, name + "-out")
        rc = nightly.main(["--size", size, "--figures", "fig3", "--build", build or self.build, "--runs", runs, "--out", out,
                           "--history", self.history, "--hard-cases", hard])
        with open(os.path.join(out, "report.json")) as f:
            return rc, json.load(f), out

    def test_1_nights(self):
        for k in range(3):  # three good nights: noise only
            rc, rep, out = self.night("good%d" % k, seed=10 * k)
            self.assertEqual(rc, 0, rep["failures"])
            self.assertTrue(rep["passed"])
        with open(self.history) as f:
            entries = [json.loads(l) for l in f]
        self.assertEqual(len(entries), 3)
        e = entries[-1]
        for key in ("commit", "date", "machine", "size", "metrics"):
            self.assertIn(key, e)
        self.assertEqual(e["metrics"]["exponential/interior_F_l"][1] > 0, True)  # each metric with its error
        self.assertEqual(len(rep["drift"]) > 0, True)  # compared with the earlier nights
        # the synthetic runs recorded no conditions (no driver made them): their minutes must not plan later nights
        self.assertEqual({r["beside_other_work"] for r in rep["runs"]}, {None})
        self.assertEqual(e["run_minutes"], {})
        self.assertEqual(sorted(e["run_minutes_beside_other_work"]), sorted(r["run"] for r in rep["runs"]))

        # the report: one file, images inline, nothing fetched from elsewhere
        with open(os.path.join(out, "report.html")) as f:
            page = f.read()
        self.assertIn("data:image/png;base64,", page)
        self.assertEqual(re.findall(r"(?:src|href)=['\"](?!data:)", page), [])
        self.assertIn("fig3/linear-gravity/signs", json.dumps(rep))
        for word in ("Versions", "Machine", "Plan and times", "paper"):
            self.assertIn(word, page)

        # a regression: flow (b)'s large particles pushed the wrong way; and a hard case that cannot run (the launcher fails)
        rc, rep, out = self.night("bad", seed=99, shift=-1.0, hard="R1.2")
        self.assertEqual(rc, 1)
        self.assertFalse(rep["passed"])
        text = "\n".join(rep["failures"])
        self.assertIn("fig3/exponential/signs", text)
        self.assertIn("drift: exponential/interior_F_l", text)
        self.assertIn("hard case R1.2", text)
        (row,) = rep["hard_cases"]["cases"]
        self.assertEqual((row["case"], row["passed"]), ("R1.2", False))
        self.assertIn("the test launcher was called", row["output"])
        with open(os.path.join(out, "report.html")) as f:
            self.assertIn("FAIL", f.read())
        with open(self.history) as f:
            last = json.loads(f.readlines()[-1])
        self.assertEqual((last["passed"], last["drift_ok"]), (False, False))

    @unittest.skipUnless(os.access(os.path.join(os.environ.get("SEGFORCE_BUILD_DIR", ""), "yade-segforce"), os.X_OK), "needs the build")
    def test_4_a_hard_case_runs_in_the_night(self):
        rc, rep, out = self.night("hard", seed=5, hard="R1.2", size="smoke", build=os.environ["SEGFORCE_BUILD_DIR"])
        self.assertEqual(rc, 0, rep["failures"])
        (row,) = rep["hard_cases"]["cases"]
        self.assertEqual((row["case"], row["passed"], rep["hard_cases"]["size"]), ("R1.2", True, "smoke"))
        self.assertGreater(row["particles"], 100)
        self.assertLess(row["max_overlap_over_d_s"], 0.05)
        with open(os.path.join(out, "report.html")) as f:
            page = f.read()
        self.assertIn("Hard cases", page)
        self.assertIn("size ratio 1.2", page)
        with open(self.history) as f:
            last = json.loads(f.readlines()[-1])
        self.assertTrue(last["hard_cases_passed"])
        # its minutes plan later nights unless it ran beside other work (a loaded CI machine): then they are kept apart
        kept, apart = "hard/R1.2" in last["run_minutes"], "hard/R1.2" in last["run_minutes_beside_other_work"]
        self.assertEqual((kept, apart), (not row["beside_other_work"], row["beside_other_work"]))

    def test_5_wall_times_beside_other_work(self):
        legs = lambda *ls: [{"runs_at_once": j, "load_1min": x} for j, x in ls]
        self.assertIsNone(nightly.figure.beside_other_work([]))
        self.assertFalse(nightly.figure.beside_other_work(legs((2, 1.4))))  # the night's other run explains the load
        self.assertFalse(nightly.figure.beside_other_work(legs((2, 2.08))))  # and the lagging average of the run just ended
        self.assertFalse(nightly.figure.beside_other_work(legs((1, 0.3), (1, 0.9))))
        self.assertTrue(nightly.figure.beside_other_work(legs((2, 3.1))))  # a test suite on the 2 cores as well
        self.assertTrue(nightly.figure.beside_other_work(legs((1, 0.2), (1, 2.5))))  # resumed beside other work

    def test_2_the_plan_fits_the_budget(self):
        figs, runs, minutes = nightly.plan("reduced", None, 2.0, 2, 10.0, {})
        self.assertLessEqual(minutes, 120)
        self.assertIn("fig3", figs)
        self.assertNotIn("fig4", figs)  # R = 3 does not fit beside the rest
        # the hard cases always run, and leave less of the night to the figures
        figs_h, runs_h, minutes_h = nightly.plan("reduced", None, 2.0, 2, 10.0, {}, list(nightly.hard.CASES), "cpu")
        self.assertLessEqual(minutes_h, 120)
        self.assertEqual(sorted(k for k in runs_h if k.startswith("hard/")), sorted("hard/" + c for c in nightly.hard.CASES))
        self.assertTrue(set(figs_h) <= set(figs))
        self.assertGreater(minutes_h - minutes, 0)
        # on YADE's engines they run at smoke size (reduced: 2.4 h), and the night still makes figures
        figs_y, runs_y, minutes_y = nightly.plan("reduced", None, 2.0, 2, 60.0, {}, list(nightly.hard.CASES), None)
        self.assertEqual(nightly.hard_size("reduced", None), "smoke")
        self.assertTrue(figs_y)
        self.assertLessEqual(minutes_y, 120)
        figs, runs, minutes = nightly.plan("reduced", None, 2.0, 2, 60.0, {})  # plain YADE: fewer figures, still within the night
        self.assertLessEqual(minutes, 120)
        self.assertTrue(figs)
        # a measured time from the history replaces the estimate
        _, runs, _ = nightly.plan("reduced", ["fig3"], 2.0, 2, 10.0, {"linear-gravity": 33.0})
        self.assertEqual(runs["linear-gravity"], 33.0)

    def test_3_bad_options_are_refused(self):
        with self.assertRaises(SystemExit) as e:
            nightly.main(["--figures", "fig9", "--dry-run", "--history", self.history])
        self.assertEqual(e.exception.code, 2)
        with self.assertRaises(SystemExit) as e:
            nightly.main(["--hard-cases", "R1.2,R9", "--dry-run", "--history", self.history])
        self.assertEqual(e.exception.code, 2)


class RunTimes(unittest.TestCase):
    def test_a_night_is_costed_by_nights_on_the_same_path(self):
        """The plan's run times come from earlier nights of the same size and path: YADE's engines, the offload on
        the CPU or on CUDA (older entries know only "gpu")."""
        apart = {"run_minutes_beside_other_work": {}}  # a night that knew what its runs ran beside
        history = [dict(apart, size="reduced", gpu=True, run_minutes={"a": 1.0}),
                   dict(apart, size="reduced", gpu=False, offload="cpu", run_minutes={"a": 2.0}),
                   dict(apart, size="reduced", gpu=False, offload=None, run_minutes={"a": 3.0, "b": 4.0}),
                   dict(apart, size="smoke", gpu=False, offload="cpu", run_minutes={"a": 5.0}),
                   dict(apart, size="reduced", gpu=False, offload="cpu", run_minutes={"b": 6.0}),
                   {"size": "reduced", "gpu": False, "offload": "cpu", "run_minutes": {"b": 60.0}}]  # it did not: unused
        self.assertEqual(nightly.measured_minutes(history, "reduced", "cuda"), {"a": 1.0})
        self.assertEqual(nightly.measured_minutes(history, "reduced", "cpu"), {"a": 2.0, "b": 6.0})
        self.assertEqual(nightly.measured_minutes(history, "reduced", None), {"a": 3.0, "b": 4.0})


if __name__ == "__main__":
    unittest.main(verbosity=2)
