"""segforce.stats on synthetic series with a known answer (plain Python, no YADE): white noise (SE = sigma/sqrt(n)),
AR(1) of coefficient a (SE from the exact variance of the mean of n samples, ~ sigma/sqrt(n) sqrt((1+a)/(1-a))),
and short or broken series, which must be refused with a reason instead of given a number. Many seeds per case;
the tolerances are several standard errors of the seed averages they bound (stated beside each)."""
import math
import unittest

import numpy as np

from segforce import stats


def ar1(a, n, seeds, rng, sigma=1.0):
    """seeds independent stationary AR(1) series x_t = a x_{t-1} + e_t of n samples and standard deviation sigma."""
    e = rng.standard_normal((seeds, n))
    x = np.empty_like(e)
    x[:, 0] = e[:, 0] / math.sqrt(1 - a * a)
    for t in range(1, n):
        x[:, t] = a * x[:, t - 1] + e[:, t]
    return sigma * math.sqrt(1 - a * a) * x


def exact_se(a, n, sigma=1.0):
    """Standard error of the mean of n samples of a stationary AR(1) series: var = sigma^2/n [tau - 2a(1 - a^n)/(n (1-a)^2)]."""
    tau = (1 + a) / (1 - a)
    return sigma * math.sqrt((tau - 2 * a * (1 - a ** n) / (n * (1 - a) ** 2)) / n)


class Calibration(unittest.TestCase):
    """Seed averages of the estimate against the exact SE, and the coverage of +-1.96 SE intervals."""

    def check(self, a, n, seeds, ratio_tol, coverage=(0.90, 0.98), sigma=1.0, seed=11, estimator=stats.mean_error, min_reported=0.97):
        rng = np.random.default_rng(seed)
        X = ar1(a, n, seeds, rng, sigma)
        est = [estimator(x) for x in X]
        ok = [e for e in est if e.reliable]
        self.assertGreaterEqual(len(ok) / seeds, min_reported, "%s refused too often at a = %g, n = %d: %s"
                                % (estimator.__name__, a, n, [e.reason for e in est if not e.reliable][:2]))
        se = exact_se(a, n, sigma)
        ratio = np.array([e.sem for e in ok]) / se
        self.assertLess(abs(ratio.mean() - 1), ratio_tol, "mean SE / exact = %.3f (a = %g, n = %d)" % (ratio.mean(), a, n))
        if coverage:
            cov = np.mean([abs(e.mean) < 1.96 * e.sem for e in ok])  # the true mean is 0
            self.assertTrue(coverage[0] <= cov <= coverage[1], "coverage %.3f (a = %g, n = %d)" % (cov, a, n))
        for e in ok:
            self.assertEqual(e.reason, "")
            self.assertTrue(math.isfinite(e.sem) and e.sem > 0)
        return ok

    # white noise: ratio sd ~ 0.08 per seed -> ~0.004 over 400 seeds; 0.03 is ~7 of those (truncation bias is ~1 %)
    def test_white_noise(self):
        ok = self.check(0.0, 1000, 400, 0.03, sigma=2.5)
        taus = np.array([e.tau for e in ok])
        self.assertLess(abs(taus.mean() - 1), 0.05, taus.mean())

    def test_white_noise_blocking(self):
        self.check(0.0, 1024, 300, 0.04, estimator=stats.blocking_error, coverage=None, min_reported=0.8)

    # AR(1) a = 0.5 (tau = 3): ratio sd ~ 0.09 -> ~0.005 over 300 seeds
    def test_ar1_half(self):
        ok = self.check(0.5, 2000, 300, 0.04)
        taus = np.array([e.tau for e in ok])
        self.assertLess(abs(taus.mean() / 3 - 1), 0.06, taus.mean())

    # AR(1) a = 0.9 (tau = 19): ratio sd ~ 0.14 -> ~0.01 over 200 seeds
    def test_ar1_strong(self):
        self.check(0.9, 5000, 200, 0.06)

    def test_ar1_strong_blocking(self):
        # blocks must be >> tau to reach the plateau: biased low by ~tau/block; looser tolerance, and often refused
        self.check(0.9, 8192, 120, 0.10, estimator=stats.blocking_error, coverage=None, min_reported=0.5)

    def test_anticorrelated(self):
        # a = -0.5: tau = 1/3, the SE is smaller than sigma/sqrt(n)
        ok = self.check(-0.5, 1000, 300, 0.06)
        self.assertLess(np.mean([e.sem for e in ok]), 0.7 / math.sqrt(1000))

    def test_moderate_length(self):
        # 300 samples of tau = 3 (100 correlation times): still calibrated
        self.check(0.5, 300, 300, 0.06)

    def test_short_series_are_not_biased_by_their_own_mean(self):
        # 100 samples of tau = 3: the sample mean's fluctuation would bias the SE ~15 % low without its correction.
        # Over every seed (sem_raw, before the reliability rule picks some): ratio sd ~0.25 -> ~0.013 over 400 seeds
        rng = np.random.default_rng(8)
        raw = np.array([stats.mean_error(x).sem_raw for x in ar1(0.5, 100, 400, rng)])
        ratio = raw[np.isfinite(raw)] / exact_se(0.5, 100)
        self.assertGreater(len(ratio), 380)
        self.assertLess(abs(ratio.mean() - 1), 0.08, ratio.mean())

    def test_the_two_methods_agree(self):
        rng = np.random.default_rng(5)
        X = ar1(0.5, 4096, 100, rng)
        both = [(stats.mean_error(x), stats.blocking_error(x)) for x in X]
        both = [(a, b) for a, b in both if a.reliable and b.reliable]
        self.assertGreater(len(both), 50)
        z = np.array([(a.sem - b.sem) / math.hypot(a.sem * a.rel_error, b.sem * b.rel_error) for a, b in both])
        self.assertLess(np.mean(np.abs(z) < 2), 1.0 + 1e-12)
        self.assertGreater(np.mean(np.abs(z) < 2), 0.9, z)


def smooth(n, seeds, rng, ell=3.0):
    """seeds series of n samples: white noise through a Gaussian kernel of width ell samples (a smooth, oversampled
    signal like F of a layer sampled every 2 ms: rho(1) ~ 0.95 but tau ~ 2 sqrt(pi) ell), and their exact SE."""
    half = int(5 * ell)
    g = np.exp(-0.5 * (np.arange(-half, half + 1) / ell) ** 2)
    e = rng.standard_normal((seeds, n + 2 * half))
    x = np.array([np.convolve(r, g, mode="valid") for r in e])
    c = np.correlate(g, g, mode="full")[2 * half:]  # c(t), t = 0 .. 2 half: the kernel's autocorrelation
    t = np.arange(len(c))
    var = (c[0] + 2 * ((1 - t[1:] / n) * c[1:]).sum()) / n
    return x, math.sqrt(var), (c[0] + 2 * c[1:].sum()) / c[0]


class Smooth(unittest.TestCase):
    def test_an_oversampled_smooth_series_is_reported_and_right(self):
        # tau ~ 10.6 samples over 1000 samples: ~94 correlation times; rho(1) = 0.97 would pass for tau = 66 if read as AR(1)
        rng = np.random.default_rng(12)
        X, se, tau = smooth(1000, 200, rng)
        est = [stats.mean_error(x) for x in X]
        ok = [e for e in est if e.reliable]
        self.assertGreater(len(ok) / len(est), 0.9, [e.reason for e in est if not e.reliable][:3])
        ratio = np.array([e.sem for e in ok]) / se
        self.assertLess(abs(ratio.mean() - 1), 0.06, ratio.mean())  # ratio sd ~0.15 -> ~0.011 over 200 seeds
        self.assertLess(abs(np.mean([e.tau for e in ok]) / tau - 1), 0.1)

    def test_efold_time(self):
        for a in (0.5, 0.8, 0.95):
            rho = a ** np.arange(500.0)
            self.assertAlmostEqual(2 * stats.efold_time(rho) / ((1 + a) / (1 - a)), 1, delta=0.12)
        self.assertEqual(stats.efold_time(np.ones(10)), math.inf)
        self.assertAlmostEqual(stats.efold_time(np.array([1.0, 0.0])), 1 - math.exp(-1))  # linear between lags 0 and 1


class Drift(unittest.TestCase):
    def test_a_transient_at_the_start_is_caught(self):
        # AR(1) a = 0.5 with its first 10 % raised by 6 standard errors of that segment: Geweke's test refuses it
        rng = np.random.default_rng(21)
        X = ar1(0.5, 1000, 100, rng)
        X[:, :100] += 6 * math.sqrt(3 / 100)
        est = [stats.mean_error(x) for x in X]
        self.assertGreaterEqual(np.mean([("not stationary" in e.reason) for e in est]), 0.9)
        self.assertTrue(all(math.isnan(e.sem) for e in est if not e.reliable))

    def test_few_false_alarms(self):
        rng = np.random.default_rng(22)
        for a in (0.0, 0.5):
            est = [stats.mean_error(x) for x in ar1(a, 1000, 400, rng)]
            self.assertLess(np.mean([("not stationary" in e.reason) for e in est]), 0.02)


class Refusals(unittest.TestCase):
    def test_few_samples_give_no_number(self):
        rng = np.random.default_rng(2)
        for n in (1, 2, 5, stats.MIN_SAMPLES - 1):
            e = stats.mean_error(rng.standard_normal(n))
            self.assertFalse(e.reliable)
            self.assertTrue(math.isnan(e.sem))
            self.assertIn("only %d samples" % n, e.reason)
            self.assertEqual(e.n, n)
        self.assertTrue(math.isnan(stats.mean_error([]).mean))

    def test_a_short_correlated_series_is_refused(self):
        # 40 samples of tau = 19 are ~2 independent ones: refused (a rare series that looks white by chance gets through)
        rng = np.random.default_rng(3)
        est = [stats.mean_error(x) for x in ar1(0.9, 40, 300, rng)]
        self.assertGreaterEqual(np.mean([not e.reliable for e in est]), 0.98)
        for e in est:
            if not e.reliable:
                self.assertTrue(math.isnan(e.sem))
                self.assertTrue(e.reason)
        # ~10 correlation times: still refused nearly always
        est = [stats.mean_error(x) for x in ar1(0.9, 200, 200, rng)]
        self.assertGreaterEqual(np.mean([not e.reliable for e in est]), 0.9)

    def test_a_drift_is_refused(self):
        # a linear trend plus noise: not stationary within the window
        x = np.linspace(0, 5, 400) + np.random.default_rng(4).standard_normal(400)
        e = stats.mean_error(x)
        self.assertFalse(e.reliable, e)
        self.assertIn("average longer", e.reason)

    def test_short_series_refused_by_blocking(self):
        e = stats.blocking_error(np.random.default_rng(1).standard_normal(20))
        self.assertFalse(e.reliable)
        self.assertTrue(math.isnan(e.sem))

    def test_gaps_and_missing_species(self):
        x = np.random.default_rng(1).standard_normal(200)
        x[50] = np.nan
        e = stats.mean_error(x)
        self.assertFalse(e.reliable)
        self.assertIn("1 of 200 samples", e.reason)
        e = stats.mean_error([np.nan] * 30)  # a layer without one of the species
        self.assertFalse(e.reliable)
        self.assertEqual(e.reason, "no finite samples")
        self.assertEqual(e.n, 0)

    def test_constant_series_is_exact(self):
        e = stats.mean_error(np.full(50, 1.0))  # k = 0: F = cos(theta) in every sample
        self.assertTrue(e.reliable)
        self.assertEqual((e.mean, e.sem), (1.0, 0.0))

    def test_bad_input(self):
        with self.assertRaises(ValueError):
            stats.mean_error(np.zeros((3, 40)))


class SummaryStandardError(unittest.TestCase):
    """stats.standard_error, what the validation reads from summary.json: the run's own SE where it has one, else a
    looser estimate from the measured tau, right on average where std/sqrt(n) is 3x too small."""

    def test_the_floor_of_refused_series(self):
        # AR(1) a = 0.8 (tau = 9) over 100 samples: ~11 independent ones, so mean_error refuses; the estimate from its
        # tau scatters by ~40 % from series to series but is right on average, where std/sqrt(n) is 1/3 of the exact SE
        rng = np.random.default_rng(5)
        X = ar1(0.8, 100, 300, rng)
        est = [stats.mean_error(x) for x in X]
        self.assertGreater(np.mean([not e.reliable for e in est]), 0.9)
        se, own = stats.standard_error([e.sem for e in est], [e.std for e in est], [e.tau for e in est], [e.n for e in est])
        exact = exact_se(0.8, 100)
        naive = np.array([e.std for e in est]) / 10
        self.assertTrue((se[~own] >= naive[~own] - 1e-15).all())  # never below the naive one
        ratio, naive_ratio = np.mean(se[~own]) / exact, np.mean(naive) / exact  # sd of the mean ratio ~0.025 over 300 seeds
        self.assertTrue(0.8 < ratio < 1.2, ratio)
        self.assertLess(naive_ratio, 0.45)

    def test_own_estimate_taken_where_given(self):
        se, own = stats.standard_error([0.1, np.nan, np.nan, np.nan], [1, 1, 1, np.nan], [3, 4, np.nan, 2], [100, 100, 100, 100])
        np.testing.assert_allclose(se[:2], [0.1, 0.2])  # own; 1 sqrt(4/100)
        self.assertTrue(np.isnan(se[2]) and np.isnan(se[3]))  # no sem and no tau; no std
        self.assertEqual(list(own), [True, False, False, False])
        self.assertEqual(float(stats.standard_error(np.nan, 1.0, 0.5, 25)[0]), 0.2)  # tau below 1 counts as 1

    def test_summary_layers(self):
        # a current summary: own, from tau, none (a layer whose series was refused without a tau); an old one: std/sqrt(n)
        new = [{"F_l_sem": 0.1, "F_l_std": 1.0, "F_l_tau": 2.0, "n_samples": 100}, {"F_l_sem": None, "F_l_std": 1.0, "F_l_tau": 4.0, "n_samples": 100},
               {"F_l_sem": None, "F_l_std": 1.0, "F_l_tau": None, "n_samples": 10}]
        se, own = stats.layer_standard_errors(new, "F_l")
        np.testing.assert_allclose(se[:2], [0.1, 0.2])
        self.assertTrue(np.isnan(se[2]))
        old = [{"F_l_std": 1.0, "n_samples": 100}, {"F_l_std": 2.0, "n_samples": 25}]
        np.testing.assert_allclose(stats.layer_standard_errors(old, "F_l")[0], [0.1, 0.4])


    def test_mean_of_independent_layers(self):
        # four independent layers of unequal errors: the error of their plain mean is the scatter of that mean over
        # many draws (sd of a sd estimate over 4000 draws ~1.1 %); a layer without an error leaves the mean without one
        rng = np.random.default_rng(11)
        se = np.array([0.05, 0.1, 0.2, 0.4])
        means = (rng.standard_normal((4000, 4)) * se).mean(axis=1)
        self.assertAlmostEqual(stats.mean_of_independent_error(se) / np.std(means), 1.0, delta=0.05)
        self.assertTrue(math.isnan(stats.mean_of_independent_error([0.1, np.nan])))
        self.assertTrue(math.isnan(stats.mean_of_independent_error([])))


class Pieces(unittest.TestCase):
    def test_autocorrelation_is_the_direct_sum(self):
        x = np.random.default_rng(7).standard_normal(37)
        d = x - x.mean()
        direct = np.array([(d[:len(x) - t] * d[t:]).sum() for t in range(len(x))]) / (d ** 2).sum()
        self.assertTrue(np.allclose(stats.autocorrelation(x), direct, rtol=0, atol=1e-12))

    def test_integrated_time_of_an_exact_ar1_autocorrelation(self):
        for a in (0.0, 0.3, 0.8):
            rho = a ** np.arange(2000.0)
            tau, W, found = stats.integrated_time(rho)
            self.assertTrue(found)
            self.assertGreaterEqual(W, stats.WINDOW_C * tau)
            self.assertAlmostEqual(tau, (1 + a) / (1 - a), delta=0.01 * (1 + a) / (1 - a))  # truncation: 2 a^(W+1)/(1-a)

    def test_blocking_levels_halve(self):
        lv = stats.blocking_levels(np.arange(100.0))
        self.assertEqual([l[1] for l in lv], [100, 50, 25, 12, 6, 3])
        self.assertEqual([l[0] for l in lv], [1, 2, 4, 8, 16, 32])

    def test_profile_mean_series(self):
        v = [[1.0, 2.0, 3.0], [3.0, 4.0, 5.0], [10.0, 10.0, 10.0]]
        self.assertEqual(list(stats.profile_mean_series(v, [0, 1])), [2.0, 3.0, 4.0])
        self.assertEqual(len(stats.profile_mean_series(v, [])), 0)


if __name__ == "__main__":
    unittest.main(verbosity=2)
