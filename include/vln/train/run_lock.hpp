// An exclusive lock on a run directory (flock on <run>/.lock, holding the owner's pid), so two
// trainers cannot write into the same run. Held for the lifetime of the object; the kernel
// releases it when the process ends, however it ends.
#pragma once

#include <string>

namespace vln::train {

class RunLock {
 public:
  /// Takes the lock or throws vln::DataError(run_dir, "", "--out", "run dir is in use by pid N
  /// ..."). The lock is per open file description: a second RunLock on the same directory, even
  /// in the same process, is refused.
  explicit RunLock(const std::string& run_dir);
  ~RunLock();
  RunLock(const RunLock&) = delete;
  RunLock& operator=(const RunLock&) = delete;

 private:
  int fd_ = -1;
};

}  // namespace vln::train
