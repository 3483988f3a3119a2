#include <iomanip>
#include <sstream>
#include <unordered_map>

#include "extensions.hpp"
#include "vln/core/io.hpp"
#include "vln/core/log.hpp"
#include "vln/graph/nav_graph.hpp"
#include "vln/viz/pictures.hpp"

namespace vln::tools {

void draw_episodes(const DrawRequest& request, const eval::Evaluator& evaluator,
                   const eval::EvalReport& report, const std::vector<eval::AgentResult>& results,
                   const graph::NavGraphSet& graphs) {
  io::ensure_writable_dir(request.dir);
  std::unordered_map<std::string, const eval::AgentResult*> by_id;  // first entry wins, as scored
  for (const auto& r : results) by_id.emplace(r.instr_id, &r);
  const std::size_t n = std::min(report.episodes.size(), static_cast<std::size_t>(request.count));
  for (std::size_t i = 0; i < n; ++i) {
    const auto& score = report.episodes[i];
    const auto& episode = evaluator.episodes()[score.episode_index];
    std::ostringstream head;
    head << std::fixed << std::setprecision(2) << score.instr_id << " | scan " << score.scan
         << " | NE " << score.nav_error << " m | " << (score.success ? "success" : "failure")
         << (!score.success && score.oracle_success ? " (passed within 3 m)" : "") << " | TL "
         << score.trajectory_length << " m | steps " << score.steps;
    const std::vector<std::string> caption{head.str(), episode.instruction};
    viz::write_trajectory_png(request.dir + "/" + score.instr_id + ".png",
                              graphs.scan(episode.scan), episode,
                              by_id.at(score.instr_id)->trajectory, caption);
  }
  VLN_INFO("drew " << n << " episodes into " << request.dir);
}

}  // namespace vln::tools
