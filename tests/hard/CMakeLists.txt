# Hard cases (label "hard", in CI): each a short run of a tiny box that must stay finite, shallow and bounded and say
# which layers are unreliable, or a refusal before anything runs (test_hard.py's doc). The cases are test_hard.py's
# own list: one CTest test each, so that ctest -j2 runs two at a time (~3 min on 2 cores, ~5 min on one).
# the tiny boxes on YADE's engines, whatever the environment says (the nightly sets these for its reduced cases)
set(HARD_ENV "SEGFORCE_BUILD_DIR=${CMAKE_BINARY_DIR};SEGFORCE_SOURCE_DIR=${PROJECT_SOURCE_DIR};PYTHONPATH=${SEGFORCE_PYTHONPATH};SEGFORCE_HARD_SIZE=smoke;SEGFORCE_HARD_OFFLOAD=")
execute_process(COMMAND ${CMAKE_COMMAND} -E env PYTHONPATH=${SEGFORCE_PYTHONPATH} ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/test_hard.py names
                OUTPUT_VARIABLE HARD_CASES RESULT_VARIABLE HARD_RC)
if(NOT HARD_RC EQUAL 0 OR HARD_CASES STREQUAL "")
  message(FATAL_ERROR "tests/hard/test_hard.py names failed (${HARD_RC}): cannot list the hard cases")
endif()
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test_hard.py)
foreach(case ${HARD_CASES} refusals)
  add_test(NAME hard.${case} COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/test_hard.py ${case})
  set_tests_properties(hard.${case} PROPERTIES LABELS "hard" TIMEOUT 900 ENVIRONMENT "${HARD_ENV}")
endforeach()
