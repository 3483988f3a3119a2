#include "vln/core/memory.hpp"

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>

#if defined(__linux__) && defined(__GLIBC__)
#include <malloc.h>
#include <sys/mman.h>
#include <unistd.h>
#endif

namespace vln::memory {

bool prefer_huge_pages(std::size_t reserve_bytes) {
#if defined(__linux__) && defined(__GLIBC__) && defined(MADV_HUGEPAGE)
  constexpr std::uintptr_t kHuge = std::uintptr_t{2} << 20;
  // One arena: a second thread's arena would be a separate mapping the advice does not cover.
  mallopt(M_ARENA_MAX, 1);
  // Blocks up to the reserve come from the heap (not their own mmap) and the heap neither grows
  // nor shrinks in small steps, so the advised range stays the one that is used.
  const int reserve = static_cast<int>(reserve_bytes);
  mallopt(M_MMAP_THRESHOLD, reserve);
  mallopt(M_TOP_PAD, reserve);
  mallopt(M_TRIM_THRESHOLD, 2 * reserve);
  // Grows the heap unless free memory served it (volatile: the compiler may not elide the pair).
  void* volatile block = std::malloc(reserve_bytes / 2);
  std::free(block);
  // Advise every [heap] mapping (pages already touched stay as they are; untouched aligned
  // 2 MiB stretches fault in whole).
  bool advised = false;
  if (std::FILE* maps = std::fopen("/proc/self/maps", "r")) {
    char line[512];
    while (std::fgets(line, sizeof line, maps)) {
      unsigned long lo = 0, hi = 0;
      if (!std::strstr(line, "[heap]") || std::sscanf(line, "%lx-%lx", &lo, &hi) != 2) continue;
      const auto begin = (std::uintptr_t{lo} + kHuge - 1) & ~(kHuge - 1);
      const auto end = std::uintptr_t{hi} & ~(kHuge - 1);
      if (end > begin)
        advised |= madvise(reinterpret_cast<void*>(begin), end - begin, MADV_HUGEPAGE) == 0;
    }
    std::fclose(maps);
  }
  return advised;
#else
  (void)reserve_bytes;
  return false;
#endif
}

}  // namespace vln::memory
