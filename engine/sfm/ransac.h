#pragma once
// LO-RANSAC (Chum, Matas & Kittler 2003) with MSAC scoring (Torr & Zisserman
// 2000): random minimal samples, each model scored by sum(min(r^2, max_error^2));
// each new best model is locally optimised on its inliers (re-fitted until the
// score stops improving). The iteration count adapts to the best inlier ratio w,
// log(1 - confidence) / log(1 - w^s), within [min_iterations, max_iterations]
// and capped at the count that min_inlier_ratio would need. Deterministic for a
// given seed (std::mt19937 and a fixed sampling rule).
//
// An estimator provides:
//   using Model = ...;
//   static constexpr size_t kMinSample;
//   size_t size() const;                                             // data count
//   void minimal(std::span<const size_t> sample, std::vector<Model>& models) const;
//   bool refine(const std::vector<size_t>& inliers, Model& model) const;  // local optimisation
//   double residual2(size_t i, const Model& model) const;            // squared residual
#include <cmath>
#include <cstdint>
#include <numeric>
#include <random>
#include <span>
#include <vector>

#include "core/error.h"

namespace px::sfm {

struct RansacOptions {
  double max_error = 4;           // inlier threshold on the residual (the estimator's units)
  double confidence = 0.9999;     // probability of drawing one all-inlier sample
  double min_inlier_ratio = 0.1;  // stop after the iterations this ratio needs, in (0, 1]
  int min_iterations = 100;
  int max_iterations = 10000;
  int lo_iterations = 10;  // re-fits per local optimisation (0: plain MSAC)
  uint32_t seed = 1;
  void check() const {
    check_option(max_error > 0 && std::isfinite(max_error), "max_error", "must be positive");
    check_option(confidence > 0 && confidence < 1, "confidence", "must be in (0, 1)");
    check_option(min_inlier_ratio > 0 && min_inlier_ratio <= 1, "min_inlier_ratio", "must be in (0, 1]");
    check_option(min_iterations >= 0, "min_iterations", "must be >= 0");
    check_option(max_iterations >= 1 && max_iterations >= min_iterations, "max_iterations",
                 "must be >= 1 and >= min_iterations");
    check_option(lo_iterations >= 0, "lo_iterations", "must be >= 0");
  }
};

template <class Model>
struct RansacReport {
  bool success = false;  // a model with at least kMinSample inliers
  Model model{};
  std::vector<char> inlier_mask;  // per datum, residual <= max_error
  size_t num_inliers = 0;
  double cost = 0;  // MSAC cost of the model
  int iterations = 0;
};

// Samples needed to draw an all-inlier sample of size s with probability `confidence`.
inline double ransac_iterations(double inlier_ratio, size_t s, double confidence) {
  const double good = std::pow(inlier_ratio, double(s));
  if (good >= 1) return 0;
  if (good <= 0) return INFINITY;
  return std::log(1 - confidence) / std::log1p(-good);
}

// data[idx[0]], data[idx[1]], ...: an estimator's sample or inlier subset.
template <class T, class Index>
std::vector<T> select(std::span<const T> data, const Index& idx) {
  std::vector<T> out;
  out.reserve(idx.size());
  for (size_t i : idx) out.push_back(data[i]);
  return out;
}

template <class Estimator>
RansacReport<typename Estimator::Model> ransac(const Estimator& est, const RansacOptions& o) {
  using Model = typename Estimator::Model;
  o.check();
  constexpr size_t s = Estimator::kMinSample;
  const size_t n = est.size();
  RansacReport<Model> rep;
  if (n < s) return rep;
  const double thr2 = o.max_error * o.max_error;

  // MSAC cost and inlier count, abandoned once it exceeds `bound`.
  auto score = [&](const Model& m, double bound, size_t& inliers) {
    double cost = 0;
    inliers = 0;
    for (size_t i = 0; i < n && cost <= bound; ++i) {
      const double r2 = est.residual2(i, m);
      if (r2 <= thr2) ++inliers, cost += r2;
      else cost += thr2;
    }
    return cost;
  };
  auto inliers_of = [&](const Model& m) {
    std::vector<size_t> idx;
    for (size_t i = 0; i < n; ++i)
      if (est.residual2(i, m) <= thr2) idx.push_back(i);
    return idx;
  };

  bool found = false;
  double best_cost = INFINITY;
  size_t best_inliers = 0;
  auto consider = [&](const Model& m) {
    size_t inl;
    const double c = score(m, best_cost, inl);
    if (c >= best_cost) return false;
    rep.model = m, best_cost = c, best_inliers = inl, found = true;
    return true;
  };
  auto local_optimise = [&] {
    for (int k = 0; k < o.lo_iterations; ++k) {
      const std::vector<size_t> inl = inliers_of(rep.model);
      Model m = rep.model;
      if (inl.size() < s || !est.refine(inl, m) || !consider(m)) break;
    }
  };

  const double cap =
      std::min<double>(o.max_iterations, ransac_iterations(o.min_inlier_ratio, s, o.confidence));
  double needed = o.max_iterations;
  std::mt19937 rng(o.seed);
  std::vector<size_t> pool(n), sample(s);
  std::iota(pool.begin(), pool.end(), size_t(0));
  std::vector<Model> models;
  int it = 0;
  for (; it < o.max_iterations; ++it) {
    if (it >= o.min_iterations && (it >= needed || it >= cap)) break;
    // Partial Fisher-Yates; the bounded draw is the same on every standard library.
    for (size_t k = 0; k < s; ++k) {
      const size_t j = k + size_t((uint64_t(rng()) * (n - k)) >> 32);
      std::swap(pool[k], pool[j]);
      sample[k] = pool[k];
    }
    models.clear();
    est.minimal(sample, models);
    for (const Model& m : models) {
      if (!consider(m)) continue;
      local_optimise();
      needed = ransac_iterations(double(best_inliers) / double(n), s, o.confidence);
    }
  }
  rep.iterations = it;
  if (!found) return rep;
  rep.cost = best_cost;
  rep.inlier_mask.assign(n, 0);
  for (size_t i : inliers_of(rep.model)) rep.inlier_mask[i] = 1, ++rep.num_inliers;
  rep.success = rep.num_inliers >= s;
  return rep;
}

}  // namespace px::sfm
