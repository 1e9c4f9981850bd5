cmake_minimum_required(VERSION 3.20)
project(dnd VERSION 0.1.0 LANGUAGES C CXX)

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
# Fuzz targets (fuzz/CMakeLists.txt): clang only; builds everything with ASan, UBSan
# and libFuzzer's coverage instrumentation, so use a build folder of its own.
option(DND_FUZZ "Build the libFuzzer targets (clang, ASan + UBSan)" OFF)
if(DND_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "DND_FUZZ needs clang: cmake -DCMAKE_CXX_COMPILER=clang++ -DCMAKE_C_COMPILER=clang -DDND_FUZZ=ON")
  endif()
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=undefined
                      -fno-omit-frame-pointer -g)
  add_link_options(-fsanitize=address,undefined)
endif()

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc imgcodecs features2d calib3d video dnn)
find_package(Ceres REQUIRED)
find_package(TBB REQUIRED)
find_package(nlohmann_json REQUIRED)
find_package(fmt REQUIRED)
find_package(spdlog REQUIRED)
find_package(CLI11 REQUIRED)
find_package(Threads REQUIRED)
find_package(ZLIB REQUIRED)
# Whole-buffer inflate for the PNG fast path (core/png_decode.h): Debian's libdeflate-dev.
find_package(PkgConfig REQUIRED)
pkg_check_modules(LIBDEFLATE REQUIRED IMPORTED_TARGET libdeflate)
find_package(Torch REQUIRED)
find_package(SQLiteCpp REQUIRED)
# Debian ships cpp-httplib as a compiled library (libcpp-httplib.so + httplib.h).
find_library(DND_HTTPLIB cpp-httplib REQUIRED)
# dnd serve --metrics (tools/serve_metrics.h): Debian's prometheus-cpp-dev; only its core
# (registry, text serializer): /metrics is served by the query server itself.
find_package(prometheus-cpp CONFIG REQUIRED)
# Debian's VTK (pulled in by PCLConfig) links VTK::mpi against MPI::MPI_C.
find_package(MPI QUIET COMPONENTS C)
find_package(PCL 1.10 REQUIRED COMPONENTS common filters features kdtree search)

# FLANN's own config/pkg-config name HDF5 by a bare -lhdf5 that Debian keeps
# outside the linker path; dnd needs only the C++ library (+ lz4).
find_library(DND_FLANN_CPP flann_cpp REQUIRED)
find_library(DND_LZ4 lz4 REQUIRED)
add_library(dnd_flann INTERFACE)
target_link_libraries(dnd_flann INTERFACE ${DND_FLANN_CPP} ${DND_LZ4})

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
  if(NOT srcs)
    # A stage that has no sources yet still gets a target, so the layering holds.
    set(srcs ${CMAKE_CURRENT_BINARY_DIR}/${name}_empty.cc)
    file(WRITE ${srcs} "namespace dnd {}\n")
  endif()
  add_library(${name} STATIC ${srcs})
  target_include_directories(${name} PUBLIC ${DND_INCLUDE_ROOT})
  target_link_libraries(${name} PUBLIC ${ARG_DEPS})
  target_compile_options(${name} PRIVATE -Wall -Wextra -Wno-unused-parameter -Wno-sign-compare)
endfunction()

dnd_add_library(dnd_core core DEPS Eigen3::Eigen ${OpenCV_LIBS} nlohmann_json::nlohmann_json fmt::fmt Threads::Threads ZLIB::ZLIB PkgConfig::LIBDEFLATE)
dnd_add_library(dnd_datasets datasets DEPS dnd_core TBB::tbb)
dnd_add_library(dnd_fusion fusion DEPS dnd_core TBB::tbb)
# Only the PCL modules fusion/ uses: PCL_LIBRARIES would drag VTK, Qt and HDF5 in.
# PCL stays private to fusion/ (no PCL type in its public headers).
# pcl_features' CMake target names all of VTK (whose HDF5 is off the linker path),
# so its shared library is linked by file; its own NEEDED entries resolve at run time.
find_library(DND_PCL_FEATURES pcl_features REQUIRED)
target_link_libraries(dnd_fusion PRIVATE pcl_common pcl_sample_consensus pcl_octree
  pcl_filters pcl_kdtree pcl_search ${DND_PCL_FEATURES} dnd_flann)
target_include_directories(dnd_fusion SYSTEM PRIVATE ${PCL_INCLUDE_DIRS})
# PCL's kd-tree modules still name FLANN's pkg-config libs (-lhdf5 among them);
# point the linker at Debian's HDF5 folder so that bare name resolves.
find_library(DND_HDF5 NAMES hdf5 PATHS /usr/lib/x86_64-linux-gnu/hdf5/openmpi /usr/lib/x86_64-linux-gnu/hdf5/serial NO_DEFAULT_PATH)
if(DND_HDF5)
  get_filename_component(DND_HDF5_DIR ${DND_HDF5} DIRECTORY)
  target_link_directories(dnd_fusion PUBLIC ${DND_HDF5_DIR})
endif()
target_compile_definitions(dnd_fusion PRIVATE ${PCL_DEFINITIONS})
# Where the shipped models are found (depth/network/model_io.cc), independent of the working directory.
set_source_files_properties(${CMAKE_CURRENT_SOURCE_DIR}/depth/network/model_io.cc PROPERTIES
                            COMPILE_DEFINITIONS "DND_SOURCE_DIR=\"${CMAKE_CURRENT_SOURCE_DIR}\"")
dnd_add_library(dnd_mapping mapping DEPS dnd_datasets dnd_fusion dnd_flann Ceres::ceres TBB::tbb)
target_link_libraries(dnd_mapping PRIVATE SQLiteCpp)
dnd_add_library(dnd_localize localize DEPS dnd_mapping dnd_flann Ceres::ceres TBB::tbb)
dnd_add_library(dnd_depth depth DEPS dnd_mapping dnd_fusion)
# libtorch stays private to depth/: no torch type appears in its public headers.
target_link_libraries(dnd_depth PRIVATE ${TORCH_LIBRARIES})
target_include_directories(dnd_depth SYSTEM PRIVATE ${TORCH_INCLUDE_DIRS})
# The query stage (DESIGN.md §2): the per-frame pipeline over localize and depth, its
# prediction writer, and the eval and robustness controllers the commands drive.
dnd_add_library(dnd_query query DEPS dnd_depth dnd_localize)
dnd_add_library(dnd_tools_lib tools DEPS dnd_query spdlog::spdlog CLI11::CLI11 ${DND_HTTPLIB})
target_link_libraries(dnd_tools_lib PRIVATE prometheus-cpp::core)

add_executable(dnd tools/main.cc)
target_link_libraries(dnd PRIVATE dnd_tools_lib)
set_target_properties(dnd PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})

add_subdirectory(fuzz)

if(DND_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(DND_BUILD_BENCH)
  add_subdirectory(bench)
endif()
