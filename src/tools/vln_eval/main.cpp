// vln_eval: scoring without LibTorch or OpenCV; --run and --draw go on to vln_eval_full.
#include "eval_cli.hpp"

int main(int argc, char** argv) {
  vln::tools::EvalExtensions scoring_only;
  scoring_only.hand_on_to_full = true;
  return vln::tools::run_vln_eval(argc, argv, scoring_only);
}
