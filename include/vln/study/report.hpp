// A study's report from whatever its directory holds (`vln_study report DIR`): per decoding,
// checkpoint, split and metric every arm's mean over seeds with a 95 % bootstrap interval
// (seeds, then houses, then episodes), each comparison's paired with-minus-without difference
// with its interval and a sign-flip p-value over seeds; the per-seed values as dots, training
// curves with and without overlaid, the same episodes drawn side by side, the plan and protocol
// verbatim, the commit, the world's fingerprint and the CPU. Cells not done yet are listed.
#pragma once

#include <cstdint>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "vln/eval/statistics.hpp"
#include "vln/study/study.hpp"

namespace vln::study {

/// One arm's decodes of one split with one decoding and checkpoint, over its seeds.
struct ArmSplit {
  std::vector<std::int64_t> seeds;             ///< those with an output, in the plan's order
  bool instructions = false;                   ///< a speaker's: BLEU per seed instead of episodes
  std::vector<double> bleu;                    ///< per seed (instructions)
  std::vector<std::string> instr_ids, houses;  ///< the episodes, in the first output's order
  /// metric key -> runs[seed index][episode]
  std::map<std::string, std::vector<std::vector<double>>> values;
};

/// The per-episode metrics a study reports (key, header, rate?): sr, spl, ne, osr, ndtw.
struct EpisodeMetric {
  std::string key, header;
  bool percent;
};
const std::vector<EpisodeMetric>& episode_metrics();

/// The decodes found for (arm, decoding index, checkpoint, split); empty seeds when none.
ArmSplit load_arm_split(const Study& study, const std::string& arm, std::size_t decoding,
                        const std::string& checkpoint, const std::string& split);

/// One arm's (or one comparison's difference's) number for a split and metric.
struct Cellwise {
  eval::Estimate estimate;
  std::vector<double> per_seed;  ///< each seed's mean (or BLEU; or difference)
  double p_value = -1;           ///< comparisons: sign-flip p over seeds; -1 otherwise
};

/// The estimate of an arm (episodes: bootstrap; BLEU: mean and t interval over seeds).
Cellwise arm_estimate(const ArmSplit& data, const std::string& metric,
                      const eval::BootstrapOptions& options);
/// with - without on the seeds both have, paired by seed (and by episode).
Cellwise difference_estimate(const ArmSplit& without, const ArmSplit& with,
                             const std::string& metric, const eval::BootstrapOptions& options);

struct ReportOptions {
  eval::BootstrapOptions bootstrap;
  int episodes_drawn = 3;  ///< per comparison, side by side
};

/// Writes <study>/report/ (index.html, self-contained; tables.md; summary.json; the pictures as
/// PNG beside them) and returns the path of index.html.
std::string write_report(const Study& study, const ReportOptions& options = {});

}  // namespace vln::study
