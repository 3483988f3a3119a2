// vln_train's command line as a function: the executable's main, and tests that drive the very
// same code in-process (an agent a test registers is then trained by vln_train's own path).
#pragma once

namespace vln::tools {

/// Runs vln_train with these arguments; returns its exit code (main.cpp's footer lists them).
/// SIGINT / SIGTERM stop training while it runs; the previous handlers are restored on return.
int run_vln_train(int argc, char** argv);

}  // namespace vln::tools
