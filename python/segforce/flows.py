"""The paper's eight flows (its figure 'Schematics of flow configurations') and their run parameters.

A flow is data: which walls, which gravity, which velocity control, which pressure condition. Params holds every
number of a run in SI units (sizes also in large diameters d_l), with the paper's values as defaults and the
--size presets smoke | reduced | paper. Plain Python: no YADE needed here.
"""
import argparse
import dataclasses
import math
from dataclasses import dataclass
from typing import Optional

from segforce import steady
from segforce.constants import G0, PHI


@dataclass(frozen=True)
class Flow:
    id: str                    # the paper's panel letter
    name: str                  # script name: scripts/<name>.py
    title: str
    walls: str                 # "smooth" (frictionless planes) or "rough" (clumps of bonded spheres)
    gravity: str               # "none", "z" (g0 along -z), "x" (g0 along +x), "inclined" (theta from -z)
    velocity: Optional[str]    # imposed profile (controlled flows) or None (natural flows)
    top: str                   # "lid" (free in z under P0), "fixed" (fixed gap) or "free" (free surface)
    P0_factor: float = 0.0     # lid flows: P0 = P0_factor rho phi g0 H
    family: str = "controlled"  # averaging times: "controlled", "wall" or "chute"
    R: float = 2.0             # the paper's size ratio for this flow
    wall_velocity: str = ""    # natural flows: "shear" (top +U, bottom -U) or "still"

    @property
    def controlled(self):
        return self.velocity is not None


FLOWS = {f.name: f for f in (
    Flow("a", "linear-gravity", "controlled linear profile with gravity", "smooth", "z", "linear", "lid", 0.5),
    Flow("b", "exponential", "controlled exponential profile, g = 0", "smooth", "none", "exponential", "fixed"),
    Flow("c", "parabolic", "controlled parabolic profile, g = 0", "smooth", "none", "parabolic", "fixed"),
    Flow("d", "exponential-gravity", "controlled exponential profile with gravity", "smooth", "z", "exponential", "lid", 0.5),
    Flow("e", "wall-driven", "wall-driven shear, g = 0", "rough", "none", None, "lid", 1.0, "wall", 1.5, "shear"),
    Flow("f", "wall-driven-gravity", "wall-driven shear with gravity", "rough", "z", None, "lid", 1.0, "wall", 1.5, "shear"),
    Flow("g", "vertical-chute", "vertical chute (gravity along the walls)", "rough", "x", None, "fixed", 0.0, "chute", 1.5, "still"),
    Flow("h", "inclined-chute", "inclined chute with a free surface", "rough", "inclined", None, "free", 0.0, "chute", 1.5, "still"),
)}
BY_ID = {f.id: f for f in FLOWS.values()}

# Box sizes in large diameters and averaging windows [s] of each preset. The paper's box is 35 x 10 x 50 d_l and
# its windows 3-5 s (controlled), 7-9 s (wall-driven), 30-32 s (chutes) after shear onset. The reduced box holds a
# whole number of the 2.5 d_l measurement layers, 6, as the paper's holds 20: 15 d_l rather than 17.5 because an even
# count puts mid-height on a layer edge as in the paper (where the parabolic flow's gdot = 0 singularity sits: no
# layer is centred on it) and costs 6 % fewer spheres than the former 16 d_l instead of 9 % more.
PRESETS = {
    "paper": dict(L=35.0, W=10.0, H=50.0, windows={"controlled": (3.0, 5.0), "wall": (7.0, 9.0), "chute": (30.0, 32.0)}),
    "reduced": dict(L=10.0, W=5.0, H=15.0, windows={"controlled": (0.5, 1.5), "wall": (1.0, 2.0), "chute": (2.0, 3.0)}),
    "smoke": dict(L=6.0, W=4.0, H=12.0, windows={"controlled": (0.05, 0.15), "wall": (0.05, 0.15), "chute": (0.05, 0.15)}),
}
PAPER_U = {"controlled": 20.0, "wall": 10.0}  # m/s; the paper gives no U for the wall-driven flows: +-10 m/s
# The pressure each fixed-gap flow runs at in the paper, P0/(rho phi g0 H) by size ratio R. The paper fixes its gap
# (H = 0.2 m) and reports the pressure that came out: (b) 0.61 and (c) 0.73 at R = 2 (caption of its figure of the
# controlled flow fields), 0.22 and 0.99 at R = 3 (section on R = 3), and the vertical chute's (g) depth-averaged
# 0.89 at R = 1.5, the only R it ran (caption of its natural-flow fields). A gap stage (segforce.scene) finds the gap
# at which our bed runs at this pressure; fixed_gap_pressure() says what is used for other R.
FIXED_GAP_P0 = {"exponential": {2.0: 0.61, 3.0: 0.22}, "parabolic": {2.0: 0.73, 3.0: 0.99}, "vertical-chute": {1.5: 0.89}}
# Solid volume the bed is filled with, as a fraction of L W H. 0.58 settles to about H under the settling protocol;
# a fixed-gap flow's gap is what its gap stage finds, so these beds hold the solid volume that ends at about H at the
# paper's pressure: bulk solid fractions measured at smoke size, R = 2 (b, c), 1.5 (g) (gap/H 1.073, 1.157, 0.93 with
# 0.58). The gap still comes out within a few % of H, depending on box and R (each run reports it).
FILL = {"exponential": 0.54, "parabolic": 0.50, "vertical-chute": 0.62}
FILL_DEFAULT = 0.58
CL_PROFILES = ("uniform", "increasing", "decreasing", "v-shaped")
THETA_MIN, THETA_MAX = 21.0, 40.0  # deg: below ~21 deg a mu = 0.5 bed stops; above ~40 deg it accelerates for ever


def fixed_gap_pressure(flow, R):
    """(P0/(rho phi g0 H), how it was chosen) for fixed-gap flow `flow` at size ratio R. At an R the paper ran, its
    value. Between two, linear interpolation in R: the paper's pressures come from its fixed gaps, not from a law in R,
    so nothing better is known. Outside them, the nearest one: two points give no trend worth extrapolating (flow b's
    would reach zero pressure at R = 3.6). The vertical chute's one value (R = 1.5) serves every R."""
    table = FIXED_GAP_P0[flow]
    Rs = sorted(table)
    paper = ", ".join("%g at R = %g" % (table[r], r) for r in Rs)
    for r in Rs:
        if abs(R - r) < 1e-9:
            return table[r], "P0 = %g rho phi g0 H, the paper's at R = %g" % (table[r], r)
    if len(Rs) == 1:
        return table[Rs[0]], ("P0 = %g rho phi g0 H at R = %g: the paper's at R = %g, the only R it ran this flow at"
                              % (table[Rs[0]], R, Rs[0]))
    if R < Rs[0] or R > Rs[-1]:
        r = Rs[0] if R < Rs[0] else Rs[-1]
        return table[r], ("P0 = %g rho phi g0 H at R = %g: the paper reports %s for this flow; outside that the nearest "
                          "value is used, not extrapolated" % (table[r], R, paper))
    lo = max(r for r in Rs if r < R)
    hi = min(r for r in Rs if r > R)
    f = table[lo] + (table[hi] - table[lo]) * (R - lo) / (hi - lo)
    return f, "P0 = %.3g rho phi g0 H at R = %g: the paper reports %s for this flow; interpolated linearly in R" % (f, R, paper)


class ParameterError(ValueError):
    """A run parameter that cannot give a valid simulation; raised before anything is simulated."""


@dataclass
class Params:
    flow: str
    size: str = "paper"
    L: float = 35.0            # box length (x, periodic) [d_l]
    W: float = 10.0            # box width (y, periodic) [d_l]
    H: float = 50.0            # gap or bed height [d_l]
    d_l: float = 4e-3          # large diameter [m]
    R: float = 2.0             # size ratio d_l/d_s
    spread: float = 0.1        # uniform +- spread of each species' diameters
    rho: float = 1000.0        # particle density [kg/m^3]
    c_l: float = 0.5           # mean volume fraction of large spheres
    cl_profile: str = "uniform"
    cl_min: float = 0.2        # depth-varying profiles run between cl_min and cl_max
    cl_max: float = 0.8
    U: float = 20.0            # velocity scale [m/s] (controlled: top of the profile; wall-driven: +-U)
    theta: float = 28.0        # inclined chute angle from -z [deg]
    P0: float = float("nan")   # lid flows: overburden; fixed-gap flows: pressure of the gap stage [Pa]; nan: the paper's
    phi: float = PHI           # solid fraction in P0's formula
    k: float = 100.0           # restoring-force spring [N/m]
    layer: float = 2.5         # layer thickness of the restoring force and of the profiles [d_l] (paper: 2.5)
    kv_top: float = float("nan")     # stabilizer gains [kg/s]; nan: the paper's for the flow
    kv_bottom: float = float("nan")
    exp_u0: float = 0.1        # u(0)/U of the exponential profiles
    tc: float = 1.5e-4         # binary collision time [s]
    en: float = 0.9            # restitution coefficient
    mu: float = 0.5            # friction coefficient
    dt: float = float("nan")   # time step [s]; nan: tc/50
    seed: int = 1
    avg_start: float = float("nan")  # averaging window after shear onset [s]; nan: the preset's
    avg_end: float = float("nan")
    sample: float = 0.01       # sampling period of the averages and of the steady-state series [s]
    reassign_time: float = float("nan")  # the restoring force's single re-assignment of layers [s]; nan: avg_start (paper)
    steady_window: float = float("nan")  # window of the steady-state criterion (segforce.steady) [s]; nan: half the averaging window
    gap_window: float = float("nan")     # fixed-gap flows: window of the gap stage's criterion [s]; nan: see gap_stage_window
    gap_max: float = float("nan")        # fixed-gap flows: longest gap stage [s]; nan: 2 avg_end
    t_end: float = float("nan")      # end of the run [s]; nan: avg_end
    offload: str = ""          # "": YADE's own contacts and integrator; "cuda" or "cpu": segforce's offload on that device
    offload_mode: str = "resident"  # resident (the offload takes the whole step) or contacts (YADE integrates)
    out: str = ""
    checkpoint_every: float = 900.0  # wall-clock seconds between checkpoints
    progress_every: float = 5.0      # wall-clock seconds between progress lines
    restart_every: float = float("nan")  # simulated seconds between restart points (see run.Run.restart_point); nan: 0.05 s
    stop_at: float = float("nan")    # simulated time at which to checkpoint and stop, as if interrupted (tests)
    changes: tuple = ()        # what the preset changed against the paper (filled by make_params)

    @property
    def spec(self):
        return FLOWS[self.flow]

    # SI geometry
    @property
    def d_s(self):
        return self.d_l / self.R

    @property
    def length(self):
        return self.L * self.d_l

    @property
    def width(self):
        return self.W * self.d_l

    @property
    def height(self):
        return self.H * self.d_l

    @property
    def time_step(self):
        return self.tc / 50 if math.isnan(self.dt) else self.dt

    @property
    def resident(self):
        """Whether the offload takes the whole step."""
        return bool(self.offload) and self.offload_mode == "resident"

    @property
    def block_steps(self):
        """Resident mode: time steps per YADE iteration (the shortest of the sample period, the restart interval and the
        steady-state record's period: the driver's own stops fall between them exactly)."""
        return max(1, int(round(min(self.sample, self.restart_interval, self.steady_period) / self.time_step)))

    @property
    def steady_period(self):
        """Period of the steady-state record (segforce.steady) [s]: the sample period, or shorter so that a window of
        the criterion holds steady.MIN_WINDOW_POINTS records."""
        return min(self.sample, self.steady_window_s / steady.MIN_WINDOW_POINTS)

    @property
    def restart_interval(self):
        return 0.05 if math.isnan(self.restart_every) else self.restart_every

    @property
    def duration(self):
        """Simulated time of the run after shear onset [s]."""
        return self.avg_end if math.isnan(self.t_end) else self.t_end

    @property
    def gravity(self):
        g = self.spec.gravity
        if g == "none":
            return (0.0, 0.0, 0.0)
        if g == "z":
            return (0.0, 0.0, -G0)
        if g == "x":
            return (G0, 0.0, 0.0)
        t = math.radians(self.theta)
        return (G0 * math.sin(t), 0.0, -G0 * math.cos(t))

    @property
    def overburden(self):
        """P0 [Pa] of the lid flows."""
        if self.spec.top != "lid":
            return 0.0
        return self.spec.P0_factor * self.rho * self.phi * G0 * self.height if math.isnan(self.P0) else self.P0

    @property
    def gap_pressure(self):
        """(P0 [Pa], how it was chosen) of the fixed-gap flows' gap stage: --P0, or fixed_gap_pressure() of the
        flow and R times rho phi g0 H (the nominal H). (0, '') for the other flows."""
        if self.spec.top != "fixed":
            return 0.0, ""
        if not math.isnan(self.P0):
            return self.P0, "P0 = %g Pa given (--P0)" % self.P0
        factor, how = fixed_gap_pressure(self.flow, self.R)
        return factor * self.rho * self.phi * G0 * self.height, how

    @property
    def steady_window_s(self):
        """Window of the steady-state criterion over the run's series [s]: half the averaging window unless given."""
        return 0.5 * (self.avg_end - self.avg_start) if math.isnan(self.steady_window) else self.steady_window

    @property
    def gap_stage_window(self):
        """Window of the gap stage's criterion [s]: the steady-state window (half the averaging window) unless given.
        At smoke size the bed dilates in ~0.03 s and overshoots; in flow c it then breathes with a period of ~0.12 s
        (measured), which two windows of 0.05 s about span."""
        return self.steady_window_s if math.isnan(self.gap_window) else self.gap_window

    @property
    def gap_stage_max(self):
        """Longest gap stage [s]: twice the run's length (2 avg_end) unless given; a stage stops once the lid is steady."""
        return 2 * self.avg_end if math.isnan(self.gap_max) else self.gap_max

    @property
    def gains(self):
        """(kv_top, kv_bottom) of the stabilizer [kg/s]: 0.01 -> 0.03 with gravity, 0.02 without (paper)."""
        top, bottom = (0.01, 0.03) if self.spec.gravity != "none" else (0.02, 0.02)
        return (top if math.isnan(self.kv_top) else self.kv_top, bottom if math.isnan(self.kv_bottom) else self.kv_bottom)

    def cl_at(self, zeta):
        """Large-sphere volume fraction at relative height zeta = z/H in [0, 1] of the initial packing."""
        lo, hi = self.cl_min, self.cl_max
        return {"uniform": lambda x: self.c_l,
                "increasing": lambda x: hi - (hi - lo) * x,        # increasing with depth: c_l max at the bottom
                "decreasing": lambda x: lo + (hi - lo) * x,
                "v-shaped": lambda x: lo + (hi - lo) * abs(2 * x - 1)}[self.cl_profile](zeta)

    @property
    def fill(self):
        """Solid volume of the bed over L W H (FILL)."""
        return FILL.get(self.flow, FILL_DEFAULT)

    def estimate_particles(self, phi_pack=None):
        """Number of spheres of the bed (walls excluded) at solid fraction phi_pack (default: the bed's fill)."""
        phi_pack = self.fill if phi_pack is None else phi_pack
        n = 0.0
        for j in range(20):
            cl = self.cl_at((j + 0.5) / 20)
            v = phi_pack * self.length * self.width * self.height / 20
            n += cl * v / (math.pi / 6 * self.d_l ** 3) + (1 - cl) * v / (math.pi / 6 * self.d_s ** 3)
        return int(round(n))

    def as_dict(self):
        d = dataclasses.asdict(self)
        d["changes"] = list(self.changes)
        return d

    @classmethod
    def from_dict(cls, d):
        """Params saved by as_dict() (JSON writes NaN as null), validated; keys this version does not know are refused."""
        fields = {f.name: f for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - set(fields))
        if unknown:
            raise ParameterError("saved parameters name options this version does not have: %s" % ", ".join(unknown))
        values = {k: (math.nan if v is None and fields[k].type is float else v) for k, v in d.items()}
        values["changes"] = tuple(values.get("changes", ()))
        p = cls(**values)
        validate(p)
        return p


def _parser(flow, preset):
    spec = FLOWS[flow]
    base = Params(flow=flow)
    p = argparse.ArgumentParser(prog="scripts/%s.py" % flow, description="Flow (%s) of the paper: %s." % (spec.id, spec.title),
                                allow_abbrev=False)
    p.add_argument("--size", choices=sorted(PRESETS), default="paper", help="fidelity preset (default: paper)")
    for name in ("L", "W", "H"):
        p.add_argument("--" + name, type=float, default=preset[name], help="box %s in large diameters" % {"L": "length (x)", "W": "width (y)", "H": "height (z)"}[name])
    add = lambda name, help, **kw: p.add_argument("--" + name.replace("_", "-"), dest=name, default=kw.pop("default", getattr(base, name)), help=help, **kw)
    add("d_l", "large diameter [m]", type=float)
    add("R", "size ratio d_l/d_s (> 1)", type=float, default=spec.R)
    add("spread", "uniform +- relative spread of each species' diameters", type=float)
    add("rho", "particle density [kg/m^3]", type=float)
    add("c_l", "volume fraction of large spheres (uniform profile)", type=float)
    add("cl_profile", "concentration profile", choices=CL_PROFILES)
    add("cl_min", "low end of a depth-varying c_l profile", type=float)
    add("cl_max", "high end of a depth-varying c_l profile", type=float)
    add("U", "velocity scale [m/s] (default: the paper's, scaled with H^1.5 in reduced boxes)", type=float, default=None)
    add("theta", "inclined chute angle [deg]", type=float)
    add("P0", "lid flows: overburden pressure [Pa]; fixed-gap flows: the pressure their gap is found at [Pa] (default: the "
        "paper's for the flow and R)", type=float)
    add("phi", "solid fraction in the P0 formula", type=float)
    add("k", "restoring-force spring constant [N/m]", type=float)
    add("layer", "layer thickness of the measurement and the profiles [d_l]", type=float)
    add("kv_top", "stabilizer gain at the top [kg/s]", type=float)
    add("kv_bottom", "stabilizer gain at the bottom [kg/s]", type=float)
    add("exp_u0", "u(0)/U of the exponential profiles", type=float)
    add("tc", "binary collision time [s]", type=float)
    add("en", "restitution coefficient", type=float)
    add("mu", "friction coefficient", type=float)
    add("dt", "time step [s] (default tc/50)", type=float)
    add("seed", "random seed of the packing", type=int)
    add("avg_start", "start of the averaging window after shear onset [s]", type=float, default=preset["windows"][spec.family][0])
    add("avg_end", "end of the averaging window [s]", type=float, default=preset["windows"][spec.family][1])
    add("sample", "sampling period of the averages and of the steady-state series [s]", type=float)
    add("reassign_time", "time of the restoring force's single re-assignment of layers [s] (default: avg_start, the paper's; "
        "0: layers of shear onset kept)", type=float)
    add("steady_window", "window of the steady-state criterion [s] (default: half the averaging window)", type=float)
    add("gap_window", "fixed-gap flows: window of the gap stage's criterion [s] (default: the steady-state window)", type=float)
    add("gap_max", "fixed-gap flows: longest gap stage [s] (default: 2 avg_end)", type=float)
    add("t_end", "simulated time of the run [s] (default: avg_end)", type=float)
    p.add_argument("--offload", dest="offload", choices=("cuda", "cpu"), default="",
                   help="run the step on segforce's offload instead of YADE's contact loop and integrator: on the GPU (cuda, needs a "
                        "CUDA build and a device) or on the CPU cores (cpu); the same physics (src/offload/README.md)")
    p.add_argument("--gpu", dest="offload", action="store_const", const="cuda", help="the same as --offload cuda")
    p.add_argument("--offload-mode", "--gpu-mode", dest="offload_mode", default=base.offload_mode, choices=("resident", "contacts"),
                   help="resident: the offload takes the whole step (default); contacts: contacts only, YADE's engines integrate")
    add("out", "output directory (default: results/<flow>-<size>-<stamp>)", type=str)
    p.add_argument("--resume", metavar="DIR", default=None, help="continue the run checkpointed in DIR, with its parameters; beside it only --offload cpu|cuda (--gpu), "
                   "to move an offload run between the CPU cores and the GPU (the same bits)")
    add("checkpoint_every", "wall-clock seconds between checkpoints", type=float)
    add("progress_every", "wall-clock seconds between progress lines", type=float)
    add("restart_every", "simulated seconds between restart points: runs are bit-identical when resumed from a checkpoint taken "
        "there; checkpoints and signals wait for the next one (default 0.05 s)", type=float)
    add("stop_at", argparse.SUPPRESS, type=float)
    return p


def make_params(flow, argv):
    """Params of flow from command-line arguments; raises ParameterError (or SystemExit for unknown options)."""
    if flow not in FLOWS:
        raise ParameterError("unknown flow '%s'; the flows are: %s" % (flow, ", ".join(sorted(FLOWS))))
    size = argparse.ArgumentParser(add_help=False)
    size.add_argument("--size", choices=sorted(PRESETS), default="paper")
    known, _ = size.parse_known_args(argv)
    preset = PRESETS[known.size]
    ns = _parser(flow, preset).parse_args(argv)
    resume = ns.resume
    others = [a for a in argv if a not in ("--resume", resume) and not a.startswith("--resume=")]
    path = [a for a in others if a in ("--gpu", "--offload", "cpu", "cuda") or a.startswith("--offload=")]
    if resume and len(path) < len(others):  # else they would be parsed and then ignored: the run goes on with its checkpointed parameters
        raise ParameterError("--resume continues the run in %s with the parameters it was started with (its checkpoint's); beside it "
                             "only the path may be given (--offload cpu|cuda, --gpu: the two give the same bits), no other option "
                             "(given: %s): drop them, or start a new run with --out" % (resume, " ".join(others)))
    values = {k: v for k, v in vars(ns).items() if k != "resume"}
    spec = FLOWS[flow]
    changes = []
    if values["U"] is None:
        paper_U = PAPER_U.get(spec.family, 0.0)
        scale = (values["H"] / PRESETS["paper"]["H"]) ** 1.5
        values["U"] = paper_U * scale
        if spec.family in PAPER_U and abs(scale - 1) > 1e-12:
            changes.append("U = %.3g m/s instead of the paper's %g m/s: scaled with (H/50 d_l)^1.5 so that gdot d/sqrt(p/rho), "
                           "the inertial number, keeps the paper's range in the smaller box" % (values["U"], paper_U))
    for name in ("L", "W", "H"):
        if values[name] != PRESETS["paper"][name]:
            changes.append("%s = %g d_l instead of the paper's %g d_l" % (name, values[name], PRESETS["paper"][name]))
    if spec.top == "fixed" and math.isnan(values["P0"]) and not any(abs(values["R"] - r) < 1e-9 for r in FIXED_GAP_P0[flow]):
        changes.append("gap stage at " + fixed_gap_pressure(flow, values["R"])[1])  # an R the paper did not run
    if known.size != "paper":
        changes.append("averaging window %g-%g s after shear onset instead of the paper's %g-%g s"
                       % (values["avg_start"], values["avg_end"], *PRESETS["paper"]["windows"][spec.family]))
    params = Params(flow=flow, **values, changes=tuple(changes))
    validate(params)
    return params, resume


def validate(p):
    """Refuse parameters that cannot give a valid run, with a message naming the parameter."""
    def need(cond, msg):
        if not cond:
            raise ParameterError(msg)
    need(p.flow in FLOWS, "unknown flow '%s'" % p.flow)
    need(p.R > 1, "R = d_l/d_s must be > 1 (the large species must be the larger), got %g" % p.R)
    need(p.d_l > 0, "d_l must be > 0 m, got %g" % p.d_l)
    need(0 <= p.spread < 0.5, "spread must lie in [0, 0.5), got %g" % p.spread)
    for name in ("c_l", "cl_min", "cl_max"):
        v = getattr(p, name)
        need(0 <= v <= 1, "%s must lie in [0, 1], got %g" % (name, v))
    need(p.cl_profile in CL_PROFILES, "cl_profile must be one of %s" % ", ".join(CL_PROFILES))
    need(p.cl_profile == "uniform" or p.cl_min < p.cl_max, "cl_min must be below cl_max, got %g >= %g" % (p.cl_min, p.cl_max))
    need(p.layer > 0, "layer must be > 0 d_l, got %g" % p.layer)
    need(p.H >= 2 * p.layer, "H = %g d_l is too small for two layers of %g d_l; use H >= %g" % (p.H, p.layer, 2 * p.layer))
    need(p.L >= 3 and p.W >= 3, "L and W must be >= 3 d_l (periodic images of a sphere must not touch it), got %g x %g" % (p.L, p.W))
    need(p.rho > 0, "rho must be > 0 kg/m^3")
    need(math.isfinite(p.U) and (p.U > 0 or p.spec.family == "chute"), "U must be > 0 m/s for this flow, got %g" % p.U)
    if p.spec.gravity == "inclined":
        need(THETA_MIN <= p.theta <= THETA_MAX, "theta = %g deg: the chute does not flow steadily outside %g-%g deg (mu = 0.5)"
             % (p.theta, THETA_MIN, THETA_MAX))
    need(math.isnan(p.P0) or p.P0 > 0, "P0 must be > 0 Pa, got %g" % p.P0)
    need(p.k >= 0, "k must be >= 0 N/m, got %g" % p.k)
    need(p.tc > 0 and 0 < p.en <= 1 and p.mu >= 0, "need tc > 0, 0 < en <= 1, mu >= 0")
    # (1 + 1e-9): dt typed as 1.5e-5 is tc/10 of tc = 1.5e-4 s, though 1.5e-4/10 rounds above it
    need(p.time_step > 0 and p.time_step <= p.tc / 10 * (1 + 1e-9), "dt = %g s must be > 0 and <= tc/10 = %g s" % (p.time_step, p.tc / 10))
    need(0 < p.exp_u0 <= 1, "exp_u0 = u(0)/U must lie in (0, 1], got %g" % p.exp_u0)
    need(0 <= p.avg_start < p.avg_end, "the averaging window must start at >= 0 s and end after it starts (%g-%g s)" % (p.avg_start, p.avg_end))
    need(p.sample > 0 and p.sample < p.avg_end - p.avg_start, "sample must be > 0 s and shorter than the averaging window")
    need(math.isnan(p.t_end) or p.t_end >= p.avg_end, "t_end must be >= avg_end")
    need(min(p.gains) >= 0, "stabilizer gains must be >= 0 kg/s")
    need(p.restart_interval >= p.time_step, "restart_every must be >= dt")
    need(math.isnan(p.reassign_time) or p.reassign_time >= 0, "reassign_time must be >= 0 s, got %g" % p.reassign_time)
    need(p.steady_window_s > 0, "steady_window must be > 0 s, got %g" % p.steady_window_s)
    if p.spec.top == "fixed":
        need(p.gap_stage_max > 0, "gap_max must be > 0 s, got %g" % p.gap_stage_max)
        need(0 < p.gap_stage_window <= p.gap_stage_max / 2,
             "gap_window = %g s must be > 0 and at most half of gap_max = %g s" % (p.gap_stage_window, p.gap_stage_max))
    _validate_numerics(p, need)


def _validate_numerics(p, need):
    """Bounds of the explicit integration of the two forces segforce adds, and of the bed's composition."""
    mixture = p.cl_profile != "uniform" or 0 < p.c_l < 1  # else one species: no restoring force, nothing to tell apart
    # Species: segforce.scene tells them apart by radius, which needs their diameter ranges d (1 +- spread) apart
    need(not mixture or p.R * (1 - p.spread) > 1 + p.spread, "R = %g with spread %g: the species' diameters overlap (large from %.3g mm, small up to "
         "%.3g mm), and they are told apart by size; lower spread below (R-1)/(R+1) = %.3g or raise R above (1+spread)/(1-spread) = %.3g"
         % (p.R, p.spread, 1e3 * p.d_l * (1 - p.spread), 1e3 * p.d_s * (1 + p.spread), (p.R - 1) / (p.R + 1), (1 + p.spread) / (1 - p.spread)))
    # Composition: a mixture needs at least one sphere of each species it asks for (counted as segforce.scene packs
    # them: solid fraction 0.58, mean sphere volume (1 + spread^2) pi/6 d^3)
    v_l, v_s = math.pi / 6 * p.d_l ** 3 * (1 + p.spread ** 2), math.pi / 6 * p.d_s ** 3 * (1 + p.spread ** 2)
    cl_mean = sum(p.cl_at((j + 0.5) / 20) for j in range(20)) / 20
    vol = 0.58 * p.length * p.width * p.height
    for name, cnt in (("large", cl_mean * vol / v_l), ("small", (1 - cl_mean) * vol / v_s)):
        need(not mixture or cnt >= 1, "the box holds about %.2f %s spheres at these concentrations (need >= 1 for a mixture); raise "
             "the %s species' concentration or enlarge the box (L, W, H)" % (cnt, name, name))
    # the lightest spheres (smallest diameter of the spread) are the first to go unstable
    m_l = p.rho * math.pi / 6 * (p.d_l * (1 - p.spread)) ** 3
    m_s = p.rho * math.pi / 6 * (p.d_s * (1 - p.spread)) ** 3
    dt = p.time_step
    # Restoring force: the two species' centres of a layer oscillate at omega^2 = k (1/M_l + 1/M_s), M = N m, fastest
    # with one sphere of each. Allowed up to the contacts' own omega dt at the coarsest step validate takes (tc/10):
    # pi/10, where the leapfrog's phase error is ~0.4 %.
    w_dt = math.sqrt(p.k * (1 / m_l + 1 / m_s)) * dt
    need(not mixture or w_dt <= math.pi / 10, "k = %g N/m is too stiff for dt = %.3g s: a layer holding one sphere of each species oscillates at "
         "omega dt = %.2f > pi/10 (the contacts' at dt = tc/10); lower k below %.3g N/m or dt below %.3g s"
         % (p.k, dt, w_dt, p.k * (math.pi / 10 / w_dt) ** 2, dt * math.pi / 10 / w_dt))
    # Restoring force against the contacts: in a randomly mixed layer the species' centres differ by about
    # dz0 = (h/sqrt(12)) sqrt(1/N_l + 1/N_s), and every sphere of the more numerous species feels at least
    # k dz0/max(N_l, N_s), all at once: the layer is squeezed, not one sphere pushed. Bound: that force alone must press
    # two spheres of that species (kn of ViscElMat's tc, en) less than 0.2 % of d_s into each other. Calibrated on the
    # tiny box (4 x 3 x 8 d_l, deepest overlap over its first 6 ms sampled every 33 steps): k = 100 N/m 2.2 % of d_s
    # (0.15 of the bound), c_l = 0.02 (one large sphere a layer, k = 100) 2.2 % (0.3), k = 1e3 5 % (1.5), k = 1e4 14 %,
    # spheres at 5x U (15). The bound grows with the spheres per layer: k = 1e4 N/m passes in the paper's box.
    if mixture:
        h = p.layer * p.d_l
        per_layer = 0.58 * p.length * p.width * h
        N_l, N_s = max(1.0, cl_mean * per_layer / v_l), max(1.0, (1 - cl_mean) * per_layer / v_s)
        dz0 = h / math.sqrt(12) * math.sqrt(1 / N_l + 1 / N_s)
        kn = 0.5 * p.rho * (v_l if N_l > N_s else v_s) * (math.pi ** 2 + math.log(p.en) ** 2) / p.tc ** 2
        squeeze = p.k * dz0 / max(N_l, N_s) / (kn * 0.002 * p.d_s)
        need(squeeze <= 1, "k = %g N/m is too stiff for layers of about %.0f large and %.0f small spheres: at their random initial "
             "separation it squeezes every sphere of a layer %.1fx harder than the bound (0.2 %% of d_s of overlap between two of "
             "them), and contacts go deep; lower k below %.3g N/m, or enlarge the box (L, W) for more spheres per layer"
             % (p.k, N_l, N_s, squeeze, p.k / squeeze))
    # Stabilizer: the explicit step of k_v (u - u_p) relaxes a sphere's velocity by k_v dt/m per step: above 1 it overshoots
    if p.spec.controlled:
        kv = max(p.gains)
        need(kv * dt / m_s <= 1, "k_v = %g kg/s is too stiff for dt = %.3g s: the stabilizer would overshoot the imposed velocity of "
             "the lightest small sphere each step (k_v dt/m = %.2f > 1); lower k_v below %.3g kg/s or dt below %.3g s"
             % (kv, dt, kv * dt / m_s, m_s / dt, m_s / kv))


def escape_bounds(p, H, cell_height, lid_height, wall_layer):
    """(floor, ceiling) [m]: the heights between which every sphere's centre must stay, or the run has broken (a sphere
    through a wall). H: the bed's height [m]; cell_height: the periodic cell's z edge [m]; lid_height: where the lid is
    now [m] (None without a lid); wall_layer: the rough wall's thickness [d_l]. Below a rough base by more than its
    thickness, or a flat one by d_l, is through it; above a lid by d_l, or a fixed top wall, is through it. A free
    surface has no wall above: spheres kicked out of a fast chute flow rise as high as their speed takes them (one rose
    from a 15 d_l bed to 3.5 H at 8 s in flow h), so only the periodic image of the base bounds them: YADE's cell is
    periodic in z too, and a sphere within 2 d_l of the image would meet it."""
    floor = -wall_layer * p.d_l if p.spec.walls == "rough" else -p.d_l
    if lid_height is not None:
        return floor, lid_height + p.d_l
    if p.spec.top == "free":
        return floor, cell_height + floor - 2 * p.d_l
    return floor, H + 2 * wall_layer * p.d_l + p.d_l
