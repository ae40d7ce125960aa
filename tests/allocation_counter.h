// Counts heap allocations for the allocation tests. A test executable that
// compiles tests/allocation_counter.cc has operator new replaced by a
// counting one; HeapAllocations() is this thread's count so far.
#ifndef SPIKEFLY_TESTS_ALLOCATION_COUNTER_H_
#define SPIKEFLY_TESTS_ALLOCATION_COUNTER_H_

namespace spikefly {

// Allocations by this thread so far (operator new, plus CountAllocation calls).
long HeapAllocations();
// Counts one allocation made through another hook (e.g. Bullet's allocator).
void CountAllocation();

}  // namespace spikefly

#endif  // SPIKEFLY_TESTS_ALLOCATION_COUNTER_H_
