// vln_eval_full: vln_eval's command line with --draw (OpenCV) and, in LibTorch builds, --run.
// vln_eval starts it for those; it can also be run directly.
#include "eval_cli.hpp"
#include "extensions.hpp"

int main(int argc, char** argv) {
  return vln::tools::run_vln_eval(argc, argv, vln::tools::full_eval_extensions());
}
