"""The contact offload (GpuContactEngine, gpu/README.md) for scene builders and flow scripts.

Must run inside YADE started by build/yade-segforce (or tools/yade-bundle/yade-segforce-bundle).

    ok, why = available()            # CUDA build and device here? (False, reason) if not
    O.engines = [ForceResetter()] + contact_engines(tc=..., en=..., mu=...) + [...force engines..., NewtonIntegrator(damping=0)]
    make_resident(substeps=K)        # optional, after the scene is built: integrate on the device too

With the offload O.interactions stays empty, so YADE's getStressProfile returns only its kinetic part: add the
contact part from stress_profile_contact() (same definition as YADE's getStressProfile_contact).
"""
import math

__all__ = ["available", "contact_engines", "make_resident", "stress_profile_contact", "RESIDENT_EMULATED"]

# Engines that resident mode runs on the device (they then only sample on the host).
RESIDENT_EMULATED = ("LayerRestoringForce", "VelocityProfileStabilizer", "SmoothWall")
_COLLIDERS = ("InsertionSortCollider", "InteractionLoop", "SpatialQuickSortCollider", "PersistentTriangulationCollider", "ZECollider",
              "FlatGridCollider", "GeneralIntegratorInsertionSortCollider")


def _engine_class():
    import yade.wrapper
    cls = getattr(yade.wrapper, "GpuContactEngine", None)
    if cls is None:
        from segforce import plugin_report
        raise ImportError(plugin_report() or "GpuContactEngine is not registered in this YADE session")
    return cls


def available():
    """(True, device description) when GpuContactEngine(device='cuda') can run here, else (False, reason): no
    segforce plugin, a build without CUDA (segforce_cuda.so missing), no driver, or no device."""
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
    """The engines that replace [collider, InteractionLoop] in O.engines: [GpuContactEngine(...)].

    device: 'cuda' (refused with the reason where unavailable), 'cpu' (the same algorithm and results on the
    CPU) or 'auto'. tc [s], en, et, mu (Coulomb coefficient) or frictionAngle [rad]: the contact law; those not
    given are read from the spheres' ViscElMat at the first step (all spheres must share one). Other keywords
    go to GpuContactEngine (skin, planeBodies, planeSides, planeZ, wallFrictionAngle, wallMassRatio, label...).
    The rest of O.engines stays as for YADE's own contacts (NewtonIntegrator moves the spheres)."""
    if device == "cuda":
        ok, why = available()
        if not ok:
            raise RuntimeError("--gpu refused: " + why)
    cls = _engine_class()
    params = dict(params)
    params.setdefault("label", "contacts")
    return [cls(device=device, **_law(tc, en, et, mu, frictionAngle), **params)]


def make_resident(substeps, O=None):
    """Switch the current scene (built with contact_engines) to resident mode: the device also integrates the
    motion and emulates LayerRestoringForce, VelocityProfileStabilizer and SmoothWall (which then only sample),
    taking `substeps` steps per YADE iteration. O.dt becomes substeps x O.dt; O.engines is reordered to
    [ForceResetter, <the emulated engines>, GpuContactEngine, <the others>, NewtonIntegrator(dead=True)].
    Python engines then see the state every substeps steps: give them virtPeriod (time) rather than iterPeriod.
    Returns the GpuContactEngine."""
    if O is None:
        from yade.wrapper import Omega
        O = Omega()
    substeps = int(substeps)
    if substeps < 1:
        raise ValueError("substeps must be >= 1")
    cls = _engine_class()
    engines = list(O.engines)
    names = [e.__class__.__name__ for e in engines]
    for bad in _COLLIDERS:
        if bad in names:
            raise ValueError("make_resident: %s is in O.engines; build the scene with segforce.gpu.contact_engines()" % bad)
    offload = [e for e in engines if isinstance(e, cls)]
    newton = [e for e in engines if e.__class__.__name__ == "NewtonIntegrator"]
    if len(offload) != 1 or len(newton) != 1:
        raise ValueError("make_resident needs exactly one GpuContactEngine and one NewtonIntegrator in O.engines")
    offload, newton = offload[0], newton[0]
    if newton.damping != 0:
        raise ValueError("resident mode integrates as NewtonIntegrator(damping=0); this one has damping=%g" % newton.damping)
    first = [e for e in engines if e.__class__.__name__ == "ForceResetter"]
    emulated = [e for e in engines if e.__class__.__name__ in RESIDENT_EMULATED]
    others = [e for e in engines if e not in first and e not in emulated and e is not offload and e is not newton]
    offload.integrate, offload.substeps = True, substeps
    newton.dead = True
    O.engines = first + emulated + [offload] + others + [newton]
    O.dt = O.dt * substeps
    return offload


def stress_profile_contact(volume, nCell, dz, zRef, engine=None, O=None):
    """The contact (Love-Weber) stress per horizontal slab from the offload's contacts, as YADE's
    getStressProfile_contact computes it from O.interactions (empty under GpuContactEngine): for each contact
    (normal + elastic shear force f on body 2, branch b = x1 - x2 - periodic shift at the current positions, pairs
    of two fixed bodies left out), f b^T / volume goes to the slab [zRef + k dz, zRef + (k+1) dz) holding both
    centres, or is shared among the slabs the branch crosses in proportion to its length in each.
    Returns an (nCell, 3, 3) numpy array: add it to getStressProfile(...)[0] for the total."""
    import numpy as np
    if O is None:
        from yade.wrapper import Omega
        O = Omega()
    if engine is None:
        cls = _engine_class()
        found = [e for e in O.engines if isinstance(e, cls)]
        if len(found) != 1:
            raise ValueError("stress_profile_contact: give the GpuContactEngine (O.engines has %d)" % len(found))
        engine = found[0]
    stress = np.zeros((nCell, 3, 3))
    c = engine.contacts()
    if not c["id1"]:
        return stress
    i1, i2 = np.array(c["id1"]), np.array(c["id2"])
    f = np.array([tuple(v) for v in c["normalForce"]]) + np.array([tuple(v) for v in c["shearForce"]])
    ids = np.union1d(i1, i2)
    where = {int(i): k for k, i in enumerate(ids)}
    pos = np.array([tuple(O.bodies[int(i)].state.pos) for i in ids])
    fixed = np.array([not O.bodies[int(i)].dynamic for i in ids])
    k1, k2 = np.array([where[int(i)] for i in i1]), np.array([where[int(i)] for i in i2])
    keep = ~(fixed[k1] & fixed[k2])
    k1, k2, f = k1[keep], k2[keep], f[keep]
    p1, p2 = pos[k1], pos[k2]
    branch = p1 - p2
    if O.periodic:
        L = np.array([O.cell.hSize[a, a] for a in range(3)])
        branch -= L * np.rint((p1 - p2) / L)
    n1, n2 = np.floor((p1[:, 2] - zRef) / dz).astype(int), np.floor((p2[:, 2] - zRef) / dz).astype(int)
    same = n1 == n2
    inside = same & (n1 >= 0) & (n1 < nCell)
    np.add.at(stress, n1[inside], np.einsum("ci,cj->cij", f[inside], branch[inside]) / volume)
    cross = np.nonzero(~same)[0]
    if len(cross):
        lo = np.where(n1[cross] < n2[cross], n1[cross], n2[cross])
        hi = np.where(n1[cross] < n2[cross], n2[cross], n1[cross])
        zlo = np.where(n1[cross] < n2[cross], p1[cross, 2], p2[cross, 2]) - zRef
        zhi = np.where(n1[cross] < n2[cross], p2[cross, 2], p1[cross, 2]) - zRef
        b = branch[cross]
        bs = b ** 2
        unit = b / np.sqrt(bs.sum(axis=1))[:, None]
        stretch = np.sqrt(1.0 + 1.0 / bs[:, 2] * (bs[:, 0] + bs[:, 1]))
        for step in range(int((hi - lo).max()) + 1):
            layer = lo + step
            live = (layer <= hi) & (layer >= 0) & (layer < nCell)
            dzc = np.full(len(cross), dz)
            dzc = np.where(layer == lo, dz - (zlo - lo * dz), np.where(layer == hi, zhi - hi * dz, dzc))
            part = (dzc * stretch)[:, None] * unit
            np.add.at(stress, layer[live], np.einsum("ci,cj->cij", f[cross][live], part[live]) / volume)
    return stress
