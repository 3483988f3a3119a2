// The feature cache ("<tsv>.cache", binary): read it as a file of any freshness, and look up
// every key it claims to hold.
#include "fuzz_common.hpp"
#include "vln/data/features.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const vln::fuzz::ScratchFile file("features.tsv.cache");
  const auto& path = file.write(vln::fuzz::as_text(data, size));
  vln::fuzz::expect_data_error_at_most([&] {
    auto store = vln::data::FeatureStore::read_cache(path);
    for (std::size_t row = 0; row < store.size(); ++row)
      if (store.find(store.scan(row), store.viewpoint(row)) == nullptr) std::abort();
  });
  return 0;
}
