# Fuzzing (issue 23). The entry functions (fuzz_entries.cc) are always built: the
# corpus replay test (tests/tools/fuzz_replay_test.cc) runs them with any compiler.
# With -DDND_FUZZ=ON (clang only) the whole project is built with ASan + UBSan and
# libFuzzer's coverage, and one fuzz_<target> binary per target is added; run them
# with bench/fuzz.sh. dnd_fuzz_seeds regenerates fuzz/corpus (not built by default).
# One library per entry's dependencies, so that each fuzz binary builds (and its
# instrumented build finishes) as soon as the stages it reads are built.
add_library(dnd_fuzz_files STATIC ${CMAKE_CURRENT_SOURCE_DIR}/fuzz_entries.cc)
target_link_libraries(dnd_fuzz_files PUBLIC dnd_datasets)
target_include_directories(dnd_fuzz_files PUBLIC ${DND_INCLUDE_ROOT})
add_library(dnd_fuzz_map STATIC ${CMAKE_CURRENT_SOURCE_DIR}/fuzz_map_bundle.cc)
target_link_libraries(dnd_fuzz_map PUBLIC dnd_fuzz_files dnd_mapping)
add_library(dnd_fuzz_http STATIC ${CMAKE_CURRENT_SOURCE_DIR}/fuzz_http_request.cc)
target_link_libraries(dnd_fuzz_http PUBLIC dnd_fuzz_files dnd_tools_lib)
# Every entry, by target name (the corpus replay test, the seed maker).
add_library(dnd_fuzz_entries STATIC ${CMAKE_CURRENT_SOURCE_DIR}/fuzz_targets.cc)
target_link_libraries(dnd_fuzz_entries PUBLIC dnd_fuzz_map dnd_fuzz_http)

add_executable(dnd_fuzz_seeds EXCLUDE_FROM_ALL ${CMAKE_CURRENT_SOURCE_DIR}/make_seeds.cc)
target_link_libraries(dnd_fuzz_seeds PRIVATE dnd_fuzz_entries)

if(DND_FUZZ)
  foreach(target kapture colmap map_bundle image png http_request)
    set(entry_kapture KaptureReaders)
    set(entry_colmap ColmapModel)
    set(entry_map_bundle MapBundleLoad)
    set(entry_image ImageHeader)
    set(entry_png PngFastPath)
    set(entry_http_request QueryRequest)
    set(lib_kapture dnd_fuzz_files)
    set(lib_colmap dnd_fuzz_files)
    set(lib_map_bundle dnd_fuzz_map)
    set(lib_image dnd_fuzz_files)
    set(lib_png dnd_fuzz_files)
    set(lib_http_request dnd_fuzz_http)
    add_executable(fuzz_${target} ${CMAKE_CURRENT_SOURCE_DIR}/fuzz_main.cc)
    target_compile_definitions(fuzz_${target} PRIVATE DND_FUZZ_TARGET=${entry_${target}})
    target_link_libraries(fuzz_${target} PRIVATE ${lib_${target}})
    target_link_options(fuzz_${target} PRIVATE -fsanitize=fuzzer)
    set_target_properties(fuzz_${target} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/fuzz)
  endforeach()
endif()
