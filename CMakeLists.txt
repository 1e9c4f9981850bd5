cmake_minimum_required(VERSION 3.20)
project(dnd VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  set(CMAKE_CXX_COMPILER_LAUNCHER ${CCACHE_PROGRAM})
endif()

option(DND_BUILD_TESTS "Build the GoogleTest suite" ON)
option(DND_BUILD_BENCH "Build benchmarks" ON)

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc imgcodecs features2d calib3d video dnn)
find_package(Ceres REQUIRED)
find_package(TBB REQUIRED)
find_package(nlohmann_json REQUIRED)
find_package(fmt REQUIRED)
find_package(spdlog REQUIRED)
find_package(CLI11 REQUIRED)
find_package(Threads REQUIRED)
find_package(Torch REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(FLANN REQUIRED IMPORTED_TARGET flann)
find_package(PCL 1.10 REQUIRED COMPONENTS common filters features kdtree search)

# Project-rooted includes: #include "core/camera.h".
set(DND_INCLUDE_ROOT ${CMAKE_CURRENT_SOURCE_DIR})

# dnd_add_library(NAME folder DEPS ...): one library per stage folder. Sources are
# globbed (excluding *_test.cc) so that each stage can grow files without
# touching this file; the dependency order (DESIGN.md §2) is spelled out below,
# so a cycle fails at link time.
function(dnd_add_library name folder)
  cmake_parse_arguments(ARG "" "" "DEPS" ${ARGN})
  file(GLOB_RECURSE srcs CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${folder}/*.cc)
  list(FILTER srcs EXCLUDE REGEX "_test\\.cc$")
  list(FILTER srcs EXCLUDE REGEX "/main\\.cc$")
  add_library(${name} STATIC ${srcs})
  target_include_directories(${name} PUBLIC ${DND_INCLUDE_ROOT})
  target_link_libraries(${name} PUBLIC ${ARG_DEPS})
  target_compile_options(${name} PRIVATE -Wall -Wextra -Wno-unused-parameter -Wno-sign-compare)
endfunction()

dnd_add_library(dnd_core core DEPS Eigen3::Eigen ${OpenCV_LIBS} nlohmann_json::nlohmann_json fmt::fmt Threads::Threads)
dnd_add_library(dnd_datasets datasets DEPS dnd_core TBB::tbb)
dnd_add_library(dnd_fusion fusion DEPS dnd_core ${PCL_LIBRARIES} TBB::tbb)
target_include_directories(dnd_fusion SYSTEM PRIVATE ${PCL_INCLUDE_DIRS})
target_compile_definitions(dnd_fusion PRIVATE ${PCL_DEFINITIONS})
dnd_add_library(dnd_mapping mapping DEPS dnd_datasets dnd_fusion Ceres::ceres TBB::tbb)
dnd_add_library(dnd_localize localize DEPS dnd_mapping PkgConfig::FLANN Ceres::ceres TBB::tbb)
dnd_add_library(dnd_depth depth DEPS dnd_localize dnd_fusion)
# libtorch stays private to depth/: no torch type appears in its public headers.
target_link_libraries(dnd_depth PRIVATE ${TORCH_LIBRARIES})
target_include_directories(dnd_depth SYSTEM PRIVATE ${TORCH_INCLUDE_DIRS})
dnd_add_library(dnd_tools_lib tools DEPS dnd_depth spdlog::spdlog CLI11::CLI11)

add_executable(dnd tools/main.cc)
target_link_libraries(dnd PRIVATE dnd_tools_lib)
set_target_properties(dnd PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})

if(DND_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(DND_BUILD_BENCH)
  add_subdirectory(bench)
endif()
