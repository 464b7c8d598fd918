"""Runs a user can trust: a run stopped, or interrupted by a signal at any instant, and resumed with --resume gives the
same numbers as one that ran through; every interrupted run leaves a checkpoint behind and the log says which; a
second signal checkpoints at once; an output directory that cannot be written is refused before anything runs, and a
checkpoint that cannot be written stops the run with the last good one kept."""
import os
import resource
import sys
import tempfile
import unittest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from resume_common import TINY, run, same_numbers, summary  # noqa: E402

from segforce.checkpoint import CheckpointStore  # noqa: E402


class Resume(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.TemporaryDirectory()
        cls.full = os.path.join(cls.tmp.name, "full")
        rc, log = run(*TINY, "--out", cls.full)
        assert rc == 0, log[-3000:]
        cls.ref = summary(cls.full)

    def test_stopped_and_resumed_equals_uninterrupted(self):
        part = os.path.join(self.tmp.name, "part")
        # no progress lines (each adds a health check when the wall clock says so): the count below is exact
        rc, log = run(*TINY, "--progress-every", "1e6", "--out", part, "--stop-at", "0.025")  # mid-window
        self.assertEqual(rc, 0, log[-3000:])
        self.assertIn("continue with: --resume", log)
        self.assertFalse(os.path.exists(os.path.join(part, "summary.json")))
        rc, log = run("--resume", part)
        self.assertEqual(rc, 0, log[-3000:])
        same_numbers(self, self.ref, summary(part))
        # every sample is checked for escapes and NaN, and the finished run once more: the legs' checks add up (a resume
        # that forgot the first leg's would count only the samples after t = 0.025 s)
        self.assertEqual(summary(part)["checks"]["health_checks_passed"], self.ref["samples"] + 1)

    def test_signal_during_a_restart_point_checkpoints_there(self):
        # the race a fresh-clone CI run hit: SIGINT while the scene is being copied through YADE's serialization. The
        # hook sends it between the save and the reload of the 3rd restart point: deterministic, no sleep.
        out = os.path.join(self.tmp.name, "race")
        rc, log = run(*TINY, "--out", out, "--checkpoint-every", "1e9", env={"SEGFORCE_TEST_HOOKS": "restart-point=SIGINT@3"})
        self.assertEqual(rc, 130, log[-3000:])
        self.assertIn("SIGINT at t = ", log)
        self.assertIn("checkpoint (signal 2) at t = 0.0100 s", log)  # restart points at 0, 0.005, 0.01: the 3rd
        self.assertIn("interrupted at t = 0.0100 s; continue with: --resume", log)
        _, meta = CheckpointStore(out).current()
        self.assertEqual((meta["why"], meta["on_restart_grid"]), ("signal 2", True))
        rc, log = run("--resume", out)
        self.assertEqual(rc, 0, log[-3000:])
        same_numbers(self, self.ref, summary(out))  # bit-identical: the checkpoint holds the restart point's own bytes

    def test_second_signal_checkpoints_at_once_off_the_grid(self):
        # restart points every 0.01 s, samples every 0.005 s: the 2nd sample (t = 0.015 s) lies between two restart points
        out = os.path.join(self.tmp.name, "twice")
        rc, log = run(*TINY, "--out", out, "--restart-every", "0.01", env={"SEGFORCE_TEST_HOOKS": "sample=SIGINT@2,sample=SIGINT@2"})
        self.assertEqual(rc, 130, log[-3000:])
        self.assertIn("SIGINT again: checkpointing at once, off the restart grid", log)
        _, meta = CheckpointStore(out).current()
        self.assertFalse(meta["on_restart_grid"])
        self.assertAlmostEqual(meta["time"], 0.015, delta=1e-4)
        rc, log = run("--resume", out)
        self.assertEqual(rc, 0, log[-3000:])
        s = summary(out)
        self.assertEqual((s["steps"], s["samples"]), (self.ref["steps"], self.ref["samples"]))  # valid, not bit-identical

    def test_signal_while_settling_stops_after_the_first_checkpoint(self):
        out = os.path.join(self.tmp.name, "settling")
        rc, log = run(*TINY, "--out", out, env={"SEGFORCE_TEST_HOOKS": "settling=SIGINT"})
        self.assertEqual(rc, 130, log[-3000:])
        self.assertIn("SIGINT during settling", log)
        self.assertIn("checkpoint (settled) at t = 0.0000 s", log)
        self.assertEqual(CheckpointStore(out).current()[1]["time"], 0)

    def test_unwritable_output_directory_is_refused_before_the_run(self):
        rc, log = run(*TINY, "--out", "/proc/segforce-cannot-write-here")
        self.assertEqual(rc, 2, log[-3000:])
        self.assertIn("cannot write the output directory /proc/segforce-cannot-write-here", log)
        self.assertNotIn("settled", log)

    def test_resume_without_a_checkpoint_is_refused(self):
        empty = os.path.join(self.tmp.name, "empty")
        os.makedirs(empty)
        rc, log = run("--resume", empty)
        self.assertEqual(rc, 2, log[-3000:])
        self.assertIn("holds no checkpoint", log)

    def test_a_checkpoint_that_cannot_be_written_stops_the_run_and_keeps_the_last_good_one(self):
        out = os.path.join(self.tmp.name, "full-disk")
        rc, log = run(*TINY, "--out", out, "--stop-at", "0.02", "--checkpoint-every", "0")  # a checkpoint at every restart point
        self.assertEqual(rc, 0, log[-3000:])
        before, meta = CheckpointStore(out).current()
        # files above 64 kB cannot be written (RLIMIT_FSIZE: the kernel refuses, as on a full disk); the scene is larger
        limit = lambda: resource.setrlimit(resource.RLIMIT_FSIZE, (64 * 1024, 64 * 1024))
        rc, log = run("--resume", out, preexec_fn=limit)
        self.assertEqual(rc, 3, log[-3000:])
        self.assertIn("could not be written", log)
        self.assertIn("the last good checkpoint in %s is kept" % out, log)
        after, meta2 = CheckpointStore(out).current()  # still there, still complete, still the same
        self.assertEqual((before, meta["time"]), (after, meta2["time"]))
        self.assertEqual([d for d in os.listdir(os.path.join(out, "checkpoints")) if d.startswith(".tmp")], [])
        rc, log = run("--resume", out)
        self.assertEqual(rc, 0, log[-3000:])
        same_numbers(self, self.ref, summary(out))


class GapStage(unittest.TestCase):
    """A fixed-gap flow's gap stage (minutes at reduced size, hours on a CPU in the paper's box) checkpoints like the
    run: a signal in it stops the run at the stage's next restart point with a checkpoint, and the resumed run
    finishes the stage and the run with the uninterrupted one's numbers, the stage's record and gap included."""
    GAP = TINY + ["--gap-window", "0.01", "--gap-max", "0.04"]

    def test_signal_in_the_gap_stage_checkpoints_and_the_resumed_run_is_the_same(self):
        for path in ([], ["--offload", "cpu"]):  # YADE's engines (restart points through its serialization), the resident step
            with self.subTest(path=path), tempfile.TemporaryDirectory() as tmp:
                full, part = os.path.join(tmp, "full"), os.path.join(tmp, "part")
                rc, log = run(*self.GAP, *path, "--out", full, flow="exponential")
                self.assertEqual(rc, 0, log[-3000:])
                # restart points of the stage at its start, 0.005 and 0.01 s: the signal at the 3rd
                rc, log = run(*self.GAP, *path, "--out", part, "--checkpoint-every", "1e9", env={"SEGFORCE_TEST_HOOKS": "restart-point=SIGINT@3"},
                              flow="exponential")
                self.assertEqual(rc, 130, log[-3000:])
                self.assertIn("SIGINT in the gap stage: checkpointing at its next restart point", log)
                self.assertIn("checkpoint (signal 2, in the gap stage) at 0.0102 s into the gap stage", log)
                self.assertIn("interrupted in the gap stage, at 0.0102 s of it; continue with: --resume", log)
                _, meta = CheckpointStore(part).current()
                self.assertEqual(len(meta["gap_stage"]["t"]), len(meta["gap_stage"]["lid_height"]))
                self.assertAlmostEqual(meta["gap_stage"]["t"][-1], 0.0102, delta=1e-4)
                rc, log = run("--resume", part, flow="exponential")
                self.assertEqual(rc, 0, log[-3000:])
                self.assertIn("resumed exponential in its gap stage, at 0.0102 s of it", log)
                a, b = summary(full), summary(part)
                same_numbers(self, a, b)
                ga, gb = a["state"]["gap_stage"], b["state"]["gap_stage"]
                for key in ("t", "lid_height", "gap", "converged", "duration_s"):
                    self.assertEqual(ga[key], gb[key], key)


if __name__ == "__main__":
    unittest.main(verbosity=2)
