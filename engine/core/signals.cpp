#include "core/signals.h"

#include <signal.h>
#include <unistd.h>

#include <atomic>
#include <cstring>
#include <mutex>

namespace px {
namespace {

constexpr int kSlots = 64;
struct Slot {
  std::atomic<bool> used{false};
  char path[4096];
};
Slot g_slots[kSlots];
std::mutex g_slots_mu;
std::atomic<int> g_scopes{0};
std::atomic<int> g_signal{0};

void remove_temps() {
  for (Slot& s : g_slots)
    if (s.used.load(std::memory_order_acquire)) ::unlink(s.path);
}

void on_signal(int sig) {
  if (g_scopes.load() > 0 && g_signal.load() == 0) {
    g_signal.store(sig);  // the loop saves and stops
    return;
  }
  remove_temps();
  ::signal(sig, SIG_DFL);
  ::raise(sig);
}

}  // namespace

void install_signal_handlers() {
  struct sigaction sa {};
  sa.sa_handler = on_signal;
  sigemptyset(&sa.sa_mask);
  sa.sa_flags = SA_RESTART;
  for (int sig : {SIGINT, SIGTERM}) sigaction(sig, &sa, nullptr);
}

StopScope::StopScope() { g_scopes.fetch_add(1); }
StopScope::~StopScope() { g_scopes.fetch_sub(1); }

bool stop_requested() { return g_signal.load() != 0; }
int stop_signal() { return g_signal.load(); }

int register_temp(const std::filesystem::path& p) {
  const std::string& s = p.native();
  if (s.size() >= sizeof(Slot::path)) return -1;
  std::lock_guard<std::mutex> lock(g_slots_mu);
  for (int i = 0; i < kSlots; ++i) {
    if (g_slots[i].used.load()) continue;
    std::memcpy(g_slots[i].path, s.c_str(), s.size() + 1);
    g_slots[i].used.store(true, std::memory_order_release);
    return i;
  }
  return -1;
}

void unregister_temp(int slot) {
  if (slot >= 0) g_slots[slot].used.store(false, std::memory_order_release);
}

}  // namespace px
