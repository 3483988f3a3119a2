// Child processes of vln_study: each started with its output in a file and tied to this process
// (it gets SIGTERM when vln_study dies, so a killed study leaves no orphan training: vln_train
// checkpoints on SIGTERM and the next `vln_study run` resumes it).
#pragma once

#include <sys/types.h>

#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "vln/study/study.hpp"

namespace vln::study {

/// Starts argv (argv[0] a path) with stdout and stderr appended to `log` ("" = inherited).
/// Cannot fork or exec -> DataError naming argv[0].
pid_t start_process(const std::vector<std::string>& argv, const std::string& log);

/// The same with stdout into `stdout_path` (truncated) and stderr appended to `log`.
pid_t start_process(const std::vector<std::string>& argv, const std::string& stdout_path,
                    const std::string& log);

/// Waits for `pid`; its exit code, or 128 + the signal that ended it.
int wait_process(pid_t pid);

/// A child that has ended, without waiting: its pid and exit code (as wait_process).
std::optional<std::pair<pid_t, int>> ended_child();

}  // namespace vln::study
