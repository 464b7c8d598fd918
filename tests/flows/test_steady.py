"""The steady-state criterion (segforce.steady) on synthetic series, plain Python: an exponential approach plus noise
ends its transient where its drift across a window falls to the noise, a series still drifting is not steady, pure
noise is steady from the start and rarely fails by chance, and the recorder's state survives a checkpoint."""
import math
import unittest
from fractions import Fraction

import numpy as np

from segforce import steady


def approach(t, tau, amplitude, noise, seed):
    """y = 1 - A exp(-t/tau) + noise: a flow settling to its steady value."""
    rng = np.random.default_rng(seed)
    return 1 - amplitude * np.exp(-t / tau) + noise * rng.standard_normal(len(t))


class Criterion(unittest.TestCase):
    def test_exponential_approach_ends_where_its_drift_reaches_the_noise(self):
        tau, A, sigma, T = 1.0, 1.0, 0.01, 1.0
        t = np.arange(0, 12, 0.002)
        # the truth: the window [t, t + T] over which the noise-free series changes by as much as it fluctuates,
        # A exp(-t/tau) (1 - exp(-T/tau)) = sigma
        truth = tau * math.log(A * (1 - math.exp(-T / tau)) / sigma)
        for seed in range(5):
            end = steady.transient_end(t, approach(t, tau, A, sigma, seed), T)
            self.assertIsNotNone(end)
            self.assertLess(abs(end - truth), 0.5 * tau, (seed, end, truth))
        # a slower approach ends later, in proportion
        slow = steady.transient_end(t, approach(t, 2 * tau, A, sigma, 0), T)
        self.assertGreater(slow, end + 2 * tau)

    def test_a_series_still_drifting_is_not_steady(self):
        t = np.arange(0, 10, 0.01)
        rng = np.random.default_rng(1)
        # drifts by 3 noise amplitudes per window to the end
        y = 0.03 * t + 0.01 * rng.standard_normal(len(t))
        self.assertIsNone(steady.transient_end(t, y, 1.0))
        # an exponential approach cut off long before it settles: not steady either
        self.assertIsNone(steady.transient_end(t[:200], approach(t[:200], 1.0, 1.0, 0.01, 2), 1.0))

    def test_pure_noise_is_steady_from_the_start(self):
        t = np.arange(0, 5, 0.01)
        y = 3 + 0.1 * np.random.default_rng(4).standard_normal(len(t))
        self.assertEqual(steady.transient_end(t, y, 0.5), 0.0)
        self.assertEqual(steady.transient_end(t, np.full(len(t), 2.0), 0.5), 0.0)  # no noise, no drift

    def test_a_jump_shorter_than_the_window_is_not_hidden_by_the_scatter_it_causes(self):
        # the paper-size record: the first point before the profile is imposed (u = 0), then the steady value. The drift
        # test alone passes the window from t = 0 (the jump inflates s as much as it tilts the line); with the series'
        # tolerance bounding its fluctuation too, the transient ends at the first record after the jump
        t = np.arange(0, 4, 0.01)
        for seed in range(3):
            y = 8.3 + 0.005 * np.random.default_rng(seed).standard_normal(len(t))
            y[0] = 0.0
            self.assertTrue(steady.window_test(t[:101], y[:101])[0] <= steady.window_test(t[:101], y[:101])[1])
            self.assertEqual(steady.transient_end(t, y, 1.0, tolerance=0.083), t[1])
            # an overshoot of 0.6 over the first 0.11 s ends later than the jump alone
            y[1:12] += 0.6 * np.sin(np.pi * t[1:12] / 0.11)
            self.assertGreater(steady.transient_end(t, y, 1.0, tolerance=0.083), 0.05)
        # steady noise larger than the tolerance (a small box) is no transient: the bound is the record's own late noise
        noisy = 1.0 + 0.01 * np.random.default_rng(6).standard_normal(len(t))
        self.assertEqual(steady.transient_end(t, noisy, 1.0, tolerance=0.005), 0.0)
        noisy[0] = 0.5  # ... and a jump in it still shows
        self.assertEqual(steady.transient_end(t, noisy, 1.0, tolerance=0.005), t[1])

    def test_noise_windows_rarely_fail_by_chance(self):
        # the module's rates for white noise: 6.6 % at 5 points, 0.4 % at 20 (MIN_WINDOW_POINTS)
        rng = np.random.default_rng(7)
        for n, bound in ((5, 0.09), (steady.MIN_WINDOW_POINTS, 0.008)):
            t = np.arange(n) * 0.01
            fails = sum(not steady.is_steady(t, rng.standard_normal(n)) for _ in range(4000))
            self.assertLess(fails / 4000, bound, n)
        # and a drift of 5 noise amplitudes across a window of 20 points is caught
        t = np.arange(20) * 0.01
        self.assertFalse(steady.is_steady(t, np.linspace(0, 5, 20) + rng.standard_normal(20)))

    def test_too_short_a_record_has_no_end(self):
        t = np.arange(0, 0.1, 0.01)
        self.assertIsNone(steady.transient_end(t, np.ones(len(t)), 0.5))  # no complete window

    def test_bad_input_is_refused(self):
        with self.assertRaisesRegex(ValueError, "increase strictly"):
            steady.transient_end([0, 1, 1, 2], [1, 2, 3, 4], 1.0)
        with self.assertRaisesRegex(ValueError, "window must be > 0"):
            steady.transient_end([0, 1, 2], [1, 2, 3], 0)
        with self.assertRaisesRegex(ValueError, "at least 3 points"):
            steady.window_test([0, 1], [1, 2])
        with self.assertRaisesRegex(ValueError, "non-finite"):
            steady.window_test([0, 1, 2], [1, float("nan"), 2])


class RecordedVelocity(unittest.TestCase):
    def test_mass_weighted_velocity_is_exact_and_independent_of_order(self):
        rng = np.random.default_rng(3)
        m = rng.choice([1.0e-4, 1.25e-5], 20000) * (1 + 1e-3 * rng.standard_normal(20000))  # two species' masses [kg]
        u = 2.0 + rng.standard_normal(20000)  # [m/s]
        mean, rms = steady.mass_weighted_velocity(m, u)
        # the oracle: the float products summed exactly (fractions), rounded once
        exact = sum(Fraction(x) for x in m * u)
        self.assertEqual(mean, float(exact) / float(sum(Fraction(x) for x in m)))
        self.assertAlmostEqual(rms, math.sqrt(float(np.sum(m * u * u) / np.sum(m))), delta=1e-12)
        # any order of the spheres gives the same bits (a BLAS dot product need not)
        for seed in range(5):
            order = np.random.default_rng(seed).permutation(len(m))
            self.assertEqual(steady.mass_weighted_velocity(m[order], u[order]), (mean, rms))
        # equal velocities: their value, whatever the masses
        self.assertEqual(steady.mass_weighted_velocity(m, np.full(len(m), 1.5)), (1.5, 1.5))


class Recorder(unittest.TestCase):
    def test_records_on_its_grid_and_survives_a_checkpoint(self):
        dt = 1e-3
        s = steady.Series(0.01, ("u_mean", "lid_height"))
        values = lambda: {"u_mean": time ** 2, "lid_height": 1 + time}
        time = 0.0
        while time < 0.1:
            s.poll(time, dt, values)
            time = round(time + dt, 12)
        self.assertEqual(len(s.t), 10)  # 0, 0.01, ..., 0.09
        self.assertAlmostEqual(s.t[3], 0.03)
        self.assertAlmostEqual(s.values["lid_height"][3], 1.03)
        copy = steady.Series(0.01, ("u_mean", "lid_height"))
        copy.restore(s.state(), time)
        self.assertEqual((copy.k, copy.t, copy.values), (s.k, s.t, s.values))

    def test_a_late_poll_records_once_and_the_grid_goes_on_from_there(self):
        # what CI hit: a record the driver did not stop for (here the first, due at t = 0) must not leave every later
        # record due in the past, which a driver stopping only at future times then never meets on its grid
        dt, s = 3e-6, steady.Series(0.0025, ("u",))
        self.assertTrue(s.poll(0.013, dt, lambda: {"u": 1.0}))
        self.assertAlmostEqual(s.next_time, 0.015)
        self.assertFalse(s.poll(0.014, dt, lambda: {"u": 1.0}))
        self.assertTrue(s.poll(0.015 - 0.4 * dt, dt, lambda: {"u": 1.0}))  # the step nearest the due time
        self.assertAlmostEqual(s.next_time, 0.0175)
        self.assertEqual(len(s.t), 2)

    def test_verdict_flags_averaging_before_the_transient_ends(self):
        s = steady.Series(0.01, ("u_mean",))
        t = np.arange(0, 6, 0.01)
        y = approach(t, 0.5, 1.0, 0.01, 3)
        for ti, yi in zip(t, y):
            s.poll(ti, 1e-4, lambda: {"u_mean": yi})
        early = s.analyse(0.5, avg_start=0.2)
        self.assertTrue(early["steady"])
        self.assertGreater(early["transient_end"], 0.2)
        self.assertTrue(early["averaging_before_steady"])
        self.assertIn("WARNING: not steady before averaging", steady.describe(early))
        late = s.analyse(0.5, avg_start=5.0)
        self.assertFalse(late["averaging_before_steady"])
        self.assertTrue(steady.describe(late).startswith("steady before averaging"))
        self.assertEqual(late["transient_end_s"]["u_mean"], late["transient_end"])

    def test_a_checkpoint_without_a_record_starts_it_at_the_resume(self):
        s = steady.Series(0.01, ("u_mean",))
        s.restore({}, 0.0523)
        self.assertAlmostEqual(s.next_time, 0.06)
        self.assertIn("note", s.analyse(0.05, 0.0))


if __name__ == "__main__":
    unittest.main(verbosity=2)
