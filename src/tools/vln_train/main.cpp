// vln_train: train an agent (recipe key agent.kind), optionally with the Causal Understanding
// Module, from a recipe. See docs/recipes.md. Exit codes: 0 ok, 2 usage/data error, 1 internal
// error, 130 / 143 stopped by SIGINT / SIGTERM (after checkpointing the last finished
// iteration), 3 data-parallel training failed.
#include "train_cli.hpp"

int main(int argc, char** argv) {
  return vln::tools::run_vln_train(argc, argv);
}
