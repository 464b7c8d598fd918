"""O.save, then O.load in a fresh YADE process, continues bit-identically to an uninterrupted run."""
import os
import subprocess
import sys
import tempfile
import unittest

import numpy as np

HERE = os.path.dirname(os.path.abspath(sys.argv[0]))
LAUNCHER = os.path.join(os.environ.get("SEGFORCE_BUILD_DIR", os.path.join(HERE, "..", "..", "build")), "yade-segforce")
CHILD = os.path.join(HERE, "checkpoint_child.py")


def child(*args):
    r = subprocess.run([LAUNCHER, "-n", "-x", CHILD] + list(args), capture_output=True, text=True, timeout=600)
    if r.returncode != 0:
        raise AssertionError("child %s failed:\n%s" % (args, r.stdout[-3000:] + r.stderr[-3000:]))


class Checkpoint(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.TemporaryDirectory()
        cls.full = os.path.join(cls.tmp.name, "full.npz")
        child("full", cls.full)

    def resume_matches(self, ext):
        state = os.path.join(self.tmp.name, "state" + ext)
        out = os.path.join(self.tmp.name, "resumed%s.npz" % ext)
        child("save", state)
        child("resume", state, out)
        a, b = np.load(self.full), np.load(out)
        self.assertEqual((int(a["iter"]), float(a["time"])), (int(b["iter"]), float(b["time"])))
        self.assertTrue(a["n"].max() > 5, "the averaging window must have samples on both sides of the checkpoint")
        for key in ("state", "F_l", "F_s", "F_l_std", "n"):
            np.testing.assert_array_equal(a[key], b[key], err_msg=key + " after resuming from " + ext)

    def test_xml_bz2(self):
        self.resume_matches(".xml.bz2")

    def test_binary(self):
        self.resume_matches(".bin.gz")


result = unittest.TextTestRunner(verbosity=2).run(unittest.defaultTestLoader.loadTestsFromTestCase(Checkpoint))
sys.exit(0 if result.wasSuccessful() else 1)
