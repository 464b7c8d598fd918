"""One flow at smoke size, as CI can afford (~0.15 s simulated): it must run to the end with nothing escaping,
bounded energy and no NaN, compose exactly the engines it calls for, hold its imposed profile or overburden, and
(flow a) show the signs of gravity-driven segregation in the interior mean.

Usage: test_smoke.py <flow>   (runs build/yade-segforce on scripts/<flow>.py --size smoke)"""
import json
import os
import subprocess
import sys
import tempfile
import unittest

import numpy as np

BUILD = os.environ["SEGFORCE_BUILD_DIR"]
SCRIPTS = os.path.join(os.environ["SEGFORCE_SOURCE_DIR"], "scripts")
FLOW = sys.argv.pop(1) if len(sys.argv) > 1 else "linear-gravity"
EXTRA = sys.argv[1:]  # e.g. --offload cpu: the same checks on the offload's resident step
del sys.argv[1:]
OFFLOAD = "--offload" in EXTRA

CONTACTS = ["ForceResetter", "InsertionSortCollider", "InteractionLoop"]
SMOOTH = CONTACTS + ["SmoothWall", "SmoothWall", "VelocityProfileStabilizer", "LayerRestoringForce", "NewtonIntegrator"]
ENGINES = {
    "linear-gravity": SMOOTH, "exponential": SMOOTH, "parabolic": SMOOTH, "exponential-gravity": SMOOTH,
    "wall-driven": CONTACTS + ["ForceEngine", "LayerRestoringForce", "NewtonIntegrator"],
    "wall-driven-gravity": CONTACTS + ["ForceEngine", "LayerRestoringForce", "NewtonIntegrator"],
    "vertical-chute": CONTACTS + ["LayerRestoringForce", "NewtonIntegrator"],
    "inclined-chute": CONTACTS + ["LayerRestoringForce", "NewtonIntegrator"],
}


def engines_of(flow):
    """The flow's exact engine list: YADE's contacts, or the resident offload in the order it carries them."""
    names = ENGINES[flow]
    if not OFFLOAD:
        return names
    carried = [n for n in names if n not in CONTACTS and n not in ("LayerRestoringForce", "NewtonIntegrator")]
    return ["ForceResetter", "LayerRestoringForce", "OffloadEngine"] + carried + ["NewtonIntegrator"]


def run_flow(flow, out, *extra):
    r = subprocess.run([os.path.join(BUILD, "yade-segforce"), "-n", "-x", os.path.join(SCRIPTS, flow + ".py"), "--size", "smoke",
                        "--out", out] + list(extra), capture_output=True, text=True, timeout=1200)
    return r.returncode, r.stdout + r.stderr


def extra_for(flow):
    return ["--sample", "0.0025", "--progress-every", "1"] if flow in ("exponential", "parabolic", "vertical-chute") else []


class Smoke(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.TemporaryDirectory()
        # the fixed-gap flows' pressure is asserted to 15 %: four times the default samples keep its standard error at
        # ~3 % (a layer's p fluctuates by 25-60 % between samples at this size)
        # (and progress every second, to see the gap stage's own progress lines)
        extra = extra_for(FLOW)
        cls.rc, cls.log = run_flow(FLOW, cls.tmp.name, *(extra + EXTRA))
        path = os.path.join(cls.tmp.name, "summary.json")
        cls.s = {}
        if os.path.exists(path):
            with open(path) as fh:
                cls.s = json.load(fh)
        cls.layers = {k: np.array([np.nan if l[k] is None else l[k] for l in cls.s.get("layers", [])], float)
                      for k in (cls.s["layers"][0] if cls.s.get("layers") else {})}
        if cls.s.get("state"):  # what the run measured of its own state, for the record of CI
            st, sd = cls.s["state"], cls.s["steady"]
            print("\n%s: H = %.3f d_l, p/(rho phi g0 H) = %s +- %s (target %s), interior phi = %s; transient end %s s (%s), "
                  "averaging before steady: %s; gap stage %s" % (
                      FLOW, cls.s["H_over_d_l"], st["p_over_rho_phi_g0_H"], st["p_error_over_rho_phi_g0_H"], st["target_p_over_rho_phi_g0_H"],
                      st["phi_interior"], sd["transient_end"], sd["transient_end_s"], sd["averaging_before_steady"],
                      {k: v for k, v in (st.get("gap_stage") or {}).items() if k in ("converged", "duration_s", "gap", "dilation", "lid_std")}), flush=True)

    def test_runs_to_the_end(self):
        self.assertEqual(self.rc, 0, self.log[-4000:])
        self.assertIn("layers", self.s, self.s.get("error"))
        self.assertGreater(self.s["checks"]["health_checks_passed"], 5)  # no escape, no NaN, no runaway speed
        # the timings' machine: this process's cores and the run's thread count (-n runs one thread: no -j given)
        self.assertEqual((self.s["machine"]["cores"], self.s["machine"]["threads"]), (os.cpu_count(), 1))
        off = self.s["cost"].get("offload_this_session")
        if off:  # the offload's phase timings cover the run after settling, as the summary's steps and rates do
            self.assertEqual(off["steps"], self.s["steps"])
        for f in ("forces.png", "forces.pdf", "profiles.csv", "CHECKPOINT"):
            self.assertTrue(os.path.getsize(os.path.join(self.tmp.name, f)) > 0, f)

    def test_settling_reports_its_progress(self):
        # progress every second (the flows given it above): a bed that settles for longer says how far it is
        if "--progress-every" not in extra_for(FLOW):
            self.skipTest("this flow runs with the default progress period")
        self.assertGreater(self.s["settling_wall_time_s"], 3, "settling too short to show a progress line")
        self.assertRegex(self.log, r"settling: t = [0-9.]+ s simulated \(at most 1 s\), mean speed [0-9.e+-]+ m/s")

    def test_engines_are_the_flows_and_no_more(self):
        self.assertEqual(self.s["engines"], engines_of(FLOW))
        g = self.s["params"]["flow"]
        self.assertEqual(g, FLOW)

    def test_no_nan_in_measured_interior(self):
        inner = self.layers["touches_wall"] == 0
        for k in ("F_l", "F_s", "u", "p", "c_l", "phi"):
            self.assertTrue(np.isfinite(self.layers[k][inner]).all(), k)
        self.assertGreater(self.s["samples"], 5)
        ok = np.isfinite(self.layers["sum_rule_residual"])
        self.assertTrue(ok.any())
        self.assertLess(np.abs(self.layers["sum_rule_residual"][ok]).max(), 1e-9)  # bookkeeping identity of the measurement
        self.assertTrue(((self.layers["phi"][inner] > 0.4) & (self.layers["phi"][inner] < 0.7)).all(), self.layers["phi"])  # dense

    def test_controlled_profile_is_held(self):
        if FLOW not in ("linear-gravity", "exponential", "parabolic", "exponential-gravity"):
            self.skipTest("natural flow")
        U, H = self.s["params"]["U"], self.s["H"]
        z = self.layers["z"]
        h = z[1] - z[0]
        k = np.log(10)  # u(0) = 0.1 U
        # the imposed profile averaged over each layer (what the layer average of the spheres' u should match)
        prim = {"linear-gravity": lambda x: x ** 2 / 2, "exponential": lambda x: np.exp(k * (x - 1)) / k,
                "exponential-gravity": lambda x: np.exp(k * (x - 1)) / k, "parabolic": lambda x: 4 * (x ** 2 / 2 - x ** 3 / 3)}[FLOW]
        lo, hi = np.clip((z - h / 2) / H, 0, 1), np.clip((z + h / 2) / H, 0, 1)
        imposed = U * (prim(hi) - prim(lo)) / (hi - lo)
        inner = self.layers["touches_wall"] == 0
        err = np.abs(self.layers["u"] - imposed)[inner] / U
        # within 2 % of U (the paper's imposed-profile match, after 0.01 s; samples start at 0.05 s); the parabolic
        # profile's curvature is held less tightly (the paper: only its middle two thirds follow it), 4 %
        self.assertLess(err.max(), 0.04 if FLOW == "parabolic" else 0.02, err)

    def test_lid_holds_the_overburden(self):
        lid = self.s["lid"]
        if self.s["params"]["flow"] not in ("linear-gravity", "exponential-gravity", "wall-driven", "wall-driven-gravity"):
            self.assertIsNone(lid)
            self.skipTest("no lid")
        H = self.s["H"]
        # the lid's height over the averaging window (summary.json). The paper's rough lid (35 x 10 d_l on 50 d_l)
        # stays within +-0.05 % once steady; 0.15 s of a smoke run is still its transient (the run says so): the rough
        # lid overshoots on dilation and breathes (period ~0.07 s, +-4 % of H measured). Sanity bounds a runaway,
        # bouncing or sinking lid fails, not the paper's number (the reduced group's runs report that)
        self.assertLess(lid["relative_fluctuation"], 0.03)
        self.assertLess((lid["max_height"] - lid["min_height"]) / H, 0.10)
        self.assertTrue(0.95 < lid["min_height"] / H and lid["max_height"] / H < 1.15, lid)
        if "mean_pressure_over_P0" in lid:  # smooth lids measure their contact force
            self.assertAlmostEqual(lid["mean_pressure_over_P0"], 1, delta=0.05)

    def test_fixed_gap_runs_at_the_papers_pressure(self):
        # flows b, c, g: the gap found by the gap stage (a lid under the paper's P0 with the flow driven) holds the
        # paper's pressure once fixed, within 15 %, or within 3 of the run's own standard errors where those are wider:
        # a smoke run's p is uncertain by 5-7 % (its series' error; runs of one flow scattered as much: (b) 0.614, 0.644,
        # 0.702 against 0.61, (g) 0.86, 1.005 against 0.89), so 15 % alone failed a sound run now and then; never beyond 25 %
        state = self.s["state"]
        if FLOW not in ("exponential", "parabolic", "vertical-chute"):
            self.assertIsNone(state["target_p_over_rho_phi_g0_H"])
            self.skipTest("not a fixed-gap flow")
        target = {"exponential": 0.61, "parabolic": 0.73, "vertical-chute": 0.89}[FLOW]
        self.assertAlmostEqual(state["target_p_over_rho_phi_g0_H"], target)
        err = state["p_error_over_rho_phi_g0_H"]
        self.assertAlmostEqual(state["p_over_rho_phi_g0_H"] / target, 1, delta=min(0.25, max(0.15, 3 * err / target if err else 0)), msg=state)
        stage = state["gap_stage"]
        self.assertEqual(stage["gap"], self.s["H"])
        if stage["wall_time_s"] > 3:  # a stage of more than a few seconds says where it is
            self.assertRegex(self.log, r"gap stage: t = [0-9.]+ s \(at most [0-9.]+ s\), lid at [0-9.]+ d_l")
        self.assertAlmostEqual(self.s["H_over_d_l"] / 12, 1, delta=0.15)  # the fill lands the gap near the nominal H
        self.assertTrue(0.45 < state["phi_interior"] < 0.65, state["phi_interior"])

    def test_steady_state_is_measured(self):
        st = self.s["steady"]
        self.assertGreater(len(st["t"]), 20)
        self.assertEqual(set(st["series"]), {"u_mean", "u_rms"} | ({"lid_height"} if self.s["lid"] is not None else set()))
        for v in st["series"].values():
            self.assertEqual(len(v), len(st["t"]))
            self.assertTrue(np.isfinite(v).all())
        self.assertIsInstance(st["averaging_before_steady"], bool)
        # the verdict follows from the detected end and the window's start
        if st["steady"]:
            self.assertEqual(st["averaging_before_steady"], st["transient_end"] > self.s["params"]["avg_start"])
            self.assertIn("steady before averaging" if not st["averaging_before_steady"] else "WARNING: not steady", self.log)
        else:
            self.assertTrue(st["averaging_before_steady"])
            self.assertIn("WARNING: not steady before averaging", self.log)

    def test_plot_without_matplotlib_is_said_and_drawn_again_later(self):
        if FLOW != "linear-gravity" or OFFLOAD:
            self.skipTest("once, on flow a")
        self.assertTrue(os.path.getsize(os.path.join(self.tmp.name, "forces.png")) > 10000)
        # a machine without matplotlib (the GPU machine's YADE bundle): the results are written, the plot is not, and
        # the run says how to draw it
        other = tempfile.mkdtemp(dir=self.tmp.name)
        code = ("import json, sys; sys.modules['matplotlib'] = None; from segforce import results; "
                "s = json.load(open(sys.argv[1])); print(results.write_run(sys.argv[2], s, results.rows_of(s)))")
        r = subprocess.run([sys.executable, "-c", code, os.path.join(self.tmp.name, "summary.json"), other], capture_output=True, text=True)
        self.assertEqual(r.returncode, 0, r.stderr)
        self.assertIn("no forces.png", r.stdout)
        self.assertIn("python3 -m segforce.results " + other, r.stdout)
        self.assertEqual(sorted(os.listdir(other)), ["profiles.csv", "summary.json"])
        r = subprocess.run([sys.executable, "-m", "segforce.results", other], capture_output=True, text=True)
        self.assertEqual(r.returncode, 0, r.stderr)
        self.assertTrue(os.path.getsize(os.path.join(other, "forces.png")) > 10000)

    def test_gravity_driven_segregation_signs(self):
        if FLOW != "linear-gravity":
            self.skipTest("asserted at smoke size for flow a only")
        inner = self.s["interior"]
        self.assertGreaterEqual(inner["layers"], 2)
        self.assertGreater(inner["F_l"], 1.0)
        self.assertLess(inner["F_s"], 1.0)


if __name__ == "__main__":
    unittest.main(verbosity=2)
