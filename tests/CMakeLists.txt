# Tests: one executable per module folder, Catch2 v2 under ctest, on lavapipe.
find_package(Catch2 2 REQUIRED)

# PX_DATA_DIR: ../shared/data beside the project (override with env PX_DATA).
get_filename_component(PX_DATA_DIR ${CMAKE_SOURCE_DIR}/../shared/data ABSOLUTE)

add_library(px_test_main STATIC main.cpp)
target_link_libraries(px_test_main PUBLIC Catch2::Catch2 px_core)
target_include_directories(px_test_main PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_definitions(px_test_main PUBLIC PX_DATA_DIR="${PX_DATA_DIR}"
  PX_SOURCE_DIR="${CMAKE_SOURCE_DIR}")

# px_add_test(<name> SOURCES ... LIBS ... [DATASET])
# DATASET: the test reads ../shared/data; it is labelled `dataset` and skips
# (exit 77) with a message when the folder is absent.
function(px_add_test name)
  cmake_parse_arguments(T "DATASET" "" "SOURCES;LIBS" ${ARGN})
  add_executable(test_${name} ${T_SOURCES})
  target_link_libraries(test_${name} PRIVATE px_test_main ${T_LIBS})
  set(args "")
  set(labels unit)
  if(T_DATASET)
    set(args --px-dataset)
    set(labels dataset)
  endif()
  add_test(NAME ${name} COMMAND test_${name} ${args})
  # Tests pick lavapipe explicitly, with validation layers when installed.
  set_tests_properties(${name} PROPERTIES
    ENVIRONMENT "PX_DEVICE=lavapipe;PX_VALIDATION=1;PX_PIPELINE_CACHE=${CMAKE_BINARY_DIR}/test-pipeline-cache"
    LABELS "${labels}" SKIP_RETURN_CODE 77 TIMEOUT 600)
endfunction()

px_add_test(core SOURCES core/test_core.cpp)
px_add_test(io SOURCES io/test_image_io.cpp LIBS px_io)
px_add_test(gpu SOURCES gpu/test_runtime.cpp gpu/test_primitives.cpp LIBS px_gpu)
px_add_test(learn SOURCES learn/test_learn.cpp LIBS px_learn)
px_add_test(nerf SOURCES nerf/test_nerf.cpp LIBS px_nerf)
px_add_test(nerf_dataset SOURCES nerf/test_nerf_dataset.cpp LIBS px_nerf DATASET)
