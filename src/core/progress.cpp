#include "vln/core/progress.hpp"

#include <unistd.h>

#include <cmath>
#include <cstdio>

namespace vln {

ProgressBar::ProgressBar(std::string label, std::int64_t total, std::string unit, bool enabled)
    : label_(std::move(label)),
      unit_(std::move(unit)),
      total_(total),
      enabled_(enabled),
      tty_(isatty(fileno(stderr)) != 0),
      start_(std::chrono::steady_clock::now()),
      last_draw_(start_) {}

ProgressBar::~ProgressBar() { finish(); }

void ProgressBar::tick(std::int64_t n, const std::string& status) { set(done_ + n, status); }

void ProgressBar::set(std::int64_t done, const std::string& status) {
  done_ = done;
  if (!status.empty()) status_ = status;
  if (!enabled_) return;
  auto now = std::chrono::steady_clock::now();
  double since = std::chrono::duration<double>(now - last_draw_).count();
  bool complete = total_ > 0 && done_ >= total_;
  if ((tty_ && since >= 0.1) || (!tty_ && since >= plain_interval_s_) || complete) {
    last_draw_ = now;
    draw(false);
  }
}

void ProgressBar::start_at(std::int64_t done) {
  done_ = start_done_ = done;
  start_ = last_draw_ = std::chrono::steady_clock::now();
}

void ProgressBar::finish() {
  if (finished_) return;
  finished_ = true;
  if (enabled_) draw(true);
}

std::string ProgressBar::format_duration(double seconds) {
  if (!std::isfinite(seconds) || seconds < 0) return "?";
  auto s = static_cast<long long>(seconds + 0.5);
  char buf[32];
  if (s >= 3600)
    std::snprintf(buf, sizeof buf, "%lld:%02lld:%02lld", s / 3600, (s / 60) % 60, s % 60);
  else
    std::snprintf(buf, sizeof buf, "%lld:%02lld", s / 60, s % 60);
  return buf;
}

void ProgressBar::draw(bool final_line) {
  double elapsed =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  double rate = elapsed > 0 ? static_cast<double>(done_ - start_done_) / elapsed : 0.0;
  std::string line = label_ + " ";
  if (total_ > 0) {
    const int width = 24;
    double frac = std::min(1.0, static_cast<double>(done_) / static_cast<double>(total_));
    int filled = static_cast<int>(frac * width);
    line += "[" + std::string(filled, '#') + std::string(width - filled, '.') + "] ";
    line += std::to_string(done_) + "/" + std::to_string(total_);
  } else {
    line += std::to_string(done_);
  }
  char buf[96];
  std::snprintf(buf, sizeof buf, " %s %.2f %s/s", unit_.c_str(), rate, unit_.c_str());
  line += buf;
  if (final_line) {
    line += " in " + format_duration(elapsed);
  } else if (total_ > 0 && rate > 0) {
    line += " ETA " + format_duration(static_cast<double>(total_ - done_) / rate);
  }
  if (!status_.empty()) line += " | " + status_;
  if (tty_) {
    std::fprintf(stderr, "\r\033[K%s%s", line.c_str(), final_line ? "\n" : "");
  } else {
    std::fprintf(stderr, "%s\n", line.c_str());
  }
  std::fflush(stderr);
}

}  // namespace vln
