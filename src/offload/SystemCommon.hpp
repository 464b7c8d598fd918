// SystemCommon.hpp: host-side parts shared by the CPU and CUDA contact systems: validation of the input,
// the grid layout, the motion and field steps (per element, used on both sides), and the host copy of a
// pair list used to carry contact histories across changes of the sphere set and through O.save.
#pragma once

#include "Algorithm.hpp"
#include "ContactSystem.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

namespace segforce { namespace offload {

// ---- motion and fields, per sphere (resident mode) -----------------------------------------------------
// YADE's NewtonIntegrator.damping: the non-viscous damping of each acceleration component,
// a *= 1 - damping sign(a (v + dt a / 2)) (its 2nd-order form, gravity damped too: dampGravity = True).
SEGFORCE_HD double dampedAcceleration(double damping, double dt, double a, double v)
{
	if (damping == 0) return a;
	const double x = a * (v + 0.5 * dt * a);
	return a * (1 - damping * (x > 0 ? 1. : (x < 0 ? -1. : 0.)));
}

// NewtonIntegrator for a sphere: a = f/m + g on free axes (damped), v += dt a, w += dt t/I (damped), x += v dt.
// A sphere whose six degrees of freedom are all blocked keeps its velocity and moves with it.
SEGFORCE_HD void leapfrog(double dt, const V3& g, double damping, double m, const V3& inertia, unsigned blocked, const V3& f, const V3& t, V3& pos,
                          V3& vel, V3& angVel)
{
	if (blocked != 63u) {
		const double fa[3] = { f.x, f.y, f.z }, ga[3] = { g.x, g.y, g.z }, ta[3] = { t.x, t.y, t.z }, ia[3] = { inertia.x, inertia.y, inertia.z };
		double*      va[3] = { &vel.x, &vel.y, &vel.z };
		double*      wa[3] = { &angVel.x, &angVel.y, &angVel.z };
		for (int a = 0; a < 3; ++a) {
			if (!(blocked & (1u << a))) *va[a] = *va[a] + dt * dampedAcceleration(damping, dt, fa[a] / m + ga[a], *va[a]);
			if (!(blocked & (8u << a))) *wa[a] = *wa[a] + dt * dampedAcceleration(damping, dt, ta[a] / ia[a], *wa[a]);
		}
	}
	pos = pos + vel * dt;
}

// A rigid wall (a clump of wall spheres, translating only) after the step: on its free axes NewtonIntegrator's
// a = F/M + g (damped), F the sum of its members' forces plus the applied one; prescribed axes keep their velocity.
SEGFORCE_HD void moveRigidWall(double dt, const V3& g, double damping, double mass, unsigned freeAxes, const V3& F, V3& vel, V3& displacement)
{
	const double fa[3] = { F.x, F.y, F.z }, ga[3] = { g.x, g.y, g.z };
	double*      va[3] = { &vel.x, &vel.y, &vel.z };
	for (int a = 0; a < 3; ++a)
		if (freeAxes & (1u << a)) *va[a] = *va[a] + dt * dampedAcceleration(damping, dt, fa[a] / mass + ga[a], *va[a]);
	displacement = displacement + vel * dt;
}

// LayerRestoringForce's force on a sphere of layer l: -k dz / N_l on the large, +k dz / N_s on the small,
// dz = zbar_l - zbar_s, from the per-layer sums of z (sums[2 l] small, sums[2 l + 1] large).
SEGFORCE_HD double restoringForce(double k, const double* sums, const int* nLarge, const int* nSmall, int l, int large)
{
	if (l < 0 || nLarge[l] == 0 || nSmall[l] == 0) return 0;
	const double dz = sums[2 * l + 1] / nLarge[l] - sums[2 * l] / nSmall[l];
	return large ? -k * dz / nLarge[l] : k * dz / nSmall[l];
}

// Linear interpolation in a uniform table of n nodes at z0 + (first + i) dz, held constant beyond its ends. The
// position is measured from the base z0 in node spacings, t = (z - z0)/dz, and split there into its node floor(t)
// and weight t - floor(t) (both exact) before the table's offset `first` is taken off, in integers: the same node
// values then give the same bits whatever range the table spans. (Subtracting `first` from t itself rounds whenever
// the difference falls into another binade: a table rebuilt over a bed that rose by a node, as the offload's
// resident mode does per block, gave other bits, and runs cut into blocks differently drifted apart.)
SEGFORCE_HD double tableAt(const double* v, int n, double z0, int first, double dz, double z)
{
	const double t    = (z - z0) / dz;
	const double node = floor(t);
	if (!(node >= first)) return v[0]; // below the table (or z not finite)
	if (node >= double(first) + (n - 1)) return v[n - 1];
	const int    a = int(node - first); // small integers: exact
	const double w = t - node;
	return v[a] + w * (v[a + 1] - v[a]);
}

// Sum of component a of the per-sphere forces f (SoA, n spheres) over chunk c of a rigid wall's members
// members[begin, end): the chunks of kReduceChunk members are summed in order, then the chunks in order.
SEGFORCE_HD double wallChunkSum(const int* members, int begin, int end, int c, const double* f, int n, int a)
{
	double    s = 0;
	const int e = begin + (c + 1) * kReduceChunk < end ? begin + (c + 1) * kReduceChunk : end;
	for (int k = begin + c * kReduceChunk; k < e; ++k)
		s += f[a * n + members[k]];
	return s;
}

// ---- plane walls: reaction and lid motion -------------------------------------------------------------------
// Sums over spheres for a plane: the spheres' force on it (negated: the reaction) and the mass of the spheres
// pressing on it (the lid's implicit contact stiffness, WallLaws.hpp).
struct PlaneSums {
	V3     force;
	double mass;
};
SEGFORCE_HD PlaneSums noPlaneSums() { return { zero3(), 0. }; }
SEGFORCE_HD PlaneSums operator+(const PlaneSums& a, const PlaneSums& b) { return { a.force + b.force, a.mass + b.mass }; }
// One sphere's part; force: what plane w did to it this step.
SEGFORCE_HD PlaneSums planePart(bool touches, const V3& force, double mass)
{
	PlaneSums s = noPlaneSums();
	if (!touches) return s;
	s.force = force;
	if (force.z != 0) s.mass = mass;
	return s;
}
SEGFORCE_HD bool touchesPlane(const PlaneWall& w, int touchesPlanes, int mask) { return touchesPlanes != 0 && (mask & w.mask) != 0; }

// A sphere's slot in the restoring force's sums, 2 layer + large, or -1 outside every layer.
SEGFORCE_HD int layerSlot(int layer, int large) { return layer >= 0 ? 2 * layer + large : -1; }

// Sum over the spheres of chunk c of the z of those in `slot` of the restoring force.
SEGFORCE_HD double layerChunkSum(int n, int c, int slot, const double* z, const int* layer, const int* large)
{
	double    s   = 0;
	const int end = (c + 1) * kReduceChunk < n ? (c + 1) * kReduceChunk : n;
	for (int q = c * kReduceChunk; q < end; ++q)
		if (layerSlot(layer[q], large[q]) == slot) s += z[q];
	return s;
}

// Resident mode: a lid (mass > 0) moves by SmoothWall's law (WallLaws.hpp); otherwise z += v_z dt.
SEGFORCE_HD void movePlane(PlaneWall& w, const PlaneSums& total, double dt)
{
	if (w.mass > 0) {
		double K, C;
		lidContactStiffness(total.mass, w.tc, w.lnEn, K, C);
		w.vz = lidVelocity(w.mass, w.vz, dt, K, C, w.damping, -total.force.z, w.applied);
	}
	if (!w.fixed) w.z = w.z + w.vz * dt;
}

// ---- host helpers ------------------------------------------------------------------------------------------
inline void require(bool ok, const std::string& what)
{
	if (!ok) throw std::invalid_argument("contact offload: " + what);
}

// The refusal of a build that meets a non-finite position (both systems: the CPU's loop, CUDA's kFirstNonFinite).
inline std::string nonFinitePosition(int id) { return "sphere #" + std::to_string(id) + " has a non-finite position"; }

// What setParticles() leaves behind: rigid walls and fields name spheres by index in the set they were given for,
// so after a new set advance() refuses until they are given again (both systems alike; before, the CPU would have
// indexed its old arrays and CUDA written past its buffers).
struct GivenForOldSet {
	bool walls = false, fields = false;
	void check() const
	{
		require(!walls, "the rigid walls were given for the previous sphere set: setRigidWalls() again after setParticles()");
		require(!fields, "the fields were given for the previous sphere set: setFields() again after setParticles()");
	}
};

inline void validateSettings(const Settings& s)
{
	require(s.dt > 0 && std::isfinite(s.dt), "the time step must be > 0 s, got " + std::to_string(s.dt));
	require(s.skin > 0 && std::isfinite(s.skin), "the Verlet skin must be > 0 m, got " + std::to_string(s.skin));
	const ViscElConstants& c = s.law;
	require(std::isfinite(c.knFactor) && c.knFactor > 0 && std::isfinite(c.cnFactor) && c.cnFactor >= 0 && std::isfinite(c.ksFactor)
	                && c.ksFactor >= 0 && std::isfinite(c.csFactor) && c.csFactor >= 0 && std::isfinite(c.tan2Friction) && c.tan2Friction >= 0,
	        "contact law constants must be finite and non-negative (tc > 0, 0 < en, et <= 1, frictionAngle >= 0)");
	if (s.periodic)
		for (int a = 0; a < 3; ++a)
			require(s.cell[a] > 0 && std::isfinite(s.cell[a]), "periodic cell edges must be > 0 m");
}

inline void validateParticles(const ParticleSet& p)
{
	const std::size_t n = p.id.size();
	require(p.radius.size() == n && p.mass.size() == n && p.groupMask.size() == n && p.clump.size() == n
	                && (p.touchesPlanes.empty() || p.touchesPlanes.size() == n),
	        "particle arrays differ in length");
	require(n < (1u << 30), "too many spheres");
	for (std::size_t i = 0; i < n; ++i) {
		require(i == 0 || p.id[i] > p.id[i - 1], "sphere ids must be strictly increasing");
		require(p.radius[i] > 0 && std::isfinite(p.radius[i]), "sphere #" + std::to_string(p.id[i]) + " has radius " + std::to_string(p.radius[i]));
		require(p.mass[i] >= 0 && std::isfinite(p.mass[i]), "sphere #" + std::to_string(p.id[i]) + " has mass " + std::to_string(p.mass[i]));
	}
}

inline void validatePlanes(const std::vector<PlaneWall>& w)
{
	require(w.size() <= std::size_t(kMaxPlanes), "at most " + std::to_string(kMaxPlanes) + " plane walls");
	for (const auto& p : w) {
		require(p.side == 1 || p.side == -1, "a plane's side must be +1 (spheres above) or -1 (below)");
		require(std::isfinite(p.z) && std::isfinite(p.vx) && std::isfinite(p.vy) && std::isfinite(p.vz), "plane position and velocity must be finite");
		require(p.tan2Friction >= 0 && std::isfinite(p.tan2Friction), "plane friction must be >= 0");
		require(p.massRatio > 0 && std::isfinite(p.massRatio), "plane massRatio must be > 0");
		require(p.tc > 0 && std::isfinite(p.tc) && p.lnEn <= 0 && std::isfinite(p.lnEn), "plane contact law needs tc > 0 and 0 < en <= 1");
		require(p.mass >= 0 && std::isfinite(p.mass) && std::isfinite(p.applied) && p.damping >= 0 && std::isfinite(p.damping),
		        "plane mass, force and damping must be finite, >= 0");
	}
}

inline void validateMotion(const Motion& m, int n)
{
	require(m.inertia.size() == std::size_t(n) && m.blockedDOFs.size() == std::size_t(n) && (m.force.empty() || m.force.size() == std::size_t(n)),
	        "motion arrays must have one entry per sphere");
	require(m.damping >= 0 && m.damping < 1, "NewtonIntegrator.damping must lie in [0, 1), got " + std::to_string(m.damping));
	require(std::isfinite(m.gravity.x) && std::isfinite(m.gravity.y) && std::isfinite(m.gravity.z), "gravity must be finite");
}

inline void validateRigidWalls(const std::vector<RigidWall>& walls, int n)
{
	std::vector<char> taken(n, 0);
	for (const auto& w : walls) {
		require(w.freeAxes < 8 && (w.freeAxes == 0 || (w.mass > 0 && std::isfinite(w.mass))), "a rigid wall free to move needs a mass > 0");
		for (std::size_t k = 0; k < w.members.size(); ++k) {
			const int q = w.members[k];
			require(q >= 0 && q < n && (k == 0 || q > w.members[k - 1]), "rigid wall members must be sphere indices, increasing");
			require(!taken[q], "a sphere belongs to two rigid walls");
			taken[q] = 1;
		}
	}
}

// advance()'s walls argument: velocities and applied forces for this call (none given: keep those held), then the
// displacements start from zero.
inline void takeRigidWallMotion(const std::vector<RigidWall>& given, std::vector<RigidWall>& held)
{
	require(given.empty() || given.size() == held.size(), "advance() got " + std::to_string(given.size()) + " rigid walls, setRigidWalls() " + std::to_string(held.size()));
	for (std::size_t w = 0; w < held.size(); ++w) {
		if (!given.empty()) held[w].vel = given[w].vel, held[w].applied = given[w].applied;
		held[w].displacement = zero3();
	}
}

// Cell grid for a build: cells at least max(r_med + r_max + skin, (2 r_max + skin)/3) wide (see Grid) over the
// periodic cell, or over the bounding box lo..hi of the spheres in open space (at most about 4 cells per sphere).
inline Grid makeGrid(const Settings& s, double rMax, double rMed, const double lo[3], const double hi[3], std::size_t n)
{
	Grid         g;
	const double w0 = std::max(rMed + rMax + s.skin, (2 * rMax + s.skin) / 3);
	g.periodic      = s.periodic;
	g.rMax = rMax, g.skin = s.skin;
	for (int a = 0; a < 3; ++a) {
		if (s.periodic) {
			require(s.cell[a] >= 2 * (2 * rMax + s.skin),
			        "the periodic cell (" + std::to_string(s.cell[a]) + " m along axis " + std::to_string(a)
			                + ") must be at least twice the largest diameter plus skin wide (" + std::to_string(2 * (2 * rMax + s.skin)) + " m)");
			g.n[a]     = std::max(1, int(std::floor(s.cell[a] / w0)));
			g.lo[a]    = 0;
			g.L[a]     = s.cell[a];
			g.width[a] = s.cell[a] / g.n[a];
		} else {
			const double span = std::max(hi[a] - lo[a], 0.) * (1 + 1e-9) + 1e-12;
			g.n[a]            = std::max(1, int(std::min(span / w0, 1e6)));
			g.lo[a]           = lo[a];
			g.L[a]            = 0;
			g.width[a]        = std::max(span / g.n[a], w0);
		}
	}
	if (!s.periodic) { // keep the grid small in sparse open space
		const double limit = 4.0 * double(n) + 64;
		while (double(g.n[0]) * g.n[1] * g.n[2] > limit)
			for (int a = 0; a < 3; ++a)
				if (g.n[a] > 1) {
					g.n[a]     = (g.n[a] + 1) / 2;
					g.width[a] = std::max(g.width[a] * 2, w0);
				}
	}
	return g;
}

// Median of the radii (for the grid).
inline double medianRadius(std::vector<double> r)
{
	if (r.empty()) return 0;
	std::nth_element(r.begin(), r.begin() + r.size() / 2, r.end());
	return r[r.size() / 2];
}

// Host copy of a pair list with its histories, sorted by (i, j), for remapping and saving.
struct HostPairs {
	std::vector<int>           start; // n + 1
	std::vector<int>           j;
	std::vector<unsigned char> inContact;
	std::vector<double>        shear[3], normal[3];
};

// Keep the contacts of `old` (indices into oldIds) whose two spheres are in newIds; result sorted by (i, j).
// Both id lists increase, so the index map is monotone and the order survives.
inline HostPairs remapPairs(const HostPairs& old, const std::vector<int>& oldIds, const std::vector<int>& newIds)
{
	std::vector<int> map(oldIds.size(), -1);
	for (std::size_t a = 0, b = 0; a < oldIds.size(); ++a) {
		while (b < newIds.size() && newIds[b] < oldIds[a])
			++b;
		if (b < newIds.size() && newIds[b] == oldIds[a]) map[a] = int(b);
	}
	HostPairs out;
	out.start.assign(newIds.size() + 1, 0);
	for (std::size_t i = 0; i + 1 < old.start.size(); ++i)
		for (int k = old.start[i]; k < old.start[i + 1]; ++k) {
			if (!old.inContact[k] || map[i] < 0 || map[old.j[k]] < 0) continue;
			out.j.push_back(map[old.j[k]]);
			out.inContact.push_back(1);
			for (int a = 0; a < 3; ++a)
				out.shear[a].push_back(old.shear[a][k]), out.normal[a].push_back(old.normal[a][k]);
			++out.start[map[i] + 1];
		}
	for (std::size_t i = 0; i < newIds.size(); ++i)
		out.start[i + 1] += out.start[i];
	return out;
}

inline void toSaved(const HostPairs& p, const std::vector<int>& ids, std::vector<SavedContact>& out)
{
	out.clear();
	for (std::size_t i = 0; i + 1 < p.start.size(); ++i)
		for (int k = p.start[i]; k < p.start[i + 1]; ++k)
			if (p.inContact[k])
				out.push_back({ ids[i], ids[p.j[k]], { p.shear[0][k], p.shear[1][k], p.shear[2][k] }, { p.normal[0][k], p.normal[1][k], p.normal[2][k] } });
}

inline HostPairs fromSaved(const std::vector<SavedContact>& in, const std::vector<int>& ids)
{
	std::vector<SavedContact> c;
	auto                      index = [&](int id) {
                auto it = std::lower_bound(ids.begin(), ids.end(), id);
                return it != ids.end() && *it == id ? int(it - ids.begin()) : -1;
	};
	for (const auto& s : in)
		if (index(s.id1) >= 0 && index(s.id2) >= 0) c.push_back(s);
	std::sort(c.begin(), c.end(), [](const SavedContact& a, const SavedContact& b) { return a.id1 != b.id1 ? a.id1 < b.id1 : a.id2 < b.id2; });
	HostPairs p;
	p.start.assign(ids.size() + 1, 0);
	for (const auto& s : c) {
		const int i = index(s.id1), j = index(s.id2);
		require(i < j, "saved contact with id1 >= id2");
		p.j.push_back(j);
		p.inContact.push_back(1);
		for (int a = 0; a < 3; ++a)
			p.shear[a].push_back(s.shear[a]), p.normal[a].push_back(s.normal[a]);
		++p.start[i + 1];
	}
	for (std::size_t i = 0; i < ids.size(); ++i)
		p.start[i + 1] += p.start[i];
	return p;
}

}} // namespace segforce::offload
