// Inner loops shared by the stepped and the event-driven window code
// (internal to snn/).
#ifndef SPIKEFLY_SNN_KERNELS_H_
#define SPIKEFLY_SNN_KERNELS_H_

#include "snn/network.h"

// The inner loops are compiled for AVX-512, AVX2 and the baseline and picked
// at load time; element-wise arithmetic only (no reductions, no FMA
// contraction in ISO C++ mode), so every variant gives bit-identical results.
// SPIKEFLY_NO_TARGET_CLONES (CMake SPIKEFLY_TARGET_CLONES=OFF, as for
// ThreadSanitizer and the fuzz build): one variant only.
#if defined(SPIKEFLY_NO_TARGET_CLONES)
#define SPIKEFLY_CLONES
#else
#define SPIKEFLY_CLONES [[gnu::target_clones("avx512f", "avx2", "default")]]
#endif

namespace spikefly::snn::detail {

// add = sum of the m columns cols[0..m) of length n (m >= 0; add = 0 if m = 0).
void SumColumns(Scalar* __restrict add, const Scalar* const* cols, int m, int n);

}  // namespace spikefly::snn::detail

#endif  // SPIKEFLY_SNN_KERNELS_H_
