// Recipes: the input is a recipe file, optionally followed by a line "--set" and one
// "section.key=value" override per line (what `vln_train --recipe F --set ...` reads).
#include <vector>

#include "fuzz_common.hpp"
#include "vln/recipe/recipe.hpp"

namespace {
constexpr const char kSetMarker[] = "\n--set\n";

std::vector<std::string> split_lines(const std::string& text) {
  std::vector<std::string> lines;
  std::size_t start = 0;
  while (start <= text.size()) {
    std::size_t end = text.find('\n', start);
    if (end == std::string::npos) end = text.size();
    if (end > start) lines.push_back(text.substr(start, end - start));
    start = end + 1;
  }
  return lines;
}
}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const vln::fuzz::ScratchFile file("recipe.json");
  const std::string input = vln::fuzz::as_text(data, size);
  const std::size_t marker = input.find(kSetMarker);
  const std::string recipe = input.substr(0, marker);
  std::vector<std::string> overrides;
  if (marker != std::string::npos)
    overrides = split_lines(input.substr(marker + sizeof(kSetMarker) - 1));
  const auto& path = file.write(recipe);
  vln::fuzz::expect_data_error_at_most([&] { (void)vln::recipe::load_recipe(path, overrides); });
  return 0;
}
