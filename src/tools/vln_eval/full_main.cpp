// vln_eval_full: vln_eval's command line with --draw (OpenCV) and, in LibTorch builds, --run.
// vln_eval starts it for those; it can also be run directly.
#include "eval_cli.hpp"
#include "extensions.hpp"

int main(int argc, char** argv) {
  vln::tools::EvalExtensions full;
  full.draw = vln::tools::draw_episodes;
#ifdef VLN_HAVE_TRAIN
  full.run_dataset = vln::tools::trained_run_dataset;
  full.decode = vln::tools::decode_trained_run;
  full.describe = vln::tools::describe_trained_run;
#endif
  return vln::tools::run_vln_eval(argc, argv, full);
}
