// vln_eval's command line as a function, so other front ends (and tests) can call it.
#pragma once

namespace vln::tools {

/// Runs vln_eval with the given arguments. Returns the process exit code: 0 on success (and
/// for --help), 2 for usage errors and bad data (the message is printed to stderr), 1 for an
/// internal error.
int run_vln_eval(int argc, char** argv);

}  // namespace vln::tools
