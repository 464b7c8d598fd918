"""The contact offload (OffloadEngine, src/offload/README.md) for scene builders and flow scripts.

Must run inside YADE started by build/yade-segforce (or tools/yade-bundle/yade-segforce-bundle).

    ok, why = available()            # CUDA build and device here? (False, reason) if not
    O.engines = [ForceResetter()] + contact_engines(tc=..., en=..., mu=...) + [...force engines..., NewtonIntegrator()]
    make_resident(substeps=K)        # optional: the offload takes the whole step, K steps of O.dt per YADE iteration
    run_steps(n)                     # n time steps, in YADE iterations of K steps (resident) or one (otherwise)

Resident mode carries LayerRestoringForce, SmoothWall, VelocityProfileStabilizer, ForceEngine, rough walls (clumps)
and NewtonIntegrator's gravity and damping, and refuses any other engine by name.
"""
import math

import numpy as np

__all__ = ["available", "contact_engines", "make_resident", "run_steps", "engine", "sphere_state", "bed_state", "stress_profile_contact",
           "load_bed", "CARRIED_BEFORE", "CARRIED_AFTER"]

# Engines resident mode carries: before the offload in O.engines (it samples between iterations), and after it.
CARRIED_BEFORE = ("LayerRestoringForce",)
CARRIED_AFTER = ("SmoothWall", "VelocityProfileStabilizer", "ForceEngine")


def load_bed(path):
    """A bed as src/offload/bench/offload_bench.cpp's writeBed stores it (little-endian: int64 n, then doubles: the
    periodic box L[3], then x, y, z, radius and kind (0 free, 1 bottom wall, 2 top wall) of n spheres, each a block).
    Returns (L, x, y, z, r, kind) as arrays [m]; plain numpy, no YADE needed."""
    with open(path, "rb") as f:
        head, body = f.read(8), f.read()
    if len(head) < 8 or len(body) % 8:
        raise ValueError("%s: %d bytes, not an 8-byte count followed by doubles (not a bed of offload_bench?)" % (path, len(head) + len(body)))
    n = int(np.frombuffer(head, dtype="<i8")[0])
    d = np.frombuffer(body, dtype="<f8")
    if n < 0 or d.size != 3 + 5 * n:
        raise ValueError("%s: %d doubles for %d spheres, expected %d (not a bed of offload_bench?)" % (path, d.size, n, 3 + 5 * n))
    L = d[:3]
    x, y, z, r, kind = (d[3 + k * n: 3 + (k + 1) * n] for k in range(5))
    return L, x, y, z, r, kind.astype(int)


def _omega(O=None):
    if O is None:
        from yade.wrapper import Omega
        O = Omega()
    return O


def _engine_class():
    import yade.wrapper
    cls = getattr(yade.wrapper, "OffloadEngine", None)
    if cls is None:
        from segforce import plugin_report
        raise ImportError(plugin_report() or "OffloadEngine is not registered in this YADE session")
    return cls


def available():
    """(True, device description) when OffloadEngine(device='cuda') can run here, else (False, reason): no
    segforce plugin, a build without CUDA (segforce_offload_cuda.so missing), no driver, or no device."""
    try:
        cls = _engine_class()
    except ImportError as e:
        return False, str(e)
    ok, info = cls.cudaInfo()
    return bool(ok), str(info)


def _law(tc=None, en=None, et=None, mu=None, frictionAngle=None):
    if mu is not None and frictionAngle is not None:
        raise ValueError("give mu or frictionAngle, not both")
    kw = {}
    for name, value in (("tc", tc), ("en", en), ("et", et)):
        if value is not None:
            kw[name] = float(value)
    if mu is not None:
        kw["frictionAngle"] = math.atan(mu)
    elif frictionAngle is not None:
        kw["frictionAngle"] = float(frictionAngle)
    return kw


def contact_engines(device="cuda", tc=None, en=None, et=None, mu=None, frictionAngle=None, **params):
    """The engines that replace [collider, InteractionLoop] in O.engines: [OffloadEngine(...)].

    device: 'cuda' (refused with the reason where unavailable), 'cpu' (the same algorithm and results on the
    CPU cores) or 'auto'. tc [s], en, et, mu (Coulomb coefficient) or frictionAngle [rad]: the contact law; those not
    given are read from the spheres' ViscElMat at the first step (all spheres must share one). Other keywords
    go to OffloadEngine (skin, planeBodies, planeSides, planeZ, wallFrictionAngle, wallMassRatio, label...)."""
    if device == "cuda":
        ok, why = available()
        if not ok:
            raise RuntimeError("--gpu refused: " + why)
    cls = _engine_class()
    params = dict(params)
    params.setdefault("label", "contacts")
    return [cls(device=device, **_law(tc, en, et, mu, frictionAngle), **params)]


def engine(O=None):
    """The scene's OffloadEngine, or None."""
    cls = _engine_class()
    found = [e for e in _omega(O).engines if isinstance(e, cls)]
    if len(found) > 1:
        raise ValueError("more than one OffloadEngine in O.engines")
    return found[0] if found else None


def make_resident(substeps, time_step=None, O=None):
    """Switch the current scene (built with contact_engines) to resident mode: the offload takes `substeps` steps of
    time_step (default: the current O.dt) per YADE iteration, O.dt becomes substeps x time_step, NewtonIntegrator is
    kept dead (its gravity and damping are read from it), and O.engines is ordered [ForceResetter,
    LayerRestoringForce, OffloadEngine, SmoothWall / VelocityProfileStabilizer / ForceEngine ..., NewtonIntegrator].
    Any other engine is refused by the offload at its first step. Calling it again (after engines were added, or to
    change substeps) is fine. Python engines see the state every substeps steps. Returns the OffloadEngine."""
    O = _omega(O)
    substeps = int(substeps)
    if substeps < 1:
        raise ValueError("substeps must be >= 1")
    engines = list(O.engines)  # one list of wrappers: each read of O.engines makes new ones
    names = [e.__class__.__name__ for e in engines]
    if names.count("OffloadEngine") != 1 or names.count("NewtonIntegrator") != 1:
        raise ValueError("make_resident needs one OffloadEngine and one NewtonIntegrator in O.engines")
    off, newton = engines[names.index("OffloadEngine")], engines[names.index("NewtonIntegrator")]
    dt = float(time_step) if time_step is not None else (off.timeStep if off.integrate else O.dt)
    order = {"ForceResetter": 0, **{n: 1 for n in CARRIED_BEFORE}, "OffloadEngine": 2, "NewtonIntegrator": 4}
    engines = [e for _, e in sorted(enumerate(engines), key=lambda ie: (order.get(names[ie[0]], 3), ie[0]))]  # stable
    off.integrate, off.substeps, off.timeStep = True, substeps, dt
    newton.dead = True
    O.engines = engines
    O.dt = substeps * dt
    return off


def run_steps(n, O=None):
    """Advance the scene by n time steps: with a resident OffloadEngine, in iterations of its substeps (the last one
    shorter), otherwise O.run(n). The time step stays exactly the offload's timeStep, so runs that split the same
    steps differently give the same bits."""
    O = _omega(O)
    n = int(n)
    if n <= 0:
        return
    off = engine(O)
    if off is None or not off.integrate:
        O.run(n, True)
        return
    k, dt = off.substeps, off.timeStep
    blocks, rest = divmod(n, k)
    for _ in range(blocks):  # O.step(): one iteration in this thread (O.run(1, True) waits ~40 ms on YADE's runner thread)
        O.step()
    if rest:
        off.substeps, O.dt = rest, rest * dt
        O.step()
        off.substeps, O.dt = k, k * dt


def sphere_state(O=None, off=None):
    """(ids, pos (3, n), vel (3, n), radius) of every sphere as numpy arrays from a resident OffloadEngine's bulk state
    (fast at any size; the state after its last block), or None without one (in contacts mode the offload holds the
    state from before the last step's integration: read O.bodies)."""
    O = _omega(O)
    off = off or engine(O)
    if off is not None and off.integrate:
        d = off.sphereState()
        if d:
            ids = np.frombuffer(d["ids"], np.int32)
            n = len(ids)
            return ids, np.frombuffer(d["pos"]).reshape(3, n), np.frombuffer(d["vel"]).reshape(3, n), np.frombuffer(d["radius"])
    return None


def bed_state(ids, O=None):
    """(pos, vel, radius) of the spheres ids, arrays (n, 3), (n, 3), (n,): from the OffloadEngine's bulk state where
    there is one, else from O.bodies."""
    O = _omega(O)
    st = sphere_state(O) if engine(O) is not None else None  # None but in resident mode
    if st is None:
        bodies = [O.bodies[i] for i in ids]
        return (np.array([tuple(b.state.pos) for b in bodies]), np.array([tuple(b.state.vel) for b in bodies]),
                np.array([b.shape.radius for b in bodies]))
    sid, pos, vel, r = st
    where = np.searchsorted(sid, ids)  # the offload's spheres are sorted by id
    return pos[:, where].T, vel[:, where].T, r[where]


def stress_profile_contact(volume, nCell, dz, zRef, engine_=None, O=None):
    """The contact (Love-Weber) stress per horizontal slab from the offload's contacts, exactly as YADE's
    getStressProfile_contact computes it from O.interactions (which stays empty under OffloadEngine): an (nCell, 3, 3)
    numpy array to add to yade._utils.getStressProfile(...)[0] (its kinetic part) for the total."""
    e = engine_ or engine(O)
    if e is None:
        raise ValueError("stress_profile_contact: no OffloadEngine in O.engines")
    return np.frombuffer(e.contactStress(volume, nCell, dz, zRef)).reshape(nCell, 3, 3)
