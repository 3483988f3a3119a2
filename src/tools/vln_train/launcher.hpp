// vln_train --nproc N: N ranks of data-parallel training on this machine, as torchrun starts
// them: this executable again with RANK, LOCAL_RANK, WORLD_SIZE, MASTER_ADDR=127.0.0.1 and a
// free MASTER_PORT in the environment.
#pragma once

namespace vln::tools {

/// Starts `ranks` copies of /proc/self/exe with argv less --nproc, forwards SIGTERM to them
/// (Ctrl-C reaches them from the terminal) and waits for all. Returns 0 when every rank exited 0, else the first failed rank's
/// exit code (128 + signal for a rank killed by a signal).
int launch_ranks(int ranks, int timeout_seconds, int argc, char** argv);

}  // namespace vln::tools
