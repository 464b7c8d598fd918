# Tests of the segregation-force model (label "model"): C++ unit tests, Python tests, the fig_tanh script.
find_package(GTest REQUIRED)
include(GoogleTest)

get_filename_component(SEGFORCE_MODEL_REPO ${CMAKE_CURRENT_SOURCE_DIR}/../.. ABSOLUTE)

add_executable(test_model_cpp test_model_cpp.cpp)
target_link_libraries(test_model_cpp PRIVATE segforce_model GTest::gtest_main)
target_compile_options(test_model_cpp PRIVATE -Wall -Wextra)
# CrossCheck needs the Python results: model.python runs it (SEGFORCE_MODEL_GTEST), so it is not a test of its own
gtest_discover_tests(test_model_cpp TEST_PREFIX "model.cpp." TEST_FILTER "-CrossCheck.*" PROPERTIES LABELS model)

# The Python tests also hand their results to test_model_cpp to check that C++ and Python agree to the bit.
add_test(NAME model.python
         COMMAND ${Python3_EXECUTABLE} -m unittest -v test_model
         WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR})
set_tests_properties(model.python PROPERTIES LABELS model TIMEOUT 600
  ENVIRONMENT "PYTHONPATH=${SEGFORCE_PYTHONPATH};PYTHONDONTWRITEBYTECODE=1;SEGFORCE_MODEL_GTEST=$<TARGET_FILE:test_model_cpp>")

# The model part of the paper's first figure builds (CSV + PNG + PDF).
add_test(NAME model.fig_tanh
         COMMAND ${Python3_EXECUTABLE} ${SEGFORCE_MODEL_REPO}/validation/fig_tanh.py
                 --out ${CMAKE_CURRENT_BINARY_DIR}/fig_tanh)
set_tests_properties(model.fig_tanh PROPERTIES LABELS model TIMEOUT 300
  ENVIRONMENT "PYTHONPATH=${SEGFORCE_PYTHONPATH};PYTHONDONTWRITEBYTECODE=1;MPLBACKEND=Agg")
