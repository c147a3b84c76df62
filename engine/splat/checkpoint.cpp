// Checkpoints: the Adam state and schedule beside a saved model (docs/formats.md).
#include "splat/trainer.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <numeric>
#include <optional>
#include <sstream>

#include "core/error.h"
#include "core/fs.h"
#include "core/log.h"
#include "geometry/camera.h"
#include "gpu/context.h"
#include "io/cameras.h"
#include "io/image_io.h"
#include "learn/metrics.h"
#include "splat/splat_interface.h"

namespace px::splat {

namespace {
constexpr char kStateMagic[8] = {'P', 'X', 'A', 'D', 'A', 'M', '0', '2'};
constexpr char kStateMagicV1[8] = {'P', 'X', 'A', 'D', 'A', 'M', '0', '1'};
}  // namespace

// docs/formats.md, "Splat optimizer state": v2 adds the densification
// statistics and the schedule (iteration, view order, RNG) after the moments.
void Trainer::save_optimizer(const std::string& path) const {
  const uint64_t n = adam_.size(), t = adam_.steps(), nd = 2 * r_.size();
  auto m = adam_.first_moment().download<float>(n);
  auto v = adam_.second_moment().download<float>(n);
  auto dens = r_.densify().download<float>(nd);
  std::ostringstream rng;
  rng << rng_;
  const std::string rs = rng.str();
  const uint32_t head[4] = {it_, uint32_t(order_pos_), uint32_t(order_.size()), uint32_t(rs.size())};
  write_atomic(path, [&](const std::filesystem::path& tmp) {
    std::ofstream f(tmp, std::ios::binary);
    auto put = [&](const void* p, size_t bytes) {
      f.write(static_cast<const char*>(p), std::streamsize(bytes));
    };
    put(kStateMagic, 8);
    put(&n, 8);
    put(&t, 8);
    put(m.data(), n * 4);
    put(v.data(), n * 4);
    put(&nd, 8);
    put(dens.data(), nd * 4);
    put(head, sizeof head);
    put(order_.data(), order_.size() * 4);
    put(rs.data(), rs.size());
    close_checked(f, path);
  });
}

void Trainer::load_optimizer(const std::string& path) {
  const std::vector<uint8_t> b = read_file(path);
  const bool v1 = b.size() >= 8 && std::memcmp(b.data(), kStateMagicV1, 8) == 0;
  if (b.size() < 24 || (!v1 && std::memcmp(b.data(), kStateMagic, 8) != 0))
    fail(path, "magic: not a Parallax splat optimizer state (PXADAM02 or PXADAM01)");
  uint64_t n, t;
  std::memcpy(&n, b.data() + 8, 8);
  std::memcpy(&t, b.data() + 16, 8);
  if (n != adam_.size())
    fail(path, strf("n: %llu parameters, the model has %llu (another model's state?)", (unsigned long long)n,
                    (unsigned long long)adam_.size()));
  const uint64_t moments_end = 24 + 8 * n;
  if (b.size() < moments_end || (v1 && b.size() != moments_end))
    fail(path,
         strf("size: %zu bytes, the moments alone need %llu", b.size(), (unsigned long long)moments_end));
  size_t at = moments_end;
  auto take = [&](void* dst, size_t bytes, const char* field) {
    if (b.size() - at < bytes) fail(path, strf("%s: the file is truncated", field));
    std::memcpy(dst, b.data() + at, bytes);
    at += bytes;
  };
  std::vector<float> dens;
  uint32_t head[4] = {0, 0, 0, 0};
  std::vector<uint32_t> order;
  std::string rs;
  if (!v1) {
    uint64_t nd;
    take(&nd, 8, "densify_count");
    if (nd != 2 * r_.size())
      fail(path,
           strf("densify_count: %llu, expected %zu (2 per Gaussian)", (unsigned long long)nd, 2 * r_.size()));
    dens.resize(nd);
    take(dens.data(), nd * 4, "densify");
    take(head, sizeof head, "schedule");
    if (head[2] != data_.train.size())
      fail(path, strf("views: %u training views, this dataset has %zu", head[2], data_.train.size()));
    if (head[2] && head[1] >= head[2])
      fail(path, strf("order_pos: %u is past the %u views", head[1], head[2]));
    order.resize(head[2]);
    take(order.data(), order.size() * 4, "order");
    for (uint32_t k : order)
      if (k >= head[2]) fail(path, strf("order: view %u is past the %u views", k, head[2]));
    rs.resize(head[3]);
    take(rs.data(), rs.size(), "rng");
    if (at != b.size()) fail(path, strf("size: %zu bytes, %zu expected", b.size(), at));
  }
  std::vector<float> m(n), v(n);
  std::memcpy(m.data(), b.data() + 24, n * 4);
  std::memcpy(v.data(), b.data() + 24 + 4 * n, n * 4);
  if (!v1) {
    std::mt19937 rng;
    std::istringstream in(rs);
    in >> rng;
    if (!in) fail(path, "rng: not a std::mt19937 state");
    r_.densify().upload(dens);
    order_ = std::move(order);
    order_pos_ = head[1];
    rng_ = rng;
    set_iteration(head[0]);
  }
  adam_.reset(n, m, v);
  adam_.set_steps(t);
}

}  // namespace px::splat
