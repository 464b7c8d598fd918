"""yade-batch through build/yade-segforce-batch: each row of a parameter table is a flow run with those options."""
import json
import os
import subprocess
import tempfile
import unittest

BUILD = os.environ["SEGFORCE_BUILD_DIR"]
SCRIPT = os.path.join(os.environ["SEGFORCE_SOURCE_DIR"], "scripts", "linear-gravity.py")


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
