"""Scene builders for the paper's flows: composable pieces, each adding only what a flow calls for.

    material -> bed packing -> walls -> settling -> the flow's driving -> gap stage (fixed-gap flows: the gap at the
    paper's pressure) -> restoring force (shear onset of the measured run at t = 0)

Must run inside YADE (build/yade-segforce). Everything is SI; Params (segforce.flows) carries the numbers.
"""
import dataclasses
import math
import time
from dataclasses import dataclass
from typing import Optional

import numpy as np
from yade import pack, utils
from yade.minieigenHP import Matrix3, Vector3
from yade.wrapper import (Bo1_Sphere_Aabb, ForceEngine, ForceResetter, Ig2_Sphere_Sphere_ScGeom, InsertionSortCollider,
                          InteractionLoop, Ip2_ViscElMat_ViscElMat_ViscElPhys, Law2_ScGeom_ViscElPhys_Basic, NewtonIntegrator,
                          Omega, ViscElMat)
from yade.wrapper import LayerRestoringForce, SmoothWall, VelocityProfileStabilizer  # segforce's plugin

from segforce import offload
from segforce.constants import G0

O = Omega()
LARGE_MASK = 4  # groupMask bit of the large species (all bodies also carry bit 1, so that they interact)
WALL_LAYER = 2.5  # rough wall thickness [d_l]
CLOUD_STRETCH = 2.2  # the loose cloud the bed settles from is this many times taller than the bed


@dataclass
class Bed:
    """What a built scene knows of itself; the run driver keeps it with its checkpoints."""
    ids: list                      # body ids of the flowing spheres
    large: np.ndarray              # per sphere: True for the large species
    H: float = math.nan            # height of the flow at shear onset [m] (the gap, the lid's height, or the free surface's)
    gap: float = math.nan          # fixed-gap flows: the top wall's height [m]
    bottom_clump: int = -1         # rough walls: body id of the bottom wall's clump
    top_clump: int = -1            # rough lid or top wall: its clump's id
    top_clump_z0: Optional[float] = None  # rough lid: its clump's z at shear onset [m] (the lid's height is H + z - z0)
    gap_stage: Optional[dict] = None  # fixed-gap flows: what the gap stage did (scene.gap_stage)

    def as_dict(self):
        d = dataclasses.asdict(self)
        d["ids"], d["large"] = [int(i) for i in self.ids], [bool(x) for x in self.large]
        return d

    @classmethod
    def from_dict(cls, d):
        d = dict(d, large=np.array(d["large"], bool))
        return cls(**{k: (math.nan if v is None and k in ("H", "gap") else v) for k, v in d.items()})


def material(p):
    """The paper's linear spring-dashpot: ViscElMat's tc/en/et give kn, cn, ks = 2/7 kn (et = en);
    frictionAngle is in radians (its default 0.5 rad would be mu = 0.546, not 0.5)."""
    return O.materials.append(ViscElMat(tc=p.tc, en=p.en, et=p.en, frictionAngle=math.atan(p.mu), density=p.rho, label="particles"))


def periodic_cell(p, extent):
    """Periodic in x and y. YADE's cell is periodic in z too: make it twice as tall as everything in it."""
    O.periodic = True
    O.cell.hSize = Matrix3(p.length, 0, 0, 0, p.width, 0, 0, 0, 2 * extent)


def _cloud_slab(sp, p, z0, z1, cl, vol, rng):
    """Add to SpherePack sp the large then the small spheres of a slab holding solid volume vol at large fraction cl."""
    v_l = math.pi / 6 * p.d_l ** 3 * (1 + p.spread ** 2)  # mean volume of a uniform +-spread diameter: (1 + s^2) d^3
    v_s = math.pi / 6 * p.d_s ** 3 * (1 + p.spread ** 2)
    n_l, n_s = int(round(cl * vol / v_l)), int(round((1 - cl) * vol / v_s))
    lo, hi = (0, 0, z0), (p.length, p.width, z1)
    for n, d, kind in ((n_l, p.d_l, 1), (n_s, p.d_s, 0)):
        if n == 0:
            continue
        got = sp.makeCloud(lo, hi, rMean=d / 2, rRelFuzz=p.spread, num=n, seed=int(rng.integers(1 << 30)))
        if got < n:
            raise RuntimeError("could not place %d spheres of %g mm in the loose cloud (got %d): lower CLOUD_STRETCH's density" % (n, 1e3 * d, got))


def packing(p, phi_pack=None):
    """A loose cloud of the bed's spheres in 0 <= z <= CLOUD_STRETCH H holding phi_pack L W H of solid (default: the
    flow's fill, Params.fill), with the requested concentration profile (slab by slab, mapped from the final height).
    Returns a SpherePack; large spheres are those with r > r_cut."""
    phi_pack = p.fill if phi_pack is None else phi_pack
    rng = np.random.default_rng(p.seed)
    sp = pack.SpherePack()
    n_slabs = 1 if p.cl_profile == "uniform" else 10
    slab_vol = phi_pack * p.length * p.width * p.height / n_slabs
    for j in range(n_slabs):
        zeta = (j + 0.5) / n_slabs
        z0 = CLOUD_STRETCH * p.height * j / n_slabs
        z1 = CLOUD_STRETCH * p.height * (j + 1) / n_slabs
        _cloud_slab(sp, p, z0, z1, p.cl_at(zeta), slab_vol, rng)
    return sp


def add_bed(p, sp, mat):
    """Spheres of the SpherePack into the scene, large ones tagged with LARGE_MASK, in spatial order (slabs of d_l in z,
    then y, then x: the cloud settles mostly straight down, so neighbours in the bed get near ids, and the contact
    loops' memory traffic stays local). Returns (ids, is_large)."""
    r_cut = 0.5 * (p.d_l * (1 - p.spread) + p.d_s * (1 + p.spread)) / 2
    ids, large = [], []
    for c, r in sorted(sp, key=lambda cr: (math.floor(cr[0][2] / p.d_l), cr[0][1], cr[0][0])):
        b = utils.sphere(c, r, material=mat)
        is_large = r > r_cut
        b.mask = 1 | LARGE_MASK if is_large else 1
        ids.append(O.bodies.append(b))
        large.append(is_large)
    return ids, np.array(large)


def rough_wall(p, mat, z_inner, side, rng):
    """A rigid rough wall WALL_LAYER d_l thick of bonded large and small spheres (a clump), inner surface at
    z_inner, on the side -1 (below the bed) or +1 (above it). Two offset square layers of large spheres at its
    back keep small spheres from passing through; a random layer of both species makes its face rough.
    Returns the clump's id."""
    spheres = []
    nx, ny = max(1, int(p.length / p.d_l)), max(1, int(p.width / p.d_l))
    ax, ay = p.length / nx, p.width / ny
    r = p.d_l / 2
    back = z_inner + side * (WALL_LAYER * p.d_l - r)
    for k, z in enumerate((back, back - side * ax / math.sqrt(2))):  # body-centred stacking: no straight gaps
        off = 0.5 * k
        for i in range(nx):
            for j in range(ny):
                spheres.append(((i + 0.5 + off) * ax % p.length, (j + 0.5 + off) * ay % p.width, z, r))
    face = pack.SpherePack()
    # the random face reaches into the back layers (members of one clump may overlap) so that large spheres fit
    zlo, zhi = sorted((z_inner, back - side * ax / math.sqrt(2)))
    face_vol = 0.25 * p.length * p.width * (zhi - zlo)
    for d, share in ((p.d_l, 0.5), (p.d_s, 0.5)):
        n = int(share * face_vol / (math.pi / 6 * d ** 3))
        if n:
            face.makeCloud((0, 0, zlo), (p.length, p.width, zhi), rMean=d / 2, rRelFuzz=p.spread, num=n, seed=int(rng.integers(1 << 30)))
    spheres += [(c[0], c[1], c[2], rr) for c, rr in face]
    members = [utils.sphere((x, y, z), rr, material=mat) for x, y, z, rr in spheres]
    clump, _ = O.bodies.appendClumped(members)
    return clump


def settle(p, bed, gravity=(0.0, 0.0, -5 * G0), max_time=1.0, log=print):
    """Let the cloud fall onto the bottom wall under a strong gravity with numerical damping (settling only),
    until the spheres are nearly at rest. The engines of the flow are not there yet."""
    newton = [e for e in O.engines if isinstance(e, NewtonIntegrator)][0]
    newton.gravity, newton.damping = gravity, 0.3
    t0, step, t = time.time(), 1000, 0.0
    rest, shown = 2e-3 * math.sqrt(G0 * p.height), t0
    while t < max_time:
        offload.run_steps(step)
        t += step * p.time_step
        speed = mean_speed(bed.ids)
        if speed < rest and t > 0.02:
            break
        if time.time() - shown >= p.progress_every:  # a large bed settles for many minutes: say how far it is
            log("settling: t = %.3f s simulated (at most %g s), mean speed %.3g m/s (settled below %.3g m/s), %.0f s wall"
                % (t, max_time, speed, rest, time.time() - t0))
            shown = time.time()
    newton.damping = 0.0
    top = max(O.bodies[i].state.pos[2] + O.bodies[i].shape.radius for i in bed.ids)
    log("settled in %.3f s simulated (%.0f s wall); bed top at %.2f d_l (target H = %g d_l)" % (t, time.time() - t0, top / p.d_l, p.H))
    return top


def mean_speed(ids):
    """Mean speed [m/s] of the spheres ids (from the offload's bulk state where there is one: fast at any size)."""
    _, vel, _ = offload.bed_state(ids)
    return float(np.sqrt((vel ** 2).sum(axis=1)).mean())


def arrange_engines(p):
    """With the resident offload, put O.engines in the order it carries them and make it take the whole step
    (segforce.offload.make_resident): after every change of O.engines."""
    if p.resident:
        offload.make_resident(p.block_steps, p.time_step)


def contact_engines(p):
    """Collider and contact loop of the paper's linear spring-dashpot (YADE's own), or the offload that replaces them."""
    if p.offload:
        return offload.contact_engines(device=p.offload, tc=p.tc, en=p.en, mu=p.mu)
    return [InsertionSortCollider([Bo1_Sphere_Aabb()], label="collider"),
            InteractionLoop([Ig2_Sphere_Sphere_ScGeom()], [Ip2_ViscElMat_ViscElMat_ViscElPhys()], [Law2_ScGeom_ViscElPhys_Basic()], label="contacts")]


class GapStageInterrupted(Exception):
    """Raised by a gap stage's hook to stop the stage (and the run) after it has written a checkpoint of it."""


def build(p, log=print, gap_hook=None):
    """The scene of flow p.flow at shear onset (t = 0): returns a Bed. gap_hook: see gap_stage."""
    bed, top = _before_gap_stage(p, log)
    if p.spec.top == "fixed":
        top = gap_stage(p, bed, top, log, hook=gap_hook)
    return _onset(p, bed, top)


def continue_gap_stage(p, bed, state, log=print, hook=None):
    """A scene loaded from a checkpoint written during its gap stage (state: the stage's, from its hook), taken to
    shear onset as build would have: returns the Bed."""
    return _onset(p, bed, gap_stage(p, bed, None, log, hook=hook, state=state))


def _before_gap_stage(p, log):
    """The bed packed, settled, topped and driven: (Bed, height of its top [m])."""
    spec = p.spec
    O.reset()
    mat = material(p)
    wall_extent = WALL_LAYER * p.d_l if spec.walls == "rough" else 0.0
    periodic_cell(p, CLOUD_STRETCH * p.height + 4 * wall_extent + 4 * p.d_l)
    rng = np.random.default_rng(p.seed + 7919)
    sp = packing(p)
    ids, large = add_bed(p, sp, mat)  # makeCloud keeps whole spheres in its box: all above the bottom face z = 0
    bed = Bed(ids=ids, large=large, bottom_clump=-1, top_clump=-1, top_clump_z0=None)
    O.engines = [ForceResetter()] + contact_engines(p)
    if spec.walls == "smooth":
        O.engines += [SmoothWall(z=0, normal=1, tc=p.tc, en=p.en, label="wallBottom")]
    else:
        bed.bottom_clump = rough_wall(p, mat, 0.0, -1, rng)
        O.bodies[bed.bottom_clump].state.blockedDOFs = "xyzXYZ"
    O.engines += [NewtonIntegrator(gravity=(0, 0, -5 * G0), damping=0.3, label="newton")]
    O.dt = p.time_step
    arrange_engines(p)
    top = settle(p, bed, log=log)

    # the top of the flow. A fixed-gap flow's top wall starts as a lid under the pressure the paper reports for the
    # flow (its gap stage below finds the gap at which the sheared bed carries it); a lid flow's stays one.
    extra = []
    pressure = p.overburden if spec.top == "lid" else p.gap_pressure[0]
    if spec.top in ("lid", "fixed"):
        if spec.walls == "smooth":
            extra.append(SmoothWall(z=top, normal=-1, tc=p.tc, en=p.en, pressure=pressure, label="wallTop"))
        else:
            bed.top_clump = rough_wall(p, mat, top, +1, rng)
            wall = O.bodies[bed.top_clump]
            z_placed = wall.state.pos[2]
            wall.state.blockedDOFs = "xyXYZ"
            # P0 A on the lid; with gravity in z, its own weight is taken off: the bed feels P0
            lid = pressure * p.length * p.width + wall.state.mass * p.gravity[2]
            extra.append(ForceEngine(ids=[bed.top_clump], force=(0, 0, -lid), label="overburden"))
    O.engines = O.engines[:-1] + extra + O.engines[-1:]
    arrange_engines(p)
    # relax under the flow's gravity and overburden before the shear starts
    newton = O.engines[-1]
    newton.gravity, newton.damping = p.gravity, 0.3
    offload.run_steps(int(0.01 / p.time_step))
    newton.damping = 0.0
    if spec.top in ("lid", "fixed"):  # the gap the lid settled at
        if spec.walls == "smooth":
            top = _engine("wallTop").z
        else:
            bed.top_clump_z0 = O.bodies[bed.top_clump].state.pos[2]  # the rough lid's height is H + (z - z0)
            top += bed.top_clump_z0 - z_placed
    elif spec.top == "free":
        top = max(O.bodies[i].state.pos[2] + O.bodies[i].shape.radius for i in ids)

    # the flow's driving: the stabilizer of a controlled flow, the walls' motion of a wall-driven one (gravity is on)
    flow_engines = []
    if spec.controlled:
        kv_top, kv_bottom = p.gains
        stab = VelocityProfileStabilizer(profile=spec.velocity, U=p.U, H=top, zBottom=0.0, kvTop=kv_top, kvBottom=kv_bottom,
                                         label="stabilizer", **({"expU0": p.exp_u0} if spec.velocity == "exponential" else {}))
        flow_engines.append(stab)
        for i in ids:  # start from the imposed profile: the stabilizer then only holds it
            s = O.bodies[i].state
            s.vel = Vector3(stab.velocityAt(s.pos[2]), 0, 0)
    if spec.wall_velocity == "shear":
        O.bodies[bed.bottom_clump].state.vel = Vector3(-p.U, 0, 0)
        O.bodies[bed.top_clump].state.vel = Vector3(p.U, 0, 0)
    O.engines = O.engines[:-1] + flow_engines + O.engines[-1:]
    arrange_engines(p)
    return bed, top


def _onset(p, bed, top):
    """Shear onset of the measured run (t = 0): layers assigned now, re-assigned once at reassign_time."""
    if p.spec.top == "fixed":
        bed.gap = top
    layers = LayerRestoringForce(k=p.k, layerThickness=p.layer * p.d_l, zBottom=0.0, largeMask=LARGE_MASK, avgStart=p.avg_start,
                                 avgEnd=p.avg_end, samplePeriod=p.sample, label="restoring",
                                 **({} if math.isnan(p.reassign_time) else {"reassignTime": p.reassign_time}))
    O.engines = O.engines[:-1] + [layers] + O.engines[-1:]
    arrange_engines(p)
    O.resetTime()
    bed.H = top
    return bed


def _engine(label):
    return next((e for e in O.engines if e.label == label), None)


def _lid_height(p, bed, top0):
    """Height of the top wall [m]: a smooth lid's plane, or a rough one's inner face (top0 at its z0)."""
    if p.spec.walls == "smooth":
        return _engine("wallTop").z
    return top0 + O.bodies[bed.top_clump].state.pos[2] - bed.top_clump_z0


def gap_stage(p, bed, top, log=print, hook=None, state=None):
    """The gap of a fixed-gap flow (b, c, g), found at the paper's state: the top wall is a lid under the pressure the
    paper reports for the flow (Params.gap_pressure) while the flow is driven as in the run (stabilizer, or gravity),
    until the bed has dilated: until the last two consecutive windows of gap_stage_window are each steady by
    segforce.steady's drift test (height tolerance) with their fluctuation about their line within it too, and the
    mean heights of the four half-windows they span all lie within it of their overall mean, or until gap_stage_max
    (a warning). The wall is then fixed at the lid's mean height over the last window. Two windows and their quarters, not one window's line: the bed
    overshoots as it dilates, and a line through a hump or a trough looks flat (measured at smoke size: flow b rose to
    13.29 d_l at 0.04 s and came back to 12.85 d_l by 0.08 s; flow g compacted by 3 % and rose back 1 % within one
    window). Restoring forces keep the species mixed meanwhile, as from shear onset in the paper. Records what it did
    in bed.gap_stage; returns the gap [m].

    A stage of minutes to hours (the paper's box) is checkpointed like the run: hook(bed, state, restart), if given,
    is called at the stage's start and after each lid height recorded, with the stage's state (plain numbers: what
    continue_gap_stage needs) and restart True on the stage's restart points (its start, then the first record at or
    after each p.restart_interval of it); the run driver passes the scene through its restart point there, writes a
    checkpoint when one is due, and raises GapStageInterrupted to stop. state: a stage checkpointed mid-way, continued
    (its restoring force and free lid are in the loaded scene)."""
    from segforce import steady
    P0, how = p.gap_pressure
    window, longest = p.gap_stage_window, p.gap_stage_max
    period = window / (2 * steady.MIN_WINDOW_POINTS)  # lid heights cost nothing: a window holds 40 of them
    rho_phi_g_H = p.rho * p.phi * G0 * p.height
    if state is None:
        keep = LayerRestoringForce(k=p.k, layerThickness=p.layer * p.d_l, zBottom=0.0, largeMask=LARGE_MASK, avgStart=1e30,
                                   avgEnd=float("inf"), label="restoringGapStage")  # forces only, never samples
        O.engines = O.engines[:-1] + [keep] + O.engines[-1:]
        arrange_engines(p)
        log("gap stage: top wall free in z under P0 = %.4g Pa (%s) with the flow driven, until the lid height is steady over "
            "2 windows of %.3g s (at most %.3g s)" % (P0, how, window, longest))
        state = {"t0": O.time, "top0": top, "wall_s": 0.0, "restart_next": 1, "t": [], "lid_height": []}
        if hook is not None:
            hook(bed, state, True)
    else:
        log("gap stage continued at t = %.3f s of it (at most %.3g s)" % (O.time - state["t0"], longest))
    t0, top0, ts, hs = state["t0"], state["top0"], state["t"], state["lid_height"]
    wall0 = time.time() - state["wall_s"]
    steps = max(1, int(round(period / p.time_step)))
    converged = False
    last_progress = time.time()
    while O.time - t0 < longest - 0.5 * p.time_step:
        offload.run_steps(steps)
        ts.append(O.time - t0)
        hs.append(_lid_height(p, bed, top0))
        if time.time() - last_progress >= p.progress_every:  # a stage of minutes at reduced size: say where it is
            last_progress = time.time()
            log("gap stage: t = %.3f s (at most %.3g s), lid at %.3f d_l (settled top %.3f d_l), %.0f s wall"
                % (ts[-1], longest, hs[-1] / p.d_l, top0 / p.d_l, last_progress - wall0))
        stab = _engine("stabilizer")  # looked up each time: a restart point on YADE's path reloads the engines
        if stab is not None:
            stab.H = hs[-1]  # the imposed profile spans the gap as it opens
        if ts[-1] >= 2 * window:
            t_arr, h_arr = np.array(ts), np.array(hs)
            last = t_arr >= ts[-1] - window - 1e-12
            before = (t_arr >= ts[-1] - 2 * window - 1e-12) & ~last
            tol = steady.RTOL["height"] * float(np.mean(h_arr[last]))
            span = last | before
            quarters = np.minimum(((t_arr[span] - (ts[-1] - 2 * window)) / (0.5 * window)).astype(int), 3)
            flat = all(abs(h_arr[span][quarters == q].mean() - h_arr[span].mean()) <= tol for q in range(4) if (quarters == q).any())
            windows = [w for w in (before, last) if w.sum() >= steady.MIN_POINTS]
            if len(windows) == 2 and flat and all(steady.is_steady(t_arr[w], h_arr[w], tol, max_fluctuation=tol) for w in windows):
                converged = True
                break
        if hook is not None:
            restart = False
            while ts[-1] > state["restart_next"] * p.restart_interval - 0.5 * p.time_step:  # past the next grid time
                state["restart_next"], restart = state["restart_next"] + 1, True
            state["wall_s"] = time.time() - wall0
            hook(bed, state, restart)
    t_arr, h_arr = np.array(ts), np.array(hs)
    # the last window: wholly past the transient once the stage converged (the one before it may hold its tail)
    used = t_arr >= ts[-1] - window - 1e-12
    gap = float(np.mean(h_arr[used]))
    # fix the wall at that height (it moves by its fluctuation about the mean, a small fraction of d_l)
    if p.spec.walls == "smooth":
        w = _engine("wallTop")
        w.pressure, w.vz, w.z = 0.0, 0.0, gap
    else:
        wall = O.bodies[bed.top_clump]
        wall.state.pos = wall.state.pos + Vector3(0, 0, gap - _lid_height(p, bed, top0))
        wall.state.vel = Vector3(wall.state.vel[0], 0, 0)
        wall.state.blockedDOFs = "xyzXYZ"
        O.engines = [e for e in O.engines if e.label != "overburden"]
    stab = _engine("stabilizer")
    if stab is not None:
        stab.H = gap
    O.engines = [e for e in O.engines if e.label != "restoringGapStage"]
    arrange_engines(p)
    bed.gap_stage = {"target_P0_Pa": P0, "target_P0_over_rho_phi_g0_H": P0 / rho_phi_g_H, "how": how, "window_s": window,
                     "max_s": longest, "criterion": "the lid height over each of the last 2 windows steady (%s) with its fluctuation "
                     "within the tolerance, the means of their 4 half-windows within it of their mean" % steady.CRITERION, "converged": converged, "duration_s": ts[-1], "wall_time_s": time.time() - wall0, "settled_top": top0,
                     "gap": gap, "averaged_from_s": float(t_arr[used][0]), "dilation": gap / top0 - 1,
                     "lid_std": float(np.std(h_arr[used])), "t": ts, "lid_height": hs}
    log("gap stage %s after %.3g s simulated (%.0f s wall): gap fixed at %.3f d_l, the lid's mean over %.3g-%.3g s "
        "(std %.3f d_l; settled top %.3f d_l, dilation %+.2f %%)"
        % ("ended, lid steady," if converged else "NOT converged: stopped at gap_max", ts[-1], time.time() - wall0,
           gap / p.d_l, t_arr[used][0], ts[-1], np.std(h_arr[used]) / p.d_l, top0 / p.d_l, 100 * (gap / top0 - 1)))
    if not converged:
        log("WARNING: the lid was still drifting when the gap stage reached gap_max = %g s; the gap is its mean over the "
            "last %.3g s (raise --gap-max)" % (longest, window))
    return gap
