// Process memory set-up for short-lived tools.
#pragma once

#include <cstddef>

namespace vln::memory {

/// Grows the malloc heap by `reserve_bytes` now and asks the kernel to back it with transparent
/// huge pages (madvise MADV_HUGEPAGE), with one arena for every thread, so a process that
/// allocates a few MB touches a handful of 2 MiB pages instead of thousands of 4 KiB ones. On
/// this project's VMs a first touch of a 4 KiB page costs 10-30 us (measured: 2,048 pages in
/// 22-60 ms; 16 MiB of huge pages in about 1 ms). A no-op returning false outside glibc/Linux or
/// when the kernel refuses (THP "never"); true when the heap region was advised.
bool prefer_huge_pages(std::size_t reserve_bytes);

}  // namespace vln::memory
