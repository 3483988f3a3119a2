// vln_import's command line as a function: the executable's main, and tests that import into an
// agent they register through the very same code.
#pragma once

namespace vln::tools {

/// Runs vln_import with these arguments; returns its exit code (0 imported, 2 bad input, 1
/// internal error).
int run_vln_import(int argc, char** argv);

}  // namespace vln::tools
