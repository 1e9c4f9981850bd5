// A damaged retrieval.bin (issue 23, defect 9): header sizes that do not match the
// bytes after them are refused naming the file, before anything is allocated.
#include <gtest/gtest.h>

#include <cstring>
#include <new>
#include <string>
#include <vector>

#include "core/error.h"
#include "localize/retrieval.h"

namespace dnd {
namespace {

// magic, version 1, then k, d, n, then `floats` zero floats.
std::vector<uint8_t> Blob(uint32_t k, uint32_t d, uint32_t n, size_t floats) {
  std::vector<uint8_t> blob = {'D', 'N', 'D', 'V', 'L', 'A', 'D', '1'};
  for (uint32_t v : {1u, k, d, n}) {
    const auto* p = reinterpret_cast<const uint8_t*>(&v);
    blob.insert(blob.end(), p, p + 4);
  }
  blob.resize(blob.size() + floats * sizeof(float), 0);
  return blob;
}

TEST(RetrievalHostile, OversizedHeaderIsAnInputErrorNotBadAlloc) {
  // Centres and mean present (4 MB), then a projection of 2^19 x 2^19 floats (1 TB)
  // and 2^26 database rows declared.
  const uint32_t k = 4096, d = k * 128;
  const std::vector<uint8_t> blob = Blob(k, d, 1u << 26, size_t{k} * 128 * 2);
  try {
    RetrievalIndex::Deserialize(blob, "retrieval.bin");
    ADD_FAILURE() << "accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("retrieval.bin"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("needs"), std::string::npos) << e.what();
  } catch (const std::bad_alloc&) {
    ADD_FAILURE() << "std::bad_alloc: the header was trusted";
  }
  // A header whose sizes match its bytes still reads (k 2, no PCA, 3 database rows).
  EXPECT_NO_THROW(RetrievalIndex::Deserialize(Blob(2, 0, 3, 2 * 128 + 3 * 2 * 128), "retrieval.bin"));
}

}  // namespace
}  // namespace dnd
