# Tests, run by CTest. Python tests that need YADE run inside it through the launcher.
set(SEGFORCE_LAUNCHER ${CMAKE_BINARY_DIR}/yade-segforce)

# segforce_yade_test(<name> <script> [LABELS ...]): a unittest script run inside YADE.
function(segforce_yade_test name script)
  cmake_parse_arguments(T "" "TIMEOUT" "LABELS;LAUNCHER_ARGS" ${ARGN})
  add_test(NAME ${name} COMMAND ${SEGFORCE_LAUNCHER} ${T_LAUNCHER_ARGS} -n -x ${CMAKE_CURRENT_SOURCE_DIR}/${script})
  if(NOT T_TIMEOUT)
    set(T_TIMEOUT 600)
  endif()
  set_tests_properties(${name} PROPERTIES LABELS "${T_LABELS}" TIMEOUT ${T_TIMEOUT}
    ENVIRONMENT "SEGFORCE_BUILD_DIR=${CMAKE_BINARY_DIR};SEGFORCE_SOURCE_DIR=${PROJECT_SOURCE_DIR}")
endfunction()

if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/model/CMakeLists.txt)
  add_subdirectory(model)
endif()
add_subdirectory(abi)
add_subdirectory(engines)
add_subdirectory(flows)
add_subdirectory(offload)
add_subdirectory(validation)
add_subdirectory(stats)
add_subdirectory(hard)
