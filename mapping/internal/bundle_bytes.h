#pragma once
// The map bundle's binary stores (map_bundle.cc, dense_blocks.cc) in core's byte
// streams, their failures named as a damaged bundle file.
#include <string>
#include <utility>

#include "core/byte_stream.h"

namespace dnd::internal {

using BundleWriter = ByteWriter;

class BundleReader : public ByteReader {
 public:
  BundleReader(const std::string& bytes, std::string file)
      : ByteReader(bytes.data(), bytes.size(), std::move(file), "damaged map bundle file: ") {}
};

}  // namespace dnd::internal
