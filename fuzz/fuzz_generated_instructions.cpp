// Generated-instructions files (a speaker's output): parse, check against a small split, write
// back, parse again.
#include "fuzz_common.hpp"
#include "vln/data/generated_instructions.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  vln::fuzz::expect_data_error_at_most([&] {
    auto generated = vln::data::parse_generated_instructions(vln::fuzz::as_text(data, size),
                                                             "fuzz_generated.json");
    auto again = vln::data::parse_generated_instructions(
        vln::data::write_generated_instructions(generated), "written back");
    if (again.size() != generated.size()) std::abort();
    // Paths 1 (3 instructions), 2 (1) and 3 (an augmentation path, none).
    const std::vector<vln::data::SplitPath> paths = {{1, 3}, {2, 1}, {3, 0}};
    auto hypotheses = vln::data::hypotheses_per_path(generated, paths, "fuzz", "split");
    if (hypotheses.size() != paths.size()) std::abort();
  });
  return 0;
}
