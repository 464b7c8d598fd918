"""The contact offload (GpuContactEngine, gpu/README.md) for scene builders and flow scripts.

Must run inside YADE started by build/yade-segforce (or tools/yade-bundle/yade-segforce-bundle).

    ok, why = available()            # CUDA build and device here? (False, reason) if not
    O.engines = [ForceResetter()] + contact_engines(tc=..., en=..., mu=...) + [...force engines..., NewtonIntegrator(damping=0)]
    make_resident(substeps=K)        # optional, after the scene is built: integrate on the device too
"""
import math

__all__ = ["available", "contact_engines", "make_resident", "RESIDENT_EMULATED"]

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
