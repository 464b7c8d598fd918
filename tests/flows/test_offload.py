"""A flow with --gpu on the offload's CPU reference (CI has no GPU): the contact engines are replaced by
GpuContactEngine, and the run gives the same kind of numbers as YADE's own contacts; --gpu on CUDA is refused
with a clear message where there is no CUDA build or device."""
import json
import os
import subprocess
import tempfile
import unittest

import numpy as np

BUILD = os.environ["SEGFORCE_BUILD_DIR"]
SCRIPT = os.path.join(os.environ["SEGFORCE_SOURCE_DIR"], "scripts", "linear-gravity.py")
TINY = ["--size", "smoke", "--L", "4", "--W", "3", "--H", "8", "--avg-start", "0.01", "--avg-end", "0.04", "--sample", "0.005"]


def run(*args):
    r = subprocess.run([os.path.join(BUILD, "yade-segforce"), "-n", "-x", SCRIPT] + list(args), capture_output=True, text=True, timeout=900)
    return r.returncode, r.stdout + r.stderr


class Offload(unittest.TestCase):
    def test_cpu_offload_runs_the_flow(self):
        with tempfile.TemporaryDirectory() as tmp:
            rc, log = run(*TINY, "--gpu", "--gpu-device", "cpu", "--out", os.path.join(tmp, "off"))
            self.assertEqual(rc, 0, log[-3000:])
            rc, log = run(*TINY, "--out", os.path.join(tmp, "yade"))
            self.assertEqual(rc, 0, log[-3000:])
            off, ref = [json.load(open(os.path.join(tmp, d, "summary.json"))) for d in ("off", "yade")]
        self.assertEqual(off["engines"][:2], ["ForceResetter", "GpuContactEngine"])
        self.assertNotIn("InteractionLoop", off["engines"])
        p_off = np.array([l["p"] for l in off["layers"]], float)
        p_ref = np.array([l["p"] for l in ref["layers"]], float)
        # the same bed and law: the contact stress of the offload must be there (not just the kinetic part)
        np.testing.assert_allclose(p_off, p_ref, rtol=0.3)
        res = [l["sum_rule_residual"] for l in off["layers"] if l["sum_rule_residual"] is not None]
        self.assertTrue(res and max(map(abs, res)) < 1e-9)  # the restoring force runs as with YADE's contacts

    def test_cuda_refused_without_a_device(self):
        import shutil
        if os.path.exists("/dev/nvidia0") or shutil.which("nvidia-smi"):
            self.skipTest("a GPU is present")
        rc, log = run(*TINY, "--gpu")
        self.assertEqual(rc, 2)
        self.assertIn("--gpu refused:", log)


if __name__ == "__main__":
    unittest.main(verbosity=2)
