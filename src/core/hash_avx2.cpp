// XXH3_64 compiled for AVX2 (this file alone gets -mavx2; hash.cpp calls it only where the CPU
// has AVX2). It gives the same values as the baseline build, about twice as fast on the multi-GB
// feature TSV and cache. Header-only xxHash, as in hash.cpp.
#include "hash_avx2.hpp"

#if VLN_HASH_HAS_AVX2
#define XXH_INLINE_ALL
#define XXH_VECTOR XXH_AVX2
#include <xxhash.h>

namespace vln::hash::avx2 {

std::uint64_t hash(const void* data, std::size_t bytes) {
  return XXH3_64bits(data, bytes);
}

void update(void* state, const void* data, std::size_t bytes) {
  XXH3_64bits_update(static_cast<XXH3_state_t*>(state), data, bytes);
}

}  // namespace vln::hash::avx2
#endif
