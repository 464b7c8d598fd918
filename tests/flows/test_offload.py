"""Flows on segforce's offload through its CPU path (CI has no GPU; the CUDA path gives the same bits):
- resident (--offload cpu): the offload takes the whole step, with exactly the engines the flow calls for around it;
  a run stopped and resumed gives the numbers of one that ran through, to the last bit, without restart copies;
- contacts only (--offload-mode contacts): the offload replaces YADE's collider and contact loop, YADE integrates; the
  pressure profile includes the offload's contacts;
- --gpu is refused with the reason where there is no CUDA build or device."""
import json
import os
import shutil
import subprocess
import sys
import tempfile
import unittest

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from resume_common import TINY, run, same_numbers, summary  # noqa: E402
from segforce.offload import load_bed  # noqa: E402


class Offload(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.TemporaryDirectory()
        cls.full = os.path.join(cls.tmp.name, "resident")
        rc, log = run(*TINY, "--offload", "cpu", "--out", cls.full)
        assert rc == 0, log[-3000:]
        cls.ref = summary(cls.full)

    def test_resident_runs_the_flow_with_its_engines(self):
        self.assertEqual(self.ref["engines"], ["ForceResetter", "LayerRestoringForce", "OffloadEngine", "SmoothWall", "SmoothWall",
                                               "VelocityProfileStabilizer", "NewtonIntegrator"])
        self.assertEqual(self.ref["params"]["offload"], "cpu")

    def test_resident_stopped_and_resumed_equals_uninterrupted(self):
        part = os.path.join(self.tmp.name, "part")
        rc, log = run(*TINY, "--offload", "cpu", "--out", part, "--stop-at", "0.025")
        self.assertEqual(rc, 0, log[-3000:])
        # beside --resume only the path may be named (to move the run between CPU and GPU); no other option
        rc, log = run("--resume", part, "--k", "300")
        self.assertEqual(rc, 2, log[-3000:])
        self.assertIn("only the path may be given", log)
        if not (os.path.exists("/dev/nvidia0") or shutil.which("nvidia-smi")):
            rc, log = run("--resume", part, "--gpu")  # the move to the GPU is refused where there is none, the checkpoint kept
            self.assertEqual(rc, 2, log[-3000:])
            self.assertIn("--gpu refused:", log)
        rc, log = run("--resume", part, "--offload", "cpu")  # its own path: no move
        self.assertEqual(rc, 0, log[-3000:])
        self.assertNotIn("moving the run", log)
        same_numbers(self, self.ref, summary(part))
        self.assertEqual(summary(part)["path_moves"], [])

    def test_a_run_on_yades_engines_cannot_move_to_the_offload(self):
        part = os.path.join(self.tmp.name, "yade-part")
        rc, log = run(*TINY, "--out", part, "--stop-at", "0.005")
        self.assertEqual(rc, 0, log[-3000:])
        rc, log = run("--resume", part, "--offload", "cpu")
        self.assertEqual(rc, 2, log[-3000:])
        self.assertIn("cannot move to the offload mid-run", log)
        self.assertNotIn("resumed", log)  # refused before YADE loaded the scene

    def test_the_machine_speed_does_not_change_a_resident_run(self):
        # progress every 0.02 s of wall time cuts the run into chunks sized by the measured speed, between the
        # simulated-time events (sparse restart points here, so that chunks fall between them); the resident
        # blocks cut there once gave other numbers (the stabilizer's table, rebuilt per block, interpolated with
        # bits that depended on its range: tests/offload Fields.StabilizerTableGivesTheSameBitsWhateverRangeItSpans)
        out = {}
        for every in ("0.02", "1000"):
            out[every] = os.path.join(self.tmp.name, "progress-" + every)
            rc, log = run(*TINY, "--offload", "cpu", "--restart-every", "0.02", "--progress-every", every, "--out", out[every])
            self.assertEqual(rc, 0, log[-3000:])
        same_numbers(self, summary(out["0.02"]), summary(out["1000"]))

    def test_contacts_only_mode_runs_the_flow(self):
        out = os.path.join(self.tmp.name, "contacts")
        rc, log = run(*TINY, "--offload", "cpu", "--offload-mode", "contacts", "--out", out)
        self.assertEqual(rc, 0, log[-3000:])
        rc, log = run(*TINY, "--out", os.path.join(self.tmp.name, "yade"))
        self.assertEqual(rc, 0, log[-3000:])
        off, yade = summary(out), summary(os.path.join(self.tmp.name, "yade"))
        self.assertEqual(off["engines"][:2], ["ForceResetter", "OffloadEngine"])
        self.assertNotIn("InteractionLoop", off["engines"])
        # the same bed and law: the contact stress of the offload must be there (not just the kinetic part)
        inner = [i for i, l in enumerate(yade["layers"]) if not l["touches_wall"]]
        p_off = np.array([off["layers"][i]["p"] for i in inner], float)
        p_ref = np.array([yade["layers"][i]["p"] for i in inner], float)
        np.testing.assert_allclose(p_off, p_ref, rtol=0.3)

    def test_cuda_refused_without_a_device(self):
        if os.path.exists("/dev/nvidia0") or shutil.which("nvidia-smi"):
            self.skipTest("a GPU is present")
        rc, log = run(*TINY, "--gpu")
        self.assertEqual(rc, 2)
        self.assertIn("--gpu refused:", log)
        self.assertIn("--offload cpu", log)


class BedFiles(unittest.TestCase):
    """offload_bench's bed files (read by the CPU and offload benchmarks): a bed reads back as written, and a file
    that is not one is refused by name instead of with numpy's reshaping error."""

    def write(self, name, blob):
        path = os.path.join(self.tmp.name, name)
        with open(path, "wb") as f:
            f.write(blob)
        return path

    def setUp(self):
        self.tmp = tempfile.TemporaryDirectory()
        self.addCleanup(self.tmp.cleanup)

    def test_round_trip(self):
        n, L = 3, [0.1, 0.05, 0.2]
        cols = np.arange(5 * n, dtype="<f8") * 1e-3
        cols[4 * n:] = [0, 1, 2]
        L_, x, y, z, r, kind = load_bed(self.write("bed.bin", np.int64(n).astype("<i8").tobytes() + np.array(L, "<f8").tobytes() + cols.tobytes()))
        np.testing.assert_array_equal(L_, L)
        np.testing.assert_array_equal(np.concatenate([x, y, z, r]), cols[:4 * n])
        self.assertEqual(kind.tolist(), [0, 1, 2])

    def test_not_a_bed_is_refused(self):
        good = np.int64(1).astype("<i8").tobytes() + np.zeros(8, "<f8").tobytes()
        for name, blob in (("empty", b""), ("short", b"abc"), ("odd", good[:-3]), ("count", good[:-8]), ("negative", np.int64(-2).astype("<i8").tobytes())):
            with self.subTest(name), self.assertRaisesRegex(ValueError, "not a bed of offload_bench"):
                load_bed(self.write(name, blob))


if __name__ == "__main__":
    unittest.main(verbosity=2)
