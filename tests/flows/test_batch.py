"""yade-batch through build/yade-segforce-batch: each row of a parameter table is a flow run with those options."""
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
import unittest

BUILD = os.environ["SEGFORCE_BUILD_DIR"]
SCRIPT = os.path.join(os.environ["SEGFORCE_SOURCE_DIR"], "scripts", "linear-gravity.py")
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), os.pardir))  # tests/
from processes import alive  # noqa: E402


def processes_with_env(entry):
    """Pids of the live processes whose environment holds entry (yade-batch passes a job its row in YADE_BATCH)."""
    found = []
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            with open("/proc/%s/environ" % pid, "rb") as f:
                env = f.read().split(b"\0")
        except OSError:
            continue
        if alive(pid) and any(e.decode(errors="replace").startswith(entry) for e in env):
            found.append(int(pid))
    return found


class Batch(unittest.TestCase):
    def test_table_rows_are_runs(self):
        with tempfile.TemporaryDirectory() as tmp:
            table = os.path.join(tmp, "table.txt")
            with open(table, "w") as f:
                f.write("description size L W H avg_start avg_end sample seed R\n")
                f.write("seed1 smoke 4 3 8 0.01 0.02 0.005 1 2\n")
                f.write("ratio3 smoke 4 3 8 0.01 0.02 0.005 2 3\n")
            # no --log: the launcher logs each row by its description beside the runs (results/batch/@.log), not
            # beside the script as yade-batch would
            r = subprocess.run([os.path.join(BUILD, "yade-segforce-batch"), "-j", "2", table, SCRIPT],
                               cwd=tmp, capture_output=True,
                               text=True, timeout=900)
            self.assertEqual(r.returncode, 0, (r.stdout + r.stderr)[-3000:])
            for name, R, seed in (("seed1", 2, 1), ("ratio3", 3, 2)):
                with open(os.path.join(tmp, "results", "batch", name + ".log")) as fh:
                    self.assertIn("results in", fh.read())
                with open(os.path.join(tmp, "results", "batch", name, "summary.json")) as fh:
                    s = json.load(fh)
                self.assertEqual((s["params"]["R"], s["seed"], s["params"]["L"]), (R, seed, 4))

    def test_a_signal_to_the_batch_reaches_its_jobs_which_checkpoint(self):
        with tempfile.TemporaryDirectory() as tmp:
            table = os.path.join(tmp, "table.txt")
            with open(table, "w") as f:  # long windows: the jobs are still running when the signal comes
                f.write("description size L W H avg_start avg_end sample seed restart_every\n")
                f.write("long1 smoke 4 3 8 0.5 2 0.01 1 0.005\n")
                f.write("long2 smoke 4 3 8 0.5 2 0.01 2 0.005\n")
            proc = subprocess.Popen([os.path.join(BUILD, "yade-segforce-batch"), "-j", "2", table, SCRIPT], cwd=tmp,
                                    stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
            logs = [os.path.join(tmp, "results", "batch", name, "log.txt") for name in ("long1", "long2")]
            deadline = time.time() + 600
            read = lambda path: open(path).read() if os.path.exists(path) else ""
            while not all("checkpoint (settled)" in read(l) for l in logs):  # both jobs running
                self.assertIsNone(proc.poll(), proc.stdout.read() if proc.poll() is not None else "")
                self.assertLess(time.time(), deadline, "the jobs did not start")
                time.sleep(0.5)
            proc.send_signal(signal.SIGTERM)
            out, _ = proc.communicate(timeout=600)
            self.assertEqual(proc.returncode, 143, out[-3000:])
            self.assertIn("SIGTERM: passed to the running jobs", out)
            for name, log in zip(("long1", "long2"), logs):
                text = read(log)
                self.assertIn("SIGTERM at t = ", text)
                self.assertIn("checkpoint (signal 15)", text)
                with open(os.path.join(tmp, "results", "batch", name, "checkpoints", open(os.path.join(tmp, "results", "batch", name, "CHECKPOINT")).read().strip(), "meta.json")) as fh:
                    self.assertEqual(json.load(fh)["why"], "signal 15")
            self.assertEqual(processes_with_env("YADE_BATCH=" + table), [], "jobs still running after the batch launcher returned")

    def test_a_row_with_a_resume_column_continues_its_run(self):
        # the row keeps its other columns; beside --resume they are dropped (the run's parameters are its checkpoint's)
        with tempfile.TemporaryDirectory() as tmp:
            table = os.path.join(tmp, "table.txt")
            batch = lambda: subprocess.run([os.path.join(BUILD, "yade-segforce-batch"), table, SCRIPT], cwd=tmp, capture_output=True,
                                           text=True, timeout=900)
            with open(table, "w") as f:
                f.write("description size L W H avg_start avg_end sample restart_every stop_at\nrow smoke 4 3 8 0.01 0.02 0.005 0.005 0.01\n")
            r = batch()
            self.assertEqual(r.returncode, 0, (r.stdout + r.stderr)[-3000:])
            run = os.path.join(tmp, "results", "batch", "row")
            self.assertTrue(os.path.exists(os.path.join(run, "CHECKPOINT")))
            self.assertFalse(os.path.exists(os.path.join(run, "summary.json")))
            with open(table, "w") as f:
                f.write("description size L W H avg_start avg_end sample restart_every stop_at resume\n"
                        "row smoke 4 3 8 0.01 0.02 0.005 0.005 * results/batch/row\n")
            r = batch()
            self.assertEqual(r.returncode, 0, (r.stdout + r.stderr)[-3000:])
            with open(os.path.join(run, "summary.json")) as fh:
                self.assertEqual(json.load(fh)["params"]["avg_end"], 0.02)
            with open(os.path.join(run, "log.txt")) as fh:
                self.assertIn("resumed linear-gravity at t = 0.0100 s", fh.read())

    def test_log_pattern_into_a_missing_directory_is_refused(self):
        with tempfile.TemporaryDirectory() as tmp:
            table = os.path.join(tmp, "table.txt")
            with open(table, "w") as f:
                f.write("description size\nrow smoke\n")
            r = subprocess.run([os.path.join(BUILD, "yade-segforce-batch"), "--log", os.path.join(tmp, "$.@.log"), table, SCRIPT],
                               cwd=tmp, capture_output=True, text=True, timeout=60)
            self.assertEqual(r.returncode, 2, r.stdout + r.stderr)
            self.assertIn("a directory that does not exist", r.stderr)
            self.assertFalse(os.path.exists(os.path.join(tmp, "results")))

    def test_help_prints_usage_and_creates_nothing(self):
        with tempfile.TemporaryDirectory() as tmp:
            r = subprocess.run([os.path.join(BUILD, "yade-segforce-batch"), "--help"], cwd=tmp, capture_output=True, text=True, timeout=60)
            self.assertEqual(r.returncode, 0, r.stdout + r.stderr)
            self.assertIn("usage", (r.stdout + r.stderr).lower())
            self.assertEqual(os.listdir(tmp), [])


if __name__ == "__main__":
    unittest.main(verbosity=2)
