#include "core/progress.h"

#include <unistd.h>

#include <cstdio>
#include <exception>

#include "core/log.h"

namespace px {

Progress::Progress(std::string label, uint64_t total, std::string unit, uint64_t first)
    : label_(std::move(label)),
      unit_(std::move(unit)),
      total_(total),
      first_(first),
      done_(first),
      tty_(isatty(STDERR_FILENO)),
      quiet_(log::level() > log::Level::info),
      start_(std::chrono::steady_clock::now()),
      last_draw_(start_),
      exceptions_(std::uncaught_exceptions()) {}

Progress::~Progress() {
  if (finished_) return;
  // Unwinding from an error: no "done" line before the error's own line.
  if (std::uncaught_exceptions() > exceptions_) {
    if (tty_ && !quiet_) std::fputs("\n", stderr);
    return;
  }
  finish();
}

void Progress::update(uint64_t done, const std::string& status) {
  done_ = done;
  status_ = status;
  auto now = std::chrono::steady_clock::now();
  double since = std::chrono::duration<double>(now - last_draw_).count();
  if (since >= (tty_ ? 0.1 : 5.0)) {
    last_draw_ = now;
    draw(false);
  }
}

void Progress::finish(const std::string& status) {
  if (finished_) return;
  finished_ = true;
  if (!status.empty()) status_ = status;
  done_ = total_ ? total_ : done_;
  draw(true);
}

void Progress::note(const std::string& line) {
  if (quiet_) return;
  std::fputs((tty_ ? "\r" + line + "\033[K\n" : line + "\n").c_str(), stderr);
  if (tty_ && !finished_) draw(false);
  std::fflush(stderr);
}

static std::string hms(double s) {
  int t = int(s + 0.5);
  return t >= 3600 ? strf("%d:%02d:%02d", t / 3600, t / 60 % 60, t % 60) : strf("%d:%02d", t / 60, t % 60);
}

void Progress::draw(bool final) {
  if (quiet_) return;
  double el = std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  double rate = el > 0 && done_ > first_ ? (done_ - first_) / el : 0;
  double frac = total_ ? double(done_) / total_ : 0;
  std::string eta = (rate > 0 && total_ > done_) ? hms((total_ - done_) / rate) : hms(0);
  std::string line;
  if (tty_) {
    const int w = 24;
    int fill = int(frac * w);
    line = "\r" + label_ + " [" + std::string(fill, '#') + std::string(w - fill, '.') + "] ";
  } else {
    line = label_ + " ";
  }
  line += strf("%llu/%llu %.1f %s/s elapsed %s eta %s", (unsigned long long)done_, (unsigned long long)total_,
               rate, unit_.c_str(), hms(el).c_str(), eta.c_str());
  if (!status_.empty()) line += "  " + status_;
  if (tty_) line += "\033[K";
  if (final || !tty_) line += "\n";
  std::fputs(line.c_str(), stderr);
  std::fflush(stderr);
}

}  // namespace px
