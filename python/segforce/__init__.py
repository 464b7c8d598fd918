"""segforce: measure and predict segregation forces in dense size-bidisperse granular flows (a YADE extension).

Inside YADE started by build/yade-segforce the C++ engines (LayerRestoringForce, VelocityProfileStabilizer, ...)
are YADE classes like YADE's own. This package holds the model (segforce.model) and the scene builders of the
paper's flows; it stays import-light so that plain Python can use segforce.model without YADE.
"""
__version__ = "0.1.0"

ENGINES = ("LayerRestoringForce", "VelocityProfileStabilizer", "SmoothWall")


def plugin_report():
    """Why the segforce engines are missing from this YADE session, or '' if they are there.

    Reads the load-time ABI self-check's verdict from the plugin library itself."""
    import ctypes
    import os

    import yade.config
    import yade.wrapper

    if all(hasattr(yade.wrapper, name) for name in ENGINES):
        return ""
    lib = os.path.join(yade.config.libDir, "libsegforce.so")
    if not os.path.exists(lib):
        return "the segforce plugin is not loaded: run YADE through build/yade-segforce (no %s)" % lib
    report = ctypes.CDLL(lib).segforce_abi_report
    report.restype = ctypes.c_char_p
    return report().decode() or "the segforce plugin was loaded, but its classes are not registered"


def require_plugin():
    """Raise ImportError with the reason unless segforce's engines are registered in this YADE session."""
    reason = plugin_report()
    if reason:
        raise ImportError(reason)
