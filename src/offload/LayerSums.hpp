#pragma once
// The restoring force's per-layer sums on the host, in the one order the offload's GPU kernels also use
// (Algorithm.hpp: within a chunk of kReduceChunk spheres in index order, then the chunks of a group of kReduceGroup
// in order, then the groups in order), the chunks in parallel. Floating-point addition is not associative, so an
// order that followed the threads (a partial sum per thread) would give other bits for another thread count; this
// one gives the same bits for any count, in the CPU path (CpuContactSystem, over its spheres) and in
// LayerRestoringForce (over its members).
#include "offload/Algorithm.hpp"

#include <algorithm>
#include <cstddef>
#include <vector>

namespace segforce { namespace offload {

	// sums[e] (e < slots) = the sum of value(q) over the items q < n with slot(q) == e (a slot outside [0, slots) is
	// left out); partial: scratch, chunks x slots.
	template <class Value, class Slot>
	void orderedSlotSums(int n, int slots, const Value& value, const Slot& slot, int threads, bool parallel, std::vector<double>& partial,
	                     std::vector<double>& sums)
	{
		const int chunks = (n + kReduceChunk - 1) / kReduceChunk, groups = (chunks + kReduceGroup - 1) / kReduceGroup;
		partial.assign(std::size_t(chunks) * slots, 0.);
#pragma omp parallel for schedule(static) num_threads(threads) if (parallel)
		for (int c = 0; c < chunks; ++c) {
			double* part = partial.data() + std::size_t(c) * slots;
			for (int q = c * kReduceChunk; q < std::min(n, (c + 1) * kReduceChunk); ++q) {
				const int e = slot(q);
				if (e >= 0 && e < slots) part[e] += value(q);
			}
		}
		sums.assign(slots, 0.);
		for (int e = 0; e < slots; ++e)
			for (int g = 0; g < groups; ++g) {
				double group = 0;
				for (int c = g * kReduceGroup; c < std::min(chunks, (g + 1) * kReduceGroup); ++c)
					group += partial[std::size_t(c) * slots + e];
				sums[e] += group;
			}
	}

}} // namespace segforce::offload
