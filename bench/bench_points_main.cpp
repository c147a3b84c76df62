// bench_points DATA_DIR [REPS] [--json]: the same run as `parallax bench points`.
#include <cstdio>
#include <cstring>
#include <exception>
#include <string>

#include "core/error.h"
#include "points_bench.h"

int main(int argc, char** argv) {
  if (argc < 2) {
    std::fprintf(stderr, "usage: bench_points DATA_DIR [REPS] [--json]\n");
    return 2;
  }
  int reps = 5;
  bool js = false;
  for (int i = 2; i < argc; ++i) {
    if (!std::strcmp(argv[i], "--json")) js = true;
    else reps = std::max(1, std::atoi(argv[i]));
  }
  try {
    auto r = px::bench::run_points_bench(argv[1], reps, true);
    std::fputs(js ? (r.dump(2) + "\n").c_str() : px::bench::format_points_bench(r).c_str(), stdout);
  } catch (const px::Error& e) {
    std::fprintf(stderr, "bench_points: %s\n", e.what());
    return 2;
  }
  return 0;
}
