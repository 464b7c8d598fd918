"""The statistical error of a time average from its own time series, without a second seed. Plain Python + numpy.

A run's F_l, F_s of a layer is the mean of n samples taken every `sample` seconds; successive samples are
correlated (the bed keeps its configuration for a while), so the standard error (SE) of that mean is larger than
std/sqrt(n). Two estimators, both for a stationary series x_1..x_n:

Autocorrelation (the one summary.json reports). With c0 = (1/n) sum (x - mean)^2 and the sample autocorrelation
rho(t) = c(t)/c0, the integrated autocorrelation time in samples is
    tau = 1 + 2 sum_{t=1}^{W} rho(t)          (n/tau independent samples: tau = 1 for white noise,
                                                (1+a)/(1-a) for an AR(1) series of coefficient a)
and SE^2 = sigma^2 tau / n. Both sigma^2 and tau must come from the sample mean, not the true one, which lowers
every c(t) by about var(mean) = sigma^2 tau/n: c0 by that, the window sum S = c0 tau(W) = sum_{|t|<=W} c(t) by
2W+1 times that. Undone: SE^2 = S/(n - 2W - 1), and the reported tau = n tau(W)/(n - 2W - 1 + tau(W)) (so that
SE^2 = c0 tau/(n - tau)); without it 100-sample AR(1) series of a = 0.5 come out 15 % low.

Window rule (Sokal's self-consistent window): W is the smallest lag with W >= WINDOW_C and W >= WINDOW_C tau(W). A
longer window adds noise to tau (its variance grows as (2W+1)/n), a shorter one cuts off correlation (the bias
falls as exp(-W/tau)); WINDOW_C = 5 leaves < 1 % bias for exponential decay. The minimum of WINDOW_C lags keeps an
anticorrelated series (tau < 1) from being cut after one or two lags.

Blocking (Flyvbjerg & Petersen 1989): the series is averaged in pairs again and again; at level k the n_k block
means give se_k = sqrt(c0_k/(n_k - 1)), with its own uncertainty se_k/sqrt(2 (n_k - 1)). se_k grows with k while
blocks are shorter than the correlation and then levels off. Plateau rule: the first level, of at least
MIN_BLOCKS blocks, whose next two levels (when they still hold MIN_BLOCKS blocks; at least one must) differ from it
by less than its own uncertainty (in either direction: an anticorrelated series falls to its plateau). A
cross-check of the first; it needs blocks much longer than tau (biased low by ~tau/block) and refuses more often.

Reliability. An estimate is given only when it can be trusted to about +-50 %: at least MIN_SAMPLES samples, a
window reached within n/4 lags, at least MIN_EFFECTIVE independent samples, and a relative uncertainty of the SE
of at most MAX_REL_ERROR, estimated as sqrt(((2W + 1) + tau)/(2n)) (Madras & Sokal's variance of tau, halved for
the square root, plus that of c0). The independent samples are counted with the longest correlation the series
shows: tau, the largest tau(W') for W' <= W, and twice the lag where rho first falls below 1/e (tau for
exponential decay, 1.1 tau for a smooth Gaussian one); a drift over the whole series otherwise passes for a short
correlation once rho(t) turns negative. (An AR(1) reading of rho(1) alone, (1 + rho(1))/(1 - rho(1)), refused every
well-resolved series of the DEM: F sampled every 2 ms has rho(1) ~ 0.9 but tau ~ 4 samples.) Otherwise sem is NaN
and `reason` says why and what to change (a longer window, or more samples). Last, the series must look stationary
(Geweke's test): the mean of its first DRIFT_HEAD and that of its last DRIFT_TAIL may differ by at most MAX_DRIFT_Z
standard errors of that difference (from the last segment's variance and tau).

It does not catch every transient. LayerRestoringForce re-assigns the spheres to layers at the start of the window
(the paper's protocol), and the restoring force's answer to the new layers is averaged in: in the tiny box of flow
(a) (4 x 3 x 8 d_l) F_l's first samples after it were 6.3, 4.9, 3.4, 2.3 against a mean of 1.3, decaying over ~10
ms; Geweke's test flags 2 of 10 seeds, and the others' SEs come out 1.4x the scatter between seeds (with the first
10 ms left out, scatter/SE = 1.08 +- 0.26). re-assigning before the window (--reassign-time) keeps it out: 0.99 +- 0.31 (6 seeds).

What it gives on AR(1) series (300 seeds each, tests/stats and validation of this module): with n/tau >= 30 it
reports >= 90 % of the time, the mean SE within 6 % of the exact one and 90-97 % of the +-1.96 SE intervals holding
the true mean; with n/tau ~ 10 it refuses >= 90 % of the time. In between (n/tau ~ 20) about half get through and
those are low (by ~25 % on average): a reported SE from fewer than ~30 correlation times is a floor.
"""
import math
from dataclasses import asdict, dataclass

import numpy as np

WINDOW_C = 5          # window W >= WINDOW_C tau(W), and W >= WINDOW_C
MIN_SAMPLES = 4 * WINDOW_C  # below this no estimate is attempted: the smallest window must fit in n/4
MAX_REL_ERROR = 0.5   # an SE less certain than this is not reported
MIN_EFFECTIVE = 20     # fewer independent samples (n over the largest tau seen inside the window): not reported
DRIFT_HEAD, DRIFT_TAIL = 0.1, 0.5  # Geweke's segments: the first 10 % against the last 50 %
MAX_DRIFT_Z = 3.0     # their means apart by more standard errors than this: not stationary (0.3 % false alarms if normal)
MIN_BLOCKS = 16       # blocking levels with fewer blocks are too noisy to read a plateau from


@dataclass
class Estimate:
    """The mean of a series and its standard error. sem is NaN unless reliable; sem_raw keeps what the formula
    gave (also when it is not to be trusted), for diagnostics."""
    n: int                 # finite samples
    mean: float
    std: float             # sample standard deviation (n - 1)
    sem: float             # standard error of the mean (NaN unless reliable)
    tau: float             # integrated autocorrelation time [samples] (blocking: implied by its SE)
    window: int            # autocorrelation: the window W [lags]; blocking: the block length [samples]
    rel_error: float       # estimated relative uncertainty of sem
    reliable: bool
    reason: str            # why not reliable ('' when reliable)
    method: str
    sem_raw: float = math.nan

    @property
    def n_eff(self):
        return self.n / self.tau if self.tau > 0 else math.nan

    def as_dict(self):
        d = asdict(self)
        d["n_eff"] = self.n_eff
        return d


def _prepare(x):
    """(finite values as float64, reason or '') of a 1-D series; NaN inside a series breaks its time structure."""
    x = np.asarray(x, dtype=float)
    if x.ndim != 1:
        raise ValueError("a time series must be 1-D, got shape %s" % (x.shape,))
    ok = np.isfinite(x)
    if not ok.any():
        return x[:0], "no finite samples"
    if not ok.all():
        return x[ok], "%d of %d samples are NaN or infinite: the series has gaps" % (len(x) - ok.sum(), len(x))
    return x, ""


def _unreliable(x, reason, method, **kw):
    n = len(x)
    return Estimate(n=n, mean=float(x.mean()) if n else math.nan, std=float(x.std(ddof=1)) if n > 1 else math.nan, sem=math.nan,
                    tau=kw.get("tau", math.nan), window=kw.get("window", 0), rel_error=kw.get("rel_error", math.nan), reliable=False,
                    reason=reason, method=method, sem_raw=kw.get("sem_raw", math.nan))


def autocorrelation(x):
    """Sample autocorrelation rho(t), t = 0..n-1, of a 1-D series: c(t)/c(0) with c(t) = (1/n) sum (x_i - m)(x_{i+t} - m)
    (the biased, positive-definite estimate), by FFT. A constant series gives NaN."""
    x = np.asarray(x, float)
    n = len(x)
    d = x - x.mean()
    size = 1 << (2 * n - 1).bit_length()  # zero-padded: a linear, not circular, correlation
    f = np.fft.rfft(d, size)
    c = np.fft.irfft(f * np.conj(f), size)[:n] / n
    with np.errstate(invalid="ignore", divide="ignore"):
        return c / c[0]


def integrated_time(rho, c=WINDOW_C):
    """(tau, W, found): tau = 1 + 2 sum_{t=1}^{W} rho(t) at the smallest W >= c with W >= c tau(W), searched up to
    W = len(rho)/4 (beyond, the sample mean's bias, 2W+1 in n, is a large correction and fewer than MIN_EFFECTIVE
    correlation times fit in the series anyway); found is False (and tau, W those at the last lag tried) when no
    such window exists."""
    n = len(rho)
    taus = 1 + 2 * np.cumsum(rho[1:])  # taus[W-1] = tau(W)
    last = max(1, n // 4)
    for W in range(int(math.ceil(c)), last + 1):
        if W >= c * taus[W - 1]:
            return float(taus[W - 1]), W, True
    return float(taus[last - 1]) if n > 1 else math.nan, last, False


def efold_time(rho):
    """The lag [samples] at which rho(t) first falls below 1/e, interpolated linearly (inf if it never does): 1/|ln a|
    for an AR(1) series, so that twice it is ~tau for exponential decay, and ~1.1 tau for a smooth (Gaussian) one."""
    below = np.nonzero(rho < math.exp(-1))[0]
    if not len(below):
        return math.inf
    t = int(below[0])
    if t == 0:
        return 0.0
    r0, r1 = rho[t - 1], rho[t]
    return t - 1 + (r0 - math.exp(-1)) / (r0 - r1)


def drift_z(x, c0, tau):
    """Geweke's test of stationarity: (mean of the first DRIFT_HEAD of x - mean of the last DRIFT_TAIL) over the
    standard error of that difference, both segments' SEs from the last segment's variance and correlation time (the
    later part of a window is the likelier to be stationary, and a transient inflates the whole series' own); the
    whole series' c0 and tau where the last segment is too short for them."""
    n = len(x)
    a, b = x[:max(1, int(DRIFT_HEAD * n))], x[n - max(1, int(DRIFT_TAIL * n)):]
    cb = float(((b - b.mean()) ** 2).mean())
    if len(b) >= MIN_SAMPLES and cb > 0:
        tw, W, found = integrated_time(autocorrelation(b))
        if found and tw > 0:
            c0, tau = cb, tw * len(b) / (len(b) - 2 * W - 1 + tw)
    var = c0 * max(tau, 1.0 / n) * (1.0 / len(a) + 1.0 / len(b))
    return float((a.mean() - b.mean()) / math.sqrt(var)) if var > 0 else 0.0


def mean_error(x, c=WINDOW_C, max_rel_error=MAX_REL_ERROR, min_samples=MIN_SAMPLES, min_effective=MIN_EFFECTIVE):
    """The mean of series x and its standard error by the autocorrelation method (module doc)."""
    x, gap = _prepare(x)
    method = "autocorrelation"
    if gap:
        return _unreliable(x, gap, method)
    n = len(x)
    if n < min_samples:
        return _unreliable(x, "only %d samples: too few for an error estimate (need >= %d; sample more often or average longer)"
                           % (n, min_samples), method)
    c0 = float(((x - x.mean()) ** 2).mean())
    if c0 == 0:  # a constant series (k = 0 gives F = cos(theta) exactly): its mean is exact
        return Estimate(n=n, mean=float(x[0]), std=0.0, sem=0.0, tau=math.nan, window=0, rel_error=0.0, reliable=True,
                        reason="", method=method, sem_raw=0.0)
    rho = autocorrelation(x)
    tau_w, W, found = integrated_time(rho, c)
    tau = tau_w * n / (n - 2 * W - 1 + tau_w) if tau_w > 0 else tau_w  # the sample mean's bias undone (module doc); 2W+1 <= n/2+1
    # the longest correlation the series shows: a slow drift can look short once rho(t) turns negative, so also the
    # largest tau(W') over W' <= W and twice the 1/e time of rho (module doc)
    peak = max(tau, float((1 + 2 * np.cumsum(rho[1:W + 1])).max()), 2 * efold_time(rho))
    rel = math.sqrt(((2 * W + 1) + max(tau, 0.0)) / (2.0 * n))
    raw = math.sqrt(c0 * tau_w / (n - 2 * W - 1)) if tau_w > 0 else math.nan
    kw = dict(tau=tau, window=W, rel_error=rel, sem_raw=raw)
    if not found:
        return _unreliable(x, "the autocorrelation does not die out within the series (no window W >= %g tau(W) up to n/4 = %d "
                           "lags): the samples are correlated over most of the window; average longer" % (c, n // 4), method, **kw)
    if not tau > 0:
        return _unreliable(x, "estimated correlation time %.3g <= 0 samples: too noisy to use; average longer" % tau, method, **kw)
    if n < min_effective * peak:
        return _unreliable(x, "%d samples hold only %.1f independent ones (correlation up to %.2g samples; need >= %d): average "
                           "longer" % (n, n / peak, peak, min_effective), method, **kw)
    if rel > max_rel_error:
        return _unreliable(x, "the error estimate itself is uncertain by %.0f %% (> %.0f %%): %d samples of correlation time "
                           "%.2g samples are too few; average longer or sample more often" % (100 * rel, 100 * max_rel_error, n, tau),
                           method, **kw)
    z = drift_z(x, c0, tau)
    if abs(z) > MAX_DRIFT_Z:
        return _unreliable(x, "not stationary: the mean of the first %d %% of the window differs from that of the last %d %% by %.1f "
                           "standard errors (> %g): a transient at the start of the window (the layers' re-assignment, or a flow "
                           "still developing); start averaging later" % (100 * DRIFT_HEAD, 100 * DRIFT_TAIL, z, MAX_DRIFT_Z), method, **kw)
    return Estimate(n=n, mean=float(x.mean()), std=float(x.std(ddof=1)), sem=raw, tau=tau, window=W, rel_error=rel, reliable=True,
                    reason="", method=method, sem_raw=raw)


def blocking_levels(x):
    """Per blocking level k (blocks of 2^k samples): (block length, n_k, se_k, its uncertainty), while n_k >= 2."""
    y = np.asarray(x, float)
    out = []
    b = 1
    while len(y) >= 2:
        nk = len(y)
        se = math.sqrt(((y - y.mean()) ** 2).mean() / (nk - 1))
        out.append((b, nk, se, se / math.sqrt(2 * (nk - 1))))
        m = nk // 2
        y = 0.5 * (y[0:2 * m:2] + y[1:2 * m:2])
        b *= 2
    return out


def blocking_error(x, min_blocks=MIN_BLOCKS, max_rel_error=MAX_REL_ERROR, min_samples=MIN_SAMPLES):
    """The mean of series x and its standard error by blocking, with the plateau rule of the module doc."""
    x, gap = _prepare(x)
    method = "blocking"
    if gap:
        return _unreliable(x, gap, method)
    n = len(x)
    if n < max(min_samples, 2 * min_blocks):
        return _unreliable(x, "only %d samples: blocking needs >= %d (two levels of %d blocks)" % (n, max(min_samples, 2 * min_blocks), min_blocks),
                           method)
    levels = [lv for lv in blocking_levels(x) if lv[1] >= min_blocks]
    s2 = float(x.var(ddof=1))
    for k, (b, nk, se, err) in enumerate(levels):
        later = levels[k + 1:k + 3]
        if later and all(abs(lv[2] - se) < err for lv in later):  # abs: anticorrelated series fall towards the plateau
            tau = n * se ** 2 / s2 if s2 > 0 else math.nan
            rel = err / se if se > 0 else 0.0
            if rel > max_rel_error:
                break
            return Estimate(n=n, mean=float(x.mean()), std=math.sqrt(s2), sem=se, tau=tau, window=b, rel_error=rel, reliable=True,
                            reason="", method=method, sem_raw=se)
    last = levels[-1]
    return _unreliable(x, "no plateau in the blocking estimates with >= %d blocks: blocks of %d samples are still shorter than the "
                       "correlation; average longer" % (min_blocks, last[0]), method, window=last[0], sem_raw=last[2])


def layer_errors(series_values):
    """Estimates of each layer's series: series_values is [per layer: [per sample]] (LayerRestoringForce.series()'s
    'F_l' or 'F_s'). Returns a list of Estimate."""
    return [mean_error(v) for v in series_values]


def profile_mean_series(series_values, layers):
    """Per sample, the mean over the given layers (indices) of their values: the series whose mean is the
    interior mean of summary.json; its SE accounts for the layers' correlation with each other."""
    a = np.asarray([series_values[i] for i in layers], float)
    if a.size == 0:
        return np.zeros(0)
    return a.mean(axis=0)


def standard_error(sem, std, tau, n):
    """The standard error of a time average from what summary.json keeps of its series (a layer's F_x_sem, F_x_std,
    F_x_tau and n_samples; scalars or arrays, NaN for a missing value). Returns (se, own), arrays:
      own = True   sem, mean_error's own estimate, where it gave one;
      own = False  where it refused (too few independent samples, a drift): std sqrt(max(tau, 1)/n) with the tau it
                   measured, a looser estimate (on AR(1) series of 100 samples and tau 9, refused 92 % of the time: right
                   on average, +-40 % from series to series, low once tau nears the window: tests/stats).
    se is NaN where neither exists (no sem and no tau: a series with gaps or under 20 samples, or none recorded; or no
    std, or n <= 0): such a value has no error to judge it by."""
    sem, std, tau, n = (np.asarray(v, dtype=float) for v in (sem, std, tau, n))
    own = np.isfinite(sem)
    with np.errstate(invalid="ignore", divide="ignore"):
        loose = std * np.sqrt(np.maximum(tau, 1.0) / np.where(n > 0, n, np.nan))
    return np.where(own, sem, loose), own


def mean_of_independent_error(se):
    """Standard error of the plain mean of independent values (e.g. a flow's interior layers) with standard errors se:
    sqrt(sum se^2) / n. NaN where any value has no error (NaN): the mean then has none either."""
    se = np.asarray(se, dtype=float)
    return float(np.sqrt(np.sum(se ** 2)) / se.size) if se.size else math.nan


def layer_standard_errors(layers, name):
    """standard_error of column `name` ('F_l', 'F_s') over summary.json's layers (dicts, None for a missing value).
    A summary with no `name`_tau at all (written before the series were kept, or a synthetic one) counts its samples
    as independent (tau = 1: std/sqrt(n), which understates the error of correlated samples)."""
    col = lambda k: np.array([np.nan if l.get(k) is None else float(l[k]) for l in layers], dtype=float)
    tau = col(name + "_tau") if any(name + "_tau" in l for l in layers) else np.ones(len(layers))
    return standard_error(col(name + "_sem"), col(name + "_std"), tau, col("n_samples"))
