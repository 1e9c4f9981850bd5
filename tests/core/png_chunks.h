#pragma once
// Writing PNG chunks by hand (ISO/IEC 15948 §5), for the tests that build PNGs no
// encoder writes: huge declared sizes, every filter type, damaged or odd chunks.
#include <cstdint>
#include <vector>

#include <zlib.h>

namespace dnd::test {

inline void PutBigEndian32(std::vector<unsigned char>* out, uint32_t v) {
  for (int shift : {24, 16, 8, 0}) out->push_back(static_cast<unsigned char>(v >> shift));
}

// Length, type, data and CRC of one chunk, appended to `png`.
inline void PutChunk(std::vector<unsigned char>* png, const char* type, const std::vector<unsigned char>& data) {
  PutBigEndian32(png, static_cast<uint32_t>(data.size()));
  std::vector<unsigned char> typed(type, type + 4);
  typed.insert(typed.end(), data.begin(), data.end());
  png->insert(png->end(), typed.begin(), typed.end());
  PutBigEndian32(png, static_cast<uint32_t>(crc32(0, typed.data(), static_cast<uInt>(typed.size()))));
}

}  // namespace dnd::test
