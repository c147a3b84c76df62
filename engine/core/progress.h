#pragma once
// A progress bar on stderr with rate and ETA. Redraws in place on a TTY and
// prints a plain line every few seconds otherwise; silent at log level quiet.
#include <chrono>
#include <cstdint>
#include <string>

namespace px {

class Progress {
 public:
  // `first`: where a resumed job starts counting, so rate and ETA cover this run only.
  Progress(std::string label, uint64_t total, std::string unit = "it", uint64_t first = 0);
  ~Progress();
  Progress(const Progress&) = delete;
  Progress& operator=(const Progress&) = delete;

  // Advance to `done`; `status` is free text (e.g. "loss 0.012 psnr 28.1").
  void update(uint64_t done, const std::string& status = {});
  void finish(const std::string& status = {});
  // A line of its own (an evaluation, say) printed above the bar.
  void note(const std::string& line);

 private:
  void draw(bool final);
  std::string label_, unit_, status_;
  uint64_t total_, first_, done_;
  bool tty_, quiet_, finished_ = false;
  std::chrono::steady_clock::time_point start_, last_draw_;
  int exceptions_;  // std::uncaught_exceptions() at construction
};

}  // namespace px
