# Contact offload (src/offload/README.md): the CPU reference, always built and linked into the plugin, and the optional
# CUDA system segforce_offload_cuda.so, opened by the plugin only when a scene asks for it.
#   -DSEGFORCE_CUDA=AUTO (default: built when a CUDA compiler is found), ON (required), OFF (never).

set(SEGFORCE_CUDA AUTO CACHE STRING "Build the CUDA contact system: AUTO, ON or OFF")
set_property(CACHE SEGFORCE_CUDA PROPERTY STRINGS AUTO ON OFF)
set(SEGFORCE_CUDA_ARCHITECTURES 90 CACHE STRING "CUDA architectures of segforce_offload_cuda.so (90: H100/H200)")

# segforce_offload_cuda.so sits beside the plugin, where the loader looks first; YADE's boot loads only lib*.so.
set(SEGFORCE_CUDA_DIR ${SEGFORCE_PREFIX}/lib/x86_64-linux-gnu/yade-double)
set(SEGFORCE_CUDA_LIBRARY ${SEGFORCE_CUDA_DIR}/segforce_offload_cuda.so)

# No contraction of a*b+c into fused multiply-adds anywhere near the contact arithmetic (ContactLaw.hpp).
set(SEGFORCE_EXACT_FP -ffp-contract=off -fno-fast-math)

add_library(segforce_offload STATIC CpuContactSystem.cpp CudaLoader.cpp)
target_include_directories(segforce_offload PUBLIC ${PROJECT_SOURCE_DIR}/src) # "offload/ContactSystem.hpp"
target_compile_options(segforce_offload PRIVATE -Wall -Wextra ${SEGFORCE_EXACT_FP})
# and in whatever includes its headers: the plugin's SmoothWall and OffloadEngine evaluate the shared lid law
target_compile_options(segforce_offload INTERFACE ${SEGFORCE_EXACT_FP})
target_compile_definitions(segforce_offload PRIVATE SEGFORCE_CUDA_LIBRARY_DEFAULT="${SEGFORCE_CUDA_LIBRARY}")
target_link_libraries(segforce_offload PUBLIC OpenMP::OpenMP_CXX ${CMAKE_DL_LIBS})
set_target_properties(segforce_offload PROPERTIES POSITION_INDEPENDENT_CODE ON)

set(SEGFORCE_CUDA_BUILT OFF)
if(NOT SEGFORCE_CUDA STREQUAL "OFF")
  include(CheckLanguage)
  if(NOT CMAKE_CUDA_COMPILER AND NOT DEFINED ENV{CUDACXX} AND EXISTS /usr/local/cuda/bin/nvcc)
    set(CMAKE_CUDA_COMPILER /usr/local/cuda/bin/nvcc)
  endif()
  if(NOT DEFINED CMAKE_CUDA_ARCHITECTURES)
    set(CMAKE_CUDA_ARCHITECTURES ${SEGFORCE_CUDA_ARCHITECTURES})
  endif()
  check_language(CUDA)
  if(CMAKE_CUDA_COMPILER)
    enable_language(CUDA)
    set(SEGFORCE_CUDA_BUILT ON)
  elseif(SEGFORCE_CUDA STREQUAL "ON")
    message(FATAL_ERROR "SEGFORCE_CUDA=ON but no CUDA compiler was found (set CMAKE_CUDA_COMPILER or CUDACXX)")
  endif()
endif()
set(SEGFORCE_CUDA_BUILT ${SEGFORCE_CUDA_BUILT} PARENT_SCOPE)

if(SEGFORCE_CUDA_BUILT)
  message(STATUS "segforce: building the CUDA contact system (${CMAKE_CUDA_COMPILER_VERSION}, sm_${SEGFORCE_CUDA_ARCHITECTURES})")
  add_library(segforce_offload_cuda SHARED CudaContactSystem.cu)
  target_include_directories(segforce_offload_cuda PRIVATE ${PROJECT_SOURCE_DIR}/src)
  target_compile_features(segforce_offload_cuda PRIVATE cuda_std_17)
  target_compile_options(segforce_offload_cuda PRIVATE
    $<$<COMPILE_LANGUAGE:CUDA>:--fmad=false -Xcompiler=-Wall,-Wextra,-ffp-contract=off --expt-relaxed-constexpr>)
  set_target_properties(segforce_offload_cuda PROPERTIES PREFIX "" OUTPUT_NAME segforce_offload_cuda LIBRARY_OUTPUT_DIRECTORY ${SEGFORCE_CUDA_DIR}
    CUDA_ARCHITECTURES ${SEGFORCE_CUDA_ARCHITECTURES} CUDA_RUNTIME_LIBRARY Static
    CXX_VISIBILITY_PRESET hidden CUDA_VISIBILITY_PRESET hidden)
  add_dependencies(segforce_offload segforce_offload_cuda) # built with the plugin, so that `--gpu` finds it
else()
  message(STATUS "segforce: CUDA contact system not built (SEGFORCE_CUDA=${SEGFORCE_CUDA}); the CPU path only")
endif()

# Stand-alone benchmark of the contact systems on synthetic dense beds (src/offload/README.md, benchmarks/offload/).
add_executable(offload_bench bench/offload_bench.cpp)
target_compile_options(offload_bench PRIVATE -Wall -Wextra ${SEGFORCE_EXACT_FP})
target_include_directories(offload_bench PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/bench)
target_link_libraries(offload_bench PRIVATE segforce_offload)
