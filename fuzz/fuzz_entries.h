#pragma once
// The fuzz targets' entry functions (issue 23), shared by the libFuzzer binaries
// (fuzz/fuzz_main.cc, -DDND_FUZZ=ON with clang) and the corpus replay test
// (tests/tools/fuzz_replay_test.cc, any compiler). Each takes arbitrary bytes and
// either returns or throws dnd::InputError; anything else (another exception, a
// crash, a sanitizer report) is a finding. The server target throws InternalError
// when an answer breaks the contract (a 5xx other than 503).
//
// Readers of folders take a small archive: entries "--- <relative path>\n" followed by
// the file's bytes up to the next "\n--- " (paths limited to [A-Za-z0-9_./-], no "..").
#include <cstddef>
#include <cstdint>
#include <map>
#include <string>

#include "core/fs.h"

namespace dnd::fuzz {

using Entry = void (*)(const uint8_t* data, std::size_t size);

void KaptureReaders(const uint8_t* data, std::size_t size);  // ReadKapture on the archive
void ColmapModel(const uint8_t* data, std::size_t size);     // ReadColmapModel (text or binary files)
void MapBundleLoad(const uint8_t* data, std::size_t size);   // MapBundle::Load
void ImageHeader(const uint8_t* data, std::size_t size);     // ProbeEncodedImage + DecodeImage
// The PNG fast path (core/png_decode.h) against OpenCV's decoder on the same bytes,
// every chunk's CRC rewritten first (so that mutations reach the inflate and the
// filters): a pixel the two decode differently, or an image only the fast path
// reads, is a finding (InternalError).
void PngFastPath(const uint8_t* data, std::size_t size);
void QueryRequest(const uint8_t* data, std::size_t size);    // the server's answer to raw request bytes

// Target name (fuzz/corpus/<name>) -> entry.
const std::map<std::string, Entry>& Targets();

// The archive format: files by relative path.
std::map<std::string, std::string> Unpack(const uint8_t* data, std::size_t size);
std::string Pack(const std::map<std::string, std::string>& files);
// Writes the archive's files (at most 32) into a folder of this process's own, emptied
// first, and returns it.
fs::path Materialize(const uint8_t* data, std::size_t size);

}  // namespace dnd::fuzz
