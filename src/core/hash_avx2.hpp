// The AVX2 build of the XXH3 functions hash.cpp uses (hash_avx2.cpp), for x86-64 only.
#pragma once

#include <cstddef>
#include <cstdint>

#if defined(__x86_64__)
#define VLN_HASH_HAS_AVX2 1
#else
#define VLN_HASH_HAS_AVX2 0
#endif

namespace vln::hash::avx2 {

std::uint64_t hash(const void* data, std::size_t bytes);
/// `state`: an XXH3_state_t reset by the baseline build (the layout does not depend on it).
void update(void* state, const void* data, std::size_t bytes);

}  // namespace vln::hash::avx2
