// The dense cloud's block index: blocks tile the cloud, levels of detail are nested
// and cover every occupied cell, the index does not depend on the input order, and
// the bundle stores it (older bundles, without it, get one built at load).
#include "mapping/dense_blocks.h"

#include <algorithm>
#include <cmath>
#include <random>
#include <set>
#include <tuple>

#include <gtest/gtest.h>

#include "core/error.h"
#include "core/fs.h"
#include "mapping/map_bundle.h"
#include "tests/test_util.h"

namespace dnd {
namespace {

// A floor and a wall sampled every `step` metres with a little jitter, plus a
// scatter of points in the air: surfaces and clutter, several blocks wide.
std::vector<DensePoint> SampleCloud(double step, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> jitter(-0.3 * step, 0.3 * step), air(-1.0, 1.0);
  std::vector<DensePoint> dense;
  auto add = [&](const Eigen::Vector3d& p) {
    DensePoint point;
    point.point_in_world = p.cast<float>();
    point.normal = Eigen::Vector3f::UnitZ();
    point.color << 10, 20, 30;
    dense.push_back(point);
  };
  for (double x = -1; x < 1; x += step)
    for (double y = -1; y < 1; y += step) add({x + jitter(rng), y + jitter(rng), 0.0});
  for (double x = -1; x < 1; x += step)
    for (double z = 0; z < 1.5; z += step) add({x + jitter(rng), 1.0, z + jitter(rng)});
  for (int i = 0; i < 500; ++i) add({air(rng), air(rng), 1 + air(rng)});
  return dense;
}

std::tuple<int64_t, int64_t, int64_t> CellOf(const Eigen::Vector3f& p, double cell) {
  return {static_cast<int64_t>(std::floor(p.x() / cell)), static_cast<int64_t>(std::floor(p.y() / cell)),
          static_cast<int64_t>(std::floor(p.z() / cell))};
}

TEST(DenseBlocks, BlocksTileTheCloudAndLevelsAreNestedCellCovers) {
  const std::vector<DensePoint> dense = SampleCloud(0.02, 1);
  const DenseBlockIndex index = DenseBlockIndex::Build(dense);
  ASSERT_EQ(index.num_points(), static_cast<int>(dense.size()));
  EXPECT_GT(index.blocks().size(), 20u);
  uint32_t expected_begin = 0;
  std::set<uint32_t> seen;
  for (const DenseBlock& block : index.blocks()) {
    EXPECT_EQ(block.begin, expected_begin);
    expected_begin = block.end;
    for (uint32_t k = block.begin; k < block.end; ++k) {
      const Eigen::Vector3f& p = index.position(k);
      EXPECT_EQ(p, dense[index.dense_index(k)].point_in_world);
      EXPECT_TRUE((p.array() >= block.min_corner.array()).all() && (p.array() <= block.max_corner.array()).all());
      seen.insert(index.dense_index(k));
    }
    for (int l = 0; l < index.options().levels; ++l) {
      // The level's points: one per occupied cell of its size, every occupied cell.
      // (Cells on the world grid: blocks are aligned to it, and cell sizes divide blocks.)
      std::set<std::tuple<int64_t, int64_t, int64_t>> level_cells, all_cells;
      for (uint32_t k = block.begin; k < block.level_end[l]; ++k)
        EXPECT_TRUE(level_cells.insert(CellOf(index.position(k), index.cell_size(l))).second)
            << "two points of level " << l << " share a cell";
      for (uint32_t k = block.begin; k < block.end; ++k) all_cells.insert(CellOf(index.position(k), index.cell_size(l)));
      EXPECT_EQ(level_cells, all_cells) << "level " << l;
      if (l > 0) EXPECT_LE(block.level_end[l - 1], block.level_end[l]);
    }
  }
  EXPECT_EQ(expected_begin, dense.size());
  EXPECT_EQ(seen.size(), dense.size());
  // Coarse levels are much smaller than the cloud: what far blocks are drawn from.
  uint64_t level2 = 0;
  for (const DenseBlock& block : index.blocks()) level2 += block.level_end[2] - block.begin;
  EXPECT_LT(level2 * 8, dense.size());
}

TEST(DenseBlocks, IndexDoesNotDependOnTheInputOrder) {
  std::vector<DensePoint> dense = SampleCloud(0.03, 2);
  const DenseBlockIndex index = DenseBlockIndex::Build(dense);
  std::shuffle(dense.begin(), dense.end(), std::mt19937(3));
  const DenseBlockIndex shuffled = DenseBlockIndex::Build(dense);
  ASSERT_EQ(index.blocks().size(), shuffled.blocks().size());
  for (size_t b = 0; b < index.blocks().size(); ++b) {
    EXPECT_EQ(index.blocks()[b].begin, shuffled.blocks()[b].begin);
    EXPECT_EQ(index.blocks()[b].level_end, shuffled.blocks()[b].level_end);
  }
  for (int k = 0; k < index.num_points(); ++k) ASSERT_EQ(index.position(k), shuffled.position(k));
  EXPECT_NE(index.content_key(), shuffled.content_key());  // the cloud's order is part of its content
}

TEST(DenseBlocks, BundleStoresTheIndexAndBundlesWithoutOneStillLoad) {
  const fs::path tmp = test::MakeTempDir("dnd_dense_blocks");
  MapBundle map;
  map.cameras["cam"] = Camera::Pinhole(32, 24, 30, 30, 15.5, 11.5);
  map.dense = SampleCloud(0.04, 4);
  std::vector<DensePoint> fusion_order = map.dense;
  map.dense_blocks = std::make_shared<const DenseBlockIndex>(SortDenseIntoBlocks(&map.dense));
  ASSERT_TRUE(map.dense_blocks->in_cloud_order());
  const fs::path dir = tmp / "map";
  map.Save(dir);
  ASSERT_TRUE(fs::exists(dir / "dense_blocks.bin"));
  const MapBundle loaded = MapBundle::Load(dir);
  ASSERT_TRUE(loaded.dense_blocks);
  EXPECT_TRUE(loaded.dense_blocks->in_cloud_order());
  EXPECT_EQ(loaded.dense_blocks->content_key(), map.dense_blocks->content_key());
  ASSERT_EQ(loaded.dense_blocks->blocks().size(), map.dense_blocks->blocks().size());
  for (size_t b = 0; b < map.dense_blocks->blocks().size(); ++b)
    EXPECT_EQ(loaded.dense_blocks->blocks()[b].level_end, map.dense_blocks->blocks()[b].level_end);

  // A bundle from before the index: its points in fusion order, no dense_blocks.bin.
  MapBundle old = map;
  old.dense = fusion_order;
  old.dense_blocks.reset();
  const fs::path old_dir = tmp / "old";
  old.Save(old_dir);
  EXPECT_FALSE(fs::exists(old_dir / "dense_blocks.bin"));
  const MapBundle old_loaded = MapBundle::Load(old_dir);
  ASSERT_TRUE(old_loaded.dense_blocks);
  EXPECT_FALSE(old_loaded.dense_blocks->in_cloud_order());  // the stored order is kept
  for (int k = 0; k < map.dense_blocks->num_points(); ++k)
    ASSERT_EQ(old_loaded.dense_blocks->position(k), map.dense_blocks->position(k));

  // An index that no longer fits its cloud is not written.
  MapBundle stale = map;
  stale.dense[7].point_in_world.x() += 5;
  const fs::path stale_dir = tmp / "stale";
  stale.Save(stale_dir);
  EXPECT_FALSE(fs::exists(stale_dir / "dense_blocks.bin"));
  EXPECT_NO_THROW(MapBundle::Load(stale_dir));
  fs::remove_all(tmp);
}

TEST(DenseBlocks, DamagedIndexIsRefusedNamingTheFile) {
  std::vector<DensePoint> dense = SampleCloud(0.05, 5);
  const DenseBlockIndex index = SortDenseIntoBlocks(&dense);
  const std::string payload = index.Encode();
  EXPECT_NO_THROW(DenseBlockIndex::Decode(payload, dense, "dense_blocks.bin"));
  // A point moved out of its block's bounds: culling would lose it.
  std::vector<DensePoint> moved = dense;
  moved[index.blocks()[3].begin].point_in_world.z() += 1.0f;
  try {
    DenseBlockIndex::Decode(payload, moved, "dense_blocks.bin");
    FAIL() << "accepted a point outside its block";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("dense_blocks.bin"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("outside its block"), std::string::npos) << e.what();
  }
  // Another cloud size, a truncated payload.
  std::vector<DensePoint> fewer(dense.begin(), dense.end() - 1);
  EXPECT_THROW(DenseBlockIndex::Decode(payload, fewer, "dense_blocks.bin"), InputError);
  EXPECT_THROW(DenseBlockIndex::Decode(payload.substr(0, payload.size() - 3), dense, "dense_blocks.bin"), InputError);
  EXPECT_THROW(DenseBlockIndex::Decode(payload + "x", dense, "dense_blocks.bin"), InputError);
  // A cloud no grid of blocks can hold (a coordinate of 1e20 m, or 400 km apart).
  std::vector<DensePoint> far = dense;
  far[0].point_in_world.x() = 1e20f;
  EXPECT_THROW(DenseBlockIndex::Build(far), InputError);
  far[0].point_in_world.x() = 4e5f;
  EXPECT_THROW(DenseBlockIndex::Build(far), InputError);
}

}  // namespace
}  // namespace dnd
