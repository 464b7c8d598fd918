"""The offload's physics against YADE's on a whole flow (label 'reduced', outside the default CI run).

One flow at --size reduced, twice from the same seed: YADE's collider, contact loop and integrator, and the offload's
resident step on the CPU cores (--offload cpu; its CUDA path gives the same bits, tests/offload). The two runs start
from beds that differ in the last bits and decorrelate within a few thousand steps, so they are two independent
samples of one flow: each interior layer's F_l and F_s must agree within their combined standard errors: no value
beyond 4 sigma, and chi^2 per value below 3 (for 8 values a chance failure below 1 in 300). A layer's standard error
is segforce.stats' from the run's own series; where stats gives none because the reduced window holds fewer than its
20 independent samples (100 samples, correlated over 7-15 of them at reduced size), std sqrt(tau/n) with the tau it
measured (segforce.stats.standard_error; marked '~': looser, right on average but +-40 % from run to run, tests/stats).
Layers touching a wall are reported, not judged.

Usage: test_reduced_offload.py <flow>; runs stay in $SEGFORCE_REDUCED_OUT/<flow>-1 (the YADE run, shared with
test_reduced.py: a finished one is reused; CTest's RESOURCE_LOCK keeps the two tests from running it at once) and
<flow>-1-offload-cpu (a flow with its own WINDOW, below: <flow>-1-window and <flow>-1-offload-cpu-window, this test's
alone); SEGFORCE_REDUCED_REUSE=1 also re-checks a finished offload run instead of re-running it."""
import json
import math
import os
import subprocess
import sys
import unittest

BUILD = os.environ["SEGFORCE_BUILD_DIR"]
SRC = os.environ["SEGFORCE_SOURCE_DIR"]
FLOW = sys.argv.pop(1) if len(sys.argv) > 1 else "linear-gravity"
ROOT = os.environ.get("SEGFORCE_REDUCED_OUT", os.path.join(SRC, "results", "reduced-tests"))
MAX_SIGMA, MAX_CHI2 = 4.0, 3.0
# Options of both runs beyond --size reduced: a window past the flow's transient where the preset's is not. Flow (f) at
# reduced size: the mean streamwise velocity settled at 1.45 s in one run and not within 2 s in another, while the
# preset averages over 1-2 s; the comparison of 2026-12-17 in that window failed (chi^2 per value 4.4, and only 3-7
# independent samples per layer: tau 14-29 of 100 samples), so (f) is compared over 2.5-5 s.
WINDOW = {"wall-driven-gravity": ["--avg-start", "2.5", "--avg-end", "5"]}.get(FLOW, [])


def run(out, *extra, shared=False):
    """The flow's reduced run into out (resumed if interrupted; kept if finished and SEGFORCE_REDUCED_REUSE=1, or if
    shared: test_reduced.py's run of the same flow and seed, made by that test or this one, is not made twice)."""
    from segforce.checkpoint import has_checkpoint
    summary = os.path.join(out, "summary.json")
    finished = os.path.exists(summary)
    if not (finished and (shared or os.environ.get("SEGFORCE_REDUCED_REUSE") == "1")):
        args = ["--resume", out] if has_checkpoint(out) and not finished else ["--size", "reduced", "--seed", "1", "--out", out] + list(extra)
        r = subprocess.run([os.path.join(BUILD, "yade-segforce"), "-n", "-x", os.path.join(SRC, "scripts", FLOW + ".py")] + args,
                           capture_output=True, text=True, timeout=6 * 3600)
        assert r.returncode == 0, (r.stdout + r.stderr)[-4000:]
    with open(summary) as fh:
        return json.load(fh)


def judged_layers(a, b):
    """(layer, species, F_a, se_a, F_b, se_b, both stats' own) of the interior layers (segforce.stats' errors; a layer
    without one in either run is left out)."""
    from segforce import stats
    out = []
    for sp in ("l", "s"):
        (ea, oa), (eb, ob) = stats.layer_standard_errors(a["layers"], "F_" + sp), stats.layer_standard_errors(b["layers"], "F_" + sp)
        for k, (la, lb) in enumerate(zip(a["layers"], b["layers"])):
            if la["touches_wall"] or lb["touches_wall"] or la["F_" + sp] is None or lb["F_" + sp] is None:
                continue
            if math.isfinite(ea[k]) and math.isfinite(eb[k]):
                out.append((k, sp, la["F_" + sp], float(ea[k]), lb["F_" + sp], float(eb[k]), bool(oa[k] and ob[k])))
    return sorted(out)


class OffloadAgainstYade(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        # a run with its own window has its own directory (test_reduced.py's run of the flow, if any, has the preset's window);
        # the YADE run, the reference, is kept once finished
        suffix = "-window" if WINDOW else ""
        cls.yade = run(os.path.join(ROOT, FLOW + "-1" + suffix), *WINDOW, shared=True)
        cls.cpu = run(os.path.join(ROOT, FLOW + "-1-offload-cpu" + suffix), "--offload", "cpu", *WINDOW)

    def test_same_flow_and_engines_carried(self):
        self.assertEqual(self.yade["particles"], self.cpu["particles"])
        self.assertEqual(len(self.yade["layers"]), len(self.cpu["layers"]))
        self.assertIn("OffloadEngine", self.cpu["engines"])
        self.assertNotIn("InteractionLoop", self.cpu["engines"])
        # the height of the flowing bed: a lid's mean over the run where there is a lid (the settled top it starts from
        # depends on when settling stopped: 15.75 and 15.42 d_l in the two runs of flow f of 2026-12-17, whose lids then
        # flowed at 15.13 and 15.16 d_l), else the settled or gap-staged height
        height = (lambda s: s["lid"]["mean_height"]) if self.yade.get("lid") else (lambda s: s["H"])
        print("\nheights: YADE %.5f m, offload %.5f m" % (height(self.yade), height(self.cpu)))
        self.assertAlmostEqual(height(self.yade) / height(self.cpu), 1, delta=0.01)

    def test_forces_agree_within_their_errors(self):
        rows = judged_layers(self.yade, self.cpu)
        self.assertGreaterEqual(len(rows), 4, "too few reliable interior layer values to compare")
        devs = [(fa - fb) / math.hypot(ea, eb) for _, _, fa, ea, fb, eb, _ in rows]
        print("\n%s, reduced: YADE against --offload cpu (%.0f s and %.0f s wall)" % (FLOW, self.yade["wall_time_s"], self.cpu["wall_time_s"]))
        for (k, sp, fa, ea, fb, eb, own), d in zip(rows, devs):
            print("  layer %d F_%s: %7.3f +- %.3f   %7.3f +- %.3f   %+5.2f sigma%s" % (k, sp, fa, ea, fb, eb, d, "" if own else "  (~)"))
        chi2 = sum(d * d for d in devs) / len(devs)
        print("  largest %.2f sigma, chi^2 per value %.2f over %d values" % (max(map(abs, devs)), chi2, len(devs)), flush=True)
        self.assertLess(max(map(abs, devs)), MAX_SIGMA)
        self.assertLess(chi2, MAX_CHI2)


if __name__ == "__main__":
    unittest.main(verbosity=2)
