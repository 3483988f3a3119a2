#include "eval_cli.hpp"

int main(int argc, char** argv) { return vln::tools::run_vln_eval(argc, argv); }
