// vln_eval: scoring without LibTorch or OpenCV; --run and --draw go on to vln_eval_full.
#include "eval_cli.hpp"
#include "vln/core/memory.hpp"

int main(int argc, char** argv) {
  // Scoring a split allocates ~10 MB of small objects (trajectories, graphs): on huge pages
  // that is a few page faults instead of ~2,000 (the bulk of a scoring process's time on a VM;
  // bench/eval_process.sh).
  vln::memory::prefer_huge_pages(std::size_t{64} << 20);
  vln::tools::EvalExtensions scoring_only;
  scoring_only.hand_on_to_full = true;
  return vln::tools::run_vln_eval(argc, argv, scoring_only);
}
