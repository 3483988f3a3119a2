// vln_import: convert a reference code base's trained weights (Seq2Seq, Speaker-Follower's
// follower and speaker, EnvDrop's listener and speaker; files written by torch.save) into a vln run
// that vln_eval --run decodes. See docs/import.md. Exit codes: 0 ok, 2 usage/data error, 1 internal
// error.
#include "import_cli.hpp"

int main(int argc, char** argv) {
  return vln::tools::run_vln_import(argc, argv);
}
