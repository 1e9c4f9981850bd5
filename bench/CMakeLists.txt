# Benchmarks print JSON; each measures its baseline in the same run.
# What they share (dataset queries, pose accuracy, the COLMAP baselines): bench/common/.
file(GLOB bench_common_srcs CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/common/*.cc)
add_library(dnd_bench_common STATIC ${bench_common_srcs})
target_link_libraries(dnd_bench_common PUBLIC dnd_query)
target_include_directories(dnd_bench_common PUBLIC ${DND_INCLUDE_ROOT})
file(GLOB bench_srcs CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_bench.cc)
foreach(src ${bench_srcs})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  # The query pipeline and the map build are dnd_query's; only the server's bench
  # needs the tools (CLI11, httplib).
  target_link_libraries(${name} PRIVATE dnd_bench_common ${TORCH_LIBRARIES})
  if(name STREQUAL "query_bench")
    target_link_libraries(${name} PRIVATE dnd_tools_lib)
  endif()
  target_include_directories(${name} SYSTEM PRIVATE ${TORCH_INCLUDE_DIRS})
  set_target_properties(${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bench)
endforeach()
