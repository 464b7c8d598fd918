// The CUDA contact system: the steps of ContactSystem.hpp as kernels over the per-element functions of
// Algorithm.hpp (shared with the CPU reference, so both give the same bits; build with --fmad=false).
// Built into segforce_offload_cuda.so with the CUDA runtime linked statically; the plugin opens it only on request
// (CudaLoader.cpp), so that a machine without CUDA never needs it.
#include "offload/SystemCommon.hpp"

#include <cub/device/device_radix_sort.cuh>
#include <cub/device/device_scan.cuh>
#include <cuda_runtime.h>

#include <chrono>
#include <cstdio>
#include <cstring>
#include <stdexcept>

namespace segforce { namespace offload {

namespace {

	void check(cudaError_t e, const char* what)
	{
		if (e != cudaSuccess) throw std::runtime_error(std::string("CUDA error in ") + what + ": " + cudaGetErrorString(e));
	}
#define SF_CUDA(call) check((call), #call)
#define SF_LAUNCH(name) check(cudaGetLastError(), name)

	// Growable device array.
	template <class T> class DeviceArray {
	public:
		DeviceArray() = default;
		DeviceArray(const DeviceArray&) = delete;
		DeviceArray& operator=(const DeviceArray&) = delete;
		~DeviceArray() { release(); }
		void reserve(std::size_t n)
		{
			if (n <= cap_) {
				size_ = n;
				return;
			}
			release();
			if (n) SF_CUDA(cudaMalloc(&p_, n * sizeof(T)));
			cap_ = size_ = n;
		}
		void release()
		{
			if (p_) cudaFree(p_);
			p_ = nullptr, cap_ = size_ = 0;
		}
		void swap(DeviceArray& o)
		{
			std::swap(p_, o.p_), std::swap(cap_, o.cap_), std::swap(size_, o.size_);
		}
		T*          get() const { return p_; }
		std::size_t size() const { return size_; }
		std::size_t bytes() const { return cap_ * sizeof(T); }

	private:
		T*          p_ = nullptr;
		std::size_t cap_ = 0, size_ = 0;
	};

	template <class T> void upload(DeviceArray<T>& d, const std::vector<T>& h, cudaStream_t s)
	{
		d.reserve(h.size());
		if (!h.empty()) SF_CUDA(cudaMemcpyAsync(d.get(), h.data(), h.size() * sizeof(T), cudaMemcpyHostToDevice, s));
	}
	template <class T> void download(std::vector<T>& h, const DeviceArray<T>& d, std::size_t n, cudaStream_t s)
	{
		h.resize(n);
		if (n) SF_CUDA(cudaMemcpyAsync(h.data(), d.get(), n * sizeof(T), cudaMemcpyDeviceToHost, s));
	}

	constexpr int kBlock = 256;
	inline int    blocks(long n) { return int((n + kBlock - 1) / kBlock); }

	struct WallArrays {
		int            np, n;
		const int*     touches;
		const PlaneWall* planes;
		unsigned char* flags;
		double *       shear[3], *force[3];
	};

	// ---- kernels (one element each; the bodies live in Algorithm.hpp and SystemCommon.hpp) --------------------
	__global__ void kCellKeys(Grid g, SphereArrays s, int* keys, int* vals)
	{
		const int i = blockIdx.x * blockDim.x + threadIdx.x;
		if (i >= s.n) return;
		keys[i] = cellOf(g, s.x[i], s.y[i], s.z[i]);
		vals[i] = i;
	}
	__global__ void kCellBounds(int n, const int* sortedKeys, int* cellStart, int* cellEnd)
	{
		const int k = blockIdx.x * blockDim.x + threadIdx.x;
		if (k >= n) return;
		const int c = sortedKeys[k];
		if (k == 0 || sortedKeys[k - 1] != c) cellStart[c] = k;
		if (k == n - 1 || sortedKeys[k + 1] != c) cellEnd[c] = k + 1;
	}
	__global__ void kCopyRef(SphereArrays s, double* ref)
	{
		const int i = blockIdx.x * blockDim.x + threadIdx.x;
		if (i >= s.n) return;
		ref[i] = s.x[i], ref[s.n + i] = s.y[i], ref[2 * s.n + i] = s.z[i];
	}
	// Copies of the spheres' data in cell order, for the search.
	__global__ void kBin(Grid g, SphereArrays s, const int* order, double* bx, double* by, double* bz, double* br, int* bm, int* bc)
	{
		const int k = blockIdx.x * blockDim.x + threadIdx.x;
		if (k >= s.n) return;
		const int i = order[k];
		bx[k] = wrapCoord(g, 0, s.x[i]), by[k] = wrapCoord(g, 1, s.y[i]), bz[k] = wrapCoord(g, 2, s.z[i]);
		br[k] = s.radius[i], bm[k] = s.mask[i], bc[k] = s.clump[i];
	}
	// Thread t searches for sphere order[t]: the threads of a warp look at the same cells.
	__global__ void kCount(Grid g, const int* cellStart, const int* cellEnd, const int* order, SphereArrays s, SphereArrays binned, int* count)
	{
		const int t = blockIdx.x * blockDim.x + threadIdx.x;
		if (t >= s.n) return;
		const int i = order[t];
		count[i]    = findCandidates(g, cellStart, cellEnd, order, s, binned, i, nullptr);
	}
	__global__ void kFill(Grid g, const int* cellStart, const int* cellEnd, const int* order, SphereArrays s, SphereArrays binned, const int* start,
	                      int* pairI, int* pairJ)
	{
		const int t = blockIdx.x * blockDim.x + threadIdx.x;
		if (t >= s.n) return;
		const int i = order[t];
		findCandidates(g, cellStart, cellEnd, order, s, binned, i, pairJ + start[i]);
		for (int k = start[i]; k < start[i + 1]; ++k)
			pairI[k] = i;
	}
	__global__ void kCarry(long m, PairArrays p, const int* oldStart, const int* oldJ, const unsigned char* oldIn, const double* oldShear0,
	                       const double* oldShear1, const double* oldShear2, const double* oldN0, const double* oldN1, const double* oldN2, int oldN)
	{
		const long k = long(blockIdx.x) * blockDim.x + threadIdx.x;
		if (k >= m) return;
		const int i  = p.i[k];
		p.inContact[k] = 0;
		if (i >= oldN) return;
		const int q = findPartner(oldJ, oldStart[i], oldStart[i + 1], p.j[k]);
		if (q < 0 || !oldIn[q]) return;
		p.inContact[k] = 1;
		p.shear[0][k] = oldShear0[q], p.shear[1][k] = oldShear1[q], p.shear[2][k] = oldShear2[q];
		p.normal[0][k] = oldN0[q], p.normal[1][k] = oldN1[q], p.normal[2][k] = oldN2[q];
	}
	__global__ void kIota(long m, int* v)
	{
		const long k = long(blockIdx.x) * blockDim.x + threadIdx.x;
		if (k < m) v[k] = int(k);
	}
	__global__ void kCountRev(long m, const int* pairJ, int* revCount)
	{
		const long k = long(blockIdx.x) * blockDim.x + threadIdx.x;
		if (k < m) atomicAdd(&revCount[pairJ[k]], 1);
	}
	__global__ void kRanges(int cells, SphereArrays s, const int* order, const int* cellStart, const int* cellEnd, const double* ref, CellRange* ranges)
	{
		const int c = blockIdx.x * blockDim.x + threadIdx.x;
		if (c < cells) ranges[c] = cellDisplacement(s, order, cellStart[c], cellEnd[c], ref, s.n);
	}
	// One block per z-slab: the threads widen over its cells, then a tree in shared memory (min and max do not
	// depend on the order).
	constexpr int kSlabThreads = 128;
	__global__ void kSlabs(Grid g, const CellRange* ranges, CellRange* slabs)
	{
		__shared__ CellRange part[kSlabThreads];
		const int            cz = blockIdx.x, cells = g.n[0] * g.n[1];
		CellRange            r  = emptyRange();
		for (int c = threadIdx.x; c < cells; c += blockDim.x)
			widen(r, ranges[cz * cells + c]);
		part[threadIdx.x] = r;
		__syncthreads();
		for (int h = blockDim.x / 2; h > 0; h /= 2) {
			if (threadIdx.x < h) widen(part[threadIdx.x], part[threadIdx.x + h]);
			__syncthreads();
		}
		if (threadIdx.x == 0) slabs[cz] = part[0];
	}
	__global__ void kSlabCheck(Grid g, const CellRange* slabs, int* flag)
	{
		const int t = blockIdx.x * blockDim.x + threadIdx.x, nz = g.n[2];
		if (t >= nz * nz) return;
		const int a = t / nz, b = t % nz;
		if (b >= a && slabsNeedRebuild(g, slabs, a, b)) *flag = 1;
	}
	__global__ void kCellCheck(int cells, Grid g, const CellRange* ranges, int* flag)
	{
		const int c = blockIdx.x * blockDim.x + threadIdx.x;
		if (c >= cells || *flag) return;
		if (cellNeedsRebuild(g, ranges, c)) *flag = 1;
	}
	__global__ void kPairs(long m, ViscElConstants law, double dt, Grid g, SphereArrays s, PairArrays p)
	{
		const long k = long(blockIdx.x) * blockDim.x + threadIdx.x;
		if (k < m) pairKernelBody(law, dt, g, s, p, int(k));
	}
	__global__ void kGather(double dt, SphereArrays s, PairArrays p, const int* pairStart, const int* revStart, const int* rev, WallArrays w, double* f)
	{
		const int q = blockIdx.x * blockDim.x + threadIdx.x;
		const int n = s.n;
		if (q >= n) return;
		V3 force, torque;
		gatherBody(p, pairStart, revStart, rev, q, force, torque);
		const SphereKin b = sphereKin(s, q);
		for (int k = 0; k < w.np; ++k) {
			const long  e  = long(k) * n + q;
			V3          sh = { w.shear[0][e], w.shear[1][e], w.shear[2][e] };
			PlaneForces pf;
			const bool  now = touchesPlane(w.planes[k], w.touches[q], s.mask[q]) && planeStep(dt, w.planes[k], b, w.flags[e] != 0, sh, pf);
			w.flags[e]      = now;
			if (!now) pf.force = pf.torque = zero3(), sh = zero3();
			force  = force + pf.force;
			torque = torque + pf.torque;
			w.shear[0][e] = sh.x, w.shear[1][e] = sh.y, w.shear[2][e] = sh.z;
			w.force[0][e] = pf.force.x, w.force[1][e] = pf.force.y, w.force[2][e] = pf.force.z;
		}
		f[q] = force.x, f[n + q] = force.y, f[2 * n + q] = force.z;
		f[3 * n + q] = torque.x, f[4 * n + q] = torque.y, f[5 * n + q] = torque.z;
	}
	// Plane reactions and lid statistics: chunk sums in order, then the chunks in order (same as the CPU).
	__global__ void kWallChunks(WallArrays w, SphereArrays s, int chunks, PlaneSums* partial)
	{
		const int t = blockIdx.x * blockDim.x + threadIdx.x;
		if (t >= chunks * w.np) return;
		const int k = t / chunks, c = t % chunks;
		PlaneSums part = noPlaneSums();
		for (int q = c * kReduceChunk; q < min(w.n, (c + 1) * kReduceChunk); ++q) {
			const long e = long(k) * w.n + q;
			part = part + planePart(touchesPlane(w.planes[k], w.touches[q], s.mask[q]), { w.force[0][e], w.force[1][e], w.force[2][e] }, s.mass[q]);
		}
		partial[t] = part;
	}
	__global__ void kWallGroups(int np, int chunks, int groups, const PlaneSums* partial, PlaneSums* grouped)
	{
		const int t = blockIdx.x * blockDim.x + threadIdx.x;
		if (t >= np * groups) return;
		const int k = t / groups, g = t % groups;
		PlaneSums s = noPlaneSums();
		for (int c = g * kReduceGroup; c < min(chunks, (g + 1) * kReduceGroup); ++c)
			s = s + partial[k * chunks + c];
		grouped[t] = s;
	}
	__global__ void kWallTotal(int np, int groups, const PlaneSums* grouped, PlaneSums* sums, V3* reactions)
	{
		const int k = threadIdx.x;
		if (k >= np) return;
		PlaneSums total = noPlaneSums();
		for (int g = 0; g < groups; ++g)
			total = total + grouped[k * groups + g];
		sums[k]      = total;
		reactions[k] = -total.force;
	}
	// Per-layer sums of z: thread (chunk, slot) over the chunk's spheres, then (group, slot), then slot.
	__global__ void kLayerChunks(int n, int chunks, int S, const double* z, const int* layer, const int* large, double* partial)
	{
		const int t = blockIdx.x * blockDim.x + threadIdx.x;
		if (t >= chunks * S) return;
		partial[t] = layerChunkSum(n, t / S, t % S, z, layer, large);
	}
	__global__ void kLayerGroups(int chunks, int groups, int S, const double* partial, double* grouped)
	{
		const int t = blockIdx.x * blockDim.x + threadIdx.x;
		if (t >= groups * S) return;
		const int g = t / S, e = t % S;
		double    s = 0;
		for (int c = g * kReduceGroup; c < min(chunks, (g + 1) * kReduceGroup); ++c)
			s += partial[long(c) * S + e];
		grouped[t] = s;
	}
	__global__ void kLayerTotal(int groups, int S, const double* grouped, double* sums)
	{
		const int e = blockIdx.x * blockDim.x + threadIdx.x;
		if (e >= S) return;
		double t = 0;
		for (int g = 0; g < groups; ++g)
			t += grouped[long(g) * S + e];
		sums[e] = t;
	}
	struct FieldArrays {
		const double* extra; // per sphere constant force, SoA 3n (ForceEngine), or nullptr
		bool          lrf, vps;
		double        k;
		const double* sums;
		const int *   layer, *large, *nLarge, *nSmall;
		double        z0, dz;
		int           first;
		int           nTable;
		const double *u, *kv;
		const int*    member;
	};
	__global__ void kFields(SphereArrays s, FieldArrays fa, double* f)
	{
		const int q = blockIdx.x * blockDim.x + threadIdx.x;
		const int n = s.n;
		if (q >= n) return;
		if (fa.extra) f[q] += fa.extra[q], f[n + q] += fa.extra[n + q], f[2 * n + q] += fa.extra[2 * n + q];
		if (fa.lrf) f[2 * n + q] += restoringForce(fa.k, fa.sums, fa.nLarge, fa.nSmall, fa.layer[q], fa.large[q]);
		if (fa.vps && fa.member[q]) {
			const double z = s.z[q];
			f[q] += tableAt(fa.kv, fa.nTable, fa.z0, fa.first, fa.dz, z) * (tableAt(fa.u, fa.nTable, fa.z0, fa.first, fa.dz, z) - s.vx[q]);
		}
	}
	// Rigid walls: thread (wall, chunk) sums its members' forces; thread wall adds the chunks in order and moves it;
	// thread member gives each member its wall's velocity.
	struct RigidBody {
		double   mass;
		unsigned freeAxes;
		V3       vel, applied, displacement;
	};
	__global__ void kRigidChunks(int nw, int maxChunks, const int* start, const int* members, const double* f, int n, V3* partial)
	{
		const int t = blockIdx.x * blockDim.x + threadIdx.x;
		if (t >= nw * maxChunks) return;
		const int w = t / maxChunks, c = t % maxChunks, b = start[w], e = start[w + 1];
		if (c * kReduceChunk >= e - b) return;
		partial[t] = { wallChunkSum(members, b, e, c, f, n, 0), wallChunkSum(members, b, e, c, f, n, 1), wallChunkSum(members, b, e, c, f, n, 2) };
	}
	__global__ void kRigidMove(int nw, int maxChunks, const int* start, const V3* partial, double dt, V3 g, double damping, RigidBody* bodies)
	{
		const int w = blockIdx.x * blockDim.x + threadIdx.x;
		if (w >= nw) return;
		const int chunks = (start[w + 1] - start[w] + kReduceChunk - 1) / kReduceChunk;
		double    F[3]   = { 0, 0, 0 };
		for (int c = 0; c < chunks; ++c)
			F[0] += partial[w * maxChunks + c].x, F[1] += partial[w * maxChunks + c].y, F[2] += partial[w * maxChunks + c].z;
		RigidBody& r = bodies[w];
		moveRigidWall(dt, g, damping, r.mass, r.freeAxes, V3 { F[0], F[1], F[2] } + r.applied, r.vel, r.displacement);
	}
	__global__ void kRigidMembers(int m, const int* members, const int* memberWall, const RigidBody* bodies, int n, double* st)
	{
		const int k = blockIdx.x * blockDim.x + threadIdx.x;
		if (k >= m) return;
		const int q = members[k];
		const V3  v = bodies[memberWall[k]].vel;
		st[3 * n + q] = v.x, st[4 * n + q] = v.y, st[5 * n + q] = v.z;
	}
	// the lowest index of a sphere with a non-finite position, into *first (set to n before): the CPU's build check
	__global__ void kFirstNonFinite(int n, const double* state, int* first)
	{
		const int i = blockIdx.x * blockDim.x + threadIdx.x;
		if (i < n && !(isfinite(state[i]) && isfinite(state[n + i]) && isfinite(state[2 * std::size_t(n) + i]))) atomicMin(first, i);
	}

	__global__ void kIntegrate(int n, double dt, V3 g, double damping, const double* mass, const double* inertia, const unsigned* blocked, const double* f,
	                           double* st)
	{
		const int q = blockIdx.x * blockDim.x + threadIdx.x;
		if (q >= n) return;
		V3 pos = { st[q], st[n + q], st[2 * n + q] }, vel = { st[3 * n + q], st[4 * n + q], st[5 * n + q] }, w = { st[6 * n + q], st[7 * n + q], st[8 * n + q] };
		leapfrog(dt, g, damping, mass[q], { inertia[q], inertia[n + q], inertia[2 * n + q] }, blocked[q], { f[q], f[n + q], f[2 * n + q] },
		         { f[3 * n + q], f[4 * n + q], f[5 * n + q] }, pos, vel, w);
		st[q] = pos.x, st[n + q] = pos.y, st[2 * n + q] = pos.z;
		st[3 * n + q] = vel.x, st[4 * n + q] = vel.y, st[5 * n + q] = vel.z;
		st[6 * n + q] = w.x, st[7 * n + q] = w.y, st[8 * n + q] = w.z;
	}
	__global__ void kMovePlanes(int np, PlaneWall* planes, const PlaneSums* sums, double dt, double* forceLog, int steps, int s)
	{
		const int k = threadIdx.x;
		if (k >= np) return;
		forceLog[long(k) * steps + s] = planes[k].side * sums[k].force.z;
		movePlane(planes[k], sums[k], dt);
	}

	// Elapsed time between two events, accumulated into a phase.
	class Phase {
	public:
		Phase() { SF_CUDA(cudaEventCreate(&a_)), SF_CUDA(cudaEventCreate(&b_)); }
		~Phase() { cudaEventDestroy(a_), cudaEventDestroy(b_); }
		void begin(cudaStream_t s) { cudaEventRecord(a_, s), open_ = true; }
		void end(cudaStream_t s) { cudaEventRecord(b_, s); }
		// after the stream has synchronized
		void collect(double& acc)
		{
			if (!open_) return;
			float ms = 0;
			if (cudaEventElapsedTime(&ms, a_, b_) == cudaSuccess) acc += 1e-3 * ms;
			else
				cudaGetLastError(); // not recorded: not an error of the computation
			open_ = false;
		}

	private:
		cudaEvent_t a_, b_;
		bool        open_ = false;
	};

	class CudaContactSystem final : public ContactSystem {
	public:
		CudaContactSystem()
		{
			int dev = 0;
			SF_CUDA(cudaGetDevice(&dev));
			cudaDeviceProp prop;
			SF_CUDA(cudaGetDeviceProperties(&prop, dev));
			device_ = prop.name;
			SF_CUDA(cudaStreamCreateWithFlags(&stream_, cudaStreamNonBlocking));
			SF_CUDA(cudaMallocHost(&hostFlag_, sizeof(int)));
		}
		~CudaContactSystem() override
		{
			if (hostState_) cudaFreeHost(hostState_);
			if (hostForces_) cudaFreeHost(hostForces_);
			if (hostPlanes_) cudaFreeHost(hostPlanes_);
			if (hostFlag_) cudaFreeHost(hostFlag_);
			cudaStreamDestroy(stream_);
		}

		std::string name() const override { return "cuda (" + device_ + ")"; }

		void configure(const Settings& s) override
		{
			validateSettings(s);
			settings_ = s;
			if (built_) old_ = hostPairs(); // the next build (new grid, skin or dt) carries the histories
			built_ = false;
		}

		void setParticles(const ParticleSet& p) override
		{
			validateParticles(p);
			HostPairs kept = remapPairs(built_ ? hostPairs() : old_, ids_, p.id);
			n_             = int(p.size());
			ids_           = p.id;
			radiusHost_    = p.radius;
			rMedian_       = medianRadius(p.radius);
			upload(radius_, p.radius, stream_), upload(mass_, p.mass, stream_);
			upload(mask_, p.groupMask, stream_), upload(clump_, p.clump, stream_);
			upload(touches_, p.touchesPlanes.empty() ? std::vector<int>(n_, 1) : p.touchesPlanes, stream_);
			if (hostState_) cudaFreeHost(hostState_), hostState_ = nullptr;
			if (hostForces_) cudaFreeHost(hostForces_), hostForces_ = nullptr;
			SF_CUDA(cudaMallocHost(&hostState_, std::max<std::size_t>(1, 9 * std::size_t(n_)) * sizeof(double)));
			SF_CUDA(cudaMallocHost(&hostForces_, std::max<std::size_t>(1, 6 * std::size_t(n_)) * sizeof(double)));
			std::memset(hostState_, 0, 9 * std::size_t(n_) * sizeof(double));
			std::memset(hostForces_, 0, 6 * std::size_t(n_) * sizeof(double));
			state_.reserve(9 * std::size_t(n_)), forces_.reserve(6 * std::size_t(n_));
			resizeWallArrays();
			SF_CUDA(cudaStreamSynchronize(stream_));
			built_     = false;
			hasMotion_ = false; // its per-sphere arrays were the old set's: setMotion() again before advance() (as the CPU)
			old_       = std::move(kept);
			oldSet_    = GivenForOldSet { !walls_.empty(), fields_.lrf || fields_.vps };
		}

		void setPlanes(const std::vector<PlaneWall>& planes) override
		{
			validatePlanes(planes);
			const bool resize = planes.size() != planes_.size();
			planes_           = planes;
			if (resize) resizeWallArrays();
		}

		double*       hostState() override { return hostState_; }
		const double* hostForces() const override { return hostForces_; }

		void computeForces() override
		{
			uploadState();
			uploadPlanes();
			checkAndBuild();
			contactsPhase_.begin(stream_);
			contactStep();
			contactsPhase_.end(stream_);
			downloadPhase_.begin(stream_);
			SF_CUDA(cudaMemcpyAsync(hostForces_, forces_.get(), 6 * std::size_t(n_) * sizeof(double), cudaMemcpyDeviceToHost, stream_));
			downloadReactions();
			downloadPhase_.end(stream_);
			SF_CUDA(cudaStreamSynchronize(stream_));
			collect();
			++timings_.steps;
		}

		V3 planeReaction(int k) const override { return reactionsHost_.at(k); }

		void setMotion(const Motion& m) override
		{
			validateMotion(m, n_);
			gravity_ = m.gravity, damping_ = m.damping;
			hasExtra_ = !m.force.empty();
			if (hasExtra_) {
				std::vector<double> e(3 * std::size_t(n_));
				for (int q = 0; q < n_; ++q)
					e[q] = m.force[q].x, e[n_ + q] = m.force[q].y, e[2 * n_ + q] = m.force[q].z;
				upload(extra_, e, stream_);
			}
			std::vector<double> in(3 * std::size_t(n_));
			for (int q = 0; q < n_; ++q)
				in[q] = m.inertia[q].x, in[n_ + q] = m.inertia[q].y, in[2 * n_ + q] = m.inertia[q].z;
			upload(inertia_, in, stream_);
			upload(blocked_, m.blockedDOFs, stream_);
			SF_CUDA(cudaStreamSynchronize(stream_));
			hasMotion_ = true;
		}

		void setFields(const LayerRestoring* lrf, const StreamwiseStabilizer* vps) override
		{
			fields_ = FieldArrays {};
			fields_.lrf = lrf != nullptr, fields_.vps = vps != nullptr, oldSet_.fields = false;
			if (lrf) {
				require(lrf->layer.size() == std::size_t(n_) && lrf->large.size() == std::size_t(n_), "layer arrays must have one entry per sphere");
				require(int(lrf->nLarge.size()) == lrf->nLayers && int(lrf->nSmall.size()) == lrf->nLayers, "layer counts must have nLayers entries");
				nLayers_ = lrf->nLayers;
				fields_.k = lrf->k;
				upload(layer_, lrf->layer, stream_), upload(large_, lrf->large, stream_);
				upload(nLarge_, lrf->nLarge, stream_), upload(nSmall_, lrf->nSmall, stream_);
				const int chunks = (n_ + kReduceChunk - 1) / kReduceChunk;
				layerPartial_.reserve(std::max<std::size_t>(1, std::size_t(chunks) * 2 * nLayers_));
				layerGroups_.reserve(std::max<std::size_t>(1, std::size_t((chunks + kReduceGroup - 1) / kReduceGroup) * 2 * nLayers_));
				layerSums_.reserve(std::max(1, 2 * nLayers_));
			}
			if (vps) {
				require(vps->u.size() >= 2 && vps->kv.size() == vps->u.size() && vps->dz > 0, "stabilizer table needs >= 2 nodes and dz > 0");
				require(vps->member.size() == std::size_t(n_), "stabilizer membership must have one entry per sphere");
				upload(tableU_, vps->u, stream_), upload(tableKv_, vps->kv, stream_), upload(member_, vps->member, stream_);
				fields_.z0 = vps->z0, fields_.first = vps->first, fields_.dz = vps->dz, fields_.nTable = int(vps->u.size());
			}
			SF_CUDA(cudaStreamSynchronize(stream_));
		}

		void setRigidWalls(const std::vector<RigidWall>& walls) override
		{
			validateRigidWalls(walls, n_);
			walls_ = walls, oldSet_.walls = false;
			std::vector<int> start(1, 0), members, memberWall;
			maxChunks_ = 1;
			for (std::size_t w = 0; w < walls.size(); ++w) {
				members.insert(members.end(), walls[w].members.begin(), walls[w].members.end());
				memberWall.insert(memberWall.end(), walls[w].members.size(), int(w));
				start.push_back(int(members.size()));
				maxChunks_ = std::max(maxChunks_, int((walls[w].members.size() + kReduceChunk - 1) / kReduceChunk));
			}
			upload(wallStart_, start, stream_), upload(wallMembers_, members, stream_), upload(memberWall_, memberWall, stream_);
			rigidPartial_.reserve(std::max<std::size_t>(1, walls.size() * std::size_t(maxChunks_)));
			rigidBodies_.reserve(std::max<std::size_t>(1, walls.size()));
			SF_CUDA(cudaStreamSynchronize(stream_));
		}

		void advance(int steps, std::vector<PlaneWall>& planes, std::vector<RigidWall>& walls, std::vector<double>& planeForces) override
		{
			require(hasMotion_, "setMotion() before advance()");
			require(n_ > 0 || steps <= 0, "advance() with no spheres: a scene without spheres has nothing to offload");
			oldSet_.check();
			uploadState();
			uploadPlanes();
			takeRigidWallMotion(walls, walls_);
			const int nw = int(walls_.size()), np = int(planes_.size());
			std::vector<RigidBody> bodies(nw);
			for (int w = 0; w < nw; ++w)
				bodies[w] = { walls_[w].mass, walls_[w].freeAxes, walls_[w].vel, walls_[w].applied, zero3() };
			if (nw) SF_CUDA(cudaMemcpyAsync(rigidBodies_.get(), bodies.data(), nw * sizeof(RigidBody), cudaMemcpyHostToDevice, stream_));
			planeForceLog_.reserve(std::max<std::size_t>(1, std::size_t(np) * std::max(steps, 0)));
			fields_.extra = hasExtra_ ? extra_.get() : nullptr;
			fields_.sums = layerSums_.get(), fields_.layer = layer_.get(), fields_.large = large_.get();
			fields_.nLarge = nLarge_.get(), fields_.nSmall = nSmall_.get(), fields_.u = tableU_.get(), fields_.kv = tableKv_.get(), fields_.member = member_.get();
			const int chunks = (n_ + kReduceChunk - 1) / kReduceChunk;
			for (int s = 0; s < steps; ++s) {
				checkAndBuild();
				contactsPhase_.begin(stream_);
				contactStep();
				contactsPhase_.end(stream_);
				integratePhase_.begin(stream_);
				if (fields_.lrf && nLayers_ > 0) {
					const int S = 2 * nLayers_, groups = (chunks + kReduceGroup - 1) / kReduceGroup;
					kLayerChunks<<<blocks(long(chunks) * S), kBlock, 0, stream_>>>(n_, chunks, S, state_.get() + 2 * std::size_t(n_), layer_.get(), large_.get(),
					                                                                layerPartial_.get());
					kLayerGroups<<<blocks(long(groups) * S), kBlock, 0, stream_>>>(chunks, groups, S, layerPartial_.get(), layerGroups_.get());
					kLayerTotal<<<blocks(S), kBlock, 0, stream_>>>(groups, S, layerGroups_.get(), layerSums_.get());
				}
				if (fields_.lrf || fields_.vps || fields_.extra) kFields<<<blocks(n_), kBlock, 0, stream_>>>(spheres(), fields_, forces_.get());
				if (nw) {
					kRigidChunks<<<blocks(long(nw) * maxChunks_), kBlock, 0, stream_>>>(nw, maxChunks_, wallStart_.get(), wallMembers_.get(), forces_.get(), n_,
					                                                                    rigidPartial_.get());
					kRigidMove<<<blocks(nw), kBlock, 0, stream_>>>(nw, maxChunks_, wallStart_.get(), rigidPartial_.get(), settings_.dt, gravity_, damping_,
					                                               rigidBodies_.get());
					const int m = int(wallMembers_.size());
					if (m) kRigidMembers<<<blocks(m), kBlock, 0, stream_>>>(m, wallMembers_.get(), memberWall_.get(), rigidBodies_.get(), n_, state_.get());
				}
				kIntegrate<<<blocks(n_), kBlock, 0, stream_>>>(n_, settings_.dt, gravity_, damping_, mass_.get(), inertia_.get(), blocked_.get(), forces_.get(),
				                                               state_.get());
				if (np) kMovePlanes<<<1, 32, 0, stream_>>>(np, planesDev_.get(), planeSums_.get(), settings_.dt, planeForceLog_.get(), steps, s);
				SF_LAUNCH("advance");
				integratePhase_.end(stream_);
				++timings_.steps;
			}
			downloadPhase_.begin(stream_);
			SF_CUDA(cudaMemcpyAsync(hostState_, state_.get(), 9 * std::size_t(n_) * sizeof(double), cudaMemcpyDeviceToHost, stream_));
			SF_CUDA(cudaMemcpyAsync(hostForces_, forces_.get(), 6 * std::size_t(n_) * sizeof(double), cudaMemcpyDeviceToHost, stream_));
			if (!planes_.empty())
				SF_CUDA(cudaMemcpyAsync(hostPlanes_, planesDev_.get(), planes_.size() * sizeof(PlaneWall), cudaMemcpyDeviceToHost, stream_));
			downloadReactions();
			if (nw) SF_CUDA(cudaMemcpyAsync(bodies.data(), rigidBodies_.get(), nw * sizeof(RigidBody), cudaMemcpyDeviceToHost, stream_));
			download(planeForces, planeForceLog_, std::size_t(np) * std::max(steps, 0), stream_);
			downloadPhase_.end(stream_);
			SF_CUDA(cudaStreamSynchronize(stream_));
			collect();
			for (std::size_t k = 0; k < planes_.size(); ++k)
				planes_[k] = hostPlanes_[k];
			for (int w = 0; w < nw; ++w)
				walls_[w].vel = bodies[w].vel, walls_[w].displacement = bodies[w].displacement;
			planes = planes_;
			walls  = walls_;
		}

		void contacts(std::vector<ContactRecord>& out) override
		{
			out.clear();
			if (!built_) return;
			const std::size_t          m = pairJ_.size();
			std::vector<int>           start, pj;
			std::vector<unsigned char> in;
			std::vector<double>        nrm[3], frc[3], shr[3], nf, pd;
			download(start, pairStart_, n_ + 1, stream_), download(pj, pairJ_, m, stream_), download(in, inContact_, m, stream_);
			for (int a = 0; a < 3; ++a)
				download(nrm[a], normal_[a], m, stream_), download(frc[a], force_[a], m, stream_), download(shr[a], shear_[a], m, stream_);
			download(nf, normalF_, m, stream_), download(pd, penetration_, m, stream_);
			SF_CUDA(cudaStreamSynchronize(stream_));
			for (int i = 0; i < n_; ++i)
				for (int k = start[i]; k < start[i + 1]; ++k) {
					if (!in[k]) continue;
					ContactRecord r;
					r.id1 = ids_[i], r.id2 = ids_[pj[k]];
					r.normal      = { nrm[0][k], nrm[1][k], nrm[2][k] };
					r.force       = { frc[0][k], frc[1][k], frc[2][k] };
					r.normalForce = nf[k] * r.normal;
					r.shearForce  = { shr[0][k], shr[1][k], shr[2][k] };
					r.penetration = pd[k];
					r.branch      = (radiusHost_[i] + radiusHost_[pj[k]] - pd[k]) * r.normal;
					out.push_back(r);
				}
		}

		void saveHistory(std::vector<SavedContact>& out) override { toSaved(built_ ? hostPairs() : old_, ids_, out); }
		void loadHistory(const std::vector<SavedContact>& in) override
		{
			old_   = fromSaved(in, ids_);
			built_ = false;
		}

		std::size_t candidatePairs() const override { return pairJ_.size(); }
		std::size_t deviceBytes() const override
		{
			std::size_t b = radius_.bytes() + mass_.bytes() + mask_.bytes() + clump_.bytes() + state_.bytes() + forces_.bytes() + keys_.bytes()
			        + vals_.bytes() + sortedKeys_.bytes() + order_.bytes() + cellStart_.bytes() + cellEnd_.bytes() + ref_.bytes() + ranges_.bytes() + slabs_.bytes()
			        + bx_.bytes() + by_.bytes() + bz_.bytes() + br_.bytes() + bm_.bytes() + bc_.bytes()
			        + flag_.bytes() + count_.bytes() + pairStart_.bytes() + pairI_.bytes() + pairJ_.bytes() + inContact_.bytes() + normalF_.bytes()
			        + penetration_.bytes() + revStart_.bytes() + rev_.bytes() + revKeys_.bytes() + revKeysSorted_.bytes() + iota_.bytes() + temp_.bytes()
			        + wallFlags_.bytes() + planesDev_.bytes() + reactions_.bytes() + wallPartial_.bytes() + wallGroups_.bytes() + inertia_.bytes() + blocked_.bytes()
			        + layer_.bytes() + large_.bytes() + nLarge_.bytes() + nSmall_.bytes() + layerPartial_.bytes() + layerGroups_.bytes() + layerSums_.bytes() + tableU_.bytes()
			        + tableKv_.bytes() + member_.bytes() + oldStart_.bytes() + oldJ_.bytes() + oldIn_.bytes() + planeSums_.bytes() + touches_.bytes()
			        + extra_.bytes() + planeForceLog_.bytes() + wallStart_.bytes() + wallMembers_.bytes() + memberWall_.bytes() + rigidPartial_.bytes()
			        + rigidBodies_.bytes();
			for (int a = 0; a < 3; ++a)
				b += shear_[a].bytes() + normal_[a].bytes() + force_[a].bytes() + torque1_[a].bytes() + torque2_[a].bytes() + wallShear_[a].bytes()
				        + wallForce_[a].bytes() + oldShear_[a].bytes() + oldNormal_[a].bytes();
			return b;
		}
		const Timings& timings() const override { return timings_; }
		void           resetTimings() override { timings_ = Timings {}; }

	private:
		std::string  device_;
		cudaStream_t stream_ = nullptr;
		Settings     settings_;
		int          n_ = 0;
		std::vector<int>    ids_;
		std::vector<double> radiusHost_;
		double *     hostState_ = nullptr, *hostForces_ = nullptr;
		PlaneWall*   hostPlanes_ = nullptr;
		int*         hostFlag_ = nullptr;
		std::vector<PlaneWall> planes_;
		std::vector<V3>        reactionsHost_;

		DeviceArray<double>        radius_, mass_, state_, forces_, ref_;
		DeviceArray<int>           mask_, clump_, touches_;
		DeviceArray<int>           keys_, vals_, sortedKeys_, order_, cellStart_, cellEnd_, flag_, count_;
		DeviceArray<CellRange>     ranges_, slabs_;
		DeviceArray<double>        bx_, by_, bz_, br_; // sphere data in cell order, for the search
		DeviceArray<int>           bm_, bc_;
		double                     rMedian_ = 0;
		DeviceArray<char>          temp_;
		Grid                       grid_ {};
		bool                       built_ = false;
		DeviceArray<int>           pairStart_, pairI_, pairJ_, revStart_, rev_, revKeys_, revKeysSorted_, iota_;
		DeviceArray<unsigned char> inContact_;
		DeviceArray<double>        shear_[3], normal_[3], force_[3], torque1_[3], torque2_[3], normalF_, penetration_;
		DeviceArray<int>           oldStart_, oldJ_;
		DeviceArray<unsigned char> oldIn_;
		DeviceArray<double>        oldShear_[3], oldNormal_[3];
		int                        oldN_ = 0;
		HostPairs                  old_; // host-side histories for the next build (new sphere set, O.load)
		bool                       oldOnHost_ = false;

		DeviceArray<unsigned char> wallFlags_;
		DeviceArray<double>        wallShear_[3], wallForce_[3];
		DeviceArray<PlaneWall>     planesDev_;
		DeviceArray<V3>            reactions_;
		DeviceArray<PlaneSums>     wallPartial_, wallGroups_, planeSums_;

		bool                  hasMotion_ = false, hasExtra_ = false;
		V3                    gravity_   = { 0, 0, 0 };
		double                damping_   = 0;
		DeviceArray<double>   extra_, planeForceLog_;
		std::vector<RigidWall> walls_;
		int                   maxChunks_ = 1;
		DeviceArray<int>      wallStart_, wallMembers_, memberWall_;
		DeviceArray<V3>       rigidPartial_;
		DeviceArray<RigidBody> rigidBodies_;
		DeviceArray<double>   inertia_;
		DeviceArray<unsigned> blocked_;
		FieldArrays           fields_ {};
		GivenForOldSet        oldSet_;
		int                   nLayers_ = 0;
		DeviceArray<int>      layer_, large_, nLarge_, nSmall_, member_;
		DeviceArray<double>   layerPartial_, layerGroups_, layerSums_, tableU_, tableKv_;

		Timings timings_;
		Phase   uploadPhase_, checkPhase_, rebuildPhase_, contactsPhase_, integratePhase_, downloadPhase_;

		SphereArrays spheres() const
		{
			const double* s = state_.get();
			const int     n = n_;
			return { n, s, s + n, s + 2 * n, s + 3 * n, s + 4 * n, s + 5 * n, s + 6 * n, s + 7 * n, s + 8 * n, radius_.get(), mass_.get(), mask_.get(), clump_.get() };
		}
		PairArrays pairs() const
		{
			PairArrays p;
			p.i = pairI_.get(), p.j = pairJ_.get(), p.inContact = inContact_.get();
			for (int a = 0; a < 3; ++a) {
				p.shear[a] = shear_[a].get(), p.normal[a] = normal_[a].get(), p.force[a] = force_[a].get();
				p.torque1[a] = torque1_[a].get(), p.torque2[a] = torque2_[a].get();
			}
			p.normalF = normalF_.get(), p.penetration = penetration_.get();
			return p;
		}
		WallArrays walls() const
		{
			WallArrays w;
			w.np = int(planes_.size()), w.n = n_, w.touches = touches_.get(), w.planes = planesDev_.get(), w.flags = wallFlags_.get();
			for (int a = 0; a < 3; ++a)
				w.shear[a] = wallShear_[a].get(), w.force[a] = wallForce_[a].get();
			return w;
		}

		void resizeWallArrays()
		{
			const std::size_t m = std::max<std::size_t>(1, planes_.size() * std::size_t(n_));
			wallFlags_.reserve(m);
			SF_CUDA(cudaMemsetAsync(wallFlags_.get(), 0, m, stream_));
			for (int a = 0; a < 3; ++a) {
				wallShear_[a].reserve(m), wallForce_[a].reserve(m);
				SF_CUDA(cudaMemsetAsync(wallShear_[a].get(), 0, m * sizeof(double), stream_));
				SF_CUDA(cudaMemsetAsync(wallForce_[a].get(), 0, m * sizeof(double), stream_));
			}
			const std::size_t np = std::max<std::size_t>(1, planes_.size());
			planesDev_.reserve(np), reactions_.reserve(np), planeSums_.reserve(np);
			SF_CUDA(cudaMemsetAsync(reactions_.get(), 0, np * sizeof(V3), stream_));
			wallPartial_.reserve(np * std::max(1, (n_ + kReduceChunk - 1) / kReduceChunk));
			wallGroups_.reserve(np * std::max(1, ((n_ + kReduceChunk - 1) / kReduceChunk + kReduceGroup - 1) / kReduceGroup));
			if (hostPlanes_) cudaFreeHost(hostPlanes_);
			SF_CUDA(cudaMallocHost(&hostPlanes_, (np + 1) * sizeof(PlaneWall) + np * sizeof(V3)));
			reactionsHost_.assign(planes_.size(), zero3());
			SF_CUDA(cudaStreamSynchronize(stream_));
		}

		void uploadState()
		{
			uploadPhase_.begin(stream_);
			SF_CUDA(cudaMemcpyAsync(state_.get(), hostState_, 9 * std::size_t(n_) * sizeof(double), cudaMemcpyHostToDevice, stream_));
			uploadPhase_.end(stream_);
		}
		void uploadPlanes()
		{
			if (planes_.empty()) return;
			std::memcpy(hostPlanes_, planes_.data(), planes_.size() * sizeof(PlaneWall));
			SF_CUDA(cudaMemcpyAsync(planesDev_.get(), hostPlanes_, planes_.size() * sizeof(PlaneWall), cudaMemcpyHostToDevice, stream_));
		}
		V3* hostReactions() const { return reinterpret_cast<V3*>(hostPlanes_ + planes_.size() + 1); }
		void downloadReactions()
		{
			if (planes_.empty()) return;
			SF_CUDA(cudaMemcpyAsync(hostReactions(), reactions_.get(), planes_.size() * sizeof(V3), cudaMemcpyDeviceToHost, stream_));
		}
		void collect()
		{
			uploadPhase_.collect(timings_.upload), checkPhase_.collect(timings_.check), rebuildPhase_.collect(timings_.rebuild);
			contactsPhase_.collect(timings_.contacts), integratePhase_.collect(timings_.integrate), downloadPhase_.collect(timings_.download);
			for (std::size_t k = 0; k < planes_.size(); ++k)
				reactionsHost_[k] = hostReactions()[k];
		}

		template <class F> void withTemp(F f)
		{
			std::size_t bytes = 0;
			f(static_cast<void*>(nullptr), bytes);
			if (bytes > temp_.size()) SF_CUDA(cudaStreamSynchronize(stream_)); // growing frees the old buffer: the queued work may still use it
			temp_.reserve(std::max(temp_.size(), bytes));
			f(static_cast<void*>(temp_.get()), bytes);
		}

		void checkAndBuild()
		{
			bool rebuild = !built_;
			if (!rebuild) {
				checkPhase_.begin(stream_);
				const int cells = grid_.n[0] * grid_.n[1] * grid_.n[2], nz = grid_.n[2];
				SF_CUDA(cudaMemsetAsync(flag_.get(), 0, sizeof(int), stream_));
				kRanges<<<blocks(cells), kBlock, 0, stream_>>>(cells, spheres(), order_.get(), cellStart_.get(), cellEnd_.get(), ref_.get(), ranges_.get());
				kSlabs<<<nz, kSlabThreads, 0, stream_>>>(grid_, ranges_.get(), slabs_.get());
				kSlabCheck<<<blocks(long(nz) * nz), kBlock, 0, stream_>>>(grid_, slabs_.get(), flag_.get());
				kCellCheck<<<blocks(cells), kBlock, 0, stream_>>>(cells, grid_, ranges_.get(), flag_.get());
				SF_LAUNCH("Verlet check");
				SF_CUDA(cudaMemcpyAsync(hostFlag_, flag_.get(), sizeof(int), cudaMemcpyDeviceToHost, stream_));
				checkPhase_.end(stream_);
				SF_CUDA(cudaStreamSynchronize(stream_));
				rebuild = *hostFlag_ != 0;
				collect(); // the events so far have completed
			}
			if (rebuild) {
				rebuildPhase_.begin(stream_);
				build();
				rebuildPhase_.end(stream_);
			}
		}

		void build()
		{
			const SphereArrays s = spheres();
			if (n_ > 0) { // as the CPU's build: a non-finite position stops the run here, before its NaN spreads through the pairs
				flag_.reserve(1);
				*hostFlag_ = n_;
				SF_CUDA(cudaMemcpyAsync(flag_.get(), hostFlag_, sizeof(int), cudaMemcpyHostToDevice, stream_));
				kFirstNonFinite<<<blocks(n_), kBlock, 0, stream_>>>(n_, state_.get(), flag_.get());
				SF_LAUNCH("non-finite check");
				SF_CUDA(cudaMemcpyAsync(hostFlag_, flag_.get(), sizeof(int), cudaMemcpyDeviceToHost, stream_));
				SF_CUDA(cudaStreamSynchronize(stream_));
				if (*hostFlag_ < n_) require(false, nonFinitePosition(ids_[*hostFlag_]));
			}
			// bounds and largest radius on the host: radii are static, positions needed only in open space
			double rMax = 0;
			for (double r : radiusHost_)
				rMax = std::max(rMax, r);
			double lo[3] = { 0, 0, 0 }, hi[3] = { 0, 0, 0 };
			if (!settings_.periodic) {
				std::vector<double> st;
				download(st, state_, 3 * std::size_t(n_), stream_);
				SF_CUDA(cudaStreamSynchronize(stream_));
				for (int a = 0; a < 3; ++a) {
					lo[a] = 1e300, hi[a] = -1e300;
					for (int i = 0; i < n_; ++i)
						lo[a] = std::min(lo[a], st[a * n_ + i]), hi[a] = std::max(hi[a], st[a * n_ + i]);
				}
			}
			if (n_ == 0) rMax = 1, lo[0] = lo[1] = lo[2] = hi[0] = hi[1] = hi[2] = 0;
			grid_           = makeGrid(settings_, rMax, rMedian_, lo, hi, n_);
			const int cells = grid_.n[0] * grid_.n[1] * grid_.n[2];
			const int n     = n_;

			// keep the current list (or the host-side one) for the carry-over
			if (built_) {
				oldStart_.swap(pairStart_), oldJ_.swap(pairJ_), oldIn_.swap(inContact_);
				for (int a = 0; a < 3; ++a)
					oldShear_[a].swap(shear_[a]), oldNormal_[a].swap(normal_[a]);
				oldN_ = n;
			} else {
				upload(oldStart_, old_.start, stream_), upload(oldJ_, old_.j, stream_), upload(oldIn_, old_.inContact, stream_);
				for (int a = 0; a < 3; ++a)
					upload(oldShear_[a], old_.shear[a], stream_), upload(oldNormal_[a], old_.normal[a], stream_);
				oldN_ = old_.start.empty() ? 0 : int(old_.start.size()) - 1;
			}

			// bin
			keys_.reserve(n), vals_.reserve(n), sortedKeys_.reserve(n), order_.reserve(n);
			cellStart_.reserve(cells), cellEnd_.reserve(cells), ranges_.reserve(cells), slabs_.reserve(grid_.n[2]), flag_.reserve(1), ref_.reserve(3 * std::size_t(n));
			bx_.reserve(n), by_.reserve(n), bz_.reserve(n), br_.reserve(n), bm_.reserve(n), bc_.reserve(n);
			SphereArrays binned = s;
			binned.x = bx_.get(), binned.y = by_.get(), binned.z = bz_.get(), binned.radius = br_.get(), binned.mask = bm_.get(), binned.clump = bc_.get();
			SF_CUDA(cudaMemsetAsync(cellStart_.get(), 0, cells * sizeof(int), stream_));
			SF_CUDA(cudaMemsetAsync(cellEnd_.get(), 0, cells * sizeof(int), stream_));
			if (n > 0) {
				kCellKeys<<<blocks(n), kBlock, 0, stream_>>>(grid_, s, keys_.get(), vals_.get());
				int bits = 1;
				while ((1 << bits) < cells)
					++bits;
				withTemp([&](void* t, std::size_t& b) {
					SF_CUDA(cub::DeviceRadixSort::SortPairs(t, b, keys_.get(), sortedKeys_.get(), vals_.get(), order_.get(), n, 0, bits, stream_));
				});
				kCellBounds<<<blocks(n), kBlock, 0, stream_>>>(n, sortedKeys_.get(), cellStart_.get(), cellEnd_.get());
				kCopyRef<<<blocks(n), kBlock, 0, stream_>>>(s, ref_.get());
				kBin<<<blocks(n), kBlock, 0, stream_>>>(grid_, s, order_.get(), bx_.get(), by_.get(), bz_.get(), br_.get(), bm_.get(), bc_.get());
				SF_LAUNCH("binning");
			}

			// candidates
			count_.reserve(n + 1), pairStart_.reserve(n + 1);
			SF_CUDA(cudaMemsetAsync(count_.get(), 0, (n + 1) * sizeof(int), stream_));
			if (n > 0) kCount<<<blocks(n), kBlock, 0, stream_>>>(grid_, cellStart_.get(), cellEnd_.get(), order_.get(), s, binned, count_.get());
			withTemp([&](void* t, std::size_t& b) { SF_CUDA(cub::DeviceScan::ExclusiveSum(t, b, count_.get(), pairStart_.get(), n + 1, stream_)); });
			SF_CUDA(cudaMemcpyAsync(hostFlag_, pairStart_.get() + n, sizeof(int), cudaMemcpyDeviceToHost, stream_));
			SF_CUDA(cudaStreamSynchronize(stream_));
			const long m = *hostFlag_;
			pairI_.reserve(m), pairJ_.reserve(m), inContact_.reserve(m), normalF_.reserve(m), penetration_.reserve(m);
			for (int a = 0; a < 3; ++a)
				shear_[a].reserve(m), normal_[a].reserve(m), force_[a].reserve(m), torque1_[a].reserve(m), torque2_[a].reserve(m);
			if (n > 0)
				kFill<<<blocks(n), kBlock, 0, stream_>>>(grid_, cellStart_.get(), cellEnd_.get(), order_.get(), s, binned, pairStart_.get(), pairI_.get(),
				                                         pairJ_.get());
			SF_LAUNCH("candidate pairs");

			// carry-over
			if (m > 0) {
				const int* os = oldN_ > 0 ? oldStart_.get() : nullptr;
				if (os)
					kCarry<<<blocks(m), kBlock, 0, stream_>>>(m, pairs(), os, oldJ_.get(), oldIn_.get(), oldShear_[0].get(), oldShear_[1].get(),
					                                           oldShear_[2].get(), oldNormal_[0].get(), oldNormal_[1].get(), oldNormal_[2].get(), oldN_);
				else
					SF_CUDA(cudaMemsetAsync(inContact_.get(), 0, m, stream_));
			}

			// reverse lists (stable sort of the pairs by j)
			revStart_.reserve(n + 1), rev_.reserve(m), revKeys_.reserve(m), revKeysSorted_.reserve(m), iota_.reserve(m);
			SF_CUDA(cudaMemsetAsync(count_.get(), 0, (n + 1) * sizeof(int), stream_));
			if (m > 0) {
				kCountRev<<<blocks(m), kBlock, 0, stream_>>>(m, pairJ_.get(), count_.get());
				kIota<<<blocks(m), kBlock, 0, stream_>>>(m, iota_.get());
				int bits = 1;
				while ((1 << bits) < n)
					++bits;
				withTemp([&](void* t, std::size_t& b) {
					SF_CUDA(cub::DeviceRadixSort::SortPairs(t, b, pairJ_.get(), revKeysSorted_.get(), iota_.get(), rev_.get(), int(m), 0, bits, stream_));
				});
			}
			withTemp([&](void* t, std::size_t& b) { SF_CUDA(cub::DeviceScan::ExclusiveSum(t, b, count_.get(), revStart_.get(), n + 1, stream_)); });
			SF_LAUNCH("reverse lists");
			built_ = true;
			old_   = HostPairs {};
			++timings_.rebuilds;
		}

		void contactStep()
		{
			const long m = long(pairJ_.size());
			forces_.reserve(6 * std::size_t(n_));
			if (m > 0) kPairs<<<blocks(m), kBlock, 0, stream_>>>(m, settings_.law, settings_.dt, grid_, spheres(), pairs());
			if (n_ > 0)
				kGather<<<blocks(n_), kBlock, 0, stream_>>>(settings_.dt, spheres(), pairs(), pairStart_.get(), revStart_.get(), rev_.get(), walls(), forces_.get());
			if (!planes_.empty() && n_ > 0) {
				const int chunks = (n_ + kReduceChunk - 1) / kReduceChunk;
				const int np = int(planes_.size()), groups = (chunks + kReduceGroup - 1) / kReduceGroup;
				kWallChunks<<<blocks(chunks * long(np)), kBlock, 0, stream_>>>(walls(), spheres(), chunks, wallPartial_.get());
				kWallGroups<<<blocks(groups * long(np)), kBlock, 0, stream_>>>(np, chunks, groups, wallPartial_.get(), wallGroups_.get());
				kWallTotal<<<1, 32, 0, stream_>>>(np, groups, wallGroups_.get(), planeSums_.get(), reactions_.get());
			}
			SF_LAUNCH("contact step");
		}

		HostPairs hostPairs()
		{
			HostPairs h;
			const std::size_t m = pairJ_.size();
			download(h.start, pairStart_, n_ + 1, stream_), download(h.j, pairJ_, m, stream_), download(h.inContact, inContact_, m, stream_);
			for (int a = 0; a < 3; ++a)
				download(h.shear[a], shear_[a], m, stream_), download(h.normal[a], normal_[a], m, stream_);
			SF_CUDA(cudaStreamSynchronize(stream_));
			return h;
		}
	};

} // namespace
}} // namespace segforce::offload

// ---- entry points for dlopen ------------------------------------------------------------------------------
namespace {
void copyText(char* dst, int len, const std::string& s)
{
	if (!dst || len <= 0) return;
	std::snprintf(dst, std::size_t(len), "%s", s.c_str());
}
} // namespace

// Number of CUDA devices (> 0) with the first one's name in `info`, or 0 with the reason.
extern "C" __attribute__((visibility("default"))) int segforce_cuda_probe(char* info, int len)
{
	int         count = 0;
	cudaError_t e     = cudaGetDeviceCount(&count);
	if (e != cudaSuccess) {
		copyText(info, len, std::string("the CUDA runtime found no usable driver or device (") + cudaGetErrorString(e) + ")");
		cudaGetLastError();
		return 0;
	}
	if (count == 0) {
		copyText(info, len, "no CUDA device");
		return 0;
	}
	cudaDeviceProp prop;
	if (cudaGetDeviceProperties(&prop, 0) != cudaSuccess) {
		copyText(info, len, "cannot read the CUDA device's properties");
		return 0;
	}
	if (prop.major < 6) {
		copyText(info, len, std::string(prop.name) + " is too old (compute capability < 6.0: no double atomics)");
		return 0;
	}
	// The library holds code for SEGFORCE_CUDA_ARCHITECTURES only: a device of another capability would fail at
	// its first launch. Asking for one kernel's attributes finds that out here, with a message that says the fix.
	cudaFuncAttributes attr;
	if (cudaFuncGetAttributes(&attr, segforce::offload::kIntegrate) != cudaSuccess) {
		cudaGetLastError();
		copyText(info, len, std::string(prop.name) + " (compute capability " + std::to_string(prop.major) + "." + std::to_string(prop.minor)
		                            + ") has no code in this build: configure with -DSEGFORCE_CUDA_ARCHITECTURES=" + std::to_string(prop.major)
		                            + std::to_string(prop.minor));
		return 0;
	}
	copyText(info, len, std::string(prop.name) + ", compute capability " + std::to_string(prop.major) + "." + std::to_string(prop.minor) + ", "
	                            + std::to_string(prop.totalGlobalMem >> 20) + " MiB");
	return count;
}

extern "C" __attribute__((visibility("default"))) segforce::offload::ContactSystem* segforce_cuda_create(char* why, int len)
{
	try {
		if (segforce_cuda_probe(why, len) <= 0) return nullptr;
		return new segforce::offload::CudaContactSystem();
	} catch (const std::exception& e) {
		copyText(why, len, e.what());
		return nullptr;
	}
}

// Measured copy bandwidths [bytes/s]: device to device (bytes read plus bytes written), pinned host to device
// and device to host. For the benchmark's floor estimate. Returns 0 on success.
extern "C" __attribute__((visibility("default"))) int segforce_cuda_bandwidth(double* d2d, double* h2d, double* d2h)
{
	const std::size_t big = std::size_t(1) << 30, pcie = std::size_t(1) << 28;
	void *            a = nullptr, *b = nullptr, *h = nullptr;
	cudaEvent_t       e0, e1;
	if (cudaMalloc(&a, big) != cudaSuccess || cudaMalloc(&b, big) != cudaSuccess || cudaMallocHost(&h, pcie) != cudaSuccess) return 1;
	cudaEventCreate(&e0), cudaEventCreate(&e1);
	cudaMemset(a, 1, big), cudaMemset(b, 2, big), std::memset(h, 3, pcie);
	auto time = [&](auto f, int reps) {
		f();
		cudaDeviceSynchronize();
		float best = 1e30f;
		for (int r = 0; r < reps; ++r) {
			cudaEventRecord(e0);
			f();
			cudaEventRecord(e1);
			cudaEventSynchronize(e1);
			float ms = 0;
			cudaEventElapsedTime(&ms, e0, e1);
			best = std::min(best, ms);
		}
		return best * 1e-3;
	};
	*d2d = 2.0 * big / time([&] { cudaMemcpy(b, a, big, cudaMemcpyDeviceToDevice); }, 10);
	*h2d = double(pcie) / time([&] { cudaMemcpy(a, h, pcie, cudaMemcpyHostToDevice); }, 5);
	*d2h = double(pcie) / time([&] { cudaMemcpy(h, a, pcie, cudaMemcpyDeviceToHost); }, 5);
	cudaEventDestroy(e0), cudaEventDestroy(e1);
	cudaFree(a), cudaFree(b), cudaFreeHost(h);
	return cudaGetLastError() == cudaSuccess ? 0 : 2;
}

// Free and total device memory [bytes].
extern "C" __attribute__((visibility("default"))) int segforce_cuda_memory(double* freeBytes, double* totalBytes)
{
	std::size_t f = 0, t = 0;
	if (cudaMemGetInfo(&f, &t) != cudaSuccess) return 1;
	*freeBytes = double(f), *totalBytes = double(t);
	return 0;
}
