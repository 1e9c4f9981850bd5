find_package(GTest REQUIRED)
include(GoogleTest)

# One test binary per stage folder (tests/<stage>/*_test.cc), registered with CTest.
# Tests find the project root and ../shared through DND_SOURCE_DIR; the dnd binary
# through DND_BINARY. After `lib`, pairs of a gtest filter and a CTest label: the
# tests a filter selects get that label (`ctest -L REGEX` runs those whose label
# matches), e.g. dnd_add_tests(tools dnd_tools_lib "ServeReplicas.*" "serve-replicas").
# One label per group: gtest_discover_tests flattens a list-valued property. The
# filters must not overlap: each test is registered once.
function(dnd_add_tests stage lib)
  file(GLOB srcs CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${stage}/*_test.cc)
  if(NOT srcs)
    return()
  endif()
  set(name dnd_${stage}_tests)
  add_executable(${name} ${srcs} ${CMAKE_CURRENT_SOURCE_DIR}/test_util.cc)
  target_link_libraries(${name} PRIVATE ${lib} GTest::gtest GTest::gtest_main GTest::gmock)
  target_include_directories(${name} PRIVATE ${DND_INCLUDE_ROOT})
  target_compile_definitions(${name} PRIVATE
    DND_SOURCE_DIR="${PROJECT_SOURCE_DIR}" DND_BINARY="$<TARGET_FILE:dnd>")
  if(stage STREQUAL "depth")
    target_link_libraries(${name} PRIVATE ${TORCH_LIBRARIES})
    target_include_directories(${name} SYSTEM PRIVATE ${TORCH_INCLUDE_DIRS})
  endif()
  # PASSIVE: libtorch's OpenMP threads sleep instead of spinning between layers, so
  # that tests running side by side (ctest -j) do not starve each other
  # (core/runtime_tuning.h).
  set(groups ${ARGN})
  set(labelled "")
  while(groups)
    list(POP_FRONT groups filter label)
    gtest_discover_tests(${name} TEST_FILTER "${filter}" DISCOVERY_TIMEOUT 60
                         PROPERTIES TIMEOUT 900 ENVIRONMENT OMP_WAIT_POLICY=PASSIVE LABELS "${label}")
    string(APPEND labelled "${filter}:")
  endwhile()
  if(labelled)
    gtest_discover_tests(${name} TEST_FILTER "-${labelled}" DISCOVERY_TIMEOUT 60
                         PROPERTIES TIMEOUT 900 ENVIRONMENT OMP_WAIT_POLICY=PASSIVE)
  else()
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 900 ENVIRONMENT OMP_WAIT_POLICY=PASSIVE)
  endif()
endfunction()

dnd_add_tests(core dnd_core)
dnd_add_tests(datasets dnd_datasets)
dnd_add_tests(fusion dnd_fusion)
dnd_add_tests(mapping dnd_mapping)
dnd_add_tests(localize dnd_localize)
dnd_add_tests(depth dnd_depth)
dnd_add_tests(query dnd_query)
# serve: the query service's tests (fake pipelines, seconds; ServerBattery ~15 s);
# serve-replicas: two real dnd serve processes behind HAProxy (the tiny map, ~1 min).
# slurm: a partitioned dnd map through a one-node Slurm cluster started by the test
# (scripts/slurm_local_cluster.sh; root and slurm-wlm + munge, else skipped; ~40 s).
# `ctest -L serve` runs both groups, `ctest -L replicas` the second.
dnd_add_tests(tools dnd_tools_lib
  "QueryServer.*:ServeLimits.*:ServeForms.*:ServeMetrics.*:ServerHostile.*:ServerBattery.*" "serve"
  "ServeReplicas.*" "serve-replicas"
  "PartitionedMapSlurm.*" "slurm")
# The fuzz corpus replay (tests/tools/fuzz_replay_test.cc) runs fuzz/'s entry functions.
target_link_libraries(dnd_tools_tests PRIVATE dnd_fuzz_entries)
