#include "process.hpp"

#include <fcntl.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

#include "vln/core/error.hpp"

namespace vln::study {
namespace {

int exit_code(int status) {
  if (WIFEXITED(status)) return WEXITSTATUS(status);
  if (WIFSIGNALED(status)) return 128 + WTERMSIG(status);
  return 1;
}

// In the child, before exec: only async-signal-safe calls.
[[noreturn]] void exec_child(const std::vector<char*>& args, const char* out_path, bool truncate,
                             const char* log_path, pid_t parent) {
  ::prctl(PR_SET_PDEATHSIG, SIGTERM);
  if (::getppid() != parent) ::_exit(143);  // the parent died before prctl
  if (log_path) {
    const int log = ::open(log_path, O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
    if (log < 0) ::_exit(126);
    ::dup2(log, STDERR_FILENO);
    if (!out_path) ::dup2(log, STDOUT_FILENO);
  }
  if (out_path) {
    const int out =
        ::open(out_path, O_WRONLY | O_CREAT | O_CLOEXEC | (truncate ? O_TRUNC : O_APPEND), 0644);
    if (out < 0) ::_exit(126);
    ::dup2(out, STDOUT_FILENO);
  }
  ::execv(args[0], args.data());
  ::_exit(127);
}

pid_t start(const std::vector<std::string>& argv, const std::string& out_path, bool truncate,
            const std::string& log) {
  VLN_CHECK(!argv.empty(), "no command");
  std::vector<char*> args;
  for (const auto& a : argv) args.push_back(const_cast<char*>(a.c_str()));
  args.push_back(nullptr);
  if (::access(argv[0].c_str(), X_OK) != 0)
    throw DataError(argv[0], "", "",
                    std::string("cannot run it: ") + std::strerror(errno) +
                        " (vln_study runs the tools installed beside it)");
  const pid_t parent = ::getpid();
  const pid_t pid = ::fork();
  if (pid < 0) throw DataError(argv[0], "", "", std::string("fork: ") + std::strerror(errno));
  if (pid == 0)
    exec_child(args, out_path.empty() ? nullptr : out_path.c_str(), truncate,
               log.empty() ? nullptr : log.c_str(), parent);
  return pid;
}

}  // namespace

pid_t start_process(const std::vector<std::string>& argv, const std::string& log) {
  return start(argv, "", false, log);
}

pid_t start_process(const std::vector<std::string>& argv, const std::string& stdout_path,
                    const std::string& log) {
  return start(argv, stdout_path, true, log);
}

int wait_process(pid_t pid) {
  int status = 0;
  while (::waitpid(pid, &status, 0) < 0)
    if (errno != EINTR) return 1;
  return exit_code(status);
}

std::optional<std::pair<pid_t, int>> ended_child() {
  int status = 0;
  const pid_t pid = ::waitpid(-1, &status, WNOHANG);
  if (pid <= 0) return std::nullopt;
  return std::make_pair(pid, exit_code(status));
}

std::string shell_line(const std::vector<std::string>& argv) {
  std::string out;
  for (const auto& a : argv) {
    if (!out.empty()) out += ' ';
    const bool plain = !a.empty() && a.find_first_not_of(
                                         "abcdefghijklmnopqrstuvwxyz"
                                         "ABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789"
                                         "_-./=:,+@%") == std::string::npos;
    if (plain) {
      out += a;
      continue;
    }
    out += '\'';
    for (char c : a) out += c == '\'' ? std::string("'\\''") : std::string(1, c);
    out += '\'';
  }
  return out;
}

}  // namespace vln::study
