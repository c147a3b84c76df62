#pragma once
// Fixed-chunk thread parallelism for per-point or per-row host work. Chunks depend only on n
// and the thread count, so reductions combined in chunk order are
// reproducible run to run on one machine.
#include <algorithm>
#include <cstddef>
#include <thread>
#include <vector>

namespace px {

inline int thread_count() {
  unsigned n = std::thread::hardware_concurrency();
  return int(std::clamp(n, 1u, 64u));
}

// f(begin, end, chunk) over [0, n) split into at most thread_count() chunks;
// small inputs run inline (thread start costs ~20 us).
template <class F>
void parallel_chunks(size_t n, F&& f, size_t min_per_chunk = 512) {
  int t = int(std::min<size_t>(size_t(thread_count()), std::max<size_t>(1, n / min_per_chunk)));
  if (t <= 1) {
    f(size_t(0), n, 0);
    return;
  }
  std::vector<std::thread> th;
  size_t step = (n + size_t(t) - 1) / size_t(t);
  for (int c = 1; c < t; ++c) {
    size_t b = std::min(n, step * size_t(c)), e = std::min(n, b + step);
    th.emplace_back([&f, b, e, c] { f(b, e, c); });
  }
  f(0, std::min(n, step), 0);
  for (auto& x : th) x.join();
}

// Number of chunks parallel_chunks will use, to size per-chunk accumulators.
inline int chunk_count(size_t n, size_t min_per_chunk = 512) {
  return int(
      std::max<size_t>(1, std::min<size_t>(size_t(thread_count()), std::max<size_t>(1, n / min_per_chunk))));
}

template <class F>
void parallel_for(size_t n, F&& f, size_t min_per_chunk = 512) {
  parallel_chunks(
      n,
      [&](size_t b, size_t e, int) {
        for (size_t i = b; i < e; ++i) f(i);
      },
      min_per_chunk);
}

}  // namespace px
