"""The run driver of the flow scripts: set-up (a fresh build or a resume), the step loop with its hooks (samples,
progress and health checks, restart points, checkpoints, signals), then the results. scripts/<flow>.py is
`from segforce.run import main; main("<flow>")`. Must run inside YADE (build/yade-segforce).

A run writes into its output directory:
    summary.json, profiles.csv, forces.png/.pdf   the results (at the end; segforce.results)
    CHECKPOINT, checkpoints/<n>/                  the state to resume from (segforce.checkpoint): after settling,
                                                  every --checkpoint-every wall seconds and on SIGINT/SIGTERM
    log.txt                                       what the console showed

Steady state. From shear onset the driver records, every sample period (or often enough for segforce.steady's
windows), the spatially averaged streamwise velocity (mean and rms) and a lid's height, and at the end detects the
end of the transient; summary.json's `steady` holds the record and the verdict, and a run whose averaging window
starts before that end says so (a warning, `averaging_before_steady`). The record travels with the checkpoints.

Restart points. YADE's O.save/O.load does not continue a dense bed to the bit (its collider rebuilds the interaction
list, so forces are summed in another order). Every --restart-every simulated seconds the scene is therefore passed
through YADE's serialization in memory and continues from the copy; a checkpoint is written from those very bytes,
so a resumed run and one that ran through continue from the same state, to the last bit. A signal is answered at the
next restart point (a second one at once, off that grid: the resumed run is then valid but not bit-identical).
A fixed-gap flow's gap stage, before shear onset, has its own restart points and checkpoints (gap_stage_hook); a run
resumed from one of them takes the stage on (scene.continue_gap_stage).
"""
import contextlib
import fcntl
import math
import os
import signal
import sys
import time

import numpy as np

import segforce
from segforce import diagnostics, flows, offload, results, scene, steady
from segforce.checkpoint import CheckpointError, CheckpointStore, check_writable
from segforce.constants import G0
from segforce.flows import ParameterError
from segforce.sampler import ProfileSampler

O = scene.O
EXIT_BAD_PARAMS, EXIT_FAILED, EXIT_INTERRUPTED = 2, 3, 130
# first cost estimate: a developed ~4k-sphere bed on one thread of a 2-core VM (measured 0.5-0.65 M); refined while running
PARTICLE_STEPS_PER_S_PER_THREAD = 0.6e6
RESTART_MARK = "segforce-restart"  # YADE's in-memory save of the last restart point
LAYERS = "restoring"  # label of the flow's LayerRestoringForce (segforce.scene), whose layers the sampler shares
# disk a run needs: two compressed checkpoints and its results (measured: 0.55 kB per sphere gzip-compressed at smoke
# size; counted 4x for margin)
CHECKPOINT_BYTES_PER_SPHERE = 2.2e3
RESULTS_BYTES = 20e6


def expected_rate(p, n, threads):
    """Particle-steps per second to expect before a run has measured its own (the first estimate and progress
    chunk): YADE's path per thread as above; the offload's resident step on the CPU ~3 M on one thread (low: flow a at
    reduced size ran 9 M on this 2-core VM, but 30k spheres 3.7 M), contacts only ~1.3 M; on a GPU, resident, a latency floor plus a per-sphere cost fitted to the
    78, 226 and 305 M measured at 20k (H200), 140k (H100) and 250k (H200) spheres (src/offload/NOTES.md), contacts
    only ~10 M (host-bound)."""
    if p.offload == "cuda":
        return n / (1.5e-4 + n / 3.5e8) if p.resident else 1e7
    if p.offload == "cpu":  # its threads only above 2000 spheres (CpuContactSystem), where two ran 1.3-1.6x one
        return (3e6 if p.resident else 1.3e6) * (math.sqrt(threads) if n > 2000 else 1)
    return PARTICLE_STEPS_PER_S_PER_THREAD * threads


class RunFailed(RuntimeError):
    pass


class Log:
    """Each line to log.txt, then to the console. A console that went away (a closed pipe: the driver that started the
    run was killed, `| head` ended) does not stop the run: it goes on writing log.txt alone."""

    def __init__(self, path):
        self.f = open(path, "a")
        self.console = True

    def __call__(self, msg):
        line = "[segforce %s] %s" % (time.strftime("%H:%M:%S"), msg)
        self.f.write(line + "\n")
        self.f.flush()
        if self.console:
            try:
                print(line, flush=True)
            except OSError:  # BrokenPipeError, or the terminal is gone
                self.console = False
                sys.stdout = open(os.devnull, "w")  # nothing else (nor the exit's flush) fails on it
                self.f.write("[segforce %s] the console is gone: this log goes on alone\n" % time.strftime("%H:%M:%S"))
                self.f.flush()


def test_hook(name):
    """Fault-injection points for the tests, inert unless SEGFORCE_TEST_HOOKS is set: a comma-separated list of
    name=action, action 'SIGINT@k' (send SIGINT to this process at the k-th passage, 1 by default), 'stall:S' (sleep S
    seconds at every passage) or 'print' (print 'hook: name' on stdout). Names: settling, sample, restart-point
    (between the scene's save and its reload), checkpoint-write (between the files of a checkpoint), checkpoint-switch
    (after the new set is complete, before it is made current)."""
    spec = os.environ.get("SEGFORCE_TEST_HOOKS")
    if not spec:
        return
    count = test_hook.counts[name] = test_hook.counts.get(name, 0) + 1
    for item in spec.split(","):
        hook, _, action = item.partition("=")
        if hook != name:
            continue
        if action == "print":
            print("hook: %s %d" % (name, count), flush=True)
        elif action.startswith("stall:"):
            time.sleep(float(action[6:]))
        elif action.startswith("SIGINT"):
            if count == int(action.partition("@")[2] or 1):
                signal.raise_signal(signal.SIGINT)  # to this thread, synchronously: two in a row are two signals


test_hook.counts = {}


def _engine(label):
    for e in O.engines:
        if e.label == label:
            return e
    return None


def _out_dir(p):
    if p.out:
        return p.out
    root = os.path.join(os.getcwd(), "results")
    return os.path.join(root, "%s-%s-%s" % (p.flow, p.size, time.strftime("%Y%m%d-%H%M%S")))


def _lock(out):
    """Hold an exclusive lock on the run directory for this process's life (released by the kernel however it
    ends): two processes must never write one run."""
    fd = os.open(os.path.join(out, ".lock"), os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        raise RunFailed("%s is in use by another running process (its .lock is held): wait for it, or stop it first" % out)
    return fd


class Run:
    """One run of a flow: set-up (build or resume), the loop and its hooks, the results."""

    def __init__(self, p, out, log):
        self.p, self.out, self.log = p, out, log
        self.store = CheckpointStore(out, hook=test_hook)
        self.phase = "starting"
        self.stop_signal = None
        self.stop_signal_count = 0
        self.wall_used = 0.0  # wall seconds of simulation in earlier sessions of this run (resumes)
        self.path_moves = []  # the run's moves between the offload's paths on --resume: [{t, from, to, wall_s, machine}]
        self._machine = None
        self.lid = []         # lid height at each sample (lid flows)
        self.k_next = 0       # index of the next sample on the grid avg_start + k sample
        self.escape_checks = 0
        self.diag = diagnostics.Tracker()  # overlaps and speeds at the sample times
        self.t_start = time.time()  # this session's wall clock, settling included
        self.settle_wall = 0.0
        self.sampler = None   # made at the first sample (_sampler)
        self.series = None    # the steady-state record, from shear onset (_new_series)
        self.gap_state = None  # during a fixed-gap flow's gap stage: its state (scene.gap_stage), kept with checkpoints
        # wall seconds of the driver's own work, by kind (summary.json's "cost"; kept across resumes)
        self.costs = {"sampling": 0.0, "health_checks": 0.0, "steady_record": 0.0, "restart_points": 0.0, "checkpoints": 0.0}

    @contextlib.contextmanager
    def timed(self, what):
        t0 = time.time()
        try:
            yield
        finally:
            self.costs[what] += time.time() - t0

    # ---- set-up ----
    def build(self):
        """The scene to shear onset: built afresh, or the gap stage of a resumed run taken on from its checkpoint."""
        p = self.p
        self._last_ckpt = time.time()
        if self.gap_state is not None:
            self.bed = scene.continue_gap_stage(p, self.bed, self.gap_state, log=self.log, hook=self.gap_stage_hook)
        else:
            self.phase = "settling"
            test_hook("settling")
            self.bed = scene.build(p, log=self.log, gap_hook=self.gap_stage_hook)
        self.gap_state = None
        self.settle_wall = self.wall_used + self.wall_now()  # a resumed gap stage: its earlier legs too
        off = offload.engine()
        if off is not None:  # its phases' timings (summary's cost) are then the run's after settling, as stepping_s is
            off.resetTimings()
        self.series = self._new_series()
        self.phase = "running"
        with self.timed("restart_points"):
            self.restart_point()  # t = 0: the first restart point
        self.save_checkpoint("settled")

    def due_checkpoint(self, since_last):
        """Why a restart point gets a checkpoint: a signal, or --checkpoint-every wall seconds since the last one
        (since_last [s]); None if neither."""
        if self.stop_signal:
            return "signal %d" % self.stop_signal
        return "periodic" if since_last >= self.p.checkpoint_every else None

    def gap_stage_hook(self, bed, state, restart):
        """scene.gap_stage's hook: the stage's restart points, and its checkpoints (every --checkpoint-every wall
        seconds and on a signal, as the run's; a second signal at the next record, off the restart grid), after which
        a signal stops the run (GapStageInterrupted)."""
        self.bed, self.gap_state, self.phase = bed, state, "gap stage"
        spent = self.costs["checkpoints"]  # the stage's checkpoints count as settling, as the whole stage's wall does
        if restart:
            self.restart_point()
            why = self.due_checkpoint(time.time() - self._last_ckpt)
            if why:
                self.save_checkpoint(why + ", in the gap stage")
                self._last_ckpt = time.time()
            if self.stop_signal and not why:  # the signal came after the decision above: this restart point still gets it
                self.save_checkpoint("signal %d, in the gap stage" % self.stop_signal)
        elif self.stop_signal_count > 1:
            self.save_checkpoint("signal %d, in the gap stage, off the restart grid: a resumed run is valid but not bit-identical"
                                 % self.stop_signal, on_grid=False)
        self.costs["checkpoints"] = spent
        if self.stop_signal and (restart or self.stop_signal_count > 1):
            raise scene.GapStageInterrupted()

    def _walls(self):
        return [w for w in ("wallBottom", "wallTop") if _engine(w) is not None]

    def _sampler(self):
        """The profile sampler, made at the first sample on the layers of the restoring force (assigned at its first
        step, after settling), so that the fields and the forces share one grid, up to the highest sphere centre now:
        the force's one re-assignment, due with the first sample, may add a layer on top of a dilated bed."""
        if self.sampler is None:
            pos, _, _ = offload.bed_state(self.bed.ids)
            self.sampler = ProfileSampler.on_layers_of(_engine(LAYERS), self.bed.ids, self.bed.large, self._walls(), top=pos[:, 2].max())
        return self.sampler

    def _new_series(self):
        """The record of the transient (segforce.steady): mean and rms streamwise velocity, and a lid's height, from
        t = 0, often enough that a steady-state window holds steady.MIN_WINDOW_POINTS records."""
        names = ("u_mean", "u_rms") + (("lid_height",) if self.p.spec.top == "lid" else ())
        scales = {"u_mean": ("velocity", "u_rms"), "u_rms": ("velocity", "u_rms"), "lid_height": ("height", "lid_height")}
        return steady.Series(self.p.steady_period, names, scales)

    def flow_means(self):
        """Spatially averaged streamwise velocity of the flowing spheres (mass-weighted), its rms, and the lid's height."""
        if getattr(self, "_mass", None) is None:
            self._mass = np.array([O.bodies[i].state.mass for i in self.bed.ids])
        u = offload.bed_state(self.bed.ids)[1][:, 0]  # in bulk from a resident offload
        u_mean, u_rms = steady.mass_weighted_velocity(self._mass, u)
        return {"u_mean": u_mean, "u_rms": u_rms, "lid_height": self.lid_height()}

    @classmethod
    def resume(cls, out, log, path=None):
        """The run checkpointed in out, continued; path ('cpu' or 'cuda', an offload run's only): move it to that
        offload path, whose steps give the other's bits (CudaVsCpu tests; src/offload/NOTES.md v10-v11), e.g. a bed
        settled on the CPU cores and then run on a GPU. The moves are kept (summary.json's path_moves): wall times
        and rates of a moved run span both machines; each move says how much came before it, and where."""
        d, meta = CheckpointStore(out).current()  # verified, or CheckpointError with the reason
        was = meta["params"].get("offload")
        moved = path is not None and path != was
        # a stop is one-shot: the resumed run goes to the end
        p = flows.Params.from_dict(dict(meta["params"], stop_at=float("nan"), **({"offload": path} if moved else {})))
        run = cls(p, out, log)
        run.path_moves = list(meta.get("path_moves", []))
        O.load(os.path.join(d, "scene.bin.gz"))
        if moved:
            offload.engine().device = path  # its system is made at the next step, from the loaded pair histories
            # with the wall time and the machine of the run so far: the summary's rates span both
            # t: the run's time since shear onset; a run moved in its gap stage (before onset) has its time in the stage
            gap = meta.get("gap_stage")
            when = {"t": None, "gap_stage_t": O.time - gap["t0"]} if gap else {"t": O.time}
            run.path_moves.append(dict(when, **{"from": was, "to": path, "wall_s": meta["wall_used"], "machine": meta.get("machine")}))
            log("moving the run from the offload on %s to the offload on %s %s (the same bits either way)"
                % (_PATH_NAMES[was], _PATH_NAMES[path], "at %.4f s into its gap stage" % when["gap_stage_t"] if gap else "at t = %.4f s" % O.time))
        O.saveTmp(RESTART_MARK)  # the restart point the run continues from, should it be interrupted at once
        run.bed = scene.Bed.from_dict(meta["bed"])
        st = np.load(os.path.join(d, "state.npz"))
        if "edges" in st:  # checkpoints before the first sample have no sampler yet
            run.sampler = ProfileSampler(run.bed.ids, run.bed.large, 0.0, 1.0, 0, run._walls())
            run.sampler.restore(st)
        run.lid = list(st["lid"])
        run.wall_used = meta["wall_used"]
        run.settle_wall = meta["settle_wall"]
        run.k_next = meta["k_next"]
        run.costs.update(meta.get("costs", {}))
        run.escape_checks = meta.get("health_checks_passed", 0)  # the legs' checks add up (older checkpoints: none kept)
        run.diag.restore(meta.get("diagnostics"))
        if "gap_stage" in meta:  # checkpointed before shear onset: build() takes the gap stage on
            run.gap_state, run.phase = meta["gap_stage"], "gap stage"
            log("resumed %s in its gap stage, at %.4f s of it, from %s (checkpoint %s, written for: %s)"
                % (p.flow, O.time - run.gap_state["t0"], out, os.path.basename(d), meta["why"]))
            return run
        run.series = run._new_series()
        run.series.restore(st, O.time)
        run.phase = "running"
        log("resumed %s at t = %.4f s (step %d) from %s (checkpoint %s, written for: %s)"
            % (p.flow, O.time, steps_done(p), out, os.path.basename(d), meta["why"]))
        return run

    # ---- restart points and checkpoints ----
    def restart_point(self):
        """Continue from a copy of the scene made through YADE's serialization (kept in memory under RESTART_MARK),
        as a resume from a checkpoint written now would; see the module's doc. The resident offload needs no copy: it
        keeps every contact's history and sums its forces in a fixed order, so a loaded scene continues to the bit
        (its checkpoint is saved from the state itself)."""
        if self.p.resident:
            test_hook("restart-point")
            return
        O.saveTmp(RESTART_MARK)
        test_hook("restart-point")
        O.loadTmp(RESTART_MARK)

    def save_checkpoint(self, why, on_grid=True):
        """Write a checkpoint of the last restart point (on_grid), or of the state now (off the restart grid)."""
        if not on_grid or self.p.resident:
            O.saveTmp(RESTART_MARK)
        t0 = time.time()
        meta = {"params": self.p.as_dict(), "bed": self.bed.as_dict(), "time": O.time, "steps": steps_done(self.p), "k_next": self.k_next,
                "costs": self.costs, "health_checks_passed": self.escape_checks,
                "wall_used": self.wall_used + self.wall_now(), "settle_wall": self.settle_wall, "why": why, "on_restart_grid": on_grid,
                "segforce": segforce.__version__, "diagnostics": self.diag.state(), "path_moves": self.path_moves, "machine": self.machine(),
                **({"gap_stage": self.gap_state} if self.gap_state is not None else {})}
        try:
            sampler = self.sampler.state() if self.sampler is not None else {}
            series = self.series.state() if self.series is not None else {}  # none before shear onset (the gap stage)
            where = self.store.write(lambda path: O.tmpToFile(RESTART_MARK, path), dict(lid=np.array(self.lid), **sampler, **series),
                                     results.clean(meta))
        except OSError as e:
            raise RunFailed("checkpoint at t = %.4f s could not be written (%s); the last good checkpoint in %s is kept: free some "
                            "space (or fix the directory) and continue with --resume %s" % (O.time, e, self.out, self.out))
        self.costs["checkpoints"] += time.time() - t0
        when = "%.4f s into the gap stage" % (O.time - self.gap_state["t0"]) if self.gap_state is not None else "t = %.4f s" % O.time
        self.log("checkpoint (%s) at %s: %s" % (why, when, where))

    # ---- the loop ----
    def wall_now(self):
        return time.time() - self.t_start

    def lid_height(self):
        w = _engine("wallTop")
        if w is not None and w.pressure > 0:
            return w.z
        if self.p.spec.top == "lid" and self.bed.top_clump >= 0:  # rough lid: H at onset plus how far it moved since
            return self.bed.H + O.bodies[self.bed.top_clump].state.pos[2] - self.bed.top_clump_z0
        return None

    def check_health(self):
        """No NaN, no runaway speed, nothing out of the domain: a run that breaks stops with a message."""
        p, b = self.p, self.bed
        pos, vel, _ = offload.bed_state(b.ids)
        if not (np.isfinite(pos).all() and np.isfinite(vel).all()):
            raise RunFailed("non-finite positions or velocities at t = %.5f s" % O.time)
        vmax = np.sqrt((vel ** 2).sum(axis=1)).max()
        bound = 50 * max(p.U, math.sqrt(G0 * p.height), 1.0)
        if vmax > bound:
            raise RunFailed("a sphere moves at %.3g m/s > %.3g m/s at t = %.5f s: the run is unstable" % (vmax, bound, O.time))
        floor, ceiling = flows.escape_bounds(p, b.H, O.cell.size[2], self.lid_height(), scene.WALL_LAYER)
        out = (pos[:, 2] < floor) | (pos[:, 2] > ceiling)
        if out.any():
            i = int(np.argmax(out))
            raise RunFailed("sphere #%d escaped the domain (z = %.4g m, allowed %.4g to %.4g m) at t = %.5f s" % (b.ids[i], pos[i, 2], floor, ceiling, O.time))
        self.escape_checks += 1

    def on_signal(self, sig):
        """Signal handler: the first signal asks for a checkpoint at the next restart point, a second one for one now."""
        self.stop_signal, self.stop_signal_count = sig, self.stop_signal_count + 1
        name = signal.Signals(sig).name
        if self.phase == "settling":
            if self.stop_signal_count > 1:
                raise KeyboardInterrupt  # nothing to checkpoint yet: stop now
            self.log("%s during settling: the run stops once the bed has settled and its first checkpoint is written; "
                     "send it again to stop at once (nothing can be resumed then)" % name)
        elif self.phase == "gap stage" and self.stop_signal_count == 1:
            self.log("%s in the gap stage: checkpointing at its next restart point (every %g s simulated); send it again to "
                     "checkpoint at its next lid record, off the restart grid" % (name, self.p.restart_interval))
        elif self.phase == "gap stage":
            self.log("%s again: checkpointing at the gap stage's next lid record, off the restart grid" % name)
        elif self.stop_signal_count == 1:
            self.log("%s at t = %.4f s: checkpointing at the next restart point (every %g s simulated); send it again to "
                     "checkpoint at once, off the restart grid" % (name, O.time, self.p.restart_interval))
        else:
            self.log("%s again: checkpointing at once, off the restart grid" % name)

    def loop(self):
        p = self.p
        dt = p.time_step
        n_particles = len(self.bed.ids)
        sample_time = lambda k: p.avg_start + k * p.sample
        restart_time = lambda m: m * p.restart_interval
        m_next = int(math.floor(O.time / p.restart_interval + 0.5)) + 1  # the run starts or resumes on a restart point
        loop_start = last_progress = last_ckpt = time.time()
        steps_at_start = steps_done(p)
        chunk = max(20, int(expected_rate(p, n_particles, O.numThreads) * p.progress_every / n_particles))
        stop_at = restart_time(math.ceil(p.stop_at / p.restart_interval - 1e-9)) if math.isfinite(p.stop_at) else math.inf
        if self.stop_signal:  # a signal while the bed settled: its checkpoint is written
            return "interrupted"
        self.series.poll(O.time, dt, self.flow_means)  # the record at t = 0 (a resumed run has it already)
        while O.time < p.duration - 0.5 * dt:
            targets = [p.duration, restart_time(m_next)]
            if sample_time(self.k_next) <= p.avg_end + 0.5 * dt:
                targets.append(sample_time(self.k_next))
            targets.append(p.avg_start)
            targets.append(self.series.next_time)
            # those not reached yet: an event is met at its nearest step (halfway between two: the later one)
            targets = [x for x in targets if x >= O.time + 0.5 * dt]
            # to the step nearest the next event, where LayerRestoringForce (and the sampler) act on it: a stop there, or
            # a progress chunk that happens to end there, gives the same run (both paths: YADE's, and the resident
            # offload whose blocks of sub-steps may be cut anywhere between events; tests/flows/test_offload.py)
            n = max(1, min(chunk, int(math.floor((min(targets) - O.time) / dt + 0.5))))
            offload.run_steps(n)
            wall_top = _engine("wallTop")
            if wall_top is not None and -0.5 * dt < O.time - p.avg_start <= 0.5 * dt:
                wall_top.resetAverage()  # the lid's mean force over the averaging window
            with self.timed("steady_record"):
                self.series.poll(O.time, dt, self.flow_means)
            if sample_time(self.k_next) <= p.avg_end + 0.5 * dt and O.time > sample_time(self.k_next) - 0.5 * dt:
                with self.timed("health_checks"):
                    self.check_health()
                test_hook("sample")
                with self.timed("sampling"):
                    self._sampler().sample()
                    self.diag.measure(self.bed)
                h = self.lid_height()
                if h is not None:
                    self.lid.append(h)
                self.k_next += 1
            now = time.time()
            if now - last_progress >= p.progress_every:
                with self.timed("health_checks"):
                    self.check_health()
                rate = (steps_done(p) - steps_at_start) / (now - loop_start)
                eta = (p.duration - O.time) / dt / max(rate, 1e-9)
                self.log("t = %.4f / %.4f s (%4.1f %%)  %6.0f steps/s  %.2f M particle-steps/s  ETA %s"
                         % (O.time, p.duration, 100 * O.time / p.duration, rate, rate * n_particles / 1e6, _hms(eta)))
                chunk = max(20, int(rate * p.progress_every))
                last_progress = now
            if O.time > restart_time(m_next) - 0.5 * dt:
                m_next += 1
                with self.timed("restart_points"):
                    self.restart_point()
                done = O.time > stop_at - 0.5 * dt
                # decided after the restart point: a signal that came during it is answered here
                why = "stop_at" if done else self.due_checkpoint(now - last_ckpt)
                if why:
                    self.save_checkpoint(why)
                    last_ckpt = time.time()
                if done:
                    return "stopped"
                if self.stop_signal:
                    if not why:  # the signal came after the decision above: this restart point still gets its checkpoint
                        self.save_checkpoint("signal %d" % self.stop_signal)
                    return "interrupted"
            elif self.stop_signal_count > 1:  # a second signal: stop now, off the restart grid
                self.save_checkpoint("signal %d, off the restart grid: a resumed run is valid but not bit-identical" % self.stop_signal,
                                     on_grid=False)
                return "interrupted"
        self.check_health()
        return "finished"

    def cost_split(self):
        """Where the wall time went [s]: settling, the driver's own work (sampling, health checks, the steady-state
        record, restart points, checkpoints), and the stepping itself; with the offload, its phases (kernels: the
        neighbour check, list rebuilds, contacts, integration and the fields, the copies; host: gathering the state
        from YADE and writing it back), over this session's steps after settling (a resumed run: this leg's))."""
        wall = self.wall_used + self.wall_now()
        out = {"wall_s": wall, "settling_s": self.settle_wall, **{k + "_s": v for k, v in self.costs.items()}}
        out["stepping_s"] = wall - self.settle_wall - sum(self.costs.values())
        off = offload.engine()
        t = off.timings() if off is not None else {}
        if "steps" in t:  # this session's phases (a resumed run's earlier sessions are not in them)
            kernels = ("check", "rebuild", "contacts", "integrate", "upload", "download")
            out["offload_this_session"] = {"kernels_s": sum(t[k] for k in kernels), "host_s": sum(t[k] for k in ("gather", "scatter", "writeBack", "setUp")),
                                           **{k + "_s": t[k] for k in kernels + ("gather", "scatter", "writeBack")},
                                           "steps": t["steps"], "rebuilds": t["rebuilds"], "backend": off.backend}
        return out

    def machine(self):
        """This leg's machine (segforce.results.machine), found once."""
        if self._machine is None:
            self._machine = results.machine(O.numThreads, offload.available()[1] if self.p.offload == "cuda" else None)
        return self._machine

    # ---- results ----
    def finish(self):
        p = self.p
        sampler = self._sampler()
        forces, series = _engine(LAYERS).profile(), _engine(LAYERS).series()
        shape = (len(series["F_l"]), len(series["t"]))  # per layer, per sample: kept for re-analysis (segforce.stats)
        np.savez_compressed(os.path.join(self.out, "series.npz"), t=np.array(series["t"]), F_l=np.array(series["F_l"], float).reshape(shape),
                            F_s=np.array(series["F_s"], float).reshape(shape))
        w = _engine("wallTop")
        area = O.cell.hSize[0, 0] * O.cell.hSize[1, 1]
        lid_pressure = w.meanForce() / area / w.pressure if w is not None and w.pressure > 0 else None
        import yade.config
        steady_state = self.series.analyse(p.steady_window_s, p.avg_start)
        self.log(steady.describe(steady_state))
        run_info = {"versions": {"segforce": segforce.__version__, "yade": yade.config.version, "python": sys.version.split()[0]},
                    "steps": steps_done(p), "wall_time_s": self.wall_used + self.wall_now(), "settling_wall_time_s": self.settle_wall,
                    "engines": [e.__class__.__name__ for e in O.engines], "health_checks_passed": self.escape_checks,
                    "diagnostics": self.diag.summary(p.d_s), "steady": steady_state, "cost": self.cost_split(),
                    # the last leg's machine (a moved run's earlier legs: path_moves)
                    "machine": self.machine(), "path_moves": self.path_moves}
        summary, rows = results.summary(p, self.bed, sampler.result(), forces, run_info, self.lid, lid_pressure, series=series)
        why = results.write_run(self.out, summary, rows)
        if why:
            self.log(why)
        inner = summary["interior"]
        se = lambda sp: ("" if inner.get("F_%s_se_own" % sp, True) or inner.get("F_%s_se" % sp) is None else "~") + _f(inner.get("F_%s_se" % sp))
        self.log("interior layers (%d): DEM F_l = %s +- %s, F_s = %s +- %s (standard errors; ~: the series is too short for its own, "
                 "std sqrt(tau/n) instead); model F_l = %s, F_s = %s; cos(theta) = %g"
                 % (inner.get("layers", 0), _f(inner.get("F_l")), se("l"), _f(inner.get("F_s")), se("s"),
                    _f(inner.get("model_F_l")), _f(inner.get("model_F_s")), summary["cos_theta"]))
        if summary["unreliable_layers"]:
            self.log("unreliable layers (summary.json's unreliable_layers says why): %s" % ", ".join(str(u["layer"]) for u in summary["unreliable_layers"]))
        self.log("results in %s (summary.json, profiles.csv%s)" % (self.out, "" if why else ", forces.png"))
        return summary


_PATH_NAMES = {"cpu": "the CPU cores", "cuda": "the GPU"}


def steps_done(p):
    """Time steps since shear onset (O.iter counts YADE iterations, which are blocks of steps in resident mode)."""
    return int(round(O.time / p.time_step))


def _hms(s):
    s = int(max(0, s))
    return "%d:%02d:%02d" % (s // 3600, s // 60 % 60, s % 60)


def _f(x):
    return "n/a" if x is None else "%.3f" % x


def batch_argv():
    """Options from the parameter table of yade-batch (YADE_BATCH=table:line): columns are option names (R, c_l,
    avg_end, ...), '*' keeps the default, 'description' and '!'-columns are not options; each job writes to
    results/batch/<description> unless the table has an 'out' column."""
    spec = os.environ.get("YADE_BATCH")
    if not spec:
        return []
    from yade.utils import TableParamReader
    table, line = spec.rsplit(":", 1)
    row = TableParamReader(table).paramDict()[int(line)]
    argv = []
    for col, val in row.items():
        if col == "description" or col.startswith("!") or val == "*":
            continue
        if col == "gpu":
            argv += ["--gpu"] if val.lower() in ("1", "true", "yes") else []
        elif col == "offload" and val.lower() in ("", "none", "no"):
            continue
        else:
            argv += ["--" + col.replace("_", "-"), val]
    if "--resume" in argv:  # a job that continues its run takes the checkpoint's parameters: its path alone beside it
        keep = lambda opt, n: argv[argv.index(opt):argv.index(opt) + n] if opt in argv else []
        return keep("--resume", 2) + keep("--offload", 2) + keep("--gpu", 1)
    if "--out" not in argv:
        argv += ["--out", os.path.join("results", "batch", row["description"])]
    return argv


def main(flow, argv=None):
    argv = (sys.argv[1:] if argv is None else argv) + batch_argv()
    try:
        p, resume = flows.make_params(flow, argv)
    except ParameterError as e:
        print("scripts/%s.py: error: %s" % (flow, e), file=sys.stderr)
        sys.exit(EXIT_BAD_PARAMS)
    segforce.require_plugin()
    out = os.path.abspath(resume or _out_dir(p))
    try:
        path = p.offload
        if resume:
            meta_p = CheckpointStore(out).current()[1]["params"]  # refuse a missing or damaged checkpoint before YADE loads anything
            n = flows.Params.from_dict(meta_p).estimate_particles()
            if p.offload and not meta_p.get("offload"):
                raise ParameterError("--offload %s: the run in %s steps with YADE's engines, whose steps differ from the offload's in "
                                     "rounding; it cannot move to the offload mid-run (start a new run with --offload %s)" % (p.offload, out, p.offload))
            path = p.offload or meta_p.get("offload")  # a run on the GPU resumes there unless moved
        else:
            n = p.estimate_particles()
        if path == "cuda":  # refuse before anything is built
            try:
                ok, why = offload.available()
            except ImportError as e:
                ok, why = False, "this build has no GPU support (%s)" % e
            if not ok:
                raise ParameterError("--gpu refused: %s (--offload cpu runs the same step on the CPU cores%s)"
                                     % (why, "; beside --resume it moves the run there" if resume else ""))
        check_writable(out, CHECKPOINT_BYTES_PER_SPHERE * n + RESULTS_BYTES)
        lock = _lock(out)  # noqa: F841 (held until the process ends)
    except (CheckpointError, OSError, RunFailed, ParameterError) as e:
        print("scripts/%s.py: error: %s" % (flow, e), file=sys.stderr)
        sys.exit(EXIT_BAD_PARAMS)
    log = Log(os.path.join(out, "log.txt"))
    if resume:
        run = Run.resume(out, log, path=p.offload or None)
    else:
        cost = n * p.duration / p.time_step / expected_rate(p, n, O.numThreads)
        where = "on the GPU" if p.offload == "cuda" else "on %d thread(s)" % O.numThreads
        log("flow (%s) %s, %s size: about %d spheres, %.3g s simulated in %d steps of %.3g s; estimated %s %s"
            % (p.spec.id, p.spec.title, p.size, n, p.duration, int(p.duration / p.time_step), p.time_step, _hms(cost), where))
        for c in p.changes:
            log("  against the paper: " + c)
        run = Run(p, out, log)
    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, lambda sig, frame: run.on_signal(sig))
    try:
        if not resume or run.gap_state is not None:
            run.build()
        status = run.loop()
    except scene.GapStageInterrupted:
        log("interrupted in the gap stage, at %.4f s of it; continue with: --resume %s" % (O.time - run.gap_state["t0"], out))
        sys.exit(EXIT_INTERRUPTED)
    except KeyboardInterrupt:
        log("stopped during settling, before the first checkpoint: nothing to resume; start the run again")
        sys.exit(EXIT_INTERRUPTED)
    except (RunFailed, RuntimeError) as e:
        log("FAILED: %s" % e)
        try:
            results.write_json(os.path.join(out, "summary.json"), {"status": "failed", "error": str(e), "params": run.p.as_dict(), "time": O.time})
        except OSError:
            pass  # the disk that failed the checkpoint may fail this too: the log has the reason
        sys.exit(EXIT_FAILED)
    if status != "finished":
        log("%s at t = %.4f s; continue with: --resume %s" % (status, O.time, out))
        sys.exit(0 if status == "stopped" else EXIT_INTERRUPTED)
    return run.finish()
