add_test(NAME abi_selfcheck COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/test_selfcheck.py)
set_tests_properties(abi_selfcheck PROPERTIES LABELS "abi" TIMEOUT 600
  ENVIRONMENT "SEGFORCE_BUILD_DIR=${CMAKE_BINARY_DIR}")
