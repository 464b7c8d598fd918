"""Runs a user can trust: a run stopped (or interrupted by SIGINT) and resumed with --resume gives the same numbers
as one that ran through, and an interrupted run leaves a checkpoint behind."""
import json
import os
import signal
import subprocess
import tempfile
import time
import unittest

BUILD = os.environ["SEGFORCE_BUILD_DIR"]
SCRIPT = os.path.join(os.environ["SEGFORCE_SOURCE_DIR"], "scripts", "linear-gravity.py")
TINY = ["--size", "smoke", "--L", "4", "--W", "3", "--H", "8", "--avg-start", "0.01", "--avg-end", "0.04", "--sample", "0.005",
        "--progress-every", "1", "--restart-every", "0.005"]


def launch(*args):
    return [os.path.join(BUILD, "yade-segforce"), "-n", "-x", SCRIPT] + list(args)


def run(*args):
    r = subprocess.run(launch(*args), capture_output=True, text=True, timeout=900)
    return r.returncode, r.stdout + r.stderr


class Resume(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.TemporaryDirectory()
        cls.full = os.path.join(cls.tmp.name, "full")
        rc, log = run(*TINY, "--out", cls.full)
        assert rc == 0, log[-3000:]

    def summary(self, d):
        with open(os.path.join(d, "summary.json")) as f:
            return json.load(f)

    def test_stopped_and_resumed_equals_uninterrupted(self):
        part = os.path.join(self.tmp.name, "part")
        rc, log = run(*TINY, "--out", part, "--stop-at", "0.025")  # mid-window
        self.assertEqual(rc, 0, log[-3000:])
        self.assertIn("continue with: --resume", log)
        self.assertFalse(os.path.exists(os.path.join(part, "summary.json")))
        rc, log = run("--resume", part)
        self.assertEqual(rc, 0, log[-3000:])
        a, b = self.summary(self.full), self.summary(part)
        self.assertEqual((a["steps"], a["samples"]), (b["steps"], b["samples"]))
        for la, lb in zip(a["layers"], b["layers"]):
            for key in ("F_l", "F_s", "F_l_std", "u", "p", "c_l", "phi", "model_F_l"):
                self.assertEqual(la[key], lb[key], key)  # to the last bit
        self.assertEqual(a["lid"], b["lid"])

    def test_interrupt_leaves_a_checkpoint(self):
        out = os.path.join(self.tmp.name, "int")
        proc = subprocess.Popen(launch(*TINY, "--out", out, "--checkpoint-every", "1e9"), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        lines = []
        for line in proc.stdout:  # wait until the shear has started, then interrupt
            lines.append(line)
            if "t = " in line and "steps/s" in line:
                proc.send_signal(signal.SIGINT)
                break
        rest, _ = proc.communicate(timeout=300)
        log = "".join(lines) + rest
        self.assertEqual(proc.returncode, 130, log[-3000:])
        self.assertIn("checkpoint (signal 2)", log)
        ck = json.load(open(os.path.join(out, "checkpoint.json")))
        self.assertGreater(ck["time"], 0)
        rc, log = run("--resume", out)
        self.assertEqual(rc, 0, log[-3000:])
        self.assertEqual(self.summary(out)["steps"], self.summary(self.full)["steps"])


if __name__ == "__main__":
    unittest.main(verbosity=2)
