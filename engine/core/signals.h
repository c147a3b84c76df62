#pragma once
// SIGINT and SIGTERM. By default a signal removes the temporary files that
// write_atomic has open (so no "*.tmp-PID" is left behind) and ends the
// process as the signal would. Inside a StopScope (a training loop) the first
// signal only asks the loop to stop: the loop polls stop_requested(), saves
// what it has and throws Interrupted; a second signal ends the process at once.
#include <exception>
#include <filesystem>

namespace px {

void install_signal_handlers();  // main() calls it once

class StopScope {
 public:
  StopScope();
  ~StopScope();
  StopScope(const StopScope&) = delete;
  StopScope& operator=(const StopScope&) = delete;
};

bool stop_requested();
int stop_signal();  // the signal that asked, or 0

// Thrown by a loop that stopped on a signal after saving its work; the CLI
// exits 128 + signal, as the shell reports a process killed by it.
class Interrupted : public std::exception {
 public:
  explicit Interrupted(int sig) : sig_(sig) {}
  int signal() const { return sig_; }
  const char* what() const noexcept override { return "interrupted"; }

 private:
  int sig_;
};

// write_atomic's temporaries, removed by the handler (async-signal-safe).
int register_temp(const std::filesystem::path& p);  // a slot, or -1 when all are taken
void unregister_temp(int slot);

}  // namespace px
