"""Nothing lost at any instant: a tiny flow (a) run is killed with SIGKILL 20 times, at random instants of every phase
(settling, sampling, restart points, checkpoint writes, and anywhere), each time continued with --resume from what
it left. Every resume must either run on from a complete checkpoint, or be refused with the reason (no checkpoint
yet); the chain's final run, and copies resumed to the end straight after some of the kills, must give the
uninterrupted run's numbers to the last bit. Also: a second process on a running run's directory is refused.

SEGFORCE_FAULT_SEED picks the random instants (default: a new seed each run, printed)."""
import os
import random
import shutil
import signal
import stat
import subprocess
import sys
import tempfile
import threading
import unittest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from resume_common import TINY, launch, run, same_numbers, summary  # noqa: E402

from segforce.checkpoint import CheckpointError, CheckpointStore, has_checkpoint  # noqa: E402

# restart points and samples dense enough that each killed process advances the chain by a few milliseconds only;
# at most (0.008 s to the first checkpoint, 4 ms a phase kill, 8 ms a kill by the clock, 2 ms the process holding the
# lock) 0.098 s in all: it cannot end
RUN = TINY + ["--avg-end", "0.1", "--sample", "0.001", "--restart-every", "0.002"]
KILLS = 20
SETTLING_KILLS = 3   # the first starts are killed while the bed settles: no checkpoint yet, the resume must refuse
BRANCHES = (4, 9, 14, 19)  # after these kills a copy of the run is resumed straight to its end and compared


def not_copied(folder, names):
    """What a branch copy of a killed run leaves out: the lock, and named pipes. A kill while a checkpoint is being
    written leaves that partial set (checkpoints/.tmp-N, which the runner never reads and replaces) with the pipe the
    scene was streaming through, which copytree cannot copy (a race this test met on a fresh clone)."""
    return [n for n in names if n == ".lock" or stat.S_ISFIFO(os.lstat(os.path.join(folder, n)).st_mode)]


class Faults(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.seed = int(os.environ.get("SEGFORCE_FAULT_SEED", random.SystemRandom().randrange(1 << 30)))
        print("SEGFORCE_FAULT_SEED=%d" % cls.seed, flush=True)
        cls.tmp = tempfile.TemporaryDirectory()
        cls.full = os.path.join(cls.tmp.name, "full")
        rc, log = run(*RUN, "--out", cls.full)
        assert rc == 0, log[-3000:]
        cls.ref = summary(cls.full)

    def start(self, out, hooks):
        args = ["--resume", out] if has_checkpoint(out) else RUN + ["--out", out, "--checkpoint-every", "0"]
        env = dict(os.environ, SEGFORCE_TEST_HOOKS=hooks, PYTHONUNBUFFERED="1")
        return subprocess.Popen(launch(*args), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)

    def kill_at(self, proc, delay, after=None, before=None):
        """SIGKILL proc `delay` s after its nth line holding a marker (after = (marker, n); None: after its start), but
        no later than its nth line holding another (before = (marker, n)). Returns its output, and whether it had
        finished (exit 0) before the kill. A thread reads the output, so that a kill by the clock needs no line."""
        lines, events = [], {"after": threading.Event(), "before": threading.Event()}
        wanted = {k: v for k, v in (("after", after), ("before", before)) if v}

        def read():
            seen = {}
            for line in proc.stdout:
                lines.append(line)
                for k, (marker, n) in wanted.items():
                    if marker in line:
                        seen[k] = seen.get(k, 0) + 1
                        if seen[k] == n:
                            events[k].set()
            for e in events.values():  # the output ended: the process is gone or going
                e.set()

        reader = threading.Thread(target=read, daemon=True)
        reader.start()
        if after:
            events["after"].wait()
        events["before"].wait(delay)
        if proc.poll() is None:
            proc.send_signal(signal.SIGKILL)  # harmless if it exited just now: the kernel keeps its status until wait
        proc.wait(timeout=300)
        reader.join(timeout=300)
        self.assertIn(proc.returncode, (0, -signal.SIGKILL), "the run failed on its own:\n" + "".join(lines)[-3000:])
        return "".join(lines), proc.returncode == 0

    def test_kills_at_random_instants(self):
        rnd = random.Random(self.seed)
        out = os.path.join(self.tmp.name, "chain")
        phases = ["settling"] * SETTLING_KILLS + ["sample", "restart-point", "checkpoint-write", "checkpoint-switch", "anywhere"] * 4
        rest = phases[SETTLING_KILLS:KILLS]
        rnd.shuffle(rest)
        phases = phases[:SETTLING_KILLS] + rest
        refused = resumed_equal = 0
        held = False
        record = []
        for k, phase in enumerate(phases):
            fresh = not has_checkpoint(out)  # a fresh start, not a resume: the only kind that may end with no checkpoint
            if phase == "settling":  # while the bed settles, and at the latest in the stall of the first restart point
                proc = self.start(out, "settling=print,restart-point=print,restart-point=stall:1")  # (before the first checkpoint)
                log, finished = self.kill_at(proc, rnd.uniform(0, 4), after=("hook: settling", 1), before=("hook: restart-point", 1))
            elif phase == "anywhere":  # by the clock (start-up, loading, stepping), but before its 4th restart point:
                proc = self.start(out, "restart-point=print")  # a fast machine must not step the chain to its end
                log, finished = self.kill_at(proc, rnd.uniform(1, 5), before=("hook: restart-point", 4))
            else:  # a stall makes the kill land inside the phase
                proc = self.start(out, "%s=print,%s=stall:0.3" % (phase, phase))
                log, finished = self.kill_at(proc, rnd.uniform(0, 0.25), after=("hook: " + phase, rnd.randint(1, 2)))
            self.assertFalse(finished, "run %d (%s) finished before its kill: make RUN longer\n%s" % (k + 1, phase, "\n".join(record)))
            try:
                d, meta = CheckpointStore(out).current()
                state = "checkpoint %s at t = %.4f" % (os.path.basename(d), meta["time"])
            except CheckpointError as e:
                state = "refused: %s" % e
                # a kill before the first checkpoint is complete (settling, or the clock or its first write on a fresh
                # start) leaves none; a resumed run always leaves one (the store keeps the old set until the new is whole)
                self.assertTrue(fresh, "a resumed run left no checkpoint (%s)" % e)
                rc, msg = run("--resume", out)
                self.assertEqual(rc, 2, msg[-2000:])
                self.assertIn("holds no checkpoint", msg)
                refused += 1
            else:
                self.assertNotEqual(phase, "settling", "a kill while the bed settles left a checkpoint: %s" % state)
            record.append("kill %2d in %-17s -> %s" % (k + 1, phase, state))
            print(record[-1], flush=True)
            if not held and k > SETTLING_KILLS and has_checkpoint(out):  # a run in progress here: a second process is refused
                held = True
                proc = self.start(out, "restart-point=stall:600")  # held at its first restart point: it cannot step the chain on
                for line in proc.stdout:  # its lock is held from before this line on (no sleep: a loaded machine is slow)
                    if "resumed " in line:
                        break
                self.assertIsNone(proc.poll(), "the first process ended before the second came")
                rc, msg = run("--resume", out)
                proc.kill()
                proc.communicate()
                self.assertEqual(rc, 2, msg[-2000:])
                self.assertIn("in use by another running process", msg)
            if k in BRANCHES and has_checkpoint(out):
                copy = os.path.join(self.tmp.name, "branch-%d" % k)
                shutil.copytree(out, copy, ignore=not_copied)
                rc, msg = run("--resume", copy)
                self.assertEqual(rc, 0, msg[-3000:])
                same_numbers(self, self.ref, summary(copy))
                resumed_equal += 1
        rc, log = run("--resume", out)
        self.assertEqual(rc, 0, log[-3000:])
        same_numbers(self, self.ref, summary(out))
        print("%d kills: %d resumes refused (no checkpoint yet), %d copies resumed to the end and the final run: all equal to the "
              "uninterrupted run to the last bit" % (len(phases), refused, resumed_equal), flush=True)
        self.assertGreaterEqual(refused, SETTLING_KILLS)
        self.assertTrue(held, "the second-process check never ran")
        self.assertGreaterEqual(resumed_equal, 2)


if __name__ == "__main__":
    unittest.main(verbosity=2)
