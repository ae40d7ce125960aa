// Inner loops shared by the stepped and the event-driven window code
// (internal to snn/).
#ifndef SPIKEFLY_SNN_KERNELS_H_
#define SPIKEFLY_SNN_KERNELS_H_

#include "snn/network.h"

namespace spikefly::snn::detail {

// add = sum of the m columns cols[0..m) of length n (m >= 0; add = 0 if m = 0).
void SumColumns(Scalar* __restrict add, const Scalar* const* cols, int m, int n);

}  // namespace spikefly::snn::detail

#endif  // SPIKEFLY_SNN_KERNELS_H_
