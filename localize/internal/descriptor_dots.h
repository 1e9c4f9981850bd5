#pragma once
// All dot products between two sets of 128-D float descriptors (rows of row-major
// arrays): out[r * nd + c] = query[r] . database[c]. The exhaustive matcher's one
// GEMM (localize/matching.cc).
//
// The library is built for the baseline x86-64 (SSE2), where Eigen's product runs
// at ~21 GMAC/s; on a CPU with AVX2 and FMA a kernel compiled for them (chosen at
// run time) runs about twice as fast. The kernel is intrinsics only, no Eigen, so
// that no Eigen template compiled for AVX2 can be linked into code that runs on a
// CPU without it.

namespace dnd {

void DescriptorDots(const float* query, int nq, const float* database, int nd, float* out);

// The same through the portable path (Eigen), for tests and CPUs without AVX2.
void DescriptorDotsPortable(const float* query, int nq, const float* database, int nd, float* out);

// Whether DescriptorDots uses the AVX2 + FMA kernel on this CPU.
bool DescriptorDotsUsesAvx2();

}  // namespace dnd
