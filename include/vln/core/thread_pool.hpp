// Minimal parallel-for. Exceptions thrown by a task are captured and the first is rethrown on
// the calling thread after all workers finished (no exception escapes a worker thread).
#pragma once

#include <cstddef>
#include <functional>

namespace vln {

/// Number of worker threads to use by default: VLN_NUM_THREADS or hardware concurrency.
int default_num_threads();

/// Calls fn(i) for i in [0, n) on up to `threads` threads (dynamic scheduling, chunk 1).
void parallel_for(std::size_t n, int threads, const std::function<void(std::size_t)>& fn);

}  // namespace vln
