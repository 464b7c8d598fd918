// The CPU reference of the contact offload (and its fallback where there is no GPU): the steps of
// ContactSystem.hpp as OpenMP loops over the per-element functions of Algorithm.hpp. The CUDA system runs the
// same functions as kernels; every sum has a fixed order, so the two agree bit for bit.
#include "offload/LayerSums.hpp"
#include "offload/SystemCommon.hpp"

#include <omp.h>

#include <algorithm>
#include <chrono>
#include <cstring>
#include <numeric>

namespace segforce { namespace offload {

ViscElConstants ViscElConstants::fromViscEl(double tc, double en, double et, double frictionAngle)
{
	const double    pi = 3.14159265358979323846; // boost's pi<double>, YADE's Mathr::PI
	ViscElConstants c;
	// YADE averages the two materials' values, (tc + tc)/2.0 == tc: one material on both sides.
	c.knFactor     = 1 / tc / tc * (pi * pi + std::pow(std::log(en), 2));
	c.cnFactor     = -2.0 / tc * std::log(en);
	c.ksFactor     = 2.0 / 7.0 / tc / tc * (pi * pi + std::pow(std::log(et), 2));
	c.csFactor     = -4.0 / 7.0 / tc * std::log(et);
	c.tan2Friction = std::pow(std::tan(frictionAngle), 2);
	return c;
}

namespace {

	double seconds()
	{
		return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
	}

	class CpuContactSystem final : public ContactSystem {
	public:
		explicit CpuContactSystem(int threads)
		        : threads_(threads > 0 ? threads : omp_get_max_threads())
		{
		}

		std::string name() const override { return "cpu (" + std::to_string(threads_) + " threads)"; }

		void configure(const Settings& s) override
		{
			validateSettings(s);
			settings_ = s;
			if (built_) old_ = takeLivePairs(); // the next build (new grid, skin or dt) carries the histories
			built_ = false;
		}

		void setParticles(const ParticleSet& p) override
		{
			validateParticles(p);
			// histories of the contacts in progress, re-indexed to the new set
			HostPairs kept = remapPairs(built_ ? hostPairs() : old_, ids_, p.id);
			n_   = int(p.size());
			ids_ = p.id, radius_ = p.radius, mass_ = p.mass, mask_ = p.groupMask, clump_ = p.clump;
			touches_ = p.touchesPlanes.empty() ? std::vector<int>(n_, 1) : p.touchesPlanes;
			state_.assign(9 * std::size_t(n_), 0.);
			forces_.assign(6 * std::size_t(n_), 0.);
			resizeWallArrays();
			built_ = false;
			old_   = std::move(kept);
			motion_ = Motion {}; // the old set's inertia and blocked axes: setMotion() again before advance() (as CUDA)
			oldSet_ = GivenForOldSet { !walls_.empty(), hasLrf_ || hasVps_ };
		}

		void setPlanes(const std::vector<PlaneWall>& planes) override
		{
			validatePlanes(planes);
			const bool resize = planes.size() != planes_.size();
			planes_           = planes;
			if (resize) resizeWallArrays();
		}

		double*       hostState() override { return state_.data(); }
		const double* hostForces() const override { return forces_.data(); }

		void computeForces() override
		{
			checkAndBuild();
			const double t0 = seconds();
			contactStep(forces_.data());
			timings_.contacts += seconds() - t0;
			++timings_.steps;
		}

		V3 planeReaction(int k) const override { return reactions_.at(k); }

		void setMotion(const Motion& m) override
		{
			validateMotion(m, n_);
			motion_ = m;
		}

		void setFields(const LayerRestoring* lrf, const StreamwiseStabilizer* vps) override
		{
			hasLrf_ = lrf != nullptr, hasVps_ = vps != nullptr, oldSet_.fields = false;
			if (lrf) {
				require(lrf->layer.size() == std::size_t(n_) && lrf->large.size() == std::size_t(n_), "layer arrays must have one entry per sphere");
				require(int(lrf->nLarge.size()) == lrf->nLayers && int(lrf->nSmall.size()) == lrf->nLayers, "layer counts must have nLayers entries");
				lrf_ = *lrf;
			}
			if (vps) {
				require(vps->u.size() >= 2 && vps->kv.size() == vps->u.size() && vps->dz > 0, "stabilizer table needs >= 2 nodes and dz > 0");
				require(vps->member.size() == std::size_t(n_), "stabilizer membership must have one entry per sphere");
				vps_ = *vps;
			}
		}

		void setRigidWalls(const std::vector<RigidWall>& walls) override
		{
			validateRigidWalls(walls, n_);
			walls_ = walls, oldSet_.walls = false;
		}
		GivenForOldSet oldSet_;

		void advance(int steps, std::vector<PlaneWall>& planes, std::vector<RigidWall>& walls, std::vector<double>& planeForces) override
		{
			require(motion_.inertia.size() == std::size_t(n_), "setMotion() before advance()");
			require(n_ > 0 || steps <= 0, "advance() with no spheres: a scene without spheres has nothing to offload");
			oldSet_.check();
			std::vector<double> f(6 * std::size_t(n_));
			planeForces.assign(planes_.size() * std::size_t(std::max(steps, 0)), 0.);
			takeRigidWallMotion(walls, walls_);
			for (int s = 0; s < steps; ++s) {
				checkAndBuild();
				const double t1 = seconds();
				contactStep(f.data());
				const double t2 = seconds();
				addFields(f.data());
				moveRigidWalls(f.data());
				integrate(f.data());
				for (std::size_t w = 0; w < planes_.size(); ++w)
					planeForces[w * steps + s] = planes_[w].side * planeSums_[w].force.z;
				timings_.contacts += t2 - t1, timings_.integrate += seconds() - t2;
				++timings_.steps;
			}
			std::copy(f.begin(), f.end(), forces_.begin());
			planes = planes_;
			walls  = walls_;
		}

		void contacts(std::vector<ContactRecord>& out) override
		{
			out.clear();
			if (!built_) return; // no list for these spheres or settings yet (as the CUDA system): the next step makes it
			for (int i = 0; i < n_; ++i)
				for (int k = pairStart_[i]; k < pairStart_[i + 1]; ++k) {
					if (!inContact_[k]) continue;
					ContactRecord r;
					r.id1 = ids_[i], r.id2 = ids_[pairJ_[k]];
					r.normal      = { normal_[0][k], normal_[1][k], normal_[2][k] };
					r.force       = { force_[0][k], force_[1][k], force_[2][k] };
					r.normalForce = normalF_[k] * r.normal;
					r.shearForce  = { shear_[0][k], shear_[1][k], shear_[2][k] };
					r.penetration = penetration_[k];
					r.branch      = (radius_[i] + radius_[pairJ_[k]] - penetration_[k]) * r.normal;
					out.push_back(r);
				}
		}

		void saveHistory(std::vector<SavedContact>& out) override
		{
			if (built_) toSaved(hostPairs(), ids_, out);
			else
				toSaved(old_, ids_, out);
		}
		void loadHistory(const std::vector<SavedContact>& in) override
		{
			old_   = fromSaved(in, ids_);
			built_ = false;
		}

		std::size_t    candidatePairs() const override { return pairJ_.size(); }
		std::size_t    deviceBytes() const override { return 0; }
		const Timings& timings() const override { return timings_; }
		void           resetTimings() override { timings_ = Timings {}; }

	private:
		int                        threads_;
		Settings                   settings_;
		int                        n_ = 0;
		std::vector<int>           ids_, mask_, clump_, touches_;
		std::vector<double>        radius_, mass_, state_, forces_;
		std::vector<PlaneWall>     planes_;
		std::vector<V3>            reactions_;
		std::vector<PlaneSums>     planeSums_;
		std::vector<unsigned char> wallFlags_;
		std::vector<double>        wallShear_[3];             // per plane and sphere: shear history (zero while apart)
		std::vector<PlaneSums>     chunkPlaneSums_;           // per chunk of spheres and plane: the step's sums

		bool                       built_ = false;
		Grid                       grid_ {};
		std::vector<int>           cellStart_, cellEnd_, order_;
		std::vector<double>        ref_; // positions at the build, 3n
		std::vector<double>        bx_, by_, bz_, br_; // sphere data in cell order (the search reads them)
		std::vector<int>           bm_, bc_;
		std::vector<CellRange>     ranges_;
		std::vector<int>           pairStart_, pairI_, pairJ_, revStart_, rev_;
		std::vector<int>           image_;                   // per pair: j's periodic image next to i, in periods (3 each)
		std::vector<int>           bound_, crossStart_, revCross_; // the threads' sphere ranges; per sphere: first pair crossing out, end of those crossing in
		std::vector<int>           crossSplit_;              // the crossing stage's sphere ranges, about equal in crossing pairs
		std::vector<std::vector<int>> found_;                 // the search's per-thread buffers
		std::vector<unsigned char> inContact_;
		std::vector<double>        shear_[3], normal_[3], force_[3], torque1_[3], torque2_[3], normalF_, penetration_;
		HostPairs                  old_; // histories waiting to be carried into the next build
		Timings                    timings_;

		Motion               motion_;
		bool                 hasLrf_ = false, hasVps_ = false;
		LayerRestoring       lrf_;
		StreamwiseStabilizer vps_;
		std::vector<RigidWall> walls_;

		SphereArrays spheres() const
		{
			const double* s = state_.data();
			const int     n = n_;
			return { n, s, s + n, s + 2 * n, s + 3 * n, s + 4 * n, s + 5 * n, s + 6 * n, s + 7 * n, s + 8 * n, radius_.data(), mass_.data(), mask_.data(), clump_.data() };
		}
		PairArrays pairs()
		{
			PairArrays p;
			p.i = pairI_.data(), p.j = pairJ_.data(), p.inContact = inContact_.data();
			for (int a = 0; a < 3; ++a) {
				p.shear[a] = shear_[a].data(), p.normal[a] = normal_[a].data(), p.force[a] = force_[a].data();
				p.torque1[a] = torque1_[a].data(), p.torque2[a] = torque2_[a].data();
			}
			p.normalF = normalF_.data(), p.penetration = penetration_.data();
			return p;
		}

		HostPairs hostPairs() const
		{
			HostPairs h;
			h.start = pairStart_, h.j = pairJ_, h.inContact = inContact_;
			for (int a = 0; a < 3; ++a)
				h.shear[a] = shear_[a], h.normal[a] = normal_[a];
			return h;
		}

		bool needsRebuild()
		{
			if (!built_) return true;
			const SphereArrays s     = spheres();
			const int          cells = int(cellStart_.size()), nz = grid_.n[2];
			displacementRanges(s, true); // slabs_[z]: the ranges of the build-time z-slabs (the union of their cells')
			int rebuild = 0;
			for (int a = 0; a < nz && !rebuild; ++a)
				for (int b = a; b < nz && !rebuild; ++b)
					rebuild |= int(slabsNeedRebuild(grid_, slabs_.data(), a, b));
			if (rebuild) return true;
			// the pairs' periodic images (image_) hold while no pair's separation along an axis can have reached half a
			// period: at the build it was below c = 2 r_max + skin, since then it changed by less than skin while the
			// tests below keep the list, so only an axis with 0.5 L - c < skin (a box a little wider than the grid's
			// minimum 2c) needs a bound of its own: the spread of D along it
			if (grid_.periodic) {
				const double c   = 2 * grid_.rMax + grid_.skin;
				CellRange    all = emptyRange();
				for (int z = 0; z < nz; ++z)
					widen(all, slabs_[z]);
				for (int a = 0; a < 3 && !all.empty; ++a) {
					const double room = 0.5 * grid_.L[a] * (1 - 1e-9) - c; // what a separation may still grow by
					if (room < grid_.skin && all.hi[a] - all.lo[a] >= room) return true;
				}
			}
			// cells within two of each other lie in slabs within two: when each slab's range against the union of the five
			// slabs around it stays below skin, so does every cell's against its neighbourhood (a range within a range has
			// a bound at most the larger's), and the cells need no test. The decision is the cell test's either way.
			const double skin2 = grid_.skin * grid_.skin;
			bool         quiet = true;
			for (int z = 0; z < nz && quiet; ++z) {
				const CellSpan sp = cellSpan(grid_, 2, z, 2);
				CellRange      u  = emptyRange();
				for (int k = 0; k < sp.count; ++k)
					widen(u, slabs_[cellAt(sp, k)]);
				quiet = slabs_[z].empty || relativeBound2(slabs_[z], u) < skin2;
			}
			if (quiet) return false;
			// cells within two of each other: each cell against the union of the ranges of its 5 x 5 x 5 neighbourhood,
			// made in three sliding passes (one per axis) instead of pair by pair. The union's bound is at least each
			// pair's, so this rebuilds whenever the pairwise test would (sometimes a little earlier); results do not
			// depend on when lists are rebuilt, only the cost does.
			displacementRanges(s, false);
			neighbourhood(ranges_, near_);
#pragma omp parallel for schedule(static) num_threads(threads_) if (par_) reduction(| : rebuild)
			for (int c = 0; c < cells; ++c)
				rebuild |= int(!ranges_[c].empty && relativeBound2(ranges_[c], near_[c]) >= skin2);
			return rebuild != 0;
		}
		std::vector<CellRange> slabs_, near_, pass_;

		// ranges_[c] (or, perSlab, slabs_[z]) = the range of D over the members of build-time cell c (z-slab z), made in
		// one sweep over the spheres in index order, which reads positions as they lie in memory instead of gathering
		// them cell by cell; min and max are exact, so the order does not matter. With threads, each sweeps a block of
		// spheres into its own ranges, merged after.
		std::vector<int>       cellOfSphere_;
		std::vector<CellRange> threadRanges_;
		void displacementRanges(const SphereArrays& s, bool perSlab)
		{
			std::vector<CellRange>& out    = perSlab ? slabs_ : ranges_;
			const int               groups = perSlab ? grid_.n[2] : int(cellStart_.size()), parts = par_ ? threads_ : 1;
			const int               slab   = perSlab ? grid_.n[0] * grid_.n[1] : 1;
			out.resize(groups);
			threadRanges_.resize(std::size_t(parts) * groups);
#pragma omp parallel for schedule(static) num_threads(threads_) if (par_)
			for (int t = 0; t < parts; ++t) {
				CellRange* r  = threadRanges_.data() + std::size_t(t) * groups;
				const int  lo = int(long(n_) * t / parts), hi = int(long(n_) * (t + 1) / parts);
				std::fill(r, r + groups, emptyRange()); // each thread clears its own block
				for (int i = lo; i < hi; ++i)
					addDisplacement(r[cellOfSphere_[i] / slab], s, i, ref_.data(), n_);
			}
#pragma omp parallel for schedule(static) num_threads(threads_) if (par_ && !perSlab)
			for (int c = 0; c < groups; ++c) {
				CellRange u = emptyRange();
				for (int t = 0; t < parts; ++t)
					widen(u, threadRanges_[std::size_t(t) * groups + c]);
				out[c] = u;
			}
		}

		// out[c] = union of in over the cells within 2 of c along every axis (periodic or clamped as the grid is). In a
		// sheared bed the slabs' test above is quiet only for a few steps after a build, so this runs most steps: each
		// pass in parallel over cells (each entry written once; min and max are exact, so the bits do not depend on it).
		void neighbourhood(const std::vector<CellRange>& in, std::vector<CellRange>& out)
		{
			out = in;
			for (int axis = 0; axis < 3; ++axis) {
				pass_.resize(out.size());
				const int n[3] = { grid_.n[0], grid_.n[1], grid_.n[2] }, stride = axis == 0 ? 1 : (axis == 1 ? n[0] : n[0] * n[1]);
				const int len = n[axis];
				const CellSpan probe = cellSpan(grid_, axis, 0, 2);
#pragma omp parallel for schedule(static) num_threads(threads_) if (par_)
				for (int c = 0; c < int(out.size()); ++c) {
					const int coord = (c / stride) % len, base = c - coord * stride;
					const CellSpan sp = probe.all ? probe : cellSpan(grid_, axis, coord, 2);
					CellRange      u  = emptyRange();
					for (int k = 0; k < sp.count; ++k)
						widen(u, out[base + cellAt(sp, k) * stride]);
					pass_[c] = u;
				}
				out.swap(pass_);
			}
		}

		// threads only where there is enough work: on a loaded machine idle OpenMP threads cost more than they give. At
		// 4132 spheres two threads ran 1.6x one on a bed (benchmarks/cpu, 2026-12-18: 10.8 against 6.87 M particle-steps/s).
		bool par_ = false;
		void checkAndBuild()
		{
			par_ = threads_ > 1 && n_ > 2000;
			const double t0 = seconds();
			const bool   rebuild = needsRebuild();
			const double t1 = seconds();
			timings_.check += t1 - t0;
			if (!rebuild) return;
			build();
			timings_.rebuild += seconds() - t1;
		}

		void resizeWallArrays()
		{
			const std::size_t m = planes_.size() * std::size_t(n_);
			wallFlags_.assign(m, 0);
			for (int a = 0; a < 3; ++a)
				wallShear_[a].assign(m, 0.);
			reactions_.assign(planes_.size(), zero3());
			planeSums_.assign(planes_.size(), noPlaneSums());
		}

		void build()
		{
			const SphereArrays s = spheres();
			double             lo[3] = { 1e300, 1e300, 1e300 }, hi[3] = { -1e300, -1e300, -1e300 }, rMax = 0;
			for (int i = 0; i < n_; ++i) {
				const double p[3] = { s.x[i], s.y[i], s.z[i] };
				for (int a = 0; a < 3; ++a)
					lo[a] = std::min(lo[a], p[a]), hi[a] = std::max(hi[a], p[a]);
				rMax = std::max(rMax, radius_[i]);
				if (!(std::isfinite(p[0]) && std::isfinite(p[1]) && std::isfinite(p[2])))
					require(false, nonFinitePosition(ids_[i])); // the message only when it is needed
			}
			if (n_ == 0) rMax = 1, lo[0] = lo[1] = lo[2] = hi[0] = hi[1] = hi[2] = 0;
			// the histories to carry: the live list if there is one, else those set aside (new set, O.load)
			HostPairs o = built_ ? takeLivePairs() : std::move(old_);
			grid_           = makeGrid(settings_, rMax, medianRadius(radius_), lo, hi, n_);
			const int cells = grid_.n[0] * grid_.n[1] * grid_.n[2];

			// bin the spheres: counting sort by cell, increasing index within a cell
			cellOfSphere_.resize(n_);
			cellStart_.assign(cells, 0), cellEnd_.assign(cells, 0);
			for (int i = 0; i < n_; ++i)
				++cellEnd_[cellOfSphere_[i] = cellOf(grid_, s.x[i], s.y[i], s.z[i])];
			for (int c = 0, acc = 0; c < cells; ++c) {
				cellStart_[c] = acc;
				acc += cellEnd_[c];
				cellEnd_[c] = cellStart_[c];
			}
			order_.assign(n_, 0);
			for (int i = 0; i < n_; ++i)
				order_[cellEnd_[cellOfSphere_[i]]++] = i;
			ranges_.assign(cells, CellRange {});
			ref_.assign(state_.begin(), state_.begin() + 3 * std::size_t(n_));
			for (auto* v : { &bx_, &by_, &bz_, &br_ })
				v->resize(n_);
			bm_.resize(n_), bc_.resize(n_);
			for (int k = 0; k < n_; ++k) {
				const int i = order_[k];
				bx_[k] = wrapCoord(grid_, 0, s.x[i]), by_[k] = wrapCoord(grid_, 1, s.y[i]), bz_[k] = wrapCoord(grid_, 2, s.z[i]), br_[k] = radius_[i], bm_[k] = mask_[i], bc_[k] = clump_[i];
			}
			SphereArrays binned = s;
			binned.x = bx_.data(), binned.y = by_.data(), binned.z = bz_.data(), binned.radius = br_.data(), binned.mask = bm_.data(), binned.clump = bc_.data();

			// candidate pairs, sorted by (i, j): one search per sphere, in cell order (neighbouring searches read the same
			// cells), each thread appending to its own buffer; then copied into place by sphere index
			const int parts = par_ ? threads_ : 1;
			found_.resize(parts);
			std::vector<int> count(n_), from(n_), part(n_);
#pragma omp parallel num_threads(threads_) if (par_)
			{
				const int        me  = par_ ? omp_get_thread_num() : 0;
				std::vector<int>& buf = found_[me];
				std::size_t      used = 0;
#pragma omp for schedule(dynamic, 256)
				for (int t = 0; t < n_; ++t) {
					const int i = order_[t];
					if (buf.size() < used + std::size_t(n_)) buf.resize(std::max(2 * buf.size(), used + std::size_t(n_))); // room for all
					count[i] = findCandidates(grid_, cellStart_.data(), cellEnd_.data(), order_.data(), s, binned, i, buf.data() + used);
					from[i] = int(used), part[i] = me;
					used += count[i];
				}
			}
			pairStart_.assign(n_ + 1, 0);
			for (int i = 0; i < n_; ++i)
				pairStart_[i + 1] = pairStart_[i] + count[i];
			const std::size_t m = pairStart_[n_];
			pairI_.resize(m), pairJ_.resize(m), image_.resize(3 * m), inContact_.assign(m, 0);
			for (auto* v : { shear_, normal_, force_, torque1_, torque2_ })
				for (int a = 0; a < 3; ++a)
					v[a].assign(m, 0.);
			normalF_.assign(m, 0.), penetration_.assign(m, 0.);
#pragma omp parallel for schedule(static) num_threads(threads_) if (par_)
			for (int i = 0; i < n_; ++i) {
				std::copy_n(found_[part[i]].data() + from[i], count[i], pairJ_.data() + pairStart_[i]);
				for (int k = pairStart_[i]; k < pairStart_[i + 1]; ++k) {
					pairI_[k] = i;
					// the periodic image of j next to i, in periods (shiftOf's rint, kept until the next build: needsRebuild
					// rebuilds before a pair's separation could reach half a period, where it would change)
					const int j = pairJ_[k];
					if (grid_.periodic) {
						image_[3 * k]     = int(rint((s.x[i] - s.x[j]) / grid_.L[0]));
						image_[3 * k + 1] = int(rint((s.y[i] - s.y[j]) / grid_.L[1]));
						image_[3 * k + 2] = int(rint((s.z[i] - s.z[j]) / grid_.L[2]));
					} else
						image_[3 * k] = image_[3 * k + 1] = image_[3 * k + 2] = 0;
				}
			}

			// carry the histories of the contacts in progress
#pragma omp parallel for schedule(static) num_threads(threads_) if (par_)
			for (long k = 0; k < long(m); ++k) {
				const int i = pairI_[k];
				if (std::size_t(i + 1) >= o.start.size()) continue;
				const int q = findPartner(o.j.data(), o.start[i], o.start[i + 1], pairJ_[k]);
				if (q < 0 || !o.inContact[q]) continue;
				inContact_[k] = 1;
				for (int a = 0; a < 3; ++a)
					shear_[a][k] = o.shear[a][q], normal_[a][k] = o.normal[a][q];
			}

			// reverse lists: the pairs naming each sphere as body 2, by increasing pair index
			revStart_.assign(n_ + 1, 0);
			for (std::size_t k = 0; k < m; ++k)
				++revStart_[pairJ_[k] + 1];
			for (int i = 0; i < n_; ++i)
				revStart_[i + 1] += revStart_[i];
			rev_.assign(m, 0);
			std::vector<int> fill(revStart_.begin(), revStart_.end() - 1);
			for (std::size_t k = 0; k < m; ++k)
				rev_[fill[pairJ_[k]]++] = int(k);

			// the threads' ranges of spheres, contiguous in index, each holding about as many of its own pairs (both
			// spheres in the range: stepped by its thread), the same share (m - crossing) / parts: a range holding about
			// m / parts of the pairs' first spheres instead leaves the crossing ones' work (a pair whose j lies past its
			// i's range, stepped apart) to the earlier ranges. The flows number spheres in spatial order, so few pairs
			// cross at first; more do as the bed mixes (flow a, reduced, 2 threads: 4 % of the pairs as shearing began,
			// 16 % at its end, 1.5 s later). Then the crossing pairs, cut into `parts` pieces of about equal count for the crossing stage.
			bound_.assign(parts + 1, n_);
			for (int t = 0, i = 0; t < parts; ++t) {
				while (i < n_ && std::size_t(pairStart_[i]) * parts < m * std::size_t(t)) ++i;
				bound_[t] = t == 0 ? 0 : i;
			}
			findCrossing();
			if (parts > 1) {
				const std::size_t share = (m - crossingPairCount()) / parts;
				for (int t = 0, i = 0; t + 1 < parts; ++t) { // own pairs of the range [bound_[t], i): those naming a sphere below i as j
					std::size_t own = 0;
					for (; i < n_ && own < share; ++i)
						for (int r = revStart_[i + 1] - 1; r >= revStart_[i] && pairI_[rev_[r]] >= bound_[t]; --r) ++own;
					bound_[t + 1] = i;
				}
				findCrossing();
			}
			crossSplit_.assign(parts + 1, n_);
			crossSplit_[0] = 0;
			const std::size_t crossing = crossingPairCount();
			std::size_t       seen     = 0;
			for (int i = 0, t = 1; i < n_ && t < parts; ++i) {
				seen += pairStart_[i + 1] - crossStart_[i];
				while (t < parts && seen * parts >= crossing * std::size_t(t)) crossSplit_[t++] = i + 1;
			}

			built_ = true;
			old_   = HostPairs {};
			++timings_.rebuilds;
		}

		// Per sphere of each range in bound_: its first pair crossing out (j past the range) and the end of the pairs
		// crossing in (i before the range) among those naming it as j.
		void findCrossing()
		{
			crossStart_.resize(n_), revCross_.resize(n_);
			for (int t = 0; t + 1 < int(bound_.size()); ++t)
				for (int i = bound_[t]; i < bound_[t + 1]; ++i) {
					int k = pairStart_[i];
					while (k < pairStart_[i + 1] && pairJ_[k] < bound_[t + 1]) ++k;
					crossStart_[i] = k;
					int r = revStart_[i];
					while (r < revStart_[i + 1] && pairI_[rev_[r]] < bound_[t]) ++r;
					revCross_[i] = r;
				}
		}

		std::size_t crossingPairCount() const
		{
			std::size_t c = 0;
			for (int i = 0; i < n_; ++i)
				c += pairStart_[i + 1] - crossStart_[i];
			return c;
		}

		HostPairs takeLivePairs()
		{
			HostPairs h;
			h.start = std::move(pairStart_), h.j = std::move(pairJ_), h.inContact = std::move(inContact_);
			for (int a = 0; a < 3; ++a)
				h.shear[a] = std::move(shear_[a]), h.normal[a] = std::move(normal_[a]);
			return h;
		}

		// The pairs' forces summed per sphere into f (6n, SoA), in increasing pair index for every sphere: the order of a
		// serial loop that adds each pair's force to both its spheres as it is made, which gatherBody (the GPU) keeps too,
		// so one thread, several and the GPU give the same bits. With several threads each takes a range of spheres
		// (bound_): pairs crossing into a later range are stepped first, apart (crossSplit_ shares them out); then each thread adds, for each of its
		// spheres, the crossing pairs from earlier ranges (they have the lowest indices among its pairs), steps its own
		// pairs adding as it goes (no other thread touches these spheres), and adds its spheres' pairs crossing out (the
		// highest indices: j is sorted within a sphere's pairs).
		void pairForces(double* f)
		{
			const int parts = int(bound_.size()) - 1;
			if (parts == 1) {
				std::fill(f, f + 6 * std::size_t(n_), 0.);
				ownPairs(f, 0, n_);
				return;
			}
#pragma omp parallel for schedule(static, 1) num_threads(threads_)
			for (int t = 0; t < parts; ++t)
				crossingPairs(crossSplit_[t], crossSplit_[t + 1]);
#pragma omp parallel for schedule(static, 1) num_threads(threads_)
			for (int t = 0; t < parts; ++t) {
				const PairArrays p = pairs();
				const int        n = n_, lo = bound_[t], hi = bound_[t + 1];
				for (int q = lo; q < hi; ++q) {
					V3 force = zero3(), torque = zero3();
					for (int r = revStart_[q]; r < revCross_[q]; ++r) {
						const int k = rev_[r];
						if (p.inContact[k])
							force = force + V3 { p.force[0][k], p.force[1][k], p.force[2][k] }, torque = torque + V3 { p.torque2[0][k], p.torque2[1][k], p.torque2[2][k] };
					}
					f[q] = force.x, f[n + q] = force.y, f[2 * n + q] = force.z, f[3 * n + q] = torque.x, f[4 * n + q] = torque.y, f[5 * n + q] = torque.z;
				}
				ownPairs(f, lo, hi);
				for (int q = lo; q < hi; ++q)
					for (int k = crossStart_[q]; k < pairStart_[q + 1]; ++k)
						if (p.inContact[k]) {
							f[q] = f[q] - p.force[0][k], f[n + q] = f[n + q] - p.force[1][k], f[2 * n + q] = f[2 * n + q] - p.force[2][k];
							f[3 * n + q] = f[3 * n + q] + p.torque1[0][k], f[4 * n + q] = f[4 * n + q] + p.torque1[1][k], f[5 * n + q] = f[5 * n + q] + p.torque1[2][k];
						}
			}
		}

		// The periodic shift of pair k's second sphere, from the images found at the build.
		V3 pairShift(long k) const
		{
			const int* im = image_.data() + 3 * k;
			return { grid_.L[0] * double(im[0]), grid_.L[1] * double(im[1]), grid_.L[2] * double(im[2]) };
		}
		V3 shiftOrZero(long k) const { return grid_.periodic ? pairShift(k) : zero3(); }

		// Candidate k (owned by sphere i, packed at a) was apart at the last step and still is: YADE's distance test on
		// the packed positions, which most candidates end at.
		bool staysApartPacked(long k, const double* a) const
		{
			if (inContact_[k]) return false;
			const double* b = packed_.data() + 4 * std::size_t(pairJ_[k]);
			return staysApart({ a[0], a[1], a[2] }, a[3], { b[0], b[1], b[2] }, b[3], shiftOrZero(k));
		}

		// Spheres lo .. hi-1: their pairs within the range stepped in increasing index, each force added to both spheres.
		void ownPairs(double* f, int lo, int hi)
		{
			const SphereArrays s  = spheres();
			const PairArrays   p  = pairs();
			const int          n  = n_;
			const double       dt = settings_.dt;
			for (int i = lo; i < hi; ++i) {
				const double*   a  = packed_.data() + 4 * std::size_t(i);
				const SphereKin b1 = sphereKin(s, i);
				for (int k = pairStart_[i]; k < crossStart_[i]; ++k) {
					if (staysApartPacked(k, a)) continue;
					const int  j = pairJ_[k];
					PairForces r;
					if (!pairStepOf(settings_.law, dt, b1, sphereKin(s, j), shiftOrZero(k), p, k, r)) continue; // forces kept for contacts()
					f[j] = f[j] + r.force.x, f[n + j] = f[n + j] + r.force.y, f[2 * n + j] = f[2 * n + j] + r.force.z;
					f[3 * n + j] = f[3 * n + j] + r.torque2.x, f[4 * n + j] = f[4 * n + j] + r.torque2.y, f[5 * n + j] = f[5 * n + j] + r.torque2.z;
					f[i] = f[i] - r.force.x, f[n + i] = f[n + i] - r.force.y, f[2 * n + i] = f[2 * n + i] - r.force.z;
					f[3 * n + i] = f[3 * n + i] + r.torque1.x, f[4 * n + i] = f[4 * n + i] + r.torque1.y, f[5 * n + i] = f[5 * n + i] + r.torque1.z;
				}
			}
		}

		// Spheres lo .. hi-1: their pairs crossing into a later range, stepped with forces and torques stored.
		void crossingPairs(int lo, int hi)
		{
			const SphereArrays s  = spheres();
			const PairArrays   p  = pairs();
			const double       dt = settings_.dt;
			for (int i = lo; i < hi; ++i) {
				const double*   a  = packed_.data() + 4 * std::size_t(i);
				const SphereKin b1 = sphereKin(s, i);
				for (int k = crossStart_[i]; k < pairStart_[i + 1]; ++k) {
					if (staysApartPacked(k, a)) continue;
					PairForces r;
					if (!pairStepOf(settings_.law, dt, b1, sphereKin(s, pairJ_[k]), shiftOrZero(k), p, k, r)) continue;
					for (int c = 0; c < 3; ++c)
						p.torque1[c][k] = (&r.torque1.x)[c], p.torque2[c][k] = (&r.torque2.x)[c];
				}
			}
		}

		// Positions and radii packed per sphere (x, y, z, r), copied from the state at each step: the distance test of
		// the candidates, most of which are apart, then reads one cache line of each partner instead of four.
		std::vector<double> packed_;
		void pack()
		{
			packed_.resize(4 * std::size_t(n_));
			const double* st = state_.data();
#pragma omp parallel for schedule(static) num_threads(threads_) if (par_)
			for (int q = 0; q < n_; ++q) {
				double* e = packed_.data() + 4 * std::size_t(q);
				e[0] = st[q], e[1] = st[n_ + q], e[2] = st[2 * n_ + q], e[3] = radius_[q];
			}
		}

		void contactStep(double* f)
		{
			const SphereArrays s  = spheres();
			const double       dt = settings_.dt;
			pack();
			pairForces(f);
			// The plane walls: each sphere's force from them, and per chunk of kReduceChunk spheres their sums for the
			// reaction and the lid (in increasing sphere index within a chunk, then chunk, group, total: the GPU's order),
			// the chunks in parallel. A sphere neither touching a plane now nor before keeps its zero history unwritten.
			const int np = int(planes_.size()), chunks = (n_ + kReduceChunk - 1) / kReduceChunk, groups = (chunks + kReduceGroup - 1) / kReduceGroup;
			chunkPlaneSums_.resize(std::size_t(chunks) * np); // every entry written below, once a chunk
#pragma omp parallel for schedule(static) num_threads(threads_) if (par_)
			for (int c = 0; c < chunks; ++c) {
				PlaneSums part[kMaxPlanes];
				for (int w = 0; w < np; ++w)
					part[w] = noPlaneSums();
				for (int q = c * kReduceChunk; q < std::min(n_, (c + 1) * kReduceChunk); ++q) {
					V3 force = { f[q], f[n_ + q], f[2 * n_ + q] }, torque = { f[3 * n_ + q], f[4 * n_ + q], f[5 * n_ + q] };
					const SphereKin b = sphereKin(s, q);
					for (int w = 0; w < np; ++w) {
						const std::size_t e       = std::size_t(w) * n_ + q;
						const bool        touches = touchesPlane(planes_[w], touches_[q], mask_[q]), was = wallFlags_[e] != 0;
						V3                sh      = was ? V3 { wallShear_[0][e], wallShear_[1][e], wallShear_[2][e] } : zero3();
						PlaneForces       pf;
						const bool        now = touches && planeStep(dt, planes_[w], b, was, sh, pf);
						if (!now) pf.force = pf.torque = zero3(), sh = zero3();
						if (now || was) wallFlags_[e] = now, wallShear_[0][e] = sh.x, wallShear_[1][e] = sh.y, wallShear_[2][e] = sh.z;
						force   = force + pf.force;
						torque  = torque + pf.torque;
						part[w] = part[w] + planePart(touches, pf.force, mass_[q]);
					}
					f[q] = force.x, f[n_ + q] = force.y, f[2 * n_ + q] = force.z;
					f[3 * n_ + q] = torque.x, f[4 * n_ + q] = torque.y, f[5 * n_ + q] = torque.z;
				}
				std::copy_n(part, np, chunkPlaneSums_.data() + std::size_t(c) * np); // once a chunk: no line shared while summing
			}
			for (int w = 0; w < np; ++w) {
				PlaneSums total = noPlaneSums();
				for (int g = 0; g < groups; ++g) {
					PlaneSums group = noPlaneSums();
					for (int c = g * kReduceGroup; c < std::min(chunks, (g + 1) * kReduceGroup); ++c)
						group = group + chunkPlaneSums_[std::size_t(c) * np + w];
					total = total + group;
				}
				planeSums_[w] = total;
				reactions_[w] = -total.force;
			}
		}

		// Resident mode: the restoring and stabilizing forces, added to the contact forces.
		std::vector<double> layerPartial_, layerSums_;
		void addFields(double* f)
		{
			const SphereArrays s = spheres();
			if (hasLrf_) { // per-layer sums of z in the GPU's order (LayerSums.hpp: the bits of layerChunkSum's)
				const int* layer = lrf_.layer.data();
				const int* large = lrf_.large.data();
				orderedSlotSums(
				    n_, 2 * lrf_.nLayers, [&](int q) { return s.z[q]; }, [&](int q) { return layerSlot(layer[q], large[q]); }, threads_, par_,
				    layerPartial_, layerSums_);
			}
			const double* sums = layerSums_.data();
			const bool extra = !motion_.force.empty();
#pragma omp parallel for schedule(static) num_threads(threads_) if (par_)
			for (int q = 0; q < n_; ++q) {
				if (extra) f[q] += motion_.force[q].x, f[n_ + q] += motion_.force[q].y, f[2 * n_ + q] += motion_.force[q].z;
				if (hasLrf_)
					f[2 * n_ + q] += restoringForce(lrf_.k, sums, lrf_.nLarge.data(), lrf_.nSmall.data(), lrf_.layer[q], lrf_.large[q]);
				if (hasVps_ && vps_.member[q]) {
					const int    nt = int(vps_.u.size());
					const double z  = s.z[q];
					f[q] += tableAt(vps_.kv.data(), nt, vps_.z0, vps_.first, vps_.dz, z) * (tableAt(vps_.u.data(), nt, vps_.z0, vps_.first, vps_.dz, z) - s.vx[q]);
				}
			}
		}

		// Rigid walls: each moves under its members' forces (summed as on the GPU: chunks in order), then its members
		// take its velocity (they are integrated as prescribed spheres).
		void moveRigidWalls(const double* f)
		{
			double* st = state_.data();
			for (auto& w : walls_) {
				const int m = int(w.members.size()), chunks = (m + kReduceChunk - 1) / kReduceChunk;
				double    F[3];
				for (int a = 0; a < 3; ++a) {
					F[a] = 0;
					for (int c = 0; c < chunks; ++c)
						F[a] += wallChunkSum(w.members.data(), 0, m, c, f, n_, a);
				}
				moveRigidWall(settings_.dt, motion_.gravity, motion_.damping, w.mass, w.freeAxes, V3 { F[0], F[1], F[2] } + w.applied, w.vel, w.displacement);
				for (int q : w.members)
					st[3 * n_ + q] = w.vel.x, st[4 * n_ + q] = w.vel.y, st[5 * n_ + q] = w.vel.z;
			}
		}

		void integrate(const double* f)
		{
			double*      st = state_.data();
			const int    n  = n_;
			const double dt = settings_.dt;
#pragma omp parallel for schedule(static) num_threads(threads_) if (par_)
			for (int q = 0; q < n; ++q) {
				V3 pos = { st[q], st[n + q], st[2 * n + q] }, vel = { st[3 * n + q], st[4 * n + q], st[5 * n + q] },
				   w = { st[6 * n + q], st[7 * n + q], st[8 * n + q] };
				leapfrog(dt, motion_.gravity, motion_.damping, mass_[q], motion_.inertia[q], motion_.blockedDOFs[q], { f[q], f[n + q], f[2 * n + q] },
				         { f[3 * n + q], f[4 * n + q], f[5 * n + q] }, pos, vel, w);
				st[q] = pos.x, st[n + q] = pos.y, st[2 * n + q] = pos.z;
				st[3 * n + q] = vel.x, st[4 * n + q] = vel.y, st[5 * n + q] = vel.z;
				st[6 * n + q] = w.x, st[7 * n + q] = w.y, st[8 * n + q] = w.z;
			}
			for (std::size_t w = 0; w < planes_.size(); ++w)
				movePlane(planes_[w], planeSums_[w], dt);
		}
	};

} // namespace

std::unique_ptr<ContactSystem> makeCpuSystem(int threads) { return std::unique_ptr<ContactSystem>(new CpuContactSystem(threads)); }

}} // namespace segforce::offload
