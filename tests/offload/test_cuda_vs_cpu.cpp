// The CUDA contact system against the CPU reference: same bits for the same input, in both modes (contacts
// only, and resident with fields, planes and a pressure-driven lid), through rebuilds and save/load.
// Exits with 77 (CTest: skipped) where there is no CUDA build or no device.
#include "Beds.hpp"

#include "offload/SystemCommon.hpp"
#include "../Refusal.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>

using namespace segforce::offload;

namespace {

struct Case {
	bench::Bed             bed;
	std::vector<PlaneWall> planes;
	LayerRestoring         lrf;
	StreamwiseStabilizer   vps;
};

// A settled R = 3 bed under a frictional top plane and a smooth lid, with layer and stabilizer fields.
Case makeCase(long n, unsigned seed)
{
	Case       c;
	c.bed      = bench::looseBed(n, 3.0, 4e-3, 0.3, seed);
	auto sys   = makeCpuSystem(0);
	sys->configure(bench::paperSettings(c.bed, 3e-6, 2e-4));
	bench::settle(*sys, c.bed, 20, 3000);
	bench::Bed& b = c.bed;
	const double top = b.topOfBed();
	for (std::size_t i = 0; i < b.size(); ++i)
		if (b.kind[i] == 0) b.vx[i] = 2.0 * b.z[i] / top;
	PlaneWall lid = bench::paperPlane(-1, top - 1e-4);
	lid.mass = 0.05, lid.applied = -5.0, lid.damping = 0; // SmoothWall's default (NaN there means 0; setPlanes wants a number)
	PlaneWall rough = bench::paperPlane(-1, top + 2e-3);
	rough.tan2Friction = 0.25, rough.vx = 1;
	c.planes = { lid, rough };
	const int L = 6;
	c.lrf.k = 100, c.lrf.nLayers = L;
	c.lrf.layer.assign(b.size(), -1), c.lrf.large.assign(b.size(), 0), c.lrf.nLarge.assign(L, 0), c.lrf.nSmall.assign(L, 0);
	for (std::size_t i = 0; i < b.size(); ++i)
		if (b.kind[i] == 0) {
			c.lrf.layer[i] = std::min(L - 1, int(L * b.z[i] / top)), c.lrf.large[i] = b.r[i] > 1.5e-3;
			++(c.lrf.large[i] ? c.lrf.nLarge : c.lrf.nSmall)[c.lrf.layer[i]];
		}
	c.vps.z0 = -0.01, c.vps.dz = (top + 0.02) / 1000, c.vps.member.assign(b.size(), 0);
	for (int i = 0; i <= 1000; ++i)
		c.vps.u.push_back(std::max(0., 2.0 * (c.vps.z0 + i * c.vps.dz) / top)), c.vps.kv.push_back(0.01 + 0.02 * i / 1000);
	for (std::size_t i = 0; i < b.size(); ++i)
		c.vps.member[i] = b.kind[i] == 0;
	return c;
}

std::unique_ptr<ContactSystem> cuda()
{
	std::string why;
	auto        s = makeCudaSystem(why);
	if (!s) ADD_FAILURE() << why;
	return s;
}

void prepare(ContactSystem& s, const Case& c, bool fields)
{
	s.configure(bench::paperSettings(c.bed, 3e-6, 2e-4));
	s.setParticles(c.bed.particles());
	s.setMotion(c.bed.motion({ 0, 0, -9.81 }));
	s.setPlanes(c.planes);
	if (fields) s.setFields(&c.lrf, &c.vps);
	c.bed.toState(s.hostState());
}

void expectSame(const double* a, const double* b, std::size_t n, const char* what)
{
	std::size_t differ = 0, first = n;
	for (std::size_t k = 0; k < n; ++k)
		if (!(a[k] == b[k]) && !(a[k] != a[k] && b[k] != b[k])) {
			if (first == n) first = k;
			++differ;
		}
	EXPECT_EQ(differ, 0u) << what << ": " << differ << " of " << n << " values differ, first at " << first << " (" << a[first] << " vs " << b[first] << ")";
}

} // namespace

TEST(CudaVsCpu, ContactsOnlyStepsAgreeBitForBit)
{
	const Case c   = makeCase(4000, 11);
	auto       cpu = makeCpuSystem(0), gpu = cuda();
	ASSERT_TRUE(gpu);
	prepare(*cpu, c, false), prepare(*gpu, c, false);
	const std::size_t n = c.bed.size();
	const Motion      m = c.bed.motion({ 0, 0, -9.81 });
	for (int step = 0; step < 300; ++step) { // host integration between the steps, identical for both
		cpu->computeForces(), gpu->computeForces();
		expectSame(cpu->hostForces(), gpu->hostForces(), 6 * n, "forces");
		for (int k = 0; k < 2; ++k) {
			EXPECT_EQ(cpu->planeReaction(k).x, gpu->planeReaction(k).x);
			EXPECT_EQ(cpu->planeReaction(k).z, gpu->planeReaction(k).z);
		}
		if (::testing::Test::HasFailure()) break;
		for (ContactSystem* s : { cpu.get(), gpu.get() }) {
			double*       st = s->hostState();
			const double* f  = s->hostForces();
			for (std::size_t q = 0; q < n; ++q) {
				V3 x = { st[q], st[n + q], st[2 * n + q] }, v = { st[3 * n + q], st[4 * n + q], st[5 * n + q] }, w = { st[6 * n + q], st[7 * n + q], st[8 * n + q] };
				leapfrog(3e-6, m.gravity, m.damping, c.bed.mass(q), m.inertia[q], m.blockedDOFs[q], { f[q], f[n + q], f[2 * n + q] }, { f[3 * n + q], f[4 * n + q], f[5 * n + q] }, x, v, w);
				st[q] = x.x, st[n + q] = x.y, st[2 * n + q] = x.z, st[3 * n + q] = v.x, st[4 * n + q] = v.y, st[5 * n + q] = v.z;
				st[6 * n + q] = w.x, st[7 * n + q] = w.y, st[8 * n + q] = w.z;
			}
		}
	}
	std::vector<ContactRecord> a, b;
	cpu->contacts(a), gpu->contacts(b);
	ASSERT_EQ(a.size(), b.size());
	for (std::size_t k = 0; k < a.size(); ++k) {
		ASSERT_EQ(a[k].id1, b[k].id1);
		ASSERT_EQ(a[k].id2, b[k].id2);
		ASSERT_EQ(a[k].shearForce.x, b[k].shearForce.x);
		ASSERT_EQ(a[k].force.z, b[k].force.z);
	}
	std::printf("contacts-only: %zu spheres, %zu contacts, %ld/%ld rebuilds, %zu candidate pairs, %.1f MiB on the device\n", n, a.size(),
	            cpu->timings().rebuilds, gpu->timings().rebuilds, gpu->candidatePairs(), gpu->deviceBytes() / 1048576.0);
}

TEST(CudaVsCpu, ResidentStepsWithFieldsAndLidAgreeBitForBit)
{
	const Case c   = makeCase(6000, 12);
	auto       cpu = makeCpuSystem(0), gpu = cuda();
	ASSERT_TRUE(gpu);
	prepare(*cpu, c, true), prepare(*gpu, c, true);
	std::vector<PlaneWall> pc = c.planes, pg = c.planes;
	for (int round = 0; round < 4; ++round) {
		cpu->advance(150, pc), gpu->advance(150, pg);
		expectSame(cpu->hostState(), gpu->hostState(), 9 * c.bed.size(), "state");
		ASSERT_EQ(pc[0].z, pg[0].z);
		ASSERT_EQ(pc[0].vz, pg[0].vz);
	}
	EXPECT_NE(pc[0].z, c.planes[0].z); // the lid moved
	// a checkpoint taken on the GPU continues on the CPU, and the reverse
	std::vector<SavedContact> hc, hg;
	cpu->saveHistory(hc), gpu->saveHistory(hg);
	ASSERT_EQ(hc.size(), hg.size());
	auto cpu2 = makeCpuSystem(0), gpu2 = cuda();
	bench::Bed now = c.bed;
	now.fromState(cpu->hostState());
	for (ContactSystem* s : { cpu2.get(), gpu2.get() }) {
		s->configure(bench::paperSettings(now, 3e-6, 2e-4));
		s->setParticles(now.particles());
		s->loadHistory(s == cpu2.get() ? hg : hc);
		s->setMotion(now.motion({ 0, 0, -9.81 }));
		s->setPlanes(pc);
		s->setFields(&c.lrf, &c.vps);
		std::copy(cpu->hostState(), cpu->hostState() + 9 * now.size(), s->hostState());
	}
	std::vector<PlaneWall> p1 = pc, p2 = pc;
	cpu2->advance(100, p1), gpu2->advance(100, p2), cpu->advance(100, pc);
	expectSame(cpu->hostState(), cpu2->hostState(), 9 * now.size(), "state after CPU reload of a GPU checkpoint");
	expectSame(cpu->hostState(), gpu2->hostState(), 9 * now.size(), "state after GPU reload of a CPU checkpoint");
}

// What the flows with rough walls, a ForceEngine and NewtonIntegrator's damping add: a rough lid (a layer of wall
// spheres moving as one rigid body, free along z under an applied force and gravity, driven along x), a constant
// force on some spheres, damping, and a stabilizer table whose node 0 is not the base's.
TEST(CudaVsCpu, ResidentStepsWithRoughLidDampingAndForcesAgreeBitForBit)
{
	Case        c = makeCase(4000, 14);
	bench::Bed& b = c.bed;
	const double      rMax = *std::max_element(b.r.begin(), b.r.end());
	const std::size_t first = b.size();
	bench::addWallLayer(b, rMax, b.topOfBed() + rMax + 1e-4, 2, 0.5);
	c.lrf.layer.resize(b.size(), -1), c.lrf.large.resize(b.size(), 0), c.vps.member.resize(b.size(), 0);
	c.vps.first = 3, c.vps.z0 -= 3 * c.vps.dz;
	RigidWall lid;
	for (std::size_t i = first; i < b.size(); ++i)
		lid.members.push_back(int(i));
	lid.mass = 0.05, lid.freeAxes = 4, lid.vel = { 0.5, 0, 0 }, lid.applied = { 0, 0, -5 };
	Motion m = b.motion({ 0, 0, -9.81 });
	m.damping = 0.3;
	m.force.assign(b.size(), { 0, 0, 0 });
	for (std::size_t i = 0; i < b.size(); i += 7)
		if (b.kind[i] == 0) m.force[i] = { 1e-4, 0, -2e-4 };
	auto cpu = makeCpuSystem(0), gpu = cuda();
	ASSERT_TRUE(gpu);
	for (ContactSystem* s : { cpu.get(), gpu.get() }) {
		s->configure(bench::paperSettings(b, 3e-6, 2e-4));
		s->setParticles(b.particles());
		s->setMotion(m);
		s->setPlanes({});
		s->setFields(&c.lrf, &c.vps);
		s->setRigidWalls({ lid });
		b.toState(s->hostState());
	}
	std::vector<PlaneWall> pc, pg;
	std::vector<RigidWall> wc = { lid }, wg = { lid };
	std::vector<double>    fc, fg;
	double                 moved = 0;
	for (int round = 0; round < 4; ++round) {
		cpu->advance(150, pc, wc, fc), gpu->advance(150, pg, wg, fg);
		expectSame(cpu->hostState(), gpu->hostState(), 9 * b.size(), "state");
		ASSERT_EQ(wc[0].displacement.z, wg[0].displacement.z);
		ASSERT_EQ(wc[0].vel.z, wg[0].vel.z);
		moved += wc[0].displacement.z;
	}
	EXPECT_LT(moved, 0); // the lid came down onto the bed
}

TEST(CudaVsCpu, OpenSpaceAgrees)
{
	Case  c = makeCase(2000, 13);
	auto  cpu = makeCpuSystem(0), gpu = cuda();
	ASSERT_TRUE(gpu);
	for (ContactSystem* s : { cpu.get(), gpu.get() }) {
		Settings st = bench::paperSettings(c.bed, 3e-6, 2e-4);
		st.periodic = false;
		s->configure(st);
		s->setParticles(c.bed.particles());
		s->setMotion(c.bed.motion({ 0, 0, -9.81 }));
		s->setPlanes({});
		c.bed.toState(s->hostState());
	}
	std::vector<PlaneWall> p;
	cpu->advance(200, p), gpu->advance(200, p);
	expectSame(cpu->hostState(), gpu->hostState(), 9 * c.bed.size(), "state");
}

TEST(CudaVsCpu, BothRefuseANonFinitePositionAndAStaleSet)
{
	Case c   = makeCase(2000, 17);
	auto cpu = makeCpuSystem(0), gpu = cuda();
	ASSERT_TRUE(gpu);
	for (ContactSystem* s : { cpu.get(), gpu.get() }) {
		prepare(*s, c, true);
		s->hostState()[2 * c.bed.size() + 11] = std::nan(""); // z of sphere 11
		std::vector<PlaneWall> p = c.planes;
		std::string            why = refusalOf([&] { s->advance(1, p); });
		EXPECT_NE(why.find("sphere #11 has a non-finite position"), std::string::npos) << why;
		// a new set without its fields given again is refused before any step
		s->setParticles(c.bed.particles());
		s->setMotion(c.bed.motion({ 0, 0, -9.81 }));
		c.bed.toState(s->hostState());
		why = refusalOf([&] { s->advance(1, p); });
		EXPECT_NE(why.find("setFields() again"), std::string::npos) << why;
	}
}

int main(int argc, char** argv)
{
	std::string info;
	if (!cudaAvailable(info)) {
		std::printf("SKIPPED: %s\n", info.c_str());
		return 77;
	}
	std::printf("CUDA device: %s\n", info.c_str());
	::testing::InitGoogleTest(&argc, argv);
	return RUN_ALL_TESTS();
}
