"""validation/accuracy_cost.py and validation/scaling.py end to end on a few tiny runs (~2 min on one core): their
CSV, table and plots come out, the error is split into the run's own SE and its bias against the reference, and a
second invocation reuses every run instead of running it again; a run outlives a driver killed under it."""
import csv
import json
import os
import subprocess
import sys
import tempfile
import time
import unittest

SRC = os.environ["SEGFORCE_SOURCE_DIR"]
sys.path.insert(0, os.path.join(SRC, "tests"))
from processes import alive, descendants  # noqa: E402

TINY = "--L 4 --W 3 --H 8 --avg-start 0.01 --avg-end 0.04 --sample 0.002"


def script(name, *args):
    r = subprocess.run([sys.executable, os.path.join(SRC, "validation", name)] + list(args), capture_output=True, text=True, timeout=1500)
    return r.returncode, r.stdout + r.stderr


def rows(path):
    with open(path) as fh:
        return list(csv.DictReader(fh))


class AccuracyCost(unittest.TestCase):
    def test_map_of_three_runs(self):
        with tempfile.TemporaryDirectory() as d:
            args = ["--base", "smoke", "--base-args", TINY, "--flows", "linear-gravity", "--knobs", "dt", "--values", "dt=20",
                    "--reference-args", "--avg-end 0.07", "--presets", "", "--out", d]
            rc, log = script("accuracy_cost.py", *args)
            self.assertEqual(rc, 0, log[-3000:])
            r = rows(os.path.join(d, "accuracy_cost.csv"))
            self.assertEqual([x["knob"] for x in r], ["base", "dt", "reference"])
            self.assertEqual([x["status"] for x in r], ["ran"] * 3)
            self.assertEqual([x["jobs"] for x in r], ["1"] * 3)  # what each run recorded as it started (legs.jsonl)
            for x in r:  # and so whether its wall time was measured beside other work (which depends on this machine)
                self.assertIn(x["beside_other_work"], ("True", "False"))
            for x in r:
                self.assertGreater(float(x["wall_time_s"]), 0)
                self.assertGreater(float(x["particle_steps_per_s"]), 0)
                self.assertTrue(x["F_l"] and x["F_s"])
            ref = float(r[2]["F_l"])
            for x in r[:2]:  # the bias is against the reference's interior mean
                self.assertAlmostEqual(float(x["F_l_bias"]), float(x["F_l"]) - ref, delta=3e-5)  # the CSV keeps 6 digits
                # 15 samples are too few for an SE: none is invented, the error is only bounded below by |bias|
                self.assertEqual(x["F_l_sem"], "")
                self.assertAlmostEqual(float(x["F_l_error_floor"]), abs(float(x["F_l_bias"])), places=5)
            self.assertAlmostEqual(int(r[1]["steps"]) / int(r[0]["steps"]), 20 / 50, delta=0.01)  # the dt knob: t_c/20 against t_c/50
            md = open(os.path.join(d, "accuracy_cost.md")).read()
            self.assertIn("| linear-gravity | dt | dt = t_c/20 |", md)
            for f in ("accuracy_cost.png", "accuracy_cost.pdf"):
                self.assertGreater(os.path.getsize(os.path.join(d, f)), 1000)
            t0 = time.time()
            rc, log = script("accuracy_cost.py", *args)
            self.assertEqual(rc, 0, log[-3000:])
            self.assertEqual([x["status"] for x in rows(os.path.join(d, "accuracy_cost.csv"))], ["reused"] * 3)
            self.assertLess(time.time() - t0, 60)
            # a preset's run made elsewhere (--preset-run): its row reads that run; one of another size is refused
            base1 = os.path.join(d, "runs", "linear-gravity", "size-smoke-" + "-".join(a.lstrip("-") for a in TINY.split()))
            given = [x if x != "" else "smoke" for x in args] + ["--preset-run", "smoke=" + base1]
            rc, log = script("accuracy_cost.py", *given)
            self.assertEqual(rc, 0, log[-3000:])
            rp = rows(os.path.join(d, "accuracy_cost.csv"))
            self.assertEqual([(x["knob"], x["status"]) for x in rp], [("base", "reused"), ("dt", "reused"), ("reference", "reused"), ("preset", "reused")])
            self.assertEqual(rp[3]["F_l"], rp[0]["F_l"])
            rc, log = script("accuracy_cost.py", *[x if x != "" else "paper" for x in args], "--preset-run", "paper=" + base1)
            self.assertEqual(rc, 2, log[-2000:])
            self.assertIn("is at size smoke; give it as smoke=DIR", log)
            # a reference made elsewhere (--reference-run, e.g. the paper's box): the bias is against that run's mean, none
            # is made here; one of other physics, or beside --reference-args, is refused before any run
            noref = [x for i, x in enumerate(args) if x != "--reference-args" and args[i - 1] != "--reference-args"]
            dt20 = os.path.join(d, "runs", "linear-gravity", "size-smoke-" + "-".join(a.lstrip("-") for a in TINY.split()) + "-dt-7.5e-06")
            rc, log = script("accuracy_cost.py", *noref, "--reference-run", dt20)
            self.assertEqual(rc, 0, log[-3000:])
            rr = rows(os.path.join(d, "accuracy_cost.csv"))
            self.assertEqual([(x["knob"], x["status"].split(";")[0]) for x in rr], [("base", "reused"), ("dt", "reused"), ("reference", "reused")])
            self.assertIn("the smoke run in", rr[2]["setting"])
            self.assertEqual(rr[2]["F_l"], rr[1]["F_l"])  # the reference row is the dt run's
            self.assertAlmostEqual(float(rr[0]["F_l_bias"]), float(rr[0]["F_l"]) - float(rr[1]["F_l"]), delta=3e-5)
            self.assertEqual(rr[1]["F_l_bias"], "")  # the dt run is the reference: no bias against itself, and it says so
            self.assertIn("the reference's own run", rr[1]["status"])
            for bad, why in (([a if a != TINY else TINY + " --R 3" for a in noref], "its physics is not the base's (R 2.0 against 3.0)"),
                             (args, "one reference per flow")):
                rc, log = script("accuracy_cost.py", *bad, "--reference-run", dt20)
                self.assertEqual(rc, 2, log[-2000:])
                self.assertIn(why, log)
            # two seeds a setting: seed 1 is the run above, seed 2 runs; the reference runs once. The row is the seeds' mean,
            # SE their sd/sqrt(2), and the total error sqrt(sd^2 + bias^2), what one such run is off by
            rc, log = script("accuracy_cost.py", *args, "--seeds", "2", "--jobs", "2")
            self.assertEqual(rc, 0, log[-3000:])
            r2 = rows(os.path.join(d, "accuracy_cost.csv"))
            self.assertEqual([(x["knob"], x["seeds"], x["status"]) for x in r2], [("base", "2", "ran; reused"), ("dt", "2", "ran; reused"), ("reference", "1", "reused")])
            # the jobs column is what the runs ran beside, not this invocation's --jobs: the seed-2 runs two at a time, the
            # reference as it was made, one at a time
            self.assertEqual([x["jobs"] for x in r2], ["2", "2", "1"])
            base2 = os.path.join(d, "runs", "linear-gravity", "size-smoke-" + "-".join(a.lstrip("-") for a in TINY.split()) + "-seed-2")
            F = [float(r[0]["F_l"]), json.load(open(os.path.join(base2, "summary.json")))["interior"]["F_l"]]
            self.assertNotEqual(F[0], F[1])  # another packing
            mean, sd = (F[0] + F[1]) / 2, abs(F[0] - F[1]) / 2 ** 0.5
            x = r2[0]
            self.assertAlmostEqual(float(x["F_l"]), mean, delta=3e-5)
            self.assertAlmostEqual(float(x["F_l_seed_sd"]), sd, delta=3e-5)
            self.assertAlmostEqual(float(x["F_l_sem"]), sd / 2 ** 0.5, delta=3e-5)
            self.assertAlmostEqual(float(x["F_l_error"]), (sd ** 2 + (mean - ref) ** 2) ** 0.5, delta=5e-5)
            self.assertIn("(2 seeds, sd ", open(os.path.join(d, "accuracy_cost.md")).read())


class AccuracyCostPlan(unittest.TestCase):
    def test_the_path_is_how_every_run_is_made_and_the_path_knob_takes_the_others(self):
        for path, others, preset in ((["--offload", "cpu"], {"YADE's engines": [], "the offload on the GPU": ["--offload", "cuda"]},
                                      ["--size", "reduced", "--offload", "cpu"]),
                                     ([], {"the offload on the CPU cores": ["--offload", "cpu"], "the offload on the GPU": ["--offload", "cuda"]},
                                      ["--size", "reduced"])):
            with self.subTest(path=path):
                rc, log = script("accuracy_cost.py", "--base", "smoke", "--base-args", TINY, *path, "--flows", "linear-gravity", "--knobs",
                                 "path,dt", "--values", "dt=20", "--values", "path=yade,cpu,cuda", "--presets", "reduced", "--dry-run")
                self.assertEqual(rc, 0, log[-2000:])
                rows = [l for l in log.splitlines() if l.startswith("linear-gravity")]
                got = {l.split(None, 2)[2].split("  ")[0].strip(): l.split("  ")[-1].split() for l in rows if l.split()[1] == "path"}
                self.assertEqual(got, {k: ["--size", "smoke"] + v + TINY.split() for k, v in others.items()})  # never the base twice
                knob = {l.split()[1]: l.split("  ")[-1].split() for l in rows}
                self.assertEqual(knob["preset"], preset)  # the presets on the base's path
                self.assertEqual(knob["dt"][:2 + len(path)], ["--size", "smoke"] + path)

    def test_the_path_in_base_args_is_refused(self):
        rc, log = script("accuracy_cost.py", "--base-args", "--offload cpu", "--dry-run")
        self.assertEqual(rc, 2, log[-2000:])
        self.assertIn("--offload cpu|cuda (or --gpu), not in --base-args", log)


class DriverKilled(unittest.TestCase):
    """A driver killed outright mid-run: the run it started goes on and finishes. Once, its output went to a pipe and
    it died at its next progress line (BrokenPipeError), losing what it had done since its last checkpoint."""
    EXTRA = TINY.split() + ["--avg-end", "0.5", "--progress-every", "1"]

    def kill_the_driver_mid_run(self, code, run):
        driver = subprocess.Popen([sys.executable, "-c", code], env=dict(os.environ))
        log = os.path.join(run, "log.txt")
        for _ in range(600):  # until the run steps (a progress line in its log), at most 10 min
            time.sleep(1)
            if os.path.exists(log):
                with open(log) as fh:
                    if "steps/s" in fh.read():
                        break
            self.assertIsNone(driver.poll(), "the driver ended before its run stepped")
        run_processes = descendants(driver.pid)
        self.assertTrue(run_processes, "the driver has no child process")
        driver.kill()
        driver.wait()
        for _ in range(900):  # the run's own end, not its summary.json's arrival: forces.png and profiles.csv come after
            if not any(alive(p) for p in run_processes):
                break
            time.sleep(1)
        self.assertFalse([p for p in run_processes if alive(p)], "the run still runs after 15 min")
        with open(log) as fh:
            text = fh.read()
        summary = os.path.join(run, "summary.json")
        self.assertTrue(os.path.exists(summary), text[-2000:])
        with open(summary) as fh:
            self.assertGreater(len(json.load(fh)["layers"]), 0)
        return text

    def test_validation_drivers_runs_outlive_them(self):
        # figure.ensure_run, every validation driver's way of making a run: its output goes to the run's console.txt
        with tempfile.TemporaryDirectory() as d:
            sys.path.insert(0, os.path.join(SRC, "validation"))
            import figure
            run = figure.run_dir(d, "smoke", "linear-gravity", self.EXTRA)
            code = ("import sys; sys.path.insert(0, %r); import figure; figure.ensure_run(%r, %r, 'smoke', 'linear-gravity', %r, 1, 'cpu')"
                    % (os.path.join(SRC, "validation"), os.environ["SEGFORCE_BUILD_DIR"], d, self.EXTRA))
            self.kill_the_driver_mid_run(code, run)
            with open(os.path.join(run, "console.txt")) as fh:
                self.assertIn("t = 0.4", fh.read())  # its output, after the driver was gone

    def test_a_run_whose_console_pipe_closes_goes_on(self):
        with tempfile.TemporaryDirectory() as d:
            run = os.path.join(d, "run")
            cmd = [os.path.join(os.environ["SEGFORCE_BUILD_DIR"], "yade-segforce"), "-n", "-x", os.path.join(SRC, "scripts", "linear-gravity.py"),
                   "--size", "smoke", "--offload", "cpu", "--out", run] + self.EXTRA
            code = "import subprocess; subprocess.run(%r, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)" % cmd
            log = self.kill_the_driver_mid_run(code, run)
            self.assertIn("the console is gone", log)


class Scaling(unittest.TestCase):
    def test_two_sizes(self):
        with tempfile.TemporaryDirectory() as d:
            rc, log = script("scaling.py", "--spheres", "300,900", "--threads", "1", "--duration", "0.005", "--out", d)
            self.assertEqual(rc, 0, log[-3000:])
            r = rows(os.path.join(d, "scaling.csv"))
            self.assertEqual(len(r), 2)
            n = [int(x["spheres"]) for x in r]
            self.assertLess(abs(n[1] / 900 - 1), 0.1, n)  # the box holds about what was asked
            for x in r:
                self.assertGreater(float(x["particle_steps_per_s"]), 0)
                self.assertGreater(float(x["wall_per_simulated_s"]), 0)
            self.assertGreater(float(r[1]["wall_per_simulated_s"]), float(r[0]["wall_per_simulated_s"]))  # more spheres cost more
            with open("/proc/cpuinfo") as fh:  # each timing names its processor (the runs' summary.json machine)
                cpu = next((ln.split(":", 1)[1].strip() for ln in fh if ln.startswith("model name")), "")
            self.assertEqual([x["machine"] for x in r], [cpu, cpu])
            for x in r:  # the step alone is faster than the run with its sampling and checks
                self.assertGreater(float(x["stepping_particle_steps_per_s"]), float(x["particle_steps_per_s"]))
            self.assertIn("cpu-j1", log)
            self.assertGreater(os.path.getsize(os.path.join(d, "scaling.png")), 1000)
            # --plan names the runs as the driver keeps them (what a GPU machine runs by plan is reused here) and
            # gives the flow script the options the driver would
            rc, plan = script("scaling.py", "--spheres", "300,900", "--threads", "1", "--duration", "0.005", "--out", d, "--plan")
            self.assertEqual(rc, 0, plan)
            lines = [ln.split() for ln in plan.splitlines()]
            self.assertEqual(sorted(ln[0] for ln in lines), sorted(os.listdir(os.path.join(d, "runs"))))
            for ln in lines:
                self.assertEqual(ln[1:3], ["1", "linear-gravity"])
                with open(os.path.join(d, "runs", ln[0], "summary.json")) as fh:
                    self.assertEqual(json.load(fh)["params"]["avg_end"], 0.005)
                self.assertIn("--avg-end 0.005", " ".join(ln[3:]))
            rc, log = script("scaling.py", "--spheres", "300,900", "--threads", "1", "--duration", "0.005", "--out", d)
            self.assertEqual([x["status"] for x in rows(os.path.join(d, "scaling.csv"))], ["reused", "reused"], log[-2000:])


if __name__ == "__main__":
    unittest.main(verbosity=2)
