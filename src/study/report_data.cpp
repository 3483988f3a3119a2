// The report's numbers: the decodes a study wrote, read back, and their estimates.
#include <algorithm>
#include <map>

#include "vln/core/error.hpp"
#include "vln/core/io.hpp"
#include "vln/core/log.hpp"
#include "vln/study/report.hpp"

namespace vln::study {

using nlohmann::json;

const std::vector<EpisodeMetric>& episode_metrics() {
  static const std::vector<EpisodeMetric> metrics = {{"sr", "SR", true},
                                                     {"spl", "SPL", true},
                                                     {"ne", "NE", false},
                                                     {"osr", "OSR", true},
                                                     {"ndtw", "nDTW", true}};
  return metrics;
}

namespace {

// An episode's value of `metric` in vln_eval --json's per_episode entry.
double episode_value(const json& e, const std::string& metric) {
  if (metric == "sr") return e.at("success").get<bool>() ? 1.0 : 0.0;
  if (metric == "osr") return e.at("oracle_success").get<bool>() ? 1.0 : 0.0;
  if (metric == "ne") return e.at("nav_error").get<double>();
  return e.at(metric).get<double>();  // spl, ndtw
}

const DecodeOutput* find_output(const std::vector<DecodeOutput>& outputs,
                                const std::string& checkpoint, const std::string& split) {
  for (const auto& o : outputs)
    if (o.checkpoint == checkpoint && o.split == split) return &o;
  return nullptr;
}

// One seed's output into `out`; false (with a warning) when its episodes are not the others'.
bool add_seed(ArmSplit& out, std::int64_t seed, const json& doc, const std::string& path) {
  if (doc.contains("bleu")) {
    out.instructions = true;
    out.seeds.push_back(seed);
    out.bleu.push_back(doc.at("bleu").get<double>());
    return true;
  }
  const auto& episodes = doc.at("per_episode");
  if (out.seeds.empty()) {
    for (const auto& e : episodes) {
      out.instr_ids.push_back(e.at("instr_id").get<std::string>());
      out.houses.push_back(e.at("scan").get<std::string>());
    }
  }
  std::map<std::string, const json*> by_id;
  for (const auto& e : episodes) by_id[e.at("instr_id").get<std::string>()] = &e;
  if (by_id.size() != out.instr_ids.size()) {
    VLN_WARN(path << ": other episodes than the arm's other seeds; left out");
    return false;
  }
  for (const auto& m : episode_metrics()) {
    std::vector<double> run;
    for (const auto& id : out.instr_ids) {
      auto it = by_id.find(id);
      if (it == by_id.end()) {
        VLN_WARN(path << ": no episode " << id << "; left out");
        return false;
      }
      run.push_back(episode_value(*it->second, m.key));
    }
    out.values[m.key].push_back(std::move(run));
  }
  out.seeds.push_back(seed);
  return true;
}

Cellwise bleu_estimate(const std::vector<double>& per_seed) {
  Cellwise out;
  out.per_seed = per_seed;
  out.estimate.runs = per_seed.size();
  out.estimate.value = eval::mean(per_seed);
  out.estimate.interval = per_seed.size() >= 2
                              ? eval::t_interval(per_seed)
                              : eval::Interval{out.estimate.value, out.estimate.value};
  return out;
}

std::vector<double> run_means(const std::vector<std::vector<double>>& runs) {
  std::vector<double> out;
  for (const auto& r : runs) out.push_back(eval::mean(r));
  return out;
}

}  // namespace

ArmSplit load_arm_split(const Study& study, const std::string& arm, std::size_t decoding,
                        const std::string& checkpoint, const std::string& split) {
  ArmSplit out;
  for (const auto& cell : study.cells()) {
    if (cell.kind != CellKind::kDecode || cell.arm != arm || cell.decoding != decoding) continue;
    const auto outputs = study.decode_outputs(cell);
    const DecodeOutput* output = find_output(outputs, checkpoint, split);
    if (!output || !io::exists(output->path)) continue;
    try {
      add_seed(out, cell.seed, io::read_json(output->path), output->path);
    } catch (const json::exception& e) {
      throw DataError(output->path, "", "",
                      std::string("not a vln_eval --json report: ") + e.what());
    }
  }
  return out;
}

Cellwise arm_estimate(const ArmSplit& data, const std::string& metric,
                      const eval::BootstrapOptions& options) {
  VLN_CHECK(!data.seeds.empty(), "no seeds to estimate over");
  if (data.instructions) return bleu_estimate(data.bleu);
  const auto& runs = data.values.at(metric);
  Cellwise out;
  out.estimate = eval::bootstrap_mean({data.houses, runs}, options);
  out.per_seed = run_means(runs);
  return out;
}

Cellwise difference_estimate(const ArmSplit& without, const ArmSplit& with,
                             const std::string& metric, const eval::BootstrapOptions& options) {
  std::vector<std::size_t> a, b;  // paired seed indices
  for (std::size_t i = 0; i < without.seeds.size(); ++i) {
    auto it = std::find(with.seeds.begin(), with.seeds.end(), without.seeds[i]);
    if (it != with.seeds.end())
      a.push_back(i), b.push_back(static_cast<std::size_t>(it - with.seeds.begin()));
  }
  VLN_CHECK(!a.empty(), "no seed in common");
  Cellwise out;
  if (without.instructions || with.instructions) {
    std::vector<double> differences;
    for (std::size_t k = 0; k < a.size(); ++k)
      differences.push_back(with.bleu.at(b[k]) - without.bleu.at(a[k]));
    out = bleu_estimate(differences);
  } else {
    VLN_CHECK(without.instr_ids == with.instr_ids, "the arms decoded other episodes");
    eval::EpisodeTable ta{without.houses, {}}, tb{with.houses, {}};
    for (std::size_t k = 0; k < a.size(); ++k) {
      ta.runs.push_back(without.values.at(metric)[a[k]]);
      tb.runs.push_back(with.values.at(metric)[b[k]]);
    }
    out.estimate = eval::bootstrap_paired_difference(ta, tb, options);
    out.per_seed = eval::paired_differences(run_means(ta.runs), run_means(tb.runs));
  }
  out.p_value = eval::sign_flip_p_value(out.per_seed);
  return out;
}

}  // namespace vln::study
