# Tests of the contact offload (label "gpu"): the CPU reference (C++), CUDA against CPU (skipped without a
# device), and GpuContactEngine against YADE's own collider + InteractionLoop inside YADE.
find_package(GTest REQUIRED)
include(GoogleTest)

add_executable(test_gpu_contacts_cpu test_contacts_cpu.cpp)
add_executable(test_gpu_cuda_vs_cpu test_cuda_vs_cpu.cpp)
foreach(t test_gpu_contacts_cpu test_gpu_cuda_vs_cpu)
  target_include_directories(${t} PRIVATE ${PROJECT_SOURCE_DIR}/gpu/bench)
  target_compile_options(${t} PRIVATE -Wall -Wextra -ffp-contract=off)
endforeach()
target_link_libraries(test_gpu_contacts_cpu PRIVATE segforce_contacts GTest::gtest_main)
target_link_libraries(test_gpu_cuda_vs_cpu PRIVATE segforce_contacts GTest::gtest) # own main: exit 77 without a device
gtest_discover_tests(test_gpu_contacts_cpu TEST_PREFIX "gpu.cpu." PROPERTIES LABELS gpu DISCOVERY_TIMEOUT 60)
# One CTest test (the CUDA test skips as a whole without a device); the library is looked up beside the build.
add_test(NAME gpu.cuda_vs_cpu COMMAND test_gpu_cuda_vs_cpu)
set_tests_properties(gpu.cuda_vs_cpu PROPERTIES LABELS gpu TIMEOUT 600 SKIP_RETURN_CODE 77)

segforce_yade_test(gpu.yade_equivalence test_yade_equivalence.py LABELS gpu TIMEOUT 600)
segforce_yade_test(gpu.engine test_engine.py LABELS gpu TIMEOUT 600)
