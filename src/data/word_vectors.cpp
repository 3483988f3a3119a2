#include "vln/data/word_vectors.hpp"

#include <charconv>
#include <cmath>
#include <fstream>
#include <string_view>
#include <unordered_map>

#include "vln/core/error.hpp"

namespace vln::data {

namespace {

// The values after the word, parsed as floats; throws naming the line.
std::vector<float> parse_values(std::string_view rest, const std::string& path,
                                std::size_t line_number) {
  std::vector<float> out;
  while (!rest.empty()) {
    const auto space = rest.find(' ');
    const auto token = rest.substr(0, space);
    float value = 0;
    const auto [end, error] = std::from_chars(token.data(), token.data() + token.size(), value);
    if (error != std::errc() || end != token.data() + token.size() || !std::isfinite(value))
      throw DataError(path, "line " + std::to_string(line_number), "value " +
                          std::to_string(out.size() + 1),
                      "expected a finite number, got \"" + std::string(token) + "\"");
    out.push_back(value);
    if (space == std::string_view::npos) break;
    rest.remove_prefix(space + 1);
  }
  return out;
}

}  // namespace

WordVectors read_word_vectors(const std::string& path, const WordTokenizer& vocabulary) {
  std::ifstream in(path);
  if (!in) throw DataError(path, "", "model.word_vectors", "cannot open the word-vector file");
  std::unordered_map<std::string, int> ids;
  for (int id = 0; id < vocabulary.vocab_size(); ++id)
    ids.emplace(vocabulary.vocab()[static_cast<std::size_t>(id)], id);
  WordVectors out;
  out.found.assign(static_cast<std::size_t>(vocabulary.vocab_size()), false);
  std::string line;
  std::size_t line_number = 0;
  while (std::getline(in, line)) {
    ++line_number;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.empty()) continue;
    const auto space = line.find(' ');
    const std::string_view rest =
        space == std::string::npos ? std::string_view() : std::string_view(line).substr(space + 1);
    if (out.dim == 0) {  // the first line fixes d
      out.dim = static_cast<int>(parse_values(rest, path, line_number).size());
      if (out.dim == 0)
        throw DataError(path, "line 1", "values", "expected a word followed by its values");
      out.values.assign(out.found.size() * static_cast<std::size_t>(out.dim), 0.0f);
    }
    auto it = ids.find(line.substr(0, space));
    if (it == ids.end() || out.found[static_cast<std::size_t>(it->second)]) continue;
    const auto values = parse_values(rest, path, line_number);
    if (static_cast<int>(values.size()) != out.dim)
      throw DataError(path, "line " + std::to_string(line_number), "values",
                      "expected " + std::to_string(out.dim) + " values (as on line 1), got " +
                          std::to_string(values.size()));
    std::copy(values.begin(), values.end(),
              out.values.begin() + static_cast<std::ptrdiff_t>(it->second) * out.dim);
    out.found[static_cast<std::size_t>(it->second)] = true;
    ++out.found_count;
  }
  if (out.dim == 0) throw DataError(path, "", "model.word_vectors", "the file has no vectors");
  if (out.found_count == 0)
    throw DataError(path, "", "model.word_vectors",
                    "none of the vocabulary's words is in the file (is it a GloVe text file?)");
  return out;
}

}  // namespace vln::data
