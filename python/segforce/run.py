"""The run driver of the flow scripts: parameters, build, a loop with sampling, progress, health checks and
checkpoints, then results. scripts/<flow>.py is `from segforce.run import main; main("<flow>")`.

A run writes into its output directory:
    summary.json, profiles.csv, forces.png/.pdf   the results (at the end)
    checkpoint.bin.gz, checkpoint.npz, checkpoint.json   the state to resume from (periodically, on SIGINT/SIGTERM,
                                                        after settling); `--resume DIR` continues bit-identically
    log.txt                                       what the console showed
Must run inside YADE (build/yade-segforce).
"""
import json
import math
import os
import signal
import sys
import time

import numpy as np

import segforce
from segforce import flows, results, scene
from segforce.flows import G0, ParameterError
from segforce.sampler import ProfileSampler

O = scene.O
EXIT_BAD_PARAMS, EXIT_FAILED, EXIT_INTERRUPTED = 2, 3, 130
# first cost estimate: a developed ~4k-sphere bed on one thread of a 2-core VM (measured 0.5-0.65 M); refined while running
PARTICLE_STEPS_PER_S_PER_THREAD = 0.6e6


class RunFailed(RuntimeError):
    pass


class Log:
    def __init__(self, path):
        self.f = open(path, "a")

    def __call__(self, msg):
        line = "[segforce %s] %s" % (time.strftime("%H:%M:%S"), msg)
        print(line, flush=True)
        self.f.write(line + "\n")
        self.f.flush()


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


class Run:
    def __init__(self, p, out, log):
        self.p, self.out, self.log = p, out, log
        self.stop_signal = None
        self.stop_signal_count = 0
        self.wall_used = 0.0  # wall seconds of simulation in earlier sessions of this run (resumes)
        self.lid = []         # lid height at each sample (lid flows)
        self.k_next = 0       # index of the next sample on the grid avg_start + k sample
        self.escape_checks = 0
        self.t_start = time.time()  # this session's wall clock, settling included
        self.settle_wall = 0.0
    # ---- building or resuming ----
    def build(self):
        p = self.p
        self.bed = scene.build(p, log=self.log)
        self.settle_wall = time.time() - self.t_start
        self.sampler = self._new_sampler()
        self.restart_point("settled")  # t = 0: the first restart point

    def _new_sampler(self):
        walls = [w for w in ("wallBottom", "wallTop") if _engine(w) is not None]
        n_layers = int(math.ceil(self.bed.H / (2.5 * self.p.d_l) - 1e-9))
        return ProfileSampler(self.bed.ids, self.bed.large, 0.0, 2.5 * self.p.d_l, n_layers, walls)

    def bed_info(self):
        b = self.bed
        return {"ids": list(map(int, b.ids)), "large": [bool(x) for x in b.large], "H": b.H, "gap": b.gap,
                "bottom_clump": b.bottom_clump, "top_clump": b.top_clump, "top_clump_z0": getattr(b, "top_clump_z0", None)}

    def save_checkpoint(self, why):
        tmp = os.path.join(self.out, "checkpoint.tmp.bin.gz")
        O.save(tmp)
        np.savez(os.path.join(self.out, "checkpoint.tmp.npz"), lid=np.array(self.lid), **self.sampler.state())
        os.replace(tmp, os.path.join(self.out, "checkpoint.bin.gz"))
        os.replace(os.path.join(self.out, "checkpoint.tmp.npz"), os.path.join(self.out, "checkpoint.npz"))
        results.write_json(os.path.join(self.out, "checkpoint.json"),
                           {"params": self.p.as_dict(), "bed": self.bed_info(), "time": O.time, "iter": O.iter, "k_next": self.k_next,
                            "wall_used": self.wall_used + self.wall_now(), "settle_wall": self.settle_wall, "why": why,
                            "segforce": segforce.__version__})
        self.log("checkpoint (%s) at t = %.4f s in %s" % (why, O.time, self.out))

    @classmethod
    def resume(cls, out, log):
        with open(os.path.join(out, "checkpoint.json")) as f:
            ck = json.load(f)
        d = dict(ck["params"])
        d["changes"] = tuple(d.get("changes", ()))
        d = {k: (float("nan") if v is None and isinstance(getattr(flows.Params, k, 0.0), float) else v) for k, v in d.items()}
        d["stop_at"] = float("nan")  # a stop is one-shot: the resumed run goes on to the end
        p = flows.Params(**d)
        flows.validate(p)
        run = cls(p, out, log)
        O.load(os.path.join(out, "checkpoint.bin.gz"))
        b = ck["bed"]
        run.bed = scene.Bed(ids=b["ids"], large=np.array(b["large"]), H=b["H"], gap=b["gap"] if b["gap"] is not None else float("nan"),
                            bottom_clump=b["bottom_clump"], top_clump=b["top_clump"], top_clump_z0=b["top_clump_z0"])
        run.sampler = run._new_sampler()
        st = np.load(os.path.join(out, "checkpoint.npz"))
        run.sampler.restore(st)
        run.lid = list(st["lid"])
        run.wall_used = ck["wall_used"]
        run.settle_wall = ck.get("settle_wall", 0.0)
        run.k_next = ck["k_next"]
        log("resumed %s at t = %.4f s (step %d) from %s (%s)" % (p.flow, O.time, O.iter, out, ck["why"]))
        return run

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
        pos = np.array([tuple(O.bodies[i].state.pos) for i in b.ids])
        vel = np.array([tuple(O.bodies[i].state.vel) for i in b.ids])
        if not (np.isfinite(pos).all() and np.isfinite(vel).all()):
            raise RunFailed("non-finite positions or velocities at t = %.5f s" % O.time)
        vmax = np.sqrt((vel ** 2).sum(axis=1)).max()
        bound = 50 * max(p.U, math.sqrt(G0 * p.height), 1.0)
        if vmax > bound:
            raise RunFailed("a sphere moves at %.3g m/s > %.3g m/s at t = %.5f s: the run is unstable" % (vmax, bound, O.time))
        floor = -scene.WALL_LAYER * p.d_l if p.spec.walls == "rough" else -p.d_l
        ceiling = (3 if p.spec.top == "free" else 1) * b.H + 2 * scene.WALL_LAYER * p.d_l + p.d_l
        lid = self.lid_height()
        if lid is not None:
            ceiling = lid + p.d_l
        out = (pos[:, 2] < floor) | (pos[:, 2] > ceiling)
        if out.any():
            i = int(np.argmax(out))
            raise RunFailed("sphere #%d escaped the domain (z = %.4g m, allowed %.4g to %.4g m) at t = %.5f s" % (b.ids[i], pos[i, 2], floor, ceiling, O.time))
        self.escape_checks += 1

    def restart_point(self, checkpoint_why=None):
        """Replace the scene by a copy of itself through YADE's own serialization, as a resume from a checkpoint does.
        YADE does not save all of its state (its collider rebuilds the interaction list after a load, so forces are
        summed in another order): a scene that went through O.save/O.load continues differently at the level of
        rounding. Doing it at the same simulated times in every run makes runs of the same parameters identical to
        the bit, whether or not they were interrupted and resumed there."""
        if checkpoint_why:
            self.save_checkpoint(checkpoint_why)
            O.load(os.path.join(self.out, "checkpoint.bin.gz"))
        else:
            O.saveTmp("segforce-restart")
            O.loadTmp("segforce-restart")

    def loop(self):
        p = self.p
        dt = O.dt
        n_particles = len(self.bed.ids)
        sample_time = lambda k: p.avg_start + k * p.sample
        restart_time = lambda m: m * p.restart_interval
        m_next = int(math.floor(O.time / p.restart_interval + 0.5)) + 1  # the run starts or resumes on a restart point
        loop_start = last_progress = last_ckpt = time.time()
        steps_at_start = O.iter
        chunk = max(20, int(PARTICLE_STEPS_PER_S_PER_THREAD * O.numThreads * p.progress_every / n_particles))
        stop_at = restart_time(math.ceil(p.stop_at / p.restart_interval - 1e-9)) if math.isfinite(p.stop_at) else math.inf
        while O.time < p.duration - 0.5 * dt:
            targets = [p.duration, restart_time(m_next)]
            if sample_time(self.k_next) <= p.avg_end + 0.5 * dt:
                targets.append(sample_time(self.k_next))
            if O.time < p.avg_start:
                targets.append(p.avg_start)
            n = max(1, min(chunk, int(math.ceil((min(targets) - O.time) / dt - 1e-9))))
            O.run(n, True)
            wall_top = _engine("wallTop")
            if wall_top is not None and abs(O.time - p.avg_start) < 0.5 * dt:
                wall_top.resetAverage()  # the lid's mean force over the averaging window
            if sample_time(self.k_next) <= p.avg_end + 0.5 * dt and O.time >= sample_time(self.k_next) - 0.5 * dt:
                self.check_health()
                self.sampler.sample()
                h = self.lid_height()
                if h is not None:
                    self.lid.append(h)
                self.k_next += 1
            now = time.time()
            if now - last_progress >= p.progress_every:
                self.check_health()
                rate = (O.iter - steps_at_start) / (now - loop_start)
                eta = (p.duration - O.time) / dt / max(rate, 1e-9)
                self.log("t = %.4f / %.4f s (%4.1f %%)  %6.0f steps/s  %.2f M particle-steps/s  ETA %s"
                         % (O.time, p.duration, 100 * O.time / p.duration, rate, rate * n_particles / 1e6, _hms(eta)))
                chunk = max(20, int(rate * p.progress_every))
                last_progress = now
            if self.stop_signal and self.stop_signal_count > 1:  # a second signal: stop now, off the restart grid
                self.save_checkpoint("signal %d, off the restart grid: a resumed run is valid but not bit-identical" % self.stop_signal)
                return "interrupted"
            if O.time >= restart_time(m_next) - 0.5 * dt:
                m_next += 1
                done = O.time >= stop_at - 0.5 * dt
                why = "stop_at" if done else "signal %d" % self.stop_signal if self.stop_signal else \
                    "periodic" if now - last_ckpt >= p.checkpoint_every else None
                self.restart_point(why)
                if why:
                    last_ckpt = time.time()
                if done:
                    return "stopped"
                if self.stop_signal:
                    return "interrupted"
        self.check_health()
        return "finished"

    # ---- results ----
    def finish(self):
        p = self.p
        wall = self.wall_used + self.wall_now()
        restoring = _engine("restoring")
        forces = restoring.profile()
        cos_theta = forces["cos_theta"]
        fields = self.sampler.result()
        rows = results.layer_table(p, self.bed.H, fields, forces, cos_theta)
        n = len(self.bed.ids)
        steps = O.iter
        import yade.config
        summary = {
            "flow": {"id": p.spec.id, "name": p.flow, "title": p.spec.title}, "params": p.as_dict(), "changes": list(p.changes),
            "versions": {"segforce": segforce.__version__, "yade": yade.config.version, "python": sys.version.split()[0]},
            "seed": p.seed, "particles": n, "steps": steps, "wall_time_s": wall, "settling_wall_time_s": self.settle_wall,
            "particle_steps_per_s": n * steps / (wall - self.settle_wall) if wall > self.settle_wall else None,
            "H": self.bed.H, "H_over_d_l": self.bed.H / p.d_l, "cos_theta": cos_theta, "samples": fields["samples"],
            "engines": [e.__class__.__name__ for e in O.engines],
            "lid": self.lid_summary(), "checks": {"health_checks_passed": self.escape_checks},
            "interior": results.interior_means(rows),
            "layers": [{c: rows[c][i] for c in results.COLUMNS} for i in range(len(rows["z"]))],
        }
        results.write_json(os.path.join(self.out, "summary.json"), summary)
        results.write_csv(os.path.join(self.out, "profiles.csv"), rows)
        results.plot(os.path.join(self.out, "forces.png"), rows, cos_theta,
                     "flow (%s) %s, R = %g, %s size, %d spheres, %g-%g s" % (p.spec.id, p.spec.title, p.R, p.size, n, p.avg_start, p.avg_end))
        inner = summary["interior"]
        self.log("interior layers (%d): DEM F_l = %s, F_s = %s; model F_l = %s, F_s = %s; cos(theta) = %g"
                 % (inner.get("layers", 0), _f(inner.get("F_l")), _f(inner.get("F_s")), _f(inner.get("model_F_l")), _f(inner.get("model_F_s")), cos_theta))
        self.log("results in %s (summary.json, profiles.csv, forces.png)" % self.out)
        return summary

    def lid_summary(self):
        if not self.lid:
            return None
        h = np.array(self.lid)
        out = {"mean_height": h.mean(), "std_height": h.std(), "relative_fluctuation": h.std() / h.mean(), "min_height": h.min(), "max_height": h.max()}
        w = _engine("wallTop")
        if w is not None and w.pressure > 0:
            area = O.cell.hSize[0, 0] * O.cell.hSize[1, 1]
            out["mean_pressure_over_P0"] = w.meanForce() / area / w.pressure
        return out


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
        else:
            argv += ["--" + col.replace("_", "-"), val]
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
    if p.gpu and p.gpu_device == "cuda":  # refuse before anything is built
        try:
            from segforce import gpu
            ok, why = gpu.available()
        except ImportError as e:
            ok, why = False, "this build has no GPU support (%s)" % e
        if not ok:
            print("scripts/%s.py: error: --gpu refused: %s" % (flow, why), file=sys.stderr)
            sys.exit(EXIT_BAD_PARAMS)
    out = resume or _out_dir(p)
    os.makedirs(out, exist_ok=True)
    log = Log(os.path.join(out, "log.txt"))
    if resume:
        run = Run.resume(out, log)
    else:
        n = p.estimate_particles()
        cost = n * p.duration / p.time_step / (PARTICLE_STEPS_PER_S_PER_THREAD * O.numThreads)
        log("flow (%s) %s, %s size: about %d spheres, %.3g s simulated in %d steps of %.3g s; estimated %s on %d thread(s)"
            % (p.spec.id, p.spec.title, p.size, n, p.duration, int(p.duration / p.time_step), p.time_step, _hms(cost), O.numThreads))
        for c in p.changes:
            log("  reduced box: " + c)
        run = Run(p, out, log)
    def handler(sig, frame):
        run.stop_signal, run.stop_signal_count = sig, run.stop_signal_count + 1
        if run.stop_signal_count == 1:
            print("[segforce] signal %d: checkpointing at the next restart point (t = multiple of %g s); signal again to stop at once"
                  % (sig, run.p.restart_interval), flush=True)
    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, handler)
    try:
        if not resume:
            run.build()
        status = run.loop()
    except (RunFailed, RuntimeError) as e:
        log("FAILED: %s" % e)
        results.write_json(os.path.join(out, "summary.json"), {"status": "failed", "error": str(e), "params": p.as_dict(), "time": O.time})
        sys.exit(EXIT_FAILED)
    if status != "finished":
        log("%s at t = %.4f s; continue with: --resume %s" % (status, O.time, out))
        sys.exit(0 if status == "stopped" else EXIT_INTERRUPTED)
    return run.finish()
