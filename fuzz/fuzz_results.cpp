// Results files (the agent's trajectories): parse, write back, parse again.
#include "fuzz_common.hpp"
#include "vln/eval/results.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  vln::fuzz::expect_data_error_at_most([&] {
    auto results = vln::eval::parse_results(vln::fuzz::as_text(data, size), "fuzz_results.json");
    auto again = vln::eval::parse_results(vln::eval::write_results(results), "written back");
    if (again.size() != results.size()) std::abort();
  });
  return 0;
}
