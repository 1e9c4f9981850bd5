#include "localize/internal/descriptor_dots.h"

#include <Eigen/Core>

#if defined(__x86_64__) && defined(__GNUC__)
#include <immintrin.h>
#define DND_HAVE_AVX2_KERNEL 1
#endif

namespace dnd {
namespace {

constexpr int kDim = 128;

#ifdef DND_HAVE_AVX2_KERNEL
__attribute__((target("avx2,fma"))) inline float HorizontalSum(__m256 v) {
  const __m128 sum4 = _mm_add_ps(_mm256_castps256_ps128(v), _mm256_extractf128_ps(v, 1));
  const __m128 sum2 = _mm_add_ps(sum4, _mm_movehl_ps(sum4, sum4));
  return _mm_cvtss_f32(_mm_add_ss(sum2, _mm_shuffle_ps(sum2, sum2, 1)));
}

// Blocks of 2 query x 4 database rows: 8 accumulators and 3 loads per 8 FMAs, so
// that the FMA units, not the loads, set the pace.
__attribute__((target("avx2,fma"))) void DotsAvx2(const float* query, int nq, const float* database, int nd,
                                                  float* out) {
  int r = 0;
  for (; r + 2 <= nq; r += 2) {
    const float* q0 = query + static_cast<long>(r) * kDim;
    const float* q1 = q0 + kDim;
    int c = 0;
    for (; c + 4 <= nd; c += 4) {
      const float* d0 = database + static_cast<long>(c) * kDim;
      const float* d1 = d0 + kDim;
      const float* d2 = d1 + kDim;
      const float* d3 = d2 + kDim;
      __m256 a00 = _mm256_setzero_ps(), a01 = a00, a02 = a00, a03 = a00;
      __m256 a10 = a00, a11 = a00, a12 = a00, a13 = a00;
      for (int k = 0; k < kDim; k += 8) {
        const __m256 x0 = _mm256_loadu_ps(q0 + k), x1 = _mm256_loadu_ps(q1 + k);
        __m256 y = _mm256_loadu_ps(d0 + k);
        a00 = _mm256_fmadd_ps(x0, y, a00);
        a10 = _mm256_fmadd_ps(x1, y, a10);
        y = _mm256_loadu_ps(d1 + k);
        a01 = _mm256_fmadd_ps(x0, y, a01);
        a11 = _mm256_fmadd_ps(x1, y, a11);
        y = _mm256_loadu_ps(d2 + k);
        a02 = _mm256_fmadd_ps(x0, y, a02);
        a12 = _mm256_fmadd_ps(x1, y, a12);
        y = _mm256_loadu_ps(d3 + k);
        a03 = _mm256_fmadd_ps(x0, y, a03);
        a13 = _mm256_fmadd_ps(x1, y, a13);
      }
      float* o0 = out + static_cast<long>(r) * nd + c;
      float* o1 = o0 + nd;
      o0[0] = HorizontalSum(a00), o0[1] = HorizontalSum(a01), o0[2] = HorizontalSum(a02), o0[3] = HorizontalSum(a03);
      o1[0] = HorizontalSum(a10), o1[1] = HorizontalSum(a11), o1[2] = HorizontalSum(a12), o1[3] = HorizontalSum(a13);
    }
    for (; c < nd; ++c) {
      const float* d0 = database + static_cast<long>(c) * kDim;
      __m256 a0 = _mm256_setzero_ps(), a1 = a0;
      for (int k = 0; k < kDim; k += 8) {
        const __m256 y = _mm256_loadu_ps(d0 + k);
        a0 = _mm256_fmadd_ps(_mm256_loadu_ps(q0 + k), y, a0);
        a1 = _mm256_fmadd_ps(_mm256_loadu_ps(q1 + k), y, a1);
      }
      out[static_cast<long>(r) * nd + c] = HorizontalSum(a0);
      out[static_cast<long>(r + 1) * nd + c] = HorizontalSum(a1);
    }
  }
  for (; r < nq; ++r) {
    const float* q0 = query + static_cast<long>(r) * kDim;
    for (int c = 0; c < nd; ++c) {
      const float* d0 = database + static_cast<long>(c) * kDim;
      __m256 a = _mm256_setzero_ps();
      for (int k = 0; k < kDim; k += 8) a = _mm256_fmadd_ps(_mm256_loadu_ps(q0 + k), _mm256_loadu_ps(d0 + k), a);
      out[static_cast<long>(r) * nd + c] = HorizontalSum(a);
    }
  }
}

bool CpuHasAvx2Fma() {
  static const bool has = __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
  return has;
}
#endif

}  // namespace

void DescriptorDotsPortable(const float* query, int nq, const float* database, int nd, float* out) {
  using RowMatrixXf = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  const Eigen::Map<const RowMatrixXf> q(query, nq, kDim);
  const Eigen::Map<const RowMatrixXf> d(database, nd, kDim);
  Eigen::Map<RowMatrixXf> dots(out, nq, nd);
  dots.noalias() = q * d.transpose();
}

bool DescriptorDotsUsesAvx2() {
#ifdef DND_HAVE_AVX2_KERNEL
  return CpuHasAvx2Fma();
#else
  return false;
#endif
}

void DescriptorDots(const float* query, int nq, const float* database, int nd, float* out) {
  if (nq <= 0 || nd <= 0) return;
#ifdef DND_HAVE_AVX2_KERNEL
  if (CpuHasAvx2Fma()) return DotsAvx2(query, nq, database, nd, out);
#endif
  DescriptorDotsPortable(query, nq, database, nd, out);
}

}  // namespace dnd
