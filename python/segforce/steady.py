"""Steady state, measured rather than assumed. Plain Python (numpy): no YADE here.

One criterion serves everything that waits for a flow to settle: the fixed-gap flows' gap stage (the lid's height,
segforce.scene) and the transient of every run (the spatially averaged streamwise velocity and, with a lid, its
height; segforce.run). A window of a series y(t) spanning the time T is steady when the drift of its least-squares
line across the window, |b| T, is no larger than the series' fluctuation about that line, s (the standard deviation
of the residuals), allowing for the uncertainty of the fitted drift itself:

    |b| T  <=  s + 2 SE(b) T

i.e. the series changes across the window by less than it fluctuates. The allowance matters for short windows only:
the fitted drift of pure noise of N points is about s sqrt(12/N), so without it a noise-only window of 5 points fails
about half the time. With it a window of white noise fails by chance 6.6 % of the time at N = 5, 1.7 % at 10, 0.4 %
at 20 and 0.015 % at 50 (measured, 20000 draws each), while the threshold tends to s as N grows (2 s at N = 50):
windows should hold 20 points or more (MIN_WINDOW_POINTS; the run driver records often enough for that).

The fluctuations of a small DEM box are not white: its mean velocity and its lid wander by ~0.5 % with correlation
times of ~0.01-0.03 s (measured at smoke size), which a short window sees as drift. A tolerance therefore bounds the
drift that counts: a window is also steady when its drift is below `tolerance`, a set fraction of the quantity's
scale (RTOL: 1 % for velocities, the paper's "effectively invariant over the averaging interval"; 0.5 % for heights,
since the pressure of a fixed gap is ~14 times as sensitive as the gap: flow (b) at smoke size ran at 0.61 rho phi
g0 H at a gap of 12.87 d_l and at 0.37 at 13.24 d_l, so 0.5 % of the gap is ~7 % of the pressure).

Where a quantity has a scale, a window must also not fluctuate about its line by more than the record's steady noise
allows: s at most max(tolerance, NOISE_FACTOR s_end), s_end the fluctuation of the record's last window. The drift
test alone passes a window holding a jump or an overshoot much shorter than itself, since the jump inflates s as
much as it tilts the line (measured in the paper's box, flow d: the mean velocity jumped from 0 to 7.8 m/s at the
first record, overshot to 8.9 m/s and was back to 8.3 m/s within ~0.15 s; the window from t = 0, with s ~ 0.8 m/s
against the end's 0.004, counted as steady, and every transient of flows a and d was reported to end at 0 s). Not
the tolerance alone: steady noise exceeds it in small boxes (the last window's s/tolerance is 0.03-0.08 at paper size,
up to 0.7 for a lid at reduced size and 1.2 for u_rms of the wall-driven flow at reduced size), so a bound of the
tolerance would call a steady record unsteady; twice the end's own noise leaves room for its variation from window
to window (the ratio of two white-noise windows' s exceeds 2 in 0.3 % of draws at 20 points, measured).

The end of a transient is the start of the earliest window from which every later window (sliding by one point) is
steady; a series whose last window still drifts has no end (None: not steady by the end of the record).
"""
import math

import numpy as np

MIN_POINTS = 3  # a line and a residual need three points
MIN_WINDOW_POINTS = 20  # what a window should hold for chance failures to stay rare (see above)
RTOL = {"velocity": 0.01, "height": 0.005}  # drifts below these fractions of a quantity's scale count as steady
NOISE_FACTOR = 2.0  # a window fluctuating more than this times the record's last window holds part of the transient
CRITERION = ("a window of duration T is steady when the drift of its least-squares line, |b| T, is at most the "
             "standard deviation s of the residuals about it plus twice the drift's standard error, 2 SE(b) T, or below a "
             "tolerance (1 % of the velocity scale, 0.5 % of a height), and, with a tolerance, s is at most the larger of it and "
             "twice the s of the record's last window; the transient ends at the start of the earliest window from which every later window (sliding by one point) "
             "is steady")


def _fit(t, y):
    """Least-squares line through (t, y): (slope, residual standard deviation, sum of (t - mean t)^2, time span)."""
    t, y = np.asarray(t, float), np.asarray(y, float)
    if t.shape != y.shape or t.ndim != 1:
        raise ValueError("t and y must be 1-d arrays of one length, got shapes %s and %s" % (t.shape, y.shape))
    if len(t) < MIN_POINTS:
        raise ValueError("a window needs at least %d points, got %d" % (MIN_POINTS, len(t)))
    if not (np.isfinite(t).all() and np.isfinite(y).all()):
        raise ValueError("the window holds non-finite values")
    tc = t - t.mean()
    stt = float((tc ** 2).sum())
    if not stt > 0:
        raise ValueError("the window's points all lie at one time")
    b = float((tc * (y - y.mean())).sum()) / stt
    residual = y - y.mean() - b * tc
    return b, math.sqrt(float((residual ** 2).sum()) / (len(t) - 2)), stt, float(t.max() - t.min())


def window_test(t, y):
    """(drift, threshold) of one window: |b| T of the least-squares line through the points (t, y) and
    s + 2 SE(b) T (see the module's doc). Raises ValueError for fewer than MIN_POINTS points or no time span."""
    b, s, stt, span = _fit(t, y)
    return abs(b) * span, s + 2 * s / math.sqrt(stt) * span


def fluctuation(t, y):
    """Standard deviation s of the window's points about its least-squares line."""
    return _fit(t, y)[1]


def is_steady(t, y, tolerance=0.0, max_fluctuation=None):
    """Whether the window (t, y) is steady by the module's drift test, drifts below `tolerance` counting as steady,
    and, given max_fluctuation, its fluctuation about its line is at most that."""
    drift, threshold = window_test(t, y)
    return drift <= max(threshold, tolerance) and (max_fluctuation is None or fluctuation(t, y) <= max_fluctuation)


def _window_ends(t, window):
    """For each start index i, one past the last index of the window [t_i, t_i + window]; -1 where the record ends
    before the window does (an incomplete window is not judged)."""
    eps = 1e-9 * max(1.0, abs(window))
    ends = np.searchsorted(t, t + window + eps, side="right")
    complete = t + window <= t[-1] + eps
    return np.where(complete, ends, -1)


def transient_end(t, y, window, tolerance=0.0):
    """Time [same unit as t] at which the transient of series y(t) ends: the start of the earliest window of duration
    `window` from which on every window is steady (drifts below `tolerance` counting as steady); None if the last
    complete window is not steady, or if the record holds no complete window of MIN_POINTS points. t must increase
    strictly."""
    t, y = np.asarray(t, float), np.asarray(y, float)
    if t.shape != y.shape or t.ndim != 1:
        raise ValueError("t and y must be 1-d arrays of one length, got shapes %s and %s" % (t.shape, y.shape))
    if not window > 0:
        raise ValueError("window must be > 0, got %r" % window)
    if len(t) == 0:
        return None
    if (np.diff(t) <= 0).any():
        raise ValueError("t must increase strictly")
    ends = _window_ends(t, window)
    judged = [i for i in range(len(t)) if ends[i] >= 0 and ends[i] - i >= MIN_POINTS]
    if not judged:
        return None
    bound = None
    if tolerance > 0:  # the record's steady noise: its last window's fluctuation (the module's doc)
        last = judged[-1]
        bound = max(tolerance, NOISE_FACTOR * fluctuation(t[last:ends[last]], y[last:ends[last]]))
    end = None
    for i in reversed(judged):  # from the last window backwards: the run of steady windows reaching the end
        if not is_steady(t[i:ends[i]], y[i:ends[i]], tolerance, bound):
            break
        end = float(t[i])
    return end


def mass_weighted_velocity(m, u):
    """The record's velocities: mass-weighted mean and rms of u over the spheres of masses m [m/s]. Sums by math.fsum,
    exactly rounded and so independent of the spheres' order and of the machine: a BLAS dot product (m @ u) rounds
    by its own blocking, which differs between builds and processors (a run moved to the GPU machine gave records
    1e-15 off the CPU's for the same state), and the record must repeat to the bit wherever the run steps."""
    m, u = np.asarray(m, float), np.asarray(u, float)
    mass = math.fsum(m)
    return math.fsum(m * u) / mass, math.sqrt(math.fsum(m * u * u) / mass)


class Series:
    """Values recorded every `period` of simulated time from t = 0, between steps (the run driver calls poll()), for
    the transient's detection; its state travels with a checkpoint, so that a resumed run has the same record."""

    def __init__(self, period, names, scales=None):
        """names: the recorded series; scales: {name: (kind, scale_name)}, the drift tolerance of series `name` being
        RTOL[kind] times the mean |scale_name| over the record's last window (default: none)."""
        if not period > 0:
            raise ValueError("period must be > 0 s, got %r" % period)
        self.period = float(period)
        self.names = tuple(names)
        self.scales = dict(scales or {})
        self.t = []
        self.values = {n: [] for n in self.names}
        self.k = 0  # index of the next record, at k period

    @property
    def next_time(self):
        return self.k * self.period

    def poll(self, time, dt, values):
        """Record values() (a dict with one number per name) if the record due at next_time is reached. The next one is
        due at the first multiple of the period after `time` (half a step of rounding counted as on it): a record the
        driver could not stop for (a resident block longer than the period) is skipped, not made up by a burst of
        late ones."""
        if time < self.next_time - 0.5 * dt:
            return False
        v = values()
        self.t.append(round(time / dt) * dt)  # the step's own time: O.time sums block lengths, whose rounding depends on the cuts
        for n in self.names:
            self.values[n].append(float(v[n]))
        self.k = max(self.k + 1, int(math.floor((time + 0.5 * dt) / self.period)) + 1)
        return True

    def state(self):
        d = {"steady_k": np.array(self.k), "steady_t": np.array(self.t, float)}
        for n in self.names:
            d["steady_" + n] = np.array(self.values[n], float)
        return d

    def restore(self, d, time):
        """From state(); a checkpoint written before this record existed (none in d) starts it at `time`, the resume's
        simulated time (flagged by analyse)."""
        if "steady_k" not in d:
            self.restored_without_record = True
            self.k = int(math.ceil(time / self.period - 1e-9))
            return
        self.k = int(d["steady_k"])
        self.t = [float(x) for x in d["steady_t"]]
        for n in self.names:
            self.values[n] = [float(x) for x in d["steady_" + n]]

    def tolerance(self, name, window):
        """Drift tolerance of series `name` (0 without a scale): RTOL of its kind times its scale's mean |value| over
        the last window of the record."""
        if name not in self.scales or not self.t:
            return 0.0
        kind, scale = self.scales[name]
        t = np.array(self.t)
        last = t >= t[-1] - window - 1e-12
        return RTOL[kind] * float(np.mean(np.abs(np.array(self.values[scale])[last])))

    def analyse(self, window, avg_start):
        """The record, each series' transient end and the verdict for summary.json: 'steady' if every series has a
        transient end, and 'averaging_before_steady' if one has none or the averaging window starts before it."""
        t = np.array(self.t)
        ends, tolerances = {}, {}
        for n in self.names:
            tolerances[n] = self.tolerance(n, window)
            ends[n] = transient_end(t, np.array(self.values[n]), window, tolerances[n]) if len(t) else None
        steady = all(e is not None for e in ends.values()) and len(t) > 0
        end = max(ends.values()) if steady else None
        before = (not steady) or end > avg_start + 1e-12
        out = {"criterion": CRITERION, "period_s": self.period, "window_s": window, "tolerance": tolerances, "t": list(self.t),
               "series": {n: list(self.values[n]) for n in self.names}, "transient_end_s": ends, "transient_end": end,
               "steady": steady, "averaging_start_s": avg_start, "averaging_before_steady": before}
        if getattr(self, "restored_without_record", False):
            out["note"] = "resumed from a checkpoint written before the record existed: it starts at the resume"
        return out


def describe(result):
    """One log line for Series.analyse()'s result: a warning if averaging starts before the flow is steady."""
    ends = ", ".join("%s %s" % (k, "-" if v is None else "%.4g s" % v) for k, v in result["transient_end_s"].items())
    if result["averaging_before_steady"]:
        return ("WARNING: not steady before averaging: the transient %s, the averaging window starts at %g s (%s)"
                % ("ends at %.4g s" % result["transient_end"] if result["steady"] else "has not ended by the end of the run",
                   result["averaging_start_s"], ends))
    return "steady before averaging: the transient ended at %.4g s (%s; criterion: summary.json's steady)" % (result["transient_end"], ends)
