# Fuzzing (issue 23). The entry functions (fuzz_entries.cc) are always built: the
# corpus replay test (tests/tools/fuzz_replay_test.cc) runs them with any compiler.
# With -DDND_FUZZ=ON (clang only) the whole project is built with ASan + UBSan and
# libFuzzer's coverage, and one fuzz_<target> binary per target is added; run them
# with bench/fuzz.sh. dnd_fuzz_seeds regenerates fuzz/corpus (not built by default).
add_library(dnd_fuzz_entries STATIC ${CMAKE_CURRENT_SOURCE_DIR}/fuzz_entries.cc)
target_link_libraries(dnd_fuzz_entries PUBLIC dnd_tools_lib)
target_include_directories(dnd_fuzz_entries PUBLIC ${DND_INCLUDE_ROOT})

add_executable(dnd_fuzz_seeds EXCLUDE_FROM_ALL ${CMAKE_CURRENT_SOURCE_DIR}/make_seeds.cc)
target_link_libraries(dnd_fuzz_seeds PRIVATE dnd_fuzz_entries)

if(DND_FUZZ)
  foreach(target kapture colmap map_bundle image http_request)
    set(entry_kapture KaptureReaders)
    set(entry_colmap ColmapModel)
    set(entry_map_bundle MapBundleLoad)
    set(entry_image ImageHeader)
    set(entry_http_request QueryRequest)
    add_executable(fuzz_${target} ${CMAKE_CURRENT_SOURCE_DIR}/fuzz_main.cc)
    target_compile_definitions(fuzz_${target} PRIVATE DND_FUZZ_TARGET=${entry_${target}})
    target_link_libraries(fuzz_${target} PRIVATE dnd_fuzz_entries)
    target_link_options(fuzz_${target} PRIVATE -fsanitize=fuzzer)
    set_target_properties(fuzz_${target} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/fuzz)
  endforeach()
endif()
