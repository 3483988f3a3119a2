#include "launcher.hpp"

#include <arpa/inet.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <iostream>
#include <string>
#include <vector>

#include "vln/core/error.hpp"

namespace vln::tools {
namespace {

volatile sig_atomic_t g_forward_signal = 0;

extern "C" void remember_signal(int signal) {
  g_forward_signal = signal;
}

// A port on 127.0.0.1 that is free now (bound to port 0, read back, released).
int free_loopback_port() {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  VLN_CHECK(fd >= 0, "socket: " << std::strerror(errno));
  sockaddr_in address{};
  address.sin_family = AF_INET;
  address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  socklen_t length = sizeof(address);
  const bool ok = ::bind(fd, reinterpret_cast<sockaddr*>(&address), sizeof(address)) == 0 &&
                  ::getsockname(fd, reinterpret_cast<sockaddr*>(&address), &length) == 0;
  ::close(fd);
  VLN_CHECK(ok, "no free port on 127.0.0.1: " << std::strerror(errno));
  return ntohs(address.sin_port);
}

// argv without --nproc N / --nproc=N.
std::vector<std::string> rank_arguments(int argc, char** argv) {
  std::vector<std::string> out;
  for (int i = 0; i < argc; ++i) {
    const std::string arg = argv[i];
    if (arg == "--nproc") {
      ++i;
      continue;
    }
    if (arg.rfind("--nproc=", 0) == 0) continue;
    out.push_back(arg);
  }
  return out;
}

pid_t start_rank(int rank, int ranks, int port, int timeout_seconds,
                 const std::vector<std::string>& arguments) {
  const pid_t pid = ::fork();
  VLN_CHECK(pid >= 0, "fork: " << std::strerror(errno));
  if (pid != 0) return pid;
  ::setenv("RANK", std::to_string(rank).c_str(), 1);
  ::setenv("LOCAL_RANK", std::to_string(rank).c_str(), 1);
  ::setenv("WORLD_SIZE", std::to_string(ranks).c_str(), 1);
  ::setenv("MASTER_ADDR", "127.0.0.1", 1);
  ::setenv("MASTER_PORT", std::to_string(port).c_str(), 1);
  if (timeout_seconds > 0) ::setenv("VLN_DIST_TIMEOUT", std::to_string(timeout_seconds).c_str(), 1);
  std::vector<char*> args;
  for (const auto& a : arguments) args.push_back(const_cast<char*>(a.c_str()));
  args.push_back(nullptr);
  ::execv("/proc/self/exe", args.data());
  std::cerr << "vln_train: rank " << rank << ": exec failed: " << std::strerror(errno) << "\n";
  ::_exit(127);
}

int exit_code_of(int status) {
  if (WIFEXITED(status)) return WEXITSTATUS(status);
  if (WIFSIGNALED(status)) return 128 + WTERMSIG(status);
  return 1;
}

}  // namespace

int launch_ranks(int ranks, int timeout_seconds, int argc, char** argv) {
  struct sigaction action {};
  action.sa_handler = remember_signal;
  sigemptyset(&action.sa_mask);
  sigaction(SIGINT, &action, nullptr);
  sigaction(SIGTERM, &action, nullptr);
  const int port = free_loopback_port();
  const auto arguments = rank_arguments(argc, argv);
  std::vector<pid_t> pids;
  for (int rank = 0; rank < ranks; ++rank)
    pids.push_back(start_rank(rank, ranks, port, timeout_seconds, arguments));
  int result = 0;
  for (std::size_t running = pids.size(); running > 0;) {
    int status = 0;
    const pid_t pid = ::waitpid(-1, &status, 0);
    if (pid < 0 && errno == EINTR) {
      // SIGTERM is forwarded (the ranks then stop after the same iteration). A terminal's
      // Ctrl-C already reached every rank (one process group); a second SIGINT would end them
      // before they checkpoint.
      if (g_forward_signal == SIGTERM)
        for (pid_t p : pids) ::kill(p, SIGTERM);
      continue;
    }
    if (pid < 0) break;
    --running;
    const int code = exit_code_of(status);
    if (code != 0 && result == 0) {
      result = code;
      for (std::size_t r = 0; r < pids.size(); ++r)
        if (pids[r] == pid) std::cerr << "vln_train: rank " << r << " exited with " << code << "\n";
    }
  }
  return result;
}

}  // namespace vln::tools
