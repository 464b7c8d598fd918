"""Flow parameters: presets, the reduced-box scaling, and refusal of bad input before anything is simulated."""
import math
import os
import subprocess
import unittest

from segforce import flows
from segforce.flows import FLOWS, ParameterError, make_params

LAUNCHER = os.path.join(os.environ["SEGFORCE_BUILD_DIR"], "yade-segforce")
SCRIPTS = os.path.join(os.environ["SEGFORCE_SOURCE_DIR"], "scripts")


class EscapeBounds(unittest.TestCase):
    """Where a sphere counts as escaped (run.py's health check): through a wall or the lid, never for rising above a
    free surface short of the base's periodic image."""

    def test_walls_lid_and_free_surface(self):
        chute, _ = make_params("inclined-chute", ["--size", "reduced"])
        H, Lz, wall = chute.height, 5.5 * chute.height, 2.5
        floor, ceiling = flows.escape_bounds(chute, H, Lz, None, wall)
        self.assertAlmostEqual(floor, -wall * chute.d_l)
        self.assertAlmostEqual(ceiling, Lz - (wall + 2) * chute.d_l)
        self.assertGreater(ceiling, 3.5 * H)  # the height a sphere of flow (h) reached at 8 s, 2026-12-17
        lid, _ = make_params("linear-gravity", ["--size", "reduced"])
        self.assertAlmostEqual(flows.escape_bounds(lid, lid.height, Lz, 1.02 * lid.height, wall)[1], 1.02 * lid.height + lid.d_l)
        gap, _ = make_params("exponential", ["--size", "reduced"])
        self.assertAlmostEqual(flows.escape_bounds(gap, gap.height, Lz, None, wall)[1], gap.height + (2 * wall + 1) * gap.d_l)


class Presets(unittest.TestCase):
    def test_paper_defaults(self):
        p, _ = make_params("linear-gravity", [])
        self.assertEqual((p.L, p.W, p.H, p.R, p.U, p.c_l, p.k, p.avg_start, p.avg_end), (35, 10, 50, 2, 20, 0.5, 100, 3, 5))
        self.assertAlmostEqual(p.overburden, 0.5 * 1000 * 0.55 * 9.81 * 0.2)
        self.assertEqual(p.gains, (0.01, 0.03))
        self.assertEqual(p.changes, ())
        self.assertAlmostEqual(p.time_step, 1.5e-4 / 50)
        e, _ = make_params("wall-driven", [])
        self.assertEqual((e.R, e.U, e.avg_start), (1.5, 10, 7))
        self.assertAlmostEqual(e.overburden, 1000 * 0.55 * 9.81 * 0.2)
        self.assertEqual(make_params("exponential", [])[0].gains, (0.02, 0.02))
        h, _ = make_params("inclined-chute", [])
        g = h.gravity
        self.assertAlmostEqual(math.degrees(math.atan2(g[0], -g[2])), 28)
        self.assertAlmostEqual(math.hypot(g[0], g[2]), 9.81)

    def test_reduced_box_keeps_the_inertial_number(self):
        paper, _ = make_params("linear-gravity", [])
        small, _ = make_params("linear-gravity", ["--size", "smoke"])
        # I ~ (U/H) d / sqrt(P0/rho) with P0 ~ H: the same at both sizes
        I = lambda p: (p.U / p.height) * p.d_l / math.sqrt(p.overburden / p.rho)
        self.assertAlmostEqual(I(small) / I(paper), 1, places=12)
        self.assertTrue(any("inertial number" in c for c in small.changes))
        self.assertEqual(make_params("linear-gravity", ["--size", "smoke", "--U", "3"])[0].U, 3)
        reduced, _ = make_params("linear-gravity", ["--size", "reduced"])
        self.assertAlmostEqual(I(reduced) / I(paper), 1, places=12)

    def test_reduced_box_holds_whole_layers(self):
        # the paper's 50 d_l hold 20 layers of 2.5 d_l; the reduced box must end on a layer edge too, at an even count
        p, _ = make_params("exponential", ["--size", "reduced"])
        layers = p.H / 2.5
        self.assertAlmostEqual(layers, round(layers), places=12)
        self.assertEqual(round(layers) % 2, 0)
        self.assertAlmostEqual(p.U, 20 * (p.H / 50) ** 1.5)

    def test_fixed_gap_pressures_are_the_papers(self):
        for flow, R, factor in (("exponential", 2, 0.61), ("exponential", 3, 0.22), ("parabolic", 2, 0.73), ("parabolic", 3, 0.99),
                                ("vertical-chute", 1.5, 0.89)):
            p, _ = make_params(flow, ["--R", str(R)])
            P0, how = p.gap_pressure
            self.assertAlmostEqual(P0, factor * 1000 * 0.55 * 9.81 * 0.2, msg=flow)
            self.assertIn("the paper's", how)
            self.assertFalse(any("gap stage" in c for c in p.changes))  # nothing changed against the paper
        # another R: interpolated between the paper's two, said in the changes
        p, _ = make_params("exponential", ["--R", "2.5"])
        self.assertAlmostEqual(p.gap_pressure[0] / (1000 * 0.55 * 9.81 * 0.2), 0.415)
        self.assertTrue(any("interpolated linearly in R" in c for c in p.changes))
        # outside them: the nearest, not extrapolated
        self.assertAlmostEqual(make_params("parabolic", ["--R", "4"])[0].gap_pressure[0] / (1000 * 0.55 * 9.81 * 0.2), 0.99)
        # --P0 sets it; lid flows have none
        self.assertEqual(make_params("parabolic", ["--P0", "300"])[0].gap_pressure[0], 300)
        self.assertEqual(make_params("linear-gravity", [])[0].gap_pressure, (0.0, ""))

    def test_concentration_profiles(self):
        for prof, bottom, mid, top in (("uniform", 0.5, 0.5, 0.5), ("increasing", 0.8, 0.5, 0.2), ("decreasing", 0.2, 0.5, 0.8),
                                       ("v-shaped", 0.8, 0.2, 0.8)):
            p, _ = make_params("exponential-gravity", ["--cl-profile", prof])
            self.assertAlmostEqual(p.cl_at(0), bottom)
            self.assertAlmostEqual(p.cl_at(0.5), mid)
            self.assertAlmostEqual(p.cl_at(1), top)

    def test_offload_options(self):
        p, _ = make_params("linear-gravity", ["--gpu", "--gpu-mode", "contacts"])  # the names the issues use
        self.assertEqual((p.offload, p.offload_mode), ("cuda", "contacts"))
        p, _ = make_params("linear-gravity", ["--offload", "cpu"])
        self.assertEqual((p.offload, p.offload_mode), ("cpu", "resident"))
        self.assertEqual(make_params("linear-gravity", [])[0].offload, "")  # YADE's own engines unless asked


class Refused(unittest.TestCase):
    def refused(self, flow, argv, pattern):
        with self.assertRaisesRegex(ParameterError, pattern):
            make_params(flow, argv)

    def test_bad_values(self):
        self.refused("linear-gravity", ["--R", "1"], "R = d_l/d_s must be > 1")
        self.refused("linear-gravity", ["--R", "-2"], "R = d_l/d_s must be > 1")
        self.refused("linear-gravity", ["--c-l", "1.5"], r"c_l must lie in \[0, 1\]")
        self.refused("linear-gravity", ["--c-l", "-0.1"], r"c_l must lie in \[0, 1\]")
        self.refused("linear-gravity", ["--H", "4"], "too small for two layers")
        self.refused("inclined-chute", ["--theta", "15"], "does not flow steadily")
        self.refused("linear-gravity", ["--avg-start", "2", "--avg-end", "1"], "averaging window")
        self.refused("linear-gravity", ["--dt", "1e-4"], "dt = ")
        self.refused("wall-driven", ["--U", "0"], "U must be > 0")
        self.refused("nonsense", [], "unknown flow 'nonsense'")
        self.refused("linear-gravity", ["--reassign-time", "-1"], "reassign_time must be >= 0")
        self.refused("exponential", ["--gap-window", "0.5", "--gap-max", "0.6"], "at most half of gap_max")
        self.refused("linear-gravity", ["--steady-window", "0"], "steady_window must be > 0")
        # a resumed run goes on with its checkpoint's parameters: an option beside --resume would be silently ignored
        self.refused("linear-gravity", ["--resume", "/tmp/run", "--k", "300"], r"only the path may be given.*\(given: --k 300\)")
        self.refused("linear-gravity", ["--size", "paper", "--resume=/tmp/run", "--gpu"], r"given: --size paper --gpu")
        self.assertEqual(make_params("linear-gravity", ["--resume", "/tmp/run"])[1], "/tmp/run")
        # but the path, to move the run between the CPU cores and the GPU
        for path in (["--gpu"], ["--offload", "cuda"], ["--offload=cpu"]):
            p, resume = make_params("linear-gravity", ["--resume", "/tmp/run"] + path)
            self.assertEqual((p.offload, resume), ("cpu" if path == ["--offload=cpu"] else "cuda", "/tmp/run"))

    def test_unknown_option_exits_before_simulating(self):
        r = subprocess.run([LAUNCHER, "-n", "-x", os.path.join(SCRIPTS, "linear-gravity.py"), "--Rr", "2"], capture_output=True, text=True, timeout=120)
        self.assertEqual(r.returncode, 2)
        self.assertIn("unrecognized arguments: --Rr", r.stderr)
        self.assertNotIn("settled", r.stdout)
        r = subprocess.run([LAUNCHER, "-n", "-x", os.path.join(SCRIPTS, "parabolic.py"), "--R", "0.8"], capture_output=True, text=True, timeout=120)
        self.assertEqual(r.returncode, 2)
        self.assertIn("error: R = d_l/d_s must be > 1", r.stderr)

    def test_every_flow_has_a_script(self):
        for name in FLOWS:
            self.assertTrue(os.path.exists(os.path.join(SCRIPTS, name + ".py")), name)


if __name__ == "__main__":
    unittest.main(verbosity=2)
