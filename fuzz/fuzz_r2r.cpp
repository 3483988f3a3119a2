// R2R episode files (R2R_<split>.json): parse, expand into episodes, and write back (whatever
// was accepted must serialise, and the serialised text must parse again).
#include "fuzz_common.hpp"
#include "vln/data/episode.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  vln::fuzz::expect_data_error_at_most([&] {
    auto paths = vln::data::parse_r2r(vln::fuzz::as_text(data, size), "fuzz_r2r.json");
    (void)vln::data::expand_episodes(paths);
    auto again = vln::data::parse_r2r(vln::data::write_r2r(paths), "written back");
    if (again.size() != paths.size()) std::abort();
  });
  return 0;
}
