"""LayerRestoringForce on frozen configurations: the applied forces, layer membership, normalization."""
import math
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(sys.argv[0])))
from common import O, frozen_mixture, material, run_tests, steps, utils  # noqa: E402
from yade.wrapper import ForceResetter, LayerRestoringForce, NewtonIntegrator  # noqa: E402

import numpy as np  # noqa: E402
import unittest  # noqa: E402

G0 = 9.81


def state(ids):
    z = np.array([O.bodies[i].state.pos[2] for i in ids])
    r = np.array([O.bodies[i].shape.radius for i in ids])
    m = np.array([O.bodies[i].state.mass for i in ids])
    return z, r, m


def expected_forces(z, layer, large, k):
    """Independent evaluation of F_res,i = -k (zbar_i - zbar_j) / N_i, layer by layer."""
    f = np.zeros(len(z))
    for l in np.unique(layer):
        L, S = (layer == l) & large, (layer == l) & ~large
        if L.sum() == 0 or S.sum() == 0:
            continue
        dz = z[L].mean() - z[S].mean()
        f[L] = -k * dz / L.sum()
        f[S] = k * dz / S.sum()
    return f


def applied_fz(ids):
    return np.array([O.forces.f(i)[2] for i in ids])


class FrozenConfiguration(unittest.TestCase):
    def setUp(self):
        self.ids, self.large = frozen_mixture(n=500, seed=7)
        self.k = 100.0
        self.eng = LayerRestoringForce(k=self.k, radiusThreshold=1.5e-3, gravityZ=-G0, layerThickness=0.01, zBottom=0.0,
                                       samplePeriod=1e-6, label="lrf")
        O.engines = [ForceResetter(), self.eng]  # no contacts, no integrator: nothing moves

    def test_forces_match_definition_and_cancel_per_layer(self):
        steps(1)
        z, r, m = state(self.ids)
        layer = np.floor(z / 0.01).astype(int)
        self.assertEqual([self.eng.layerOf(i) for i in self.ids], list(layer))
        want = expected_forces(z, layer, self.large, self.k)
        got = applied_fz(self.ids)
        self.assertTrue(np.all(want != 0), "every layer of this scene holds both species")
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=0)
        for l in np.unique(layer):
            sel = layer == l
            self.assertLess(abs(got[sel].sum()), 1e-12 * np.abs(got[sel]).sum())
        # and nothing in x or y
        self.assertEqual(max(abs(O.forces.f(i)[0]) + abs(O.forces.f(i)[1]) for i in self.ids), 0.0)

    def test_profile_normalization_and_sum_rule(self):
        steps(5)
        z, r, m = state(self.ids)
        layer = np.floor(z / 0.01).astype(int)
        f = expected_forces(z, layer, self.large, self.k)
        p = self.eng.profile()
        self.assertEqual(p["cos_theta"], 1.0)
        for l in range(self.eng.nLayers):
            L, S = (layer == l) & self.large, (layer == l) & ~self.large
            self.assertEqual((p["N_l"][l], p["N_s"][l]), (L.sum(), S.sum()))
            vol = r ** 3
            self.assertAlmostEqual(p["c_l"][l], vol[L].sum() / vol[layer == l].sum(), places=14)
            # F_i = cos(theta) - F_res,i / (mbar_i g0), with each sphere's own mass in mbar_i
            self.assertAlmostEqual(p["F_l"][l], 1 - f[L][0] / (m[L].mean() * G0), places=10)
            self.assertAlmostEqual(p["F_s"][l], 1 - f[S][0] / (m[S].mean() * G0), places=10)
            self.assertEqual(p["n_l"][l], 5)
            self.assertLess(p["F_l_std"][l], 1e-9)  # frozen: every sample the same
            self.assertLess(abs(p["sum_rule_residual"][l]), 1e-12)

    def test_gravity_read_from_newton(self):
        O.engines = [ForceResetter(), LayerRestoringForce(radiusThreshold=1.5e-3, layerThickness=0.01, zBottom=0.0, label="lrf"),
                     NewtonIntegrator(gravity=(G0 * math.sin(0.5), 0, -G0 * math.cos(0.5)))]
        steps(1)
        self.assertAlmostEqual(lrf.profile()["cos_theta"], math.cos(0.5), places=15)


def chunk_ordered_sums(z, slot, slots, chunk=256, group=32):
    """Per-slot sums in the offload's one order (offload/LayerSums.hpp): in index order within a chunk of 256, then
    the chunks of a group of 32 in order, then the groups in order (Python floats are IEEE doubles: the same bits)."""
    n = len(z)
    chunks = (n + chunk - 1) // chunk
    part = [[0.0] * slots for _ in range(chunks)]
    for c in range(chunks):
        for q in range(c * chunk, min(n, (c + 1) * chunk)):
            part[c][slot[q]] += float(z[q])
    sums = [0.0] * slots
    for e in range(slots):
        for g in range(0, chunks, group):
            grp = 0.0
            for c in range(g, min(chunks, g + group)):
                grp += part[c][e]
            sums[e] += grp
    return sums


def forces_from_sums(sums, layer, large, k):
    f = np.zeros(len(layer))
    for l in np.unique(layer):
        nL, nS = int(((layer == l) & large).sum()), int(((layer == l) & ~large).sum())
        dz = sums[2 * l + 1] / nL - sums[2 * l] / nS
        f[(layer == l) & large], f[(layer == l) & ~large] = -k * dz / nL, k * dz / nS
    return f


class ThreadCount(unittest.TestCase):
    """The layers' sums have one order whatever the threads (this file runs with -j 3): 9000 spheres make 36 chunks,
    two groups, and layers that straddle the threads' index ranges. A partial sum per thread, as before, gave runs on
    1 and 2 threads other last bits of the measured F (flow (a), 2.7e5 spheres, 2026-12-22)."""

    def test_one_two_and_three_threads_apply_the_same_bits_in_the_offloads_order(self):
        # tests/engines/CMakeLists.txt starts this file with -j 3; with fewer the engine would quietly run on fewer
        self.assertGreaterEqual(O.numThreads, 3, "run this file with yade -j 3")
        ids, large = frozen_mixture(n=9000, box=(0.06, 0.04, 0.05), seed=11)
        eng = LayerRestoringForce(k=100.0, radiusThreshold=1.5e-3, gravityZ=-G0, layerThickness=0.01, zBottom=0.0, label="lrf_threads")
        O.engines = [ForceResetter(), eng]
        z = np.array([O.bodies[i].state.pos[2] for i in ids])
        layer = np.floor(z / 0.01).astype(int)
        slot, S = list(2 * layer + large.astype(int)), 2 * (int(layer.max()) + 1)
        want = forces_from_sums(chunk_ordered_sums(z, slot, S), layer, large, 100.0)
        for t in (1, 2, 3):
            eng.ompThreads = t
            steps(1)
            self.assertEqual(list(applied_fz(ids)), list(want), "%d thread(s)" % t)
        # the test tells orders apart: two halves summed apart, then added (a thread's partial sums), differ here
        h = len(z) // 2
        halves = [a + b for a, b in zip(chunk_ordered_sums(z[:h], slot[:h], S, chunk=h, group=1),
                                        chunk_ordered_sums(z[h:], slot[h:], S, chunk=len(z) - h, group=1))]
        self.assertNotEqual(list(forces_from_sums(halves, layer, large, 100.0)), list(want))


class Membership(unittest.TestCase):
    def setUp(self):
        self.ids, self.large = frozen_mixture(n=300, seed=11)
        self.eng = LayerRestoringForce(radiusThreshold=1.5e-3, gravityZ=0, layerThickness=0.01, zBottom=0.0,
                                       avgStart=1.0, reassignTime=3.5e-6)
        O.engines = [ForceResetter(), self.eng]

    def move_all(self, dz):
        for i in self.ids:
            p = O.bodies[i].state.pos
            O.bodies[i].state.pos = (p[0], p[1], p[2] + dz)

    def test_fixed_until_reassignment_then_follows_once(self):
        steps(1)  # t = 0: first assignment
        first = [self.eng.layerOf(i) for i in self.ids]
        self.move_all(0.013)  # more than a layer
        steps(3)  # t = 1, 2, 3 us: before reassignTime
        self.assertEqual([self.eng.layerOf(i) for i in self.ids], first)
        self.assertFalse(self.eng.reassigned)
        # forces still follow the original membership
        z, r, m = state(self.ids)
        np.testing.assert_allclose(applied_fz(self.ids), expected_forces(z, np.array(first), self.large, 100.0), rtol=1e-12)
        steps(1)  # t = 4 us >= reassignTime: membership follows z once
        now = [self.eng.layerOf(i) for i in self.ids]
        self.assertTrue(self.eng.reassigned)
        self.assertEqual(now, list(np.floor(z / 0.01).astype(int)))
        self.assertNotEqual(now, first)
        self.move_all(-0.02)
        steps(3)
        self.assertEqual([self.eng.layerOf(i) for i in self.ids], now)


class HardCases(unittest.TestCase):
    def test_one_species_and_empty_layers(self):
        O.reset()
        mat = material()
        # layer 0: large only; layer 1: empty; layer 2: both species; layer 3: small only
        spec = [(0.002, 2e-3), (0.004, 2e-3), (0.022, 2e-3), (0.024, 1e-3), (0.026, 1e-3), (0.034, 1e-3)]
        ids = [O.bodies.append(utils.sphere((0.001 * i, 0, z), r, material=mat)) for i, (z, r) in enumerate(spec)]
        eng = LayerRestoringForce(radiusThreshold=1.5e-3, gravityZ=0, layerThickness=0.01, zBottom=0.0, samplePeriod=1e-6)
        O.engines = [ForceResetter(), eng]
        O.dt = 1e-6
        steps(3)
        p = eng.profile()
        self.assertEqual(eng.nLayers, 4)
        self.assertEqual((p["N_l"], p["N_s"]), ([2, 0, 1, 0], [0, 0, 2, 1]))
        self.assertEqual(p["n_l"], [0, 0, 3, 0])
        for l in (0, 1, 3):
            self.assertTrue(math.isnan(p["F_l"][l]) and math.isnan(p["F_s"][l]))
        self.assertFalse(math.isnan(p["F_l"][2]))
        f = applied_fz(ids)
        self.assertEqual(list(f[[0, 1, 5]]), [0, 0, 0])
        self.assertAlmostEqual(f[2] + f[3] + f[4], 0, places=15)
        self.assertEqual(p["cos_theta"], 0.0)  # g = 0: F-hat still uses g0 = 9.81 for scale
        self.assertAlmostEqual(p["F_l"][2], -f[2] / (O.bodies[ids[2]].state.mass * G0), places=12)

    def test_fixed_and_masked_bodies_take_no_part(self):
        ids, large = frozen_mixture(n=60, seed=5)
        O.bodies[ids[0]].dynamic = False
        O.bodies[ids[1]].mask = 2
        eng = LayerRestoringForce(radiusThreshold=1.5e-3, gravityZ=0, mask=1)
        O.engines = [ForceResetter(), eng]
        steps(1)
        self.assertEqual((eng.layerOf(ids[0]), eng.layerOf(ids[1])), (-1, -1))
        self.assertTrue(all(eng.layerOf(i) >= 0 for i in ids[2:]))
        self.assertEqual(O.forces.f(ids[0]).norm() + O.forces.f(ids[1]).norm(), 0)

    def test_default_layer_thickness_is_two_and_a_half_large_diameters(self):
        ids, large = frozen_mixture(n=200, seed=9)
        eng = LayerRestoringForce(largeMask=4, gravityZ=0)
        for i, l in zip(ids, large):
            O.bodies[i].mask = 5 if l else 1
        O.engines = [ForceResetter(), eng]
        steps(1)
        z, r, m = state(ids)
        p = eng.profile()
        self.assertAlmostEqual(p["layer_thickness"], 2.5 * 2 * r[large].mean(), places=15)
        self.assertAlmostEqual(p["z_bottom"], (z - r).min(), places=15)
        self.assertEqual(sum(p["N_l"]), large.sum())


class ExtremeSizeRatios(unittest.TestCase):
    def check(self, R, **species):
        ids, large = frozen_mixture(n=300, R=R, seed=13)
        for i, l in zip(ids, large):
            O.bodies[i].mask = 5 if l else 1
        eng = LayerRestoringForce(gravityZ=-G0, layerThickness=0.01, zBottom=0.0, samplePeriod=1e-6, **species)
        O.engines = [ForceResetter(), eng]
        steps(3)
        p = eng.profile()
        z, r, m = state(ids)
        want = expected_forces(z, np.floor(z / 0.01).astype(int), large, 100.0)
        np.testing.assert_allclose(applied_fz(ids), want, rtol=1e-12)
        for l in range(eng.nLayers):
            if p["n_l"][l]:
                self.assertTrue(math.isfinite(p["F_l"][l]) and math.isfinite(p["F_s"][l]))
                self.assertLess(abs(p["sum_rule_residual"][l]), 1e-11 * max(1, abs(p["F_l"][l]) + abs(p["F_s"][l])))

    def test_nearly_equal_sizes_told_apart_by_tag(self):
        self.check(1.01, largeMask=4)  # +-10 % spreads overlap: a radius threshold could not tell them apart

    def test_large_size_ratio(self):
        self.check(10.0, radiusThreshold=1e-3)

    def test_one_sphere_of_each_species(self):
        O.reset()
        mat = material()
        a = O.bodies.append(utils.sphere((0, 0, 0.003), 2e-3, material=mat))
        b = O.bodies.append(utils.sphere((0, 0, 0.006), 1e-3, material=mat))
        O.engines = [ForceResetter(), LayerRestoringForce(radiusThreshold=1.5e-3, gravityZ=-G0, layerThickness=0.01, zBottom=0)]
        O.dt = 1e-6
        steps(1)
        self.assertAlmostEqual(O.forces.f(a)[2], -100 * (0.003 - 0.006), places=14)
        self.assertAlmostEqual(O.forces.f(b)[2], 100 * (0.003 - 0.006), places=14)


run_tests()
