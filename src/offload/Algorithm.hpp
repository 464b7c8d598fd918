// Algorithm.hpp: the per-element steps of the contact offload (one sphere, one cell or one pair each),
// written once and called from the CPU reference's loops and from the CUDA kernels alike. Everything works
// on raw arrays (structure of arrays) that live in host or device memory.
#pragma once

#include "ContactLaw.hpp"

namespace segforce { namespace offload {

// The spheres' state and static data, structure of arrays over n spheres.
struct SphereArrays {
	int           n;
	const double *x, *y, *z, *vx, *vy, *vz, *wx, *wy, *wz; // position (unwrapped) [m], velocity, angular velocity
	const double *radius, *mass;
	const int *   mask, *clump;
};

SEGFORCE_HD SphereKin sphereKin(const SphereArrays& s, int i)
{
	return { { s.x[i], s.y[i], s.z[i] }, { s.vx[i], s.vy[i], s.vz[i] }, { s.wx[i], s.wy[i], s.wz[i] }, s.radius[i], s.mass[i] };
}

// ---- cell grid ---------------------------------------------------------------------------------------
// The periodic cell (or, in open space, the bounding box at the last build) cut into n[0] x n[1] x n[2]
// cells of width w >= r_med + r_max + skin (r_med: the median radius), so that a sphere of radius r finds all
// its candidates within reach(r) = ceil((r + r_max + skin) / w) cells (1 for the smaller half of the spheres,
// at most 3). Members of cell c: order[cellStart[c] .. cellEnd[c]) (sphere indices, increasing).
struct Grid {
	int    n[3];
	double lo[3], width[3], L[3]; // origin, cell width, periodic lengths [m]
	bool   periodic;
	double rMax, skin;            // largest radius and skin [m]
};

SEGFORCE_HD int cellCoord(const Grid& g, int axis, double x)
{
	double u = x - g.lo[axis];
	if (g.periodic) u = u - g.L[axis] * floor(u / g.L[axis]); // wrap into [0, L)
	int c = int(u / g.width[axis]);
	return c < 0 ? 0 : (c >= g.n[axis] ? g.n[axis] - 1 : c);
}
SEGFORCE_HD int cellIndex(const Grid& g, int cx, int cy, int cz) { return cx + g.n[0] * (cy + g.n[1] * cz); }
SEGFORCE_HD int cellOf(const Grid& g, double x, double y, double z)
{
	return cellIndex(g, cellCoord(g, 0, x), cellCoord(g, 1, y), cellCoord(g, 2, z));
}

// The distinct cells within `reach` (<= 3) of cell coordinate c along one axis, without an array (which would
// live in the GPU's local memory): their count, then the k-th one.
struct CellSpan {
	int lo, count, n;
	bool wrap, all;
};
SEGFORCE_HD CellSpan cellSpan(const Grid& g, int axis, int c, int reach)
{
	const int n = g.n[axis];
	if (g.periodic && n <= 2 * reach) return { 0, n, n, false, true };
	int lo = c - reach, hi = c + reach;
	if (!g.periodic) lo = lo < 0 ? 0 : lo, hi = hi > n - 1 ? n - 1 : hi;
	return { lo, hi - lo + 1, n, g.periodic, false };
}
SEGFORCE_HD int cellAt(const CellSpan& s, int k) { return s.all ? k : (s.wrap ? (s.lo + k + s.n) % s.n : s.lo + k); }

// A coordinate wrapped into the periodic cell [lo, lo + L) (unchanged in open space).
SEGFORCE_HD double wrapCoord(const Grid& g, int axis, double x)
{
	if (!g.periodic) return x;
	const double u = x - g.lo[axis];
	return g.lo[axis] + (u - g.L[axis] * floor(u / g.L[axis]));
}

// The image shift of the k-th cell of a span narrower than the periodic cell (the span's raw cell index below 0 or
// beyond the last cell: one period down or up).
SEGFORCE_HD double spanShift(const Grid& g, int axis, const CellSpan& s, int k)
{
	if (!s.wrap) return 0.;
	const int raw = s.lo + k;
	return raw < 0 ? -g.L[axis] : (raw >= s.n ? g.L[axis] : 0.);
}

// The distinct cells along one axis that the interval [x - cut, x + cut] overlaps (x wrapped into the periodic
// cell): a sphere searches only the cells its reach actually touches, not a fixed stencil around its own.
SEGFORCE_HD CellSpan cellsWithin(const Grid& g, int axis, double x, double cut)
{
	const int n = g.n[axis];
	double    u = x - g.lo[axis];
	if (g.periodic) u = u - g.L[axis] * floor(u / g.L[axis]);
	int lo = int(floor((u - cut) / g.width[axis])), hi = int(floor((u + cut) / g.width[axis]));
	if (g.periodic) {
		if (hi - lo + 1 >= n) return { 0, n, n, false, true };
		return { lo, hi - lo + 1, n, true, false };
	}
	lo = lo < 0 ? 0 : (lo > n - 1 ? n - 1 : lo), hi = hi < 0 ? 0 : (hi > n - 1 ? n - 1 : hi);
	return { lo, hi - lo + 1, n, false, false };
}

SEGFORCE_HD int searchReach(const Grid& g, double r)
{
	const double w = g.width[0] < g.width[1] ? (g.width[0] < g.width[2] ? g.width[0] : g.width[2]) : (g.width[1] < g.width[2] ? g.width[1] : g.width[2]);
	const int    k = int(ceil((r + g.rMax + g.skin) / w));
	return k < 1 ? 1 : (k > 3 ? 3 : k);
}

// Image shift of a sphere at (x2, y2, z2) next to one at (x1, y1, z1) (zero in open space).
SEGFORCE_HD V3 shiftBetween(const Grid& g, double x1, double y1, double z1, double x2, double y2, double z2)
{
	if (!g.periodic) return zero3();
	return { imageShift(x1, x2, g.L[0]), imageShift(y1, y2, g.L[1]), imageShift(z1, z2, g.L[2]) };
}
SEGFORCE_HD V3 shiftOf(const Grid& g, const SphereArrays& s, int i, int j) { return shiftBetween(g, s.x[i], s.y[i], s.z[i], s.x[j], s.y[j], s.z[j]); }

// ---- candidate pairs ---------------------------------------------------------------------------------
// The spheres' data copied in cell order at each build (binned.x[k] = x[order[k]], ...), so that the search
// reads each cell's members from contiguous memory.
// Candidates of sphere i: j > i, admissible, closer than r_i + r_j + skin. With pairJ == nullptr only
// counts them; else writes them to pairJ[0..count) sorted by j. Returns the count.
SEGFORCE_HD int findCandidates(const Grid& g, const int* cellStart, const int* cellEnd, const int* order, const SphereArrays& s,
                               const SphereArrays& binned, int i, int* pairJ)
{
	const double   reach = s.radius[i] + g.rMax + g.skin; // the farthest a candidate's centre can be
	const CellSpan sx = cellsWithin(g, 0, s.x[i], reach), sy = cellsWithin(g, 1, s.y[i], reach), sz = cellsWithin(g, 2, s.z[i], reach);
	// binned positions are wrapped into the periodic cell: a cell of a span narrower than the cell is met once, at
	// the image within reach, whose shift follows from the cell's place in the span (no rounding per candidate); a
	// span over a whole axis (a cell only a few grid cells wide) takes each candidate's nearest image
	const double xi = wrapCoord(g, 0, s.x[i]), yi = wrapCoord(g, 1, s.y[i]), zi = wrapCoord(g, 2, s.z[i]), ri = s.radius[i];
	const int    mi = s.mask[i], ci = s.clump[i];
	int          count = 0;
	for (int a = 0; a < sz.count; ++a) {
		const double shz = spanShift(g, 2, sz, a);
		for (int b = 0; b < sy.count; ++b) {
			const double shy = spanShift(g, 1, sy, b);
			for (int c = 0; c < sx.count; ++c) {
				const double shx  = spanShift(g, 0, sx, c);
				const int    cell = cellIndex(g, cellAt(sx, c), cellAt(sy, b), cellAt(sz, a));
				for (int k = cellStart[cell]; k < cellEnd[cell]; ++k) {
					const double xj = binned.x[k], yj = binned.y[k], zj = binned.z[k];
					const V3     d  = sx.all || sy.all || sz.all ? (V3 { xj, yj, zj } + shiftBetween(g, xi, yi, zi, xj, yj, zj)) - V3 { xi, yi, zi }
					                                             : V3 { xj + shx - xi, yj + shy - yi, zj + shz - zi };
					const double cut = ri + binned.radius[k] + g.skin;
					if (squaredNorm(d) >= cut * cut) continue; // most candidates end here: the rest is read only now
					const int j = order[k];
					if (j > i && mayInteract(mi, binned.mask[k], ci, binned.clump[k])) {
						if (pairJ) pairJ[count] = j;
						++count;
					}
				}
			}
		}
	}
	if (pairJ) // insertion sort: a canonical order whatever the traversal
		for (int a = 1; a < count; ++a) {
			const int v = pairJ[a];
			int       b = a - 1;
			while (b >= 0 && pairJ[b] > v) {
				pairJ[b + 1] = pairJ[b];
				--b;
			}
			pairJ[b + 1] = v;
		}
	return count;
}

// Index of j in the sorted range pairJ[lo..hi), or -1.
SEGFORCE_HD int findPartner(const int* pairJ, int lo, int hi, int j)
{
	const int end = hi;
	while (lo < hi) {
		const int mid = (lo + hi) / 2;
		if (pairJ[mid] < j) lo = mid + 1;
		else
			hi = mid;
	}
	return (lo < end && pairJ[lo] == j) ? lo : -1;
}

// ---- Verlet check ----------------------------------------------------------------------------------------
// Every pair missing from the list was at least r_i + r_j + skin apart at the build (it lay beyond the
// search reach, or was checked and found farther), so it can touch only once its relative displacement
// exceeds skin. With D the displacement of each sphere since the build, the range [Dmin, Dmax] of D over the
// members of a group bounds the relative displacement of any pair from two groups. Rebuild when
//  - for two build-time cells at most two apart, that bound reaches skin, or
//  - for two z-slabs of cells (rows of the grid in z) m apart, it reaches max(2, m - 1) w - 2 r_max: spheres
//    in cells three or more apart started at least 2 w (and (m - 1) w) apart and touch only within 2 r_max.
// Only relative motion counts, so a bed streaming or sheared as a whole rebuilds when its neighbourhoods
// change, not when it has travelled skin/2 (the plain Verlet rule), with the same guarantee.
struct CellRange {
	double lo[3], hi[3];
	int    empty;
};

SEGFORCE_HD CellRange emptyRange()
{
	CellRange r;
	r.empty = 1;
	for (int a = 0; a < 3; ++a)
		r.lo[a] = 1e300, r.hi[a] = -1e300;
	return r;
}
SEGFORCE_HD void widen(CellRange& r, const CellRange& o)
{
	if (o.empty) return;
	r.empty = 0;
	for (int a = 0; a < 3; ++a)
		r.lo[a] = o.lo[a] < r.lo[a] ? o.lo[a] : r.lo[a], r.hi[a] = o.hi[a] > r.hi[a] ? o.hi[a] : r.hi[a];
}
// Square of the largest relative displacement between a member of a and one of b.
SEGFORCE_HD double relativeBound2(const CellRange& a, const CellRange& b)
{
	double bound2 = 0;
	for (int k = 0; k < 3; ++k) {
		const double u = fabs(b.hi[k] - a.lo[k]), v = fabs(b.lo[k] - a.hi[k]);
		const double m = u > v ? u : v;
		bound2 += m * m;
	}
	return bound2;
}

// Widen r by the displacement D of sphere i since the build (ref: the positions then, 3n).
SEGFORCE_HD void addDisplacement(CellRange& r, const SphereArrays& s, int i, const double* ref, int n)
{
	const double d[3] = { s.x[i] - ref[i], s.y[i] - ref[n + i], s.z[i] - ref[2 * n + i] };
	r.empty           = 0;
	for (int a = 0; a < 3; ++a) {
		r.lo[a] = d[a] < r.lo[a] ? d[a] : r.lo[a];
		r.hi[a] = d[a] > r.hi[a] ? d[a] : r.hi[a];
	}
}

// Range of D over the members of one cell.
SEGFORCE_HD CellRange cellDisplacement(const SphereArrays& s, const int* order, int begin, int end, const double* ref, int n)
{
	CellRange r = emptyRange();
	for (int k = begin; k < end; ++k)
		addDisplacement(r, s, order[k], ref, n);
	return r;
}

// Whether some pair from cell c and a cell within two of it may have come closer by skin.
SEGFORCE_HD bool cellNeedsRebuild(const Grid& g, const CellRange* ranges, int c)
{
	const CellRange& me = ranges[c];
	if (me.empty) return false;
	const double skin2 = g.skin * g.skin;
	const int    cx = c % g.n[0], cy = (c / g.n[0]) % g.n[1], cz = c / (g.n[0] * g.n[1]);
	const CellSpan sx = cellSpan(g, 0, cx, 2), sy = cellSpan(g, 1, cy, 2), sz = cellSpan(g, 2, cz, 2);
	for (int a = 0; a < sz.count; ++a)
		for (int b = 0; b < sy.count; ++b)
			for (int d = 0; d < sx.count; ++d) {
				const int        k = cellIndex(g, cellAt(sx, d), cellAt(sy, b), cellAt(sz, a));
				if (k < c) continue; // each pair of cells once
				const CellRange& o = ranges[k];
				if (!o.empty && relativeBound2(me, o) >= skin2) return true;
			}
	return false;
}

// Whether some pair from slabs s1 and s2 (cells three or more apart) may have come into reach.
SEGFORCE_HD bool slabsNeedRebuild(const Grid& g, const CellRange* slabs, int s1, int s2)
{
	if (slabs[s1].empty || slabs[s2].empty) return false;
	int m = s1 > s2 ? s1 - s2 : s2 - s1;
	if (g.periodic && g.n[2] - m < m) m = g.n[2] - m;
	const double w = g.width[0] < g.width[1] ? (g.width[0] < g.width[2] ? g.width[0] : g.width[2]) : (g.width[1] < g.width[2] ? g.width[1] : g.width[2]);
	const double limit = (m - 1 > 2 ? m - 1 : 2) * w - 2 * g.rMax;
	return relativeBound2(slabs[s1], slabs[s2]) >= limit * limit;
}

// ---- per-pair and per-sphere steps ---------------------------------------------------------------------------
// Per-pair arrays (structure of arrays over the candidate pairs).
struct PairArrays {
	const int*     i;
	const int*     j;
	unsigned char* inContact; // 1: in contact after the last step
	double *       shear[3], *normal[3];    // history
	double *       force[3], *torque1[3], *torque2[3], *normalF, *penetration; // results of the last step
};

// One step of candidate pair k between spheres of kinematics b1 (p.i[k]) and b2 (p.j[k]), b2 seen at shift2: its
// history, force, normal force and penetration stored in p (torques are not: the caller keeps or spreads them); false
// when the pair is not in contact after the step.
SEGFORCE_HD bool pairStepOf(const ViscElConstants& c, double dt, const SphereKin& b1, const SphereKin& b2, const V3& shift2, const PairArrays& p,
                            int k, PairForces& f)
{
	const bool was = p.inContact[k] != 0;
	// most candidates are apart: pairStep's own first test, before the pair's history is read (inContact[k] stays 0)
	if (!was && staysApart(b1.pos, b1.radius, b2.pos, b2.radius, shift2)) return false;
	PairHistory h   = { { p.shear[0][k], p.shear[1][k], p.shear[2][k] }, { p.normal[0][k], p.normal[1][k], p.normal[2][k] } };
	const bool  now = pairStep(c, dt, b1, b2, shift2, was, h, f);
	p.inContact[k]  = now;
	if (!now) return false;
	for (int a = 0; a < 3; ++a) {
		p.shear[a][k]  = (&h.shear.x)[a];
		p.normal[a][k] = (&h.normal.x)[a];
		p.force[a][k]  = (&f.force.x)[a];
	}
	p.normalF[k]     = f.normalF;
	p.penetration[k] = f.penetration;
	return true;
}

// The same with the kinematics read from the sphere arrays.
SEGFORCE_HD bool pairStepStored(const ViscElConstants& c, double dt, const Grid& g, const SphereArrays& s, const PairArrays& p, int k,
                                PairForces& f)
{
	const int i = p.i[k], j = p.j[k];
	return pairStepOf(c, dt, sphereKin(s, i), sphereKin(s, j), shiftOf(g, s, i, j), p, k, f);
}

// One step of pair k with its torques stored too, for gatherBody.
SEGFORCE_HD void pairKernelBody(const ViscElConstants& c, double dt, const Grid& g, const SphereArrays& s, const PairArrays& p, int k)
{
	PairForces f;
	if (!pairStepStored(c, dt, g, s, p, k, f)) return;
	for (int a = 0; a < 3; ++a) {
		p.torque1[a][k] = (&f.torque1.x)[a];
		p.torque2[a][k] = (&f.torque2.x)[a];
	}
}

// Sum of the pair forces on sphere q in increasing pair index: first the pairs listing it as body 2 (their owners
// have lower indices), then those it owns (as body 1). The order of a serial loop over the pairs that adds each
// pair's force to both its spheres at once: the CPU path keeps it on any number of threads, to the same bits.
SEGFORCE_HD void gatherBody(const PairArrays& p, const int* pairStart, const int* revStart, const int* rev, int q, V3& force, V3& torque)
{
	V3 f = zero3(), t = zero3();
	for (int r = revStart[q]; r < revStart[q + 1]; ++r) {
		const int k = rev[r];
		if (p.inContact[k]) {
			f = f + V3 { p.force[0][k], p.force[1][k], p.force[2][k] };
			t = t + V3 { p.torque2[0][k], p.torque2[1][k], p.torque2[2][k] };
		}
	}
	for (int k = pairStart[q]; k < pairStart[q + 1]; ++k)
		if (p.inContact[k]) {
			f = f - V3 { p.force[0][k], p.force[1][k], p.force[2][k] };
			t = t + V3 { p.torque1[0][k], p.torque1[1][k], p.torque1[2][k] };
		}
	force = f, torque = t;
}

// Deterministic sums over spheres, the same on both backends: over each chunk of kReduceChunk spheres in order,
// then over each group of kReduceGroup chunks in order, then over the groups in order. (Each level is parallel on
// the GPU; a single sequential level over all chunks was latency-bound there.)
constexpr int kReduceChunk = 256;
constexpr int kReduceGroup = 32;

}} // namespace segforce::offload
