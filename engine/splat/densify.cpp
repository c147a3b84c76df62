// Densification: clone, split, prune and opacity reset, or MCMC relocation and growth.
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

void Trainer::densify() {
  Model p = r_.download_model();
  const size_t N = p.size();
  Model mm = p, vv = p;  // moments in the same layout
  mm.unflatten(adam_.first_moment().download<float>(p.param_floats()));
  vv.unflatten(adam_.second_moment().download<float>(p.param_floats()));
  auto dens = r_.densify().download<float>(N * 2);
  const bool grow = it_ >= opt_.densify_from && it_ <= opt_.densify_until && it_ % opt_.densify_every == 0;
  const bool reset = opt_.opacity_reset_every && it_ % opt_.opacity_reset_every == 0;
  const float ext = data_.extent;
  auto sig = [](float x) { return 1.f / (1.f + std::exp(-x)); };

  std::vector<uint8_t> clone(N, 0), split(N, 0), keep(N, 1);
  std::vector<std::pair<float, uint32_t>> cand;
  if (grow) {
    for (size_t i = 0; i < N; ++i) {
      float g = dens[2 * i + 1] > 0 ? dens[2 * i] / dens[2 * i + 1] : 0.f;
      if (g >= opt_.densify_grad) cand.push_back({g, uint32_t(i)});
    }
    if (opt_.max_gaussians) {  // budget: the largest gradients first, new ones never past the cap
      std::sort(cand.begin(), cand.end(), std::greater<>());
      size_t room = opt_.max_gaussians > N ? opt_.max_gaussians - N : 0;
      if (cand.size() > room) cand.resize(room);
    }
    for (auto& [g, i] : cand) {
      float smax = std::exp(std::max({p.scales[i * 3], p.scales[i * 3 + 1], p.scales[i * 3 + 2]}));
      (smax <= opt_.percent_dense * ext ? clone : split)[i] = 1;
    }
    for (size_t i = 0; i < N; ++i) {
      float smax = std::exp(std::max({p.scales[i * 3], p.scales[i * 3 + 1], p.scales[i * 3 + 2]}));
      if (sig(p.opacities[i]) < opt_.prune_opacity) keep[i] = 0;
      if (it_ > opt_.opacity_reset_every && smax > 0.1f * ext) keep[i] = 0;
    }
  }
  Model np, nm, nv;
  np.sh_degree = nm.sh_degree = nv.sh_degree = p.sh_degree;
  Model zero;
  zero.sh_degree = p.sh_degree;
  zero.resize(1);
  std::fill(zero.quats.begin(), zero.quats.end(), 0.f);
  std::normal_distribution<float> nd(0.f, 1.f);
  for (size_t i = 0; i < N; ++i) {
    if (split[i]) {
      // Two samples from the Gaussian, scales / 1.6; the original goes.
      float w = p.quats[i * 4], x = p.quats[i * 4 + 1], y = p.quats[i * 4 + 2], z = p.quats[i * 4 + 3];
      float qn = std::sqrt(w * w + x * x + y * y + z * z);
      w /= qn, x /= qn, y /= qn, z /= qn;
      float R[9] = {1 - 2 * (y * y + z * z), 2 * (x * y - w * z),     2 * (x * z + w * y),
                    2 * (x * y + w * z),     1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
                    2 * (x * z - w * y),     2 * (y * z + w * x),     1 - 2 * (x * x + y * y)};
      for (int k = 0; k < 2; ++k) {
        float s[3];
        for (int a = 0; a < 3; ++a) s[a] = nd(rng_) * std::exp(p.scales[i * 3 + a]);
        np.push_from(p, i);
        size_t j = np.size() - 1;
        for (int a = 0; a < 3; ++a) {
          np.means[j * 3 + a] += R[a * 3] * s[0] + R[a * 3 + 1] * s[1] + R[a * 3 + 2] * s[2];
          np.scales[j * 3 + a] -= std::log(1.6f);
        }
        nm.push_from(zero, 0);
        nv.push_from(zero, 0);
      }
      continue;
    }
    if (!keep[i]) continue;
    np.push_from(p, i), nm.push_from(mm, i), nv.push_from(vv, i);
    if (clone[i]) np.push_from(p, i), nm.push_from(zero, 0), nv.push_from(zero, 0);
  }
  if (reset) {
    const float cap = std::log(0.01f / 0.99f);
    for (size_t i = 0; i < np.size(); ++i) {
      if (np.opacities[i] > cap) {
        np.opacities[i] = cap;
        nm.opacities[i] = nv.opacities[i] = 0.f;
      }
    }
  }
  r_.set_model(np);  // also clears the densification statistics
  adam_.reset(np.param_floats(), nm.flatten(), nv.flatten());
  log::debug("splat densify at %u: %zu -> %zu Gaussians", it_, N, np.size());
}

// MCMC relocation (3DGS-MCMC, eq. 9): n Gaussians sharing one source's
// place keep its rendered contribution with opacity 1 - (1 - o)^(1/n) and
// scales times o / sum_{i=1..n} sum_{k<i} C(i-1, k) (-1)^k o'^(k+1) / sqrt(k+1).
namespace {
constexpr int kMaxShare = 51;
void share(float& logit, float* log_scale, int n) {
  n = std::min(n, kMaxShare);
  double o = 1 / (1 + std::exp(-double(logit)));
  double on = std::clamp(1 - std::pow(1 - o, 1.0 / n), 0.005, 1 - 1e-7);
  double sum = 0;
  for (int i = 1; i <= n; ++i) {
    double c = 1;  // C(i-1, k)
    for (int k = 0; k < i; ++k) {
      sum += c * ((k & 1) ? -1 : 1) * std::pow(on, k + 1) / std::sqrt(k + 1.0);
      c = c * (i - 1 - k) / (k + 1);
    }
  }
  logit = float(std::log(on / (1 - on)));
  double f = o / sum;
  for (int a = 0; a < 3; ++a) log_scale[a] += float(std::log(std::max(f, 1e-12)));
}
}  // namespace

void Trainer::relocate() {
  Model p = r_.download_model();
  const size_t N = p.size();
  Model mm = p, vv = p;
  mm.unflatten(adam_.first_moment().download<float>(p.param_floats()));
  vv.unflatten(adam_.second_moment().download<float>(p.param_floats()));
  auto sig = [](float x) { return 1.f / (1.f + std::exp(-x)); };
  std::vector<size_t> dead;
  std::vector<double> w_alive(N);
  for (size_t i = 0; i < N; ++i) {
    double o = sig(p.opacities[i]);
    bool d = o <= opt_.prune_opacity;
    if (d) dead.push_back(i);
    w_alive[i] = d ? 0 : o;
  }
  const size_t target = std::max(N, std::min<size_t>(opt_.max_gaussians, size_t(opt_.mcmc_grow * double(N))));
  const size_t add = target - N;
  if (dead.size() == N || (dead.empty() && add == 0)) return;
  Model zero;
  zero.sh_degree = p.sh_degree;
  zero.resize(1);
  std::fill(zero.quats.begin(), zero.quats.end(), 0.f);
  auto reset_moments = [&](size_t i) { mm.copy_from(zero, 0, i), vv.copy_from(zero, 0, i); };
  // Sources drawn by opacity (with replacement); each source's copies share it.
  auto place = [&](const std::vector<double>& w, size_t count, auto&& put) {
    std::discrete_distribution<size_t> pick(w.begin(), w.end());
    std::vector<size_t> src(count);
    std::vector<int> uses(N, 1);
    for (auto& s : src) ++uses[s = pick(rng_)];
    for (size_t i = 0; i < N; ++i)
      if (uses[i] > 1) {
        share(p.opacities[i], &p.scales[i * 3], uses[i]);
        reset_moments(i);
      }
    for (size_t k = 0; k < count; ++k) put(k, src[k]);
  };
  if (!dead.empty())
    place(w_alive, dead.size(), [&](size_t k, size_t s) {
      p.copy_from(p, s, dead[k]);
      reset_moments(dead[k]);
    });
  if (add > 0) {  // growth: sources drawn from all Gaussians, after the moves
    std::vector<double> w_all(N);
    for (size_t i = 0; i < N; ++i) w_all[i] = sig(p.opacities[i]);
    std::vector<size_t> news;
    place(w_all, add, [&](size_t, size_t s) { news.push_back(s); });
    const Model src = p;  // push_from must not read the vectors it grows
    for (size_t s : news) p.push_from(src, s), mm.push_from(zero, 0), vv.push_from(zero, 0);
  }
  r_.set_model(p);
  adam_.reset(p.param_floats(), mm.flatten(), vv.flatten());
  log::debug("splat mcmc at %u: %zu dead moved, %zu -> %zu Gaussians", it_, dead.size(), N, p.size());
}

}  // namespace px::splat
