// Reading back what COLMAP's database holds: image ids by name and the pairs' ids.
#include "mapping/colmap_driver.h"

#include <gtest/gtest.h>

#include "core/error.h"
#include "tests/test_util.h"

namespace dnd {
namespace {

TEST(ColmapDatabase, PairIdDecodesToBothImageIds) {
  // Database::ImagePairToPairId(3, 7) = 2147483647 * 3 + 7, whichever order.
  EXPECT_EQ(ColmapImageIdsFromPairId(2147483647ull * 3 + 7), (std::pair<uint32_t, uint32_t>(3, 7)));
  EXPECT_EQ(ColmapImageIdsFromPairId(2147483647ull * 1 + 2), (std::pair<uint32_t, uint32_t>(1, 2)));
  EXPECT_EQ(ColmapImageIdsFromPairId(2147483647ull * 100000 + 2147483646ull),
            (std::pair<uint32_t, uint32_t>(100000, 2147483646u)));
}

TEST(ColmapDatabase, ReadsImageIdsByName) {
  if (test::RunCommand("QT_QPA_PLATFORM=offscreen colmap help > /dev/null 2>&1") != 0)
    GTEST_SKIP() << "colmap is not installed; skipping";
  const fs::path dir = test::MakeTempDir("dnd_colmap_db");
  ColmapDriver colmap(ColmapDriverOptions{}, dir);
  const Camera camera = Camera::Pinhole(64, 48, 50, 50, 31.5, 23.5);
  std::vector<ColmapDatabaseImage> images(2);
  images[0].image_id = 4;
  images[0].camera_id = 1;
  images[0].name = "db/a.png";
  images[1].image_id = 9;
  images[1].camera_id = 1;
  images[1].name = "query/b.png";
  colmap.CreateDatabase(dir / "database.db", {{1, camera}}, images);
  const auto ids = ReadColmapImageIds(dir / "database.db");
  EXPECT_EQ(ids, (std::map<std::string, uint32_t>{{"db/a.png", 4}, {"query/b.png", 9}}));
  EXPECT_TRUE(ReadColmapPairs(dir / "database.db").empty());
  EXPECT_THROW(ReadColmapImageIds(dir / "missing.db"), InputError);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace dnd
