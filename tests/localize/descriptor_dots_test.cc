#include "localize/internal/descriptor_dots.h"

#include <cmath>
#include <random>
#include <vector>

#include <gtest/gtest.h>

namespace dnd {
namespace {

std::vector<float> RandomDescriptors(int n, std::mt19937* rng) {
  std::uniform_real_distribution<float> u(-1.f, 1.f);
  std::vector<float> v(static_cast<size_t>(n) * 128);
  for (float& x : v) x = u(*rng);
  return v;
}

// Odd sizes on purpose: the kernel works in blocks of 2 x 4 and has edge loops.
TEST(DescriptorDots, EqualsTheDoublePrecisionProductForEverySizeAndEdge) {
  std::mt19937 rng(3);
  for (const auto& [nq, nd] : std::vector<std::pair<int, int>>{{1, 1}, {2, 4}, {3, 5}, {7, 9}, {37, 130}}) {
    const std::vector<float> q = RandomDescriptors(nq, &rng), d = RandomDescriptors(nd, &rng);
    std::vector<float> fast(static_cast<size_t>(nq) * nd, -99.f), portable(fast.size(), -99.f);
    DescriptorDots(q.data(), nq, d.data(), nd, fast.data());
    DescriptorDotsPortable(q.data(), nq, d.data(), nd, portable.data());
    for (int r = 0; r < nq; ++r)
      for (int c = 0; c < nd; ++c) {
        double exact = 0;
        for (int k = 0; k < 128; ++k) exact += double(q[r * 128 + k]) * d[c * 128 + k];
        ASSERT_NEAR(fast[r * nd + c], exact, 1e-4) << nq << "x" << nd << " at " << r << "," << c;
        ASSERT_NEAR(portable[r * nd + c], exact, 1e-4) << nq << "x" << nd << " at " << r << "," << c;
      }
  }
}

TEST(DescriptorDots, EmptySetsWriteNothing) {
  std::vector<float> q(128, 1.f), out(1, 5.f);
  DescriptorDots(q.data(), 1, nullptr, 0, out.data());
  DescriptorDots(nullptr, 0, q.data(), 1, out.data());
  EXPECT_EQ(out[0], 5.f);
}

}  // namespace
}  // namespace dnd
