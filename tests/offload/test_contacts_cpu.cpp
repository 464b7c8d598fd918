// Tests of the contact offload's CPU reference (gpu/): two-sphere collisions against the spring-dashpot's
// own solution, the Coulomb cone, contact histories through neighbour-list rebuilds, sphere-set changes and
// save/load, periodic images, the candidate list against brute force, plane walls and the resident fields.
#include "Beds.hpp"

#include "offload/SystemCommon.hpp"
#include "../Refusal.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <set>

using namespace segforce::offload;

namespace {

const double kTc = 1.5e-4, kEn = 0.9, kMu = 0.5;

Settings openSpace(double dt, double skin)
{
	Settings s;
	s.law  = ViscElConstants::fromViscEl(kTc, kEn, kEn, std::atan(kMu));
	s.dt   = dt;
	s.skin = skin;
	return s;
}

ParticleSet spheres(const std::vector<double>& radius, double density = 1000)
{
	ParticleSet p;
	for (std::size_t i = 0; i < radius.size(); ++i) {
		p.id.push_back(int(i)), p.radius.push_back(radius[i]);
		p.mass.push_back(density * 4. / 3. * M_PI * std::pow(radius[i], 3)), p.groupMask.push_back(1), p.clump.push_back(-1);
	}
	return p;
}

Motion freeMotion(const ParticleSet& p, V3 g = { 0, 0, 0 })
{
	Motion m;
	m.gravity = g;
	for (std::size_t i = 0; i < p.size(); ++i) {
		const double I = 0.4 * p.mass[i] * p.radius[i] * p.radius[i];
		m.inertia.push_back({ I, I, I }), m.blockedDOFs.push_back(0);
	}
	return m;
}

void setSphere(double* s, int n, int i, V3 x, V3 v, V3 w = { 0, 0, 0 })
{
	s[i] = x.x, s[n + i] = x.y, s[2 * n + i] = x.z, s[3 * n + i] = v.x, s[4 * n + i] = v.y, s[5 * n + i] = v.z;
	s[6 * n + i] = w.x, s[7 * n + i] = w.y, s[8 * n + i] = w.z;
}

// The spring-dashpot m x'' = -(k x + c x') (force clamped at 0, as in ViscEl) integrated with RK4 at a tiny
// step: independent reference for the collision time and restitution actually produced by the law.
void referenceCollision(double meff, double v0, double& duration, double& restitution)
{
	const double lnE = std::log(kEn), k = meff * (M_PI * M_PI + lnE * lnE) / (kTc * kTc), c = -2 * meff * lnE / kTc;
	auto         acc = [&](double x, double v) { return std::max(0., k * x + c * v) * -1 / meff; };
	// duration: while the force pushes (it ends, clamped at zero, slightly before the overlap does)
	double       x = 0, v = v0, t = 0;
	const double h = kTc * 1e-5;
	while (true) {
		const double k1x = v, k1v = acc(x, v);
		const double k2x = v + 0.5 * h * k1v, k2v = acc(x + 0.5 * h * k1x, v + 0.5 * h * k1v);
		const double k3x = v + 0.5 * h * k2v, k3v = acc(x + 0.5 * h * k2x, v + 0.5 * h * k2v);
		const double k4x = v + h * k3v, k4v = acc(x + h * k3x, v + h * k3v);
		x += h / 6 * (k1x + 2 * k2x + 2 * k3x + k4x), v += h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v), t += h;
		if (x < 0 || k * x + c * v <= 0) break;
	}
	duration = t, restitution = -v / v0;
}

// Head-on collision of spheres 0 and 1 (radii r0, r1) approaching at v each; duration and restitution.
void collide(double r0, double r1, double dt, double& duration, double& restitution)
{
	auto        sys = makeCpuSystem(1);
	ParticleSet p   = spheres({ r0, r1 });
	sys->configure(openSpace(dt, 0.2 * std::min(r0, r1)));
	sys->setParticles(p);
	sys->setMotion(freeMotion(p));
	std::vector<PlaneWall> planes;
	sys->setPlanes(planes);
	double* s = sys->hostState();
	const double v = 0.5, gap = 0.3 * r1;
	setSphere(s, 2, 0, { 0, 0, 0 }, { v, 0, 0 });
	setSphere(s, 2, 1, { r0 + r1 + gap, 0, 0 }, { -v, 0, 0 });
	int  pushing = 0;
	bool started = false;
	std::vector<ContactRecord> c;
	for (int step = 0; step < 100000; ++step) {
		sys->advance(1, planes);
		sys->contacts(c);
		if (!c.empty() && squaredNorm(c[0].normalForce) > 0) started = true, ++pushing;
		else if (started)
			break;
	}
	duration    = pushing * dt;
	restitution = (sys->hostState()[3 * 2 + 1] - sys->hostState()[3 * 2 + 0]) / (2 * v);
}

} // namespace

TEST(ContactLaw, StiffnessFromCollisionTimeAndRestitution)
{
	const ViscElConstants c  = ViscElConstants::fromViscEl(kTc, kEn, kEn, std::atan(kMu));
	const double          m  = 1e-4;
	const PairStiffness   k  = pairStiffness(c, m, m);
	const double          me = m / 2, lnE = std::log(kEn);
	EXPECT_NEAR(k.kn, me * (M_PI * M_PI + lnE * lnE) / (kTc * kTc), 1e-12 * k.kn);
	EXPECT_NEAR(k.cn, -2 * me * lnE / kTc, 1e-12 * k.cn);
	EXPECT_NEAR(k.ks / k.kn, 2. / 7., 1e-14);
	EXPECT_NEAR(k.cs / k.cn, 2. / 7., 1e-14);
	EXPECT_NEAR(c.tan2Friction, kMu * kMu, 1e-15);
	// a massless partner takes the other's mass (YADE), a heavy one gives m_eff -> m
	EXPECT_DOUBLE_EQ(pairStiffness(c, m, 0).kn, k.kn);
	EXPECT_NEAR(pairStiffness(c, m, 1e6 * m).kn / k.kn, 2, 1e-5);
}

TEST(ContactLaw, HeadOnCollisionRecoversCollisionTimeAndRestitution)
{
	for (double ratio : { 1.0, 3.0 }) { // equal spheres, and a large and a small one (R = 3)
		const double r0 = 2e-3, r1 = 2e-3 / ratio;
		const double m0 = 1000 * 4. / 3. * M_PI * r0 * r0 * r0, m1 = 1000 * 4. / 3. * M_PI * r1 * r1 * r1;
		double       refT, refE, T, E;
		referenceCollision(m0 * m1 / (m0 + m1), 1.0, refT, refE);
		collide(r0, r1, kTc / 500, T, E);
		SCOPED_TRACE("R = " + std::to_string(ratio));
		// the law's own solution (the clamp of attraction ends contact slightly early): to the time step
		EXPECT_NEAR(T, refT, 1.5 * kTc / 500);
		EXPECT_NEAR(E, refE, 2e-3);
		// and the nominal values of the paper (the force vanishes about 2 % before the half period tc)
		EXPECT_NEAR(T, 1.5e-4, 0.03 * 1.5e-4);
		EXPECT_NEAR(E, 0.9, 0.01);
		std::printf("R = %g: collision %.4f ms (law's own solution %.4f ms), restitution %.5f (%.5f)\n", ratio, T * 1e3, refT * 1e3, E, refE);
	}
	double T, E; // the flows' time step tc/50 still gives them
	collide(2e-3, 2e-3, kTc / 50, T, E);
	EXPECT_NEAR(T, 1.5e-4, 0.05 * 1.5e-4);
	EXPECT_NEAR(E, 0.9, 0.02);
	std::printf("dt = tc/50: collision %.4f ms, restitution %.5f\n", T * 1e3, E);
}

TEST(ContactLaw, CoulombCone)
{
	auto        sys = makeCpuSystem(1);
	ParticleSet p   = spheres({ 2e-3, 2e-3 });
	sys->configure(openSpace(3e-6, 1e-4));
	sys->setParticles(p);
	sys->setPlanes({});
	double*       s = sys->hostState();
	const double  overlap = 2e-5;
	std::vector<ContactRecord> c;
	// slow sliding: sticks at first (elastic + viscous, |F_t| < mu F_n), then slides on the cone
	setSphere(s, 2, 0, { 0, 0, 0 }, { 0, 0, 0 });
	setSphere(s, 2, 1, { 4e-3 - overlap, 0, 0 }, { 0, 0.01, 0 });
	sys->computeForces();
	sys->contacts(c);
	ASSERT_EQ(c.size(), 1u);
	const double Fn = std::sqrt(squaredNorm(c[0].normalForce));
	EXPECT_LT(std::fabs(c[0].force.y), kMu * Fn);
	for (int step = 0; step < 20000; ++step)
		sys->computeForces();
	sys->contacts(c);
	const V3 shear = c[0].shearForce;
	EXPECT_NEAR(std::sqrt(squaredNorm(shear)), kMu * Fn, 1e-12 * Fn); // elastic part on the cone
	EXPECT_NEAR(std::fabs(c[0].force.y), kMu * Fn, 1e-12 * Fn);         // no viscous part while sliding
	EXPECT_LT(c[0].force.y, 0);                                         // opposes sphere 1's sliding along +y
	EXPECT_NEAR(c[0].force.x, Fn, 1e-12 * Fn);
	// reversing the sliding direction turns the force round, through sticking
	setSphere(s, 2, 1, { 4e-3 - overlap, 0, 0 }, { 0, -0.01, 0 });
	for (int step = 0; step < 20000; ++step)
		sys->computeForces();
	sys->contacts(c);
	EXPECT_NEAR(c[0].force.y, kMu * Fn, 1e-12 * Fn);
	// torques: -(c1x x F) on 1, c2x x F on 2, both about z here
	const double* f = sys->hostForces();
	EXPECT_NEAR(f[5 * 2 + 0], f[5 * 2 + 1], 1e-12 * std::fabs(f[5 * 2 + 0]));
}

namespace {

// A settled bidisperse bed (R = 2) of about n spheres over a rough wall, in a periodic cell.
bench::Bed settledBed(long n, unsigned seed)
{
	static std::map<std::pair<long, unsigned>, bench::Bed> cache;
	auto                                                   it = cache.find({ n, seed });
	if (it != cache.end()) return it->second;
	bench::Bed b   = bench::looseBed(n, 2.0, 4e-3, 0.4, seed);
	auto       sys = makeCpuSystem(0);
	sys->configure(bench::paperSettings(b, 3e-6, 2e-4));
	bench::settle(*sys, b, 50, 6000);
	for (std::size_t i = 0; i < b.size(); ++i)
		if (b.kind[i] == 0) b.vx[i] = 0.3 * std::sin(1e3 * b.z[i]), b.vz[i] = 0.05 * std::cos(7e3 * b.x[i]); // keep it moving
	cache[{ n, seed }] = b;
	return b;
}

std::vector<double> run(const bench::Bed& b, double skin, int steps, int chunk, long* rebuilds = nullptr)
{
	auto sys = makeCpuSystem(0);
	sys->configure(bench::paperSettings(b, 3e-6, skin));
	sys->setParticles(b.particles());
	sys->setMotion(b.motion({ 0, 0, -9.81 }));
	std::vector<PlaneWall> planes;
	sys->setPlanes(planes);
	b.toState(sys->hostState());
	for (int s = 0; s < steps; s += chunk)
		sys->advance(std::min(chunk, steps - s), planes);
	if (rebuilds) *rebuilds = sys->timings().rebuilds;
	return std::vector<double>(sys->hostState(), sys->hostState() + 9 * b.size());
}

} // namespace

TEST(NeighbourList, HistorySurvivesRebuildsBitForBit)
{
	const bench::Bed b = settledBed(1500, 1);
	long             rebuildsSmall = 0, rebuildsLarge = 0;
	const auto       a = run(b, 5e-6, 400, 400, &rebuildsSmall); // rebuilt almost every step
	const auto       c = run(b, 1.5e-3, 400, 400, &rebuildsLarge);
	EXPECT_GT(rebuildsSmall, 20 * rebuildsLarge);
	ASSERT_EQ(a.size(), c.size());
	for (std::size_t k = 0; k < a.size(); ++k)
		ASSERT_EQ(a[k], c[k]) << "state entry " << k;
	// and calling advance in pieces changes nothing
	const auto d = run(b, 5e-6, 400, 7);
	for (std::size_t k = 0; k < a.size(); ++k)
		ASSERT_EQ(a[k], d[k]) << "state entry " << k;
}

// A periodic cell only a little wider than the grid's minimum (two cells of c = 2 r_max + skin per axis): the pairs'
// images stay those of the build while the list is kept, so the run matches one rebuilt almost every step, and the
// list is kept over many steps (a guard on the images that fired whenever c > 0.45 L rebuilt it every step).
TEST(NeighbourList, NarrowPeriodicCellKeepsItsListAndItsImages)
{
	const bench::Bed b    = settledBed(1500, 1);
	const double     rMax = *std::max_element(b.r.begin(), b.r.end());
	const double     Lmin = std::min(b.L[0], b.L[1]);
	const double     skin = 0.47 * Lmin - 2 * rMax; // c = 0.47 L along the narrow axis
	ASSERT_GT(skin, 1e-3);
	long       rebuildsSmall = 0, rebuildsWide = 0;
	const auto a = run(b, 5e-6, 400, 400, &rebuildsSmall);
	const auto c = run(b, skin, 400, 400, &rebuildsWide);
	EXPECT_GT(rebuildsSmall, 200);
	EXPECT_LT(rebuildsWide, 40);
	ASSERT_EQ(a.size(), c.size());
	for (std::size_t k = 0; k < a.size(); ++k)
		ASSERT_EQ(a[k], c[k]) << "state entry " << k;
}

TEST(NeighbourList, SaveLoadAndSphereSetChangesKeepHistories)
{
	bench::Bed b = settledBed(1500, 1);
	// a far-away sphere that never touches the bed: removing it must change nothing for the others
	b.add(0.5 * b.L[0], 0.5 * b.L[1], b.L[2] - 3e-3, 1e-3, 0);
	b.vz.back() = 0;
	auto sysA = makeCpuSystem(0), sysB = makeCpuSystem(0);
	for (auto* s : { sysA.get(), sysB.get() }) {
		s->configure(bench::paperSettings(b, 3e-6, 2e-4));
		s->setParticles(b.particles());
		s->setMotion(b.motion({ 0, 0, 0 }));
		s->setPlanes({});
		b.toState(s->hostState());
	}
	std::vector<PlaneWall> planes;
	sysA->advance(300, planes), sysB->advance(150, planes);
	// B: save, rebuild the sphere set without the far sphere, reload, go on
	std::vector<SavedContact> saved;
	sysB->saveHistory(saved);
	EXPECT_GT(saved.size(), b.size()); // a dense bed: more contacts than spheres
	bench::Bed b2 = b;
	b2.fromState(sysB->hostState());
	b2.x.pop_back(), b2.y.pop_back(), b2.z.pop_back(), b2.vx.pop_back(), b2.vy.pop_back(), b2.vz.pop_back(), b2.r.pop_back(), b2.kind.pop_back();
	std::vector<double> w(sysB->hostState() + 6 * b.size(), sysB->hostState() + 9 * b.size());
	auto                sysC = makeCpuSystem(0);
	sysC->configure(bench::paperSettings(b2, 3e-6, 2e-4));
	sysC->setParticles(b2.particles());
	sysC->loadHistory(saved);
	sysC->setMotion(b2.motion({ 0, 0, 0 }));
	sysC->setPlanes({});
	b2.toState(sysC->hostState());
	const std::size_t n2 = b2.size(), n = b.size();
	for (int a = 0; a < 3; ++a)
		for (std::size_t i = 0; i < n2; ++i)
			sysC->hostState()[(6 + a) * n2 + i] = w[a * n + i];
	sysC->advance(150, planes);
	for (int comp = 0; comp < 9; ++comp)
		for (std::size_t i = 0; i < n2; ++i)
			ASSERT_EQ(sysA->hostState()[comp * n + i], sysC->hostState()[comp * n2 + i]) << "component " << comp << " sphere " << i;
}

TEST(NeighbourList, CandidatesContainEveryContactBruteForce)
{
	for (unsigned seed : { 1u, 2u }) {
		const bench::Bed b   = settledBed(1500, seed);
		auto             sys = makeCpuSystem(0);
		sys->configure(bench::paperSettings(b, 3e-6, 2e-4));
		sys->setParticles(b.particles());
		sys->setPlanes({});
		b.toState(sys->hostState());
		sys->computeForces();
		std::vector<ContactRecord> c;
		sys->contacts(c);
		std::set<std::pair<int, int>> got, expect;
		for (const auto& r : c)
			got.insert({ r.id1, r.id2 });
		for (std::size_t i = 0; i < b.size(); ++i)
			for (std::size_t j = i + 1; j < b.size(); ++j) {
				if (b.kind[i] != 0 && b.kind[i] == b.kind[j]) continue; // one clump
				double d[3] = { b.x[j] - b.x[i], b.y[j] - b.y[i], b.z[j] - b.z[i] };
				for (int a = 0; a < 3; ++a)
					d[a] -= b.L[a] * std::rint(d[a] / b.L[a]);
				if (d[0] * d[0] + d[1] * d[1] + d[2] * d[2] < (b.r[i] + b.r[j]) * (b.r[i] + b.r[j])) expect.insert({ int(i), int(j) });
			}
		EXPECT_GT(expect.size(), b.size());
		EXPECT_EQ(got, expect);
	}
}

TEST(Periodic, ImagesAcrossTheCellAndFarUnwrappedPositions)
{
	const double r = 2e-3, L = 0.02, overlap = 3e-5;
	auto         forcesOf = [&](double x0, double x1, double y1) {
                auto     sys = makeCpuSystem(1);
                Settings s   = openSpace(3e-6, 1e-4);
                s.periodic   = true;
                s.cell[0] = s.cell[1] = s.cell[2] = L;
                sys->configure(s);
                sys->setParticles(spheres({ r, r }));
                sys->setPlanes({});
                double* st = sys->hostState();
                setSphere(st, 2, 0, { x0, 0.01, 0.01 }, { 0.1, 0, 0 }, { 0, 0, 30 });
                setSphere(st, 2, 1, { x1, 0.01 + y1, 0.01 }, { -0.1, 0.05, 0 });
                sys->computeForces();
                std::vector<ContactRecord> c;
                sys->contacts(c);
                return c;
	};
	const double gap = 2 * r - overlap;
	const auto   inside = forcesOf(0.005, 0.005 + gap, 1e-4);
	const auto   across = forcesOf(L - 0.5 * gap, 0.5 * gap, 1e-4);              // straddles x = 0 = L
	const auto   far    = forcesOf(0.005 + 1000 * L, 0.005 + gap - 250 * L, 1e-4); // unwrapped far apart
	ASSERT_EQ(inside.size(), 1u);
	ASSERT_EQ(across.size(), 1u);
	ASSERT_EQ(far.size(), 1u);
	const double F = std::sqrt(squaredNorm(inside[0].force));
	for (const auto* c : { &across, &far }) {
		EXPECT_NEAR((*c)[0].force.x, inside[0].force.x, 1e-9 * F);
		EXPECT_NEAR((*c)[0].force.y, inside[0].force.y, 1e-9 * F);
		EXPECT_NEAR((*c)[0].penetration, inside[0].penetration, 1e-9 * overlap);
	}
	// a cell only two grid cells wide (every neighbour cell is the same along that axis)
	auto     sys = makeCpuSystem(1);
	Settings s   = openSpace(3e-6, 1e-4);
	s.periodic   = true;
	s.cell[0] = s.cell[1] = s.cell[2] = 2.05 * (4 * r + 1e-4);
	sys->configure(s);
	sys->setParticles(spheres({ r, r, r }));
	sys->setPlanes({});
	double* st = sys->hostState();
	setSphere(st, 3, 0, { 0.001, 0.001, 0.001 }, {});
	setSphere(st, 3, 1, { 0.001 + gap, 0.001, 0.001 }, {});
	setSphere(st, 3, 2, { 0.001 - gap, 0.001, 0.001 }, {}); // touches 0 from the other side, through the image
	sys->computeForces();
	std::vector<ContactRecord> c;
	sys->contacts(c);
	EXPECT_EQ(c.size(), 2u);
}

TEST(PlaneWall, BounceRecoversCollisionTimeAndRestitution)
{
	auto        sys = makeCpuSystem(1);
	ParticleSet p   = spheres({ 2e-3 });
	sys->configure(openSpace(kTc / 500, 1e-4));
	sys->setParticles(p);
	sys->setMotion(freeMotion(p));
	std::vector<PlaneWall> planes(1);
	planes[0].side = 1, planes[0].z = 0, planes[0].tc = kTc, planes[0].lnEn = std::log(kEn);
	sys->setPlanes(planes);
	setSphere(sys->hostState(), 1, 0, { 0, 0, 2.1e-3 }, { 0, 0, -1.0 });
	int touching = 0;
	for (int step = 0; step < 20000; ++step) {
		sys->advance(1, planes);
		if (std::fabs(sys->planeReaction(0).z) > 0) ++touching;
		else if (touching)
			break;
	}
	double refT, refE;
	referenceCollision(p.mass[0], 1.0, refT, refE); // a rigid wall: m_eff = m
	EXPECT_NEAR(touching * kTc / 500, refT, 1.5 * kTc / 500);
	EXPECT_NEAR(sys->hostState()[5], refE, 2e-3);
	EXPECT_NEAR(sys->hostState()[5], 0.9, 0.01);
}

TEST(PlaneWall, LidUnderPressureAndFrictionalWall)
{
	// a lid with no contacts accelerates under its applied force, its damping taken implicitly (WallLaws.hpp):
	// M (v' - v)/dt = F - c v'
	PlaneWall w;
	w.side = -1, w.z = 1, w.tc = kTc, w.lnEn = std::log(kEn), w.mass = 2, w.applied = -4, w.damping = 0.5;
	double z = 1, v = 0;
	for (int i = 0; i < 10; ++i) {
		movePlane(w, noPlaneSums(), 1e-3);
		v = (2 * v / 1e-3 - 4) / (2 / 1e-3 + 0.5), z += v * 1e-3;
	}
	EXPECT_DOUBLE_EQ(w.z, z);
	EXPECT_DOUBLE_EQ(w.vz, v);
	// on a spring-like bed of stiffness K it comes to rest where the bed holds the applied force (the implicit
	// law's fixed point), here with K and C of 10 spheres of 1e-5 kg and a bed force K (z0 - z) + C (0 - v)
	PlaneWall lid;
	lid.side = -1, lid.z = 0, lid.tc = kTc, lid.lnEn = std::log(kEn), lid.mass = 1e-4, lid.applied = -1;
	double K, C;
	lidContactStiffness(10 * 1e-5, kTc, lid.lnEn, K, C);
	for (int i = 0; i < 20000; ++i) {
		PlaneSums s = noPlaneSums();
		s.mass      = 10 * 1e-5;
		s.force.z   = -(K * (0 - lid.z) + C * (0 - lid.vz)); // the spheres pushed down (negative) by a lid below z0 = 0
		if (lid.z > 0) s = noPlaneSums();                  // out of contact above the bed
		movePlane(lid, s, 3e-6);
	}
	EXPECT_NEAR(lid.z, -1 / K, 1e-6 / K); // K (z0 - z) = P A
	EXPECT_NEAR(lid.vz, 0, 1e-9);
	// a frictional wall drags a sliding sphere with at most mu F_n
	auto        sys = makeCpuSystem(1);
	ParticleSet p   = spheres({ 2e-3 });
	sys->configure(openSpace(3e-6, 1e-4));
	sys->setParticles(p);
	std::vector<PlaneWall> planes(1);
	planes[0].side = 1, planes[0].tc = kTc, planes[0].lnEn = std::log(kEn), planes[0].tan2Friction = 0.25, planes[0].vx = 1;
	sys->setPlanes(planes);
	setSphere(sys->hostState(), 1, 0, { 0, 0, 2e-3 - 1e-5 }, { 0, 0, 0 });
	for (int i = 0; i < 20000; ++i)
		sys->computeForces();
	const double* f = sys->hostForces();
	EXPECT_NEAR(f[0], 0.5 * f[2], 1e-12 * f[2]);
	EXPECT_NEAR(sys->planeReaction(0).x, -f[0], 1e-15);
}

TEST(Motion, DampingAsNewtonIntegrator)
{
	// YADE's NewtonIntegrator: a *= 1 - damping sign(a (v + dt a / 2)), on each axis
	EXPECT_EQ(dampedAcceleration(0.3, 1e-3, -9.81, 0.), -9.81 * 0.7);       // a and v + dt a/2 of one sign: reduced
	EXPECT_EQ(dampedAcceleration(0.3, 1e-3, -9.81, 1.), -9.81 * 1.3);       // opposite: enhanced
	EXPECT_EQ(dampedAcceleration(0.3, 1e-3, 0., 1.), 0.);
	EXPECT_EQ(dampedAcceleration(0., 1e-3, -9.81, 1.), -9.81);
	// a free sphere falling with damping reaches v = dt sum of damped steps; positions follow
	auto        sys = makeCpuSystem(1);
	ParticleSet p   = spheres({ 1e-3 });
	sys->configure(openSpace(1e-4, 1e-4));
	sys->setParticles(p);
	Motion m  = freeMotion(p, { 0, 0, -9.81 });
	m.damping = 0.3;
	m.force.push_back({ 0, 0, 2 * 9.81 * p.mass[0] }); // a constant force (ForceEngine) of twice the weight, upwards
	sys->setMotion(m);
	std::vector<PlaneWall> planes;
	sys->setPlanes(planes);
	setSphere(sys->hostState(), 1, 0, { 0, 0, 0 }, { 0, 0, 0 });
	sys->advance(100, planes);
	double v = 0, z = 0;
	for (int i = 0; i < 100; ++i) {
		v = v + 1e-4 * dampedAcceleration(0.3, 1e-4, 2 * 9.81 * p.mass[0] / p.mass[0] - 9.81, v);
		z = z + v * 1e-4;
	}
	EXPECT_EQ(sys->hostState()[5], v);
	EXPECT_EQ(sys->hostState()[2], z);
	EXPECT_NEAR(v, 100 * 1e-4 * 9.81 * 0.7, 1e-12); // rising: a and v share their sign, damped by 30 %
}

TEST(RigidWall, LidOfSpheresFallsUnderItsLoadAndMembersFollow)
{
	// three wall spheres of one clump, free in z, pushed down by an applied force under gravity, no contacts;
	// a fourth sphere, prescribed, keeps its velocity
	auto        sys = makeCpuSystem(1);
	ParticleSet p   = spheres({ 1e-3, 1e-3, 1e-3, 1e-3 });
	for (int i = 0; i < 3; ++i)
		p.clump[i] = 10;
	sys->configure(openSpace(1e-4, 1e-4));
	sys->setParticles(p);
	Motion m = freeMotion(p, { 0, 0, -9.81 });
	for (auto& b : m.blockedDOFs)
		b = 63u;
	sys->setMotion(m);
	std::vector<PlaneWall> planes;
	sys->setPlanes(planes);
	RigidWall w;
	w.members = { 0, 1, 2 }, w.mass = 3 * p.mass[0], w.freeAxes = 4u, w.vel = { 1, 0, 0 }, w.applied = { 0, 0, -w.mass * 9.81 };
	sys->setRigidWalls({ w });
	for (int i = 0; i < 4; ++i)
		setSphere(sys->hostState(), 4, i, { 0, 0.01 * i, 0 }, { 1, 0, 0 });
	sys->hostState()[3 * 4 + 3] = 2; // the lone prescribed sphere moves at 2 m/s in x
	std::vector<RigidWall> walls;
	std::vector<double>    forces;
	sys->advance(50, planes, walls, forces);
	ASSERT_EQ(walls.size(), 1u);
	double vz = 0, dz = 0;
	for (int i = 0; i < 50; ++i)
		vz = vz + 1e-4 * ((0 + -w.mass * 9.81) / w.mass + -9.81), dz = dz + vz * 1e-4;
	EXPECT_EQ(walls[0].vel.z, vz);
	EXPECT_EQ(walls[0].vel.x, 1); // prescribed axis
	EXPECT_EQ(walls[0].displacement.z, dz);
	EXPECT_NEAR(vz, -50 * 1e-4 * 2 * 9.81, 1e-12);
	const double* s = sys->hostState();
	for (int i = 0; i < 3; ++i) {
		EXPECT_EQ(s[5 * 4 + i], vz) << i;                   // members take the wall's velocity
		EXPECT_NEAR(s[2 * 4 + i], dz, 1e-15) << i;         // and move with it
		EXPECT_NEAR(s[0 * 4 + i], 50 * 1e-4, 1e-15) << i;
	}
	EXPECT_NEAR(s[3], 2 * 50 * 1e-4, 1e-15);
	EXPECT_EQ(s[2 * 4 + 3], 0);
	// velocity and applied force given to advance() are taken; a wall member of two walls is refused
	walls[0].applied = { 0, 0, 0 }, walls[0].vel = { 0, 0, 0 };
	sys->advance(1, planes, walls, forces);
	EXPECT_EQ(walls[0].vel.z, -9.81 * 1e-4);
	RigidWall twice = w;
	EXPECT_THROW(sys->setRigidWalls({ w, twice }), std::invalid_argument);
}

TEST(Motion, AdvanceWithoutSpheresIsRefused)
{
	// the CUDA system cannot launch over zero spheres; both systems refuse alike rather than one moving its planes
	const bench::Bed b = bench::looseBed(200, 2.0, 4e-3, 0.4, 1);
	bench::Bed       none;
	none.L[0] = b.L[0], none.L[1] = b.L[1], none.L[2] = b.L[2];
	auto sys = makeCpuSystem(1);
	sys->configure(bench::paperSettings(b, 3e-6, 2e-4));
	sys->setParticles(none.particles());
	sys->setMotion(none.motion({ 0, 0, -9.81 }));
	std::vector<PlaneWall> planes;
	sys->setPlanes(planes);
	const std::string why = refusalOf([&] { sys->advance(1, planes); });
	EXPECT_NE(why.find("advance() with no spheres"), std::string::npos) << why;
	EXPECT_NO_THROW(sys->advance(0, planes));
}

TEST(Motion, ANewSphereSetNeedsItsMotionWallsAndFieldsAgain)
{
	// rigid walls and fields name spheres by index: after setParticles() advance() refuses until each is given again
	bench::Bed  b   = settledBed(1500, 1);
	auto        sys = makeCpuSystem(1);
	ParticleSet p   = b.particles();
	sys->configure(bench::paperSettings(b, 3e-6, 2e-4));
	sys->setParticles(p);
	std::vector<PlaneWall> planes;
	sys->setPlanes(planes);
	b.toState(sys->hostState());
	RigidWall w;
	for (std::size_t i = 0; i < b.size(); ++i)
		if (b.kind[i] == 1) w.members.push_back(int(i)), w.mass += p.mass[i];
	ASSERT_FALSE(w.members.empty());
	LayerRestoring lr;
	lr.k = 100, lr.nLayers = 1, lr.layer.assign(b.size(), -1), lr.large.assign(b.size(), 0), lr.nLarge = { 0 }, lr.nSmall = { 0 };
	auto giveAll = [&] { sys->setMotion(b.motion({ 0, 0, -9.81 })), sys->setRigidWalls({ w }), sys->setFields(&lr, nullptr); };
	giveAll();
	std::vector<RigidWall> walls;
	std::vector<double>    forces;
	ASSERT_NO_THROW(sys->advance(2, planes, walls, forces));
	sys->setParticles(p);
	b.toState(sys->hostState());
	auto refusal = [&] { return refusalOf([&] { sys->advance(1, planes, walls, forces); }); };
	EXPECT_NE(refusal().find("setMotion()"), std::string::npos);
	sys->setMotion(b.motion({ 0, 0, -9.81 }));
	EXPECT_NE(refusal().find("setRigidWalls() again"), std::string::npos);
	sys->setRigidWalls({ w });
	EXPECT_NE(refusal().find("setFields() again"), std::string::npos);
	sys->setFields(&lr, nullptr);
	EXPECT_NO_THROW(sys->advance(1, planes, walls, forces));
}

TEST(NeighbourList, NonFinitePositionStopsTheBuild)
{
	bench::Bed b   = settledBed(1500, 1);
	auto       sys = makeCpuSystem(1);
	sys->configure(bench::paperSettings(b, 3e-6, 2e-4));
	sys->setParticles(b.particles());
	sys->setMotion(b.motion({ 0, 0, -9.81 }));
	std::vector<PlaneWall> planes;
	sys->setPlanes(planes);
	b.toState(sys->hostState());
	sys->hostState()[2 * b.size() + 7] = std::nan("");
	const std::string why = refusalOf([&] { sys->advance(1, planes); });
	EXPECT_NE(why.find("sphere #7 has a non-finite position"), std::string::npos) << why;
}

TEST(Fields, RestoringForcesCancelPerLayerAndStabilizerPulls)
{
	bench::Bed  b = settledBed(1500, 1);
	auto        sys = makeCpuSystem(0);
	sys->configure(bench::paperSettings(b, 3e-6, 2e-4));
	sys->setParticles(b.particles());
	sys->setMotion(b.motion({ 0, 0, 0 }));
	std::vector<PlaneWall> planes;
	sys->setPlanes(planes);
	b.toState(sys->hostState());
	LayerRestoring lr;
	lr.k = 100, lr.nLayers = 4;
	lr.layer.assign(b.size(), -1), lr.large.assign(b.size(), 0), lr.nLarge.assign(4, 0), lr.nSmall.assign(4, 0);
	double zMax = 0;
	for (std::size_t i = 0; i < b.size(); ++i)
		zMax = std::max(zMax, b.z[i]);
	for (std::size_t i = 0; i < b.size(); ++i)
		if (b.kind[i] == 0) {
			lr.layer[i] = std::min(3, int(4 * b.z[i] / zMax)), lr.large[i] = b.r[i] > 1.5e-3;
			++(lr.large[i] ? lr.nLarge : lr.nSmall)[lr.layer[i]];
		}
	StreamwiseStabilizer st;
	st.z0 = 0, st.dz = zMax / 100, st.u.resize(101), st.kv.assign(101, 0.02), st.member.assign(b.size(), 0);
	for (int i = 0; i <= 100; ++i)
		st.u[i] = 2.0 * i / 100;
	for (std::size_t i = 0; i < b.size(); ++i)
		st.member[i] = b.kind[i] == 0;
	// forces of the fields alone: switch contacts off by spreading nothing... compare with and without fields
	auto run1 = [&](bool fields) {
		auto s = makeCpuSystem(0);
		s->configure(bench::paperSettings(b, 3e-6, 2e-4));
		s->setParticles(b.particles());
		s->setMotion(b.motion({ 0, 0, 0 }));
		s->setPlanes(planes);
		if (fields) s->setFields(&lr, &st);
		b.toState(s->hostState());
		std::vector<PlaneWall> pl;
		s->advance(1, pl);
		return std::vector<double>(s->hostForces(), s->hostForces() + 6 * b.size());
	};
	const auto with = run1(true), without = run1(false);
	const std::size_t n = b.size();
	std::vector<double> sumZ(4, 0.), scale(4, 0.);
	for (std::size_t i = 0; i < n; ++i) {
		if (lr.layer[i] < 0) continue;
		const double fz = with[2 * n + i] - without[2 * n + i];
		sumZ[lr.layer[i]] += fz, scale[lr.layer[i]] += std::fabs(fz);
		const double u = 2.0 * b.z[i] / zMax;
		EXPECT_NEAR(with[i] - without[i], 0.02 * (u - b.vx[i]), 1e-9) << i << " z " << b.z[i] << " vx " << b.vx[i] << " kind " << b.kind[i];
	}
	for (int l = 0; l < 4; ++l)
		EXPECT_NEAR(sumZ[l], 0, 1e-12 * scale[l] + 1e-18);
}

// The stabilizer's table is rebuilt per block over the bed's z range (OffloadEngine::setFields): a table over another
// range, with the same nodes, must give the same bits at every height, or runs cut into blocks differently drift apart.
TEST(Fields, StabilizerTableGivesTheSameBitsWhateverRangeItSpans)
{
	const double z0 = 0.0, dz = 0.0375 / 8192; // flow (a)'s smoke bed: H/8192 from the floor
	auto         u  = [&](long node) { return 3.29 * double(node) * dz / 0.0375 + 1e-3 * std::sin(double(node)); }; // any node values
	std::vector<double> wide, narrow;
	const int firstWide = -3000, firstNarrow = 1013; // nodes first, first + 1, ... from the base
	for (long i = 0; i < 20000; ++i)
		wide.push_back(u(firstWide + i));
	for (long i = 0; i < 9000; ++i)
		narrow.push_back(u(firstNarrow + i));
	long differ = 0, checked = 0;
	for (int k = 0; k < 100000; ++k) {
		const double z = (firstNarrow + 1) * dz + k * 7.3e-4 * dz * 97; // inside both tables
		if (z >= (firstNarrow + 9000 - 1) * dz) break;
		const double a = tableAt(wide.data(), int(wide.size()), z0, firstWide, dz, z);
		const double b = tableAt(narrow.data(), int(narrow.size()), z0, firstNarrow, dz, z);
		differ += a != b, ++checked;
		ASSERT_NEAR(a, u(long(std::floor(z / dz))), 4e-3);
	}
	EXPECT_GT(checked, 10000);
	EXPECT_EQ(differ, 0) << "of " << checked << " heights";
	// ends: held constant, and a non-finite height reads the lowest node
	EXPECT_EQ(tableAt(narrow.data(), int(narrow.size()), z0, firstNarrow, dz, 0.0), narrow.front());
	EXPECT_EQ(tableAt(narrow.data(), int(narrow.size()), z0, firstNarrow, dz, 1.0), narrow.back());
	EXPECT_EQ(tableAt(narrow.data(), int(narrow.size()), z0, firstNarrow, dz, std::nan("")), narrow.front());
}

TEST(Threads, OneTwoAndThreeThreadsGiveTheSameBits)
{
	// with several threads (above 2000 spheres) each steps the pairs of a range of spheres, those crossing into a later
	// range stepped first and added in their place; one thread the fused loop over all pairs: every sphere sums its
	// pairs in increasing pair index either way, so the bits are the same, here over 300 resident steps of a settled
	// bed under gravity on a fixed plane. The bed's spheres are numbered at random (not in spatial order, as the flows
	// number them), so most pairs cross, some of them past the next range: three threads (on two cores) test that.
	// A frictional lid under a load, dragged along x, rests on the bed's top spheres (shear histories against it)
	// and moves by the plane sums (each thread's chunks, summed in the GPU's order): its path and its reaction must
	// be the same bits too.
	const bench::Bed b   = settledBed(4500, 2);
	double           top = 0;
	for (std::size_t i = 0; i < b.size(); ++i)
		if (b.kind[i] == 0) top = std::max(top, b.z[i] + b.r[i] - 2e-5);
	std::vector<std::vector<double>> states, lids, reactions;
	for (int threads : { 1, 2, 3 }) {
		auto sys = makeCpuSystem(threads);
		sys->configure(bench::paperSettings(b, 3e-6, 2e-4));
		sys->setParticles(b.particles());
		sys->setMotion(b.motion({ 0, 0, -9.81 }));
		std::vector<PlaneWall> planes(2);
		planes[0].side = 1, planes[0].z = 0, planes[0].tc = kTc, planes[0].lnEn = std::log(kEn), planes[0].fixed = 1;
		planes[1].side = -1, planes[1].z = top, planes[1].tc = kTc, planes[1].lnEn = std::log(kEn), planes[1].mass = 1e-3, planes[1].applied = -0.5;
		planes[1].tan2Friction = 0.25, planes[1].vx = 0.05;
		sys->setPlanes(planes);
		b.toState(sys->hostState());
		std::vector<RigidWall> walls;
		std::vector<double>    planeForces;
		sys->advance(300, planes, walls, planeForces);
		states.emplace_back(sys->hostState(), sys->hostState() + 9 * b.size());
		lids.push_back({ planes[1].z, planes[1].vz });
		reactions.push_back(planeForces);
	}
	EXPECT_LT(lids[0][0], top); // it came down, pressing on spheres at some steps (25 of 300: it knocks the top ones down)
	EXPECT_GT(std::count_if(reactions[0].begin() + 300, reactions[0].end(), [](double r) { return r != 0; }), 10);
	for (int t : { 1, 2 }) {
		EXPECT_EQ(states[0], states[t]);
		EXPECT_EQ(lids[0], lids[t]);
		EXPECT_EQ(reactions[0], reactions[t]);
	}
}
