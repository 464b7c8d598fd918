// HostDevice.hpp: SEGFORCE_HD marks a function compiled for the host and, under nvcc, for the CUDA device too.
#pragma once

#if defined(__CUDACC__)
#define SEGFORCE_HD __host__ __device__ __forceinline__
#else
#define SEGFORCE_HD inline __attribute__((always_inline)) // the per-element steps belong in their loops (a call per candidate pair cost ~40 %)
#endif
