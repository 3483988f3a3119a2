// Feature TSV (scanId, viewpointId, image_w, image_h, vfov, base64 float32[36][D]): parse, and
// write back what was accepted.
#include "fuzz_common.hpp"
#include "vln/data/features.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  vln::fuzz::expect_data_error_at_most([&] {
    auto store = vln::data::FeatureStore::parse_tsv(vln::fuzz::as_text(data, size), "fuzz.tsv");
    auto again = vln::data::FeatureStore::parse_tsv(store.to_tsv(), "written back");
    if (again.size() != store.size() || again.dim() != store.dim()) std::abort();
  });
  vln::fuzz::expect_data_error_at_most(
      [&] { (void)vln::data::base64_decode(vln::fuzz::as_text(data, size)); });
  return 0;
}
