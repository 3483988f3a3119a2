#include "vln/eval/bleu.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <nlohmann/json.hpp>
#include <unordered_map>

#include "vln/core/error.hpp"
#include "vln/data/tokenizer.hpp"

namespace vln::eval {

namespace {

constexpr int kMaxOrder = 4;

// Tokens as small integers, so that n-grams are short integer vectors.
class Vocabulary {
 public:
  std::vector<int> encode(const Sentence& sentence) {
    std::vector<int> out;
    out.reserve(sentence.size());
    for (const std::string& token : sentence)
      out.push_back(ids_.emplace(token, static_cast<int>(ids_.size())).first->second);
    return out;
  }

 private:
  std::unordered_map<std::string, int> ids_;
};

using NgramCounts = std::map<std::vector<int>, std::int64_t>;

NgramCounts count_ngrams(const std::vector<int>& tokens, std::size_t n) {
  NgramCounts counts;
  for (std::size_t i = 0; i + n <= tokens.size(); ++i)
    ++counts[std::vector<int>(tokens.begin() + static_cast<std::ptrdiff_t>(i),
                              tokens.begin() + static_cast<std::ptrdiff_t>(i + n))];
  return counts;
}

// multi-bleu.perl: the closest reference length, ties to the shorter one.
std::int64_t closest_reference_length(const std::vector<std::vector<int>>& references,
                                      std::int64_t hypothesis_length) {
  std::int64_t best = -1;
  for (const auto& reference : references) {
    const auto length = static_cast<std::int64_t>(reference.size());
    const auto diff = std::llabs(length - hypothesis_length);
    const auto best_diff = std::llabs(best - hypothesis_length);
    if (best < 0 || diff < best_diff || (diff == best_diff && length < best)) best = length;
  }
  return best;
}

// Adds one sentence's clipped matches and n-gram counts for n = 1..4.
void add_sentence(const std::vector<std::vector<int>>& references,
                  const std::vector<int>& hypothesis, BleuScore& score) {
  for (std::size_t n = 1; n <= kMaxOrder; ++n) {
    const NgramCounts hyp = count_ngrams(hypothesis, n);
    NgramCounts most;  // per hypothesis n-gram, its largest count in one reference
    for (const auto& reference : references)
      for (const auto& [ngram, count] : count_ngrams(reference, n))
        if (hyp.count(ngram)) most[ngram] = std::max(most[ngram], count);
    for (const auto& [ngram, count] : hyp) {
      const auto it = most.find(ngram);
      score.matches[n - 1] += it == most.end() ? 0 : std::min(count, it->second);
      score.ngrams[n - 1] += count;
    }
  }
  score.hypothesis_length += static_cast<std::int64_t>(hypothesis.size());
  score.reference_length +=
      closest_reference_length(references, static_cast<std::int64_t>(hypothesis.size()));
}

void finish(BleuScore& score) {
  double log_sum = 0;
  bool any_zero = false;
  for (int n = 0; n < kMaxOrder; ++n) {
    const std::size_t k = static_cast<std::size_t>(n);
    score.precisions[k] = score.ngrams[k] > 0 ? static_cast<double>(score.matches[k]) /
                                                    static_cast<double>(score.ngrams[k])
                                              : 0.0;
    if (score.precisions[k] == 0)
      any_zero = true;
    else
      log_sum += std::log(score.precisions[k]);
  }
  const double c = static_cast<double>(score.hypothesis_length);
  const double r = static_cast<double>(score.reference_length);
  score.brevity_penalty = c >= r ? 1.0 : c == 0 ? 0.0 : std::exp(1.0 - r / c);
  score.unpenalized_bleu = any_zero ? 0.0 : std::exp(log_sum / kMaxOrder);
  score.bleu = score.brevity_penalty * score.unpenalized_bleu;
}

}  // namespace

BleuScore corpus_bleu(const std::vector<std::vector<Sentence>>& references,
                      const std::vector<Sentence>& hypotheses) {
  VLN_CHECK(references.size() == hypotheses.size(),
            references.size() << " reference sets for " << hypotheses.size() << " hypotheses");
  Vocabulary vocabulary;
  BleuScore score;
  for (std::size_t i = 0; i < hypotheses.size(); ++i) {
    VLN_CHECK(!references[i].empty(), "hypothesis " << i << " has no reference");
    std::vector<std::vector<int>> refs;
    refs.reserve(references[i].size());
    for (const Sentence& reference : references[i]) refs.push_back(vocabulary.encode(reference));
    add_sentence(refs, vocabulary.encode(hypotheses[i]), score);
  }
  finish(score);
  return score;
}

InstructionScore score_instructions(const std::vector<data::Episode>& split,
                                    const data::GeneratedInstructions& generated,
                                    const std::string& source, const std::string& split_name,
                                    int references_per_path) {
  VLN_CHECK(references_per_path >= 1, "references_per_path " << references_per_path);
  const std::vector<data::SplitPath> paths = data::split_paths(split);
  std::vector<Sentence> hypotheses =
      data::hypotheses_per_path(generated, paths, source, split_name);
  // The first references_per_path instructions of each path (by instruction index).
  std::unordered_map<std::int64_t, std::size_t> slot;
  for (std::size_t i = 0; i < paths.size(); ++i) slot.emplace(paths[i].path_id, i);
  std::vector<std::vector<Sentence>> references(paths.size());
  for (const data::Episode& e : split)
    if (e.instruction_index < references_per_path)
      references[slot.at(e.path_id)].push_back(data::split_sentence(e.instruction));

  InstructionScore out;
  out.references_per_path = references_per_path;
  std::vector<std::vector<Sentence>> scored_references;
  std::vector<Sentence> scored_hypotheses;
  for (std::size_t i = 0; i < paths.size(); ++i) {
    if (references[i].size() < static_cast<std::size_t>(references_per_path)) {
      ++out.paths_skipped;
      out.skipped_path_ids.push_back(paths[i].path_id);
      continue;
    }
    scored_references.push_back(std::move(references[i]));
    scored_hypotheses.push_back(std::move(hypotheses[i]));
  }
  out.paths_scored = scored_hypotheses.size();
  out.bleu = corpus_bleu(scored_references, scored_hypotheses);
  return out;
}

std::string format_instruction_table(const InstructionScore& score) {
  const BleuScore& b = score.bleu;
  char line[160];
  std::string out;
  auto row = [&](const char* name, double value, const char* what) {
    std::snprintf(line, sizeof(line), "  %-16s %8.2f  %s\n", name, value, what);
    out += line;
  };
  out = std::to_string(score.paths_scored) + " paths scored, " +
        std::to_string(score.paths_skipped) + " skipped (fewer than " +
        std::to_string(score.references_per_path) + " reference instructions)\n";
  row("bleu", 100 * b.bleu, "corpus BLEU-4 x100 (multi-bleu.perl)");
  row("unpenalized_bleu", 100 * b.unpenalized_bleu, "without the brevity penalty, x100");
  std::snprintf(line, sizeof(line), "  %-16s %8.2f / %.2f / %.2f / %.2f  n-gram precisions x100\n",
                "precisions", 100 * b.precisions[0], 100 * b.precisions[1], 100 * b.precisions[2],
                100 * b.precisions[3]);
  out += line;
  std::snprintf(line, sizeof(line),
                "  %-16s %8.4f  hypothesis length %lld, reference length %lld\n", "brevity_penalty",
                b.brevity_penalty, static_cast<long long>(b.hypothesis_length),
                static_cast<long long>(b.reference_length));
  out += line;
  return out;
}

std::string format_instruction_json(const InstructionScore& score) {
  const BleuScore& b = score.bleu;
  nlohmann::ordered_json j;
  j["bleu"] = 100 * b.bleu;
  j["unpenalized_bleu"] = 100 * b.unpenalized_bleu;
  j["precisions"] = {100 * b.precisions[0], 100 * b.precisions[1], 100 * b.precisions[2],
                     100 * b.precisions[3]};
  j["brevity_penalty"] = b.brevity_penalty;
  j["hypothesis_length"] = b.hypothesis_length;
  j["reference_length"] = b.reference_length;
  j["paths_scored"] = score.paths_scored;
  j["paths_skipped"] = score.paths_skipped;
  j["skipped_path_ids"] = score.skipped_path_ids;
  return j.dump(2) + "\n";
}

}  // namespace vln::eval
