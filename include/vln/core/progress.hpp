// Progress bar for long work: "label [#####.....] 12/90 3.1 it/s ETA 0:25 | loss 0.81".
// Draws in place on a terminal (stderr); on a pipe/file it prints a plain line at most every
// `plain_interval_s` seconds so CI logs stay short. Not thread-safe: tick from one thread.
#pragma once

#include <chrono>
#include <cstdint>
#include <string>

namespace vln {

class ProgressBar {
 public:
  /// total: number of units of work (0 = unknown); unit: e.g. "scans", "it".
  ProgressBar(std::string label, std::int64_t total, std::string unit = "it",
              bool enabled = true);
  ~ProgressBar();
  ProgressBar(const ProgressBar&) = delete;
  ProgressBar& operator=(const ProgressBar&) = delete;

  /// Advance by `n` units; `status` is shown after the bar (e.g. "loss 0.81").
  void tick(std::int64_t n = 1, const std::string& status = "");
  /// Set an absolute position (e.g. when resuming at iteration k).
  void set(std::int64_t done, const std::string& status = "");
  /// Resume at `done` units without counting them in the rate (e.g. --resume at iter k).
  void start_at(std::int64_t done);
  /// Print the final line (also done by the destructor).
  void finish();

  std::int64_t done() const { return done_; }
  /// Formats seconds as H:MM:SS or M:SS.
  static std::string format_duration(double seconds);

 private:
  void draw(bool final_line);

  std::string label_, unit_, status_;
  std::int64_t total_, done_ = 0, start_done_ = 0;
  bool enabled_, tty_, finished_ = false;
  std::chrono::steady_clock::time_point start_, last_draw_;
  double plain_interval_s_ = 10.0;
};

}  // namespace vln
