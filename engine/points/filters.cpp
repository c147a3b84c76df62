#include "points/filters.h"

#include <Eigen/LU>

#include <algorithm>
#include <cmath>
#include <numeric>
#include <random>

#include "core/error.h"
#include "core/log.h"
#include "core/parallel.h"
#include "points/kdtree.h"

namespace px::points {
namespace {

// LSD radix sort of (key, index) pairs, 11-bit digits, skipping digits
// that are equal for every key.
void radix_sort(std::vector<std::pair<uint64_t, uint32_t>>& v) {
  if (v.size() < 2) return;
  uint64_t all_or = 0, all_and = ~0ull;
  for (auto& e : v) all_or |= e.first, all_and &= e.first;
  uint64_t diff = all_or ^ all_and;
  // Reused across calls: fresh megabyte buffers cost page faults that
  // dominate a ~1 ms downsample.
  thread_local std::vector<std::pair<uint64_t, uint32_t>> tmp;
  tmp.resize(v.size());
  for (int shift = 0; shift < 64; shift += 11) {
    if (!((diff >> shift) & 2047)) continue;
    size_t cnt[2049] = {};
    for (auto& e : v) cnt[((e.first >> shift) & 2047) + 1]++;
    for (int i = 0; i < 2048; ++i) cnt[i + 1] += cnt[i];
    for (auto& e : v) tmp[cnt[(e.first >> shift) & 2047]++] = e;
    v.swap(tmp);
  }
}

}  // namespace

PointCloud voxel_downsample(const PointCloud& pc, double voxel) {
  check_option(voxel > 0 && std::isfinite(voxel), "voxel", "must be a positive size");
  auto [lo, hi] = pc.bounds();
  PointCloud out;
  out.las_records = pc.las_records;
  out.las_global_encoding = pc.las_global_encoding;
  if (!lo.allFinite()) return out;
  Eigen::Vector3d origin = lo - Eigen::Vector3d::Constant(voxel * 0.5);
  Eigen::Vector3d ext = ((hi - origin) / voxel).array().floor() + 1;
  if (ext.prod() >= 9.0e18)
    fail("voxel_downsample", strf("voxel %g is too small for the cloud's extent", voxel));
  // Dense linear key x + nx (y + ny z): few distinct bits, so few radix passes.
  uint64_t nx = uint64_t(ext.x()), nxy = nx * uint64_t(ext.y());
  double inv = 1.0 / voxel;
  thread_local std::vector<std::pair<uint64_t, uint32_t>> keys;
  keys.clear();
  keys.reserve(pc.size());
  for (size_t i = 0; i < pc.size(); ++i) {
    const auto& p = pc.positions[i];
    if (!p.allFinite()) continue;
    uint64_t x = uint64_t((p.x() - origin.x()) * inv), y = uint64_t((p.y() - origin.y()) * inv),
             z = uint64_t((p.z() - origin.z()) * inv);
    keys.push_back({x + nx * y + nxy * z, uint32_t(i)});
  }
  radix_sort(keys);
  bool col = pc.has_colors(), nrm = pc.has_normals(), inten = pc.has_intensity();
  for (auto& f : pc.fields) out.fields.push_back({f.name, {}});
  for (size_t a = 0; a < keys.size();) {
    size_t b = a;
    Eigen::Vector3d p = Eigen::Vector3d::Zero();
    Eigen::Vector3d c = Eigen::Vector3d::Zero(), n = Eigen::Vector3d::Zero();
    double in = 0;
    for (; b < keys.size() && keys[b].first == keys[a].first; ++b) {
      uint32_t i = keys[b].second;
      p += pc.positions[i];
      if (col) c += pc.colors[i].cast<double>();
      if (nrm) n += pc.normals[i].cast<double>();
      if (inten) in += pc.intensity[i];
    }
    double w = 1.0 / double(b - a);
    out.positions.push_back(p * w);
    if (col) out.colors.push_back((c * w).cast<float>());
    if (nrm)
      out.normals.push_back(n.norm() > 0 ? Eigen::Vector3f(n.normalized().cast<float>())
                                         : Eigen::Vector3f::Zero());
    if (inten) out.intensity.push_back(float(in * w));
    for (size_t k = 0; k < pc.fields.size(); ++k) {
      double s = 0;
      for (size_t j = a; j < b; ++j) s += pc.fields[k].values[keys[j].second];
      out.fields[k].values.push_back(s * w);
    }
    a = b;
  }
  out.width = uint32_t(out.size());
  return out;
}

template <class Keep>
static PointCloud keep_if(const PointCloud& pc, Keep keep, std::vector<size_t>* kept) {
  std::vector<size_t> idx;
  for (size_t i = 0; i < pc.size(); ++i)
    if (keep(i)) idx.push_back(i);
  PointCloud out = pc.select(idx);
  if (kept) *kept = std::move(idx);
  return out;
}

PointCloud crop_aabb(const PointCloud& pc, const Eigen::Vector3d& lo, const Eigen::Vector3d& hi,
                     std::vector<size_t>* kept) {
  check_option((lo.array() <= hi.array()).all(), "crop", "box minimum must not exceed its maximum");
  return keep_if(
      pc,
      [&](size_t i) {
        const auto& p = pc.positions[i];
        return (p.array() >= lo.array()).all() && (p.array() <= hi.array()).all();
      },
      kept);
}

PointCloud crop_obb(const PointCloud& pc, const Obb& box, std::vector<size_t>* kept) {
  check_option((box.half.array() >= 0).all(), "crop-obb", "half-extents must be non-negative");
  Eigen::Matrix3d Rt = box.R.transpose();
  return keep_if(
      pc,
      [&](size_t i) {
        Eigen::Vector3d l = Rt * (pc.positions[i] - box.center);
        return (l.cwiseAbs().array() <= box.half.array()).all();
      },
      kept);
}

PointCloud pass_through(const PointCloud& pc, const std::string& field, double lo, double hi, bool negative,
                        std::vector<size_t>* kept) {
  if (!io::has_attribute(pc, field)) throw Error("pass-through: the cloud has no attribute '" + field + "'");
  return keep_if(
      pc,
      [&](size_t i) {
        double v = io::attribute(pc, field, i);
        bool in = v >= lo && v <= hi;
        return in != negative;
      },
      kept);
}

PointCloud random_downsample(const PointCloud& pc, double ratio, uint64_t seed) {
  check_option(ratio >= 0 && ratio <= 1, "ratio", "must be in [0, 1]");
  std::vector<size_t> idx(pc.size());
  std::iota(idx.begin(), idx.end(), 0);
  std::mt19937_64 rng(seed);
  size_t m = size_t(std::llround(ratio * double(pc.size())));
  // Partial Fisher-Yates: the first m entries are a uniform sample.
  for (size_t i = 0; i < m; ++i) std::swap(idx[i], idx[i + rng() % (idx.size() - i)]);
  idx.resize(m);
  std::sort(idx.begin(), idx.end());
  return pc.select(idx);
}

PointCloud uniform_downsample(const PointCloud& pc, size_t k) {
  check_option(k >= 1, "every_k", "must be at least 1");
  std::vector<size_t> idx;
  for (size_t i = 0; i < pc.size(); i += k) idx.push_back(i);
  return pc.select(idx);
}

PointCloud farthest_point_sample(const PointCloud& pc, size_t m, std::vector<size_t>* kept) {
  check_option(m <= pc.size(), "samples", "cannot exceed the number of points");
  std::vector<size_t> idx;
  if (m) {
    std::vector<double> d(pc.size(), std::numeric_limits<double>::infinity());
    size_t cur = 0;
    int T = chunk_count(pc.size(), 4096);
    std::vector<std::pair<double, size_t>> best(static_cast<size_t>(T));
    for (size_t s = 0; s < m; ++s) {
      idx.push_back(cur);
      const Eigen::Vector3d c = pc.positions[cur];
      parallel_chunks(
          pc.size(),
          [&](size_t b, size_t e, int t) {
            std::pair<double, size_t> bb{-1, 0};
            for (size_t i = b; i < e; ++i) {
              d[i] = std::min(d[i], (pc.positions[i] - c).squaredNorm());
              if (d[i] > bb.first) bb = {d[i], i};
            }
            best[size_t(t)] = bb;
          },
          4096);
      // Ties go to the lowest index, independent of the chunking.
      std::pair<double, size_t> win{-1, 0};
      for (auto& b : best)
        if (b.first > win.first || (b.first == win.first && b.second < win.second)) win = b;
      cur = win.second;
    }
  }
  PointCloud out = pc.select(idx);
  if (kept) *kept = std::move(idx);
  return out;
}

PointCloud statistical_outlier_removal(const PointCloud& pc, int k, double std_ratio,
                                       std::vector<size_t>* kept) {
  check_option(k >= 1, "sor k", "must be at least 1");
  check_option(std_ratio > 0, "sor std_ratio", "must be positive");
  if (pc.empty()) return pc;
  PointCloud fin = pc.finite();
  KdTree tree(fin.positions);
  std::vector<double> avg(fin.size());
  parallel_chunks(fin.size(), [&](size_t b, size_t e, int) {
    std::vector<uint32_t> idx;
    std::vector<double> d2;
    for (size_t i = b; i < e; ++i) {
      int n = tree.knn(fin.positions[i], k, idx, d2);
      double s = 0;
      for (int j = 0; j < n; ++j) s += std::sqrt(d2[size_t(j)]);
      avg[i] = n ? s / n : -1;
    }
  });
  double mean = 0;
  size_t valid = 0;
  for (double a : avg)
    if (a > 0) mean += a, ++valid;
  if (valid < 2) return PointCloud{};
  mean /= double(valid);
  double sq = 0;
  for (double a : avg)
    if (a > 0) sq += (a - mean) * (a - mean);
  double thr = mean + std_ratio * std::sqrt(sq / double(valid - 1));
  return keep_if(
      fin, [&](size_t i) { return avg[i] > 0 && avg[i] < thr; }, kept);
}

PointCloud radius_outlier_removal(const PointCloud& pc, double r, int min_points, std::vector<size_t>* kept) {
  check_option(r > 0, "radius", "must be positive");
  check_option(min_points >= 1, "min_points", "must be at least 1");
  PointCloud fin = pc.finite();
  KdTree tree(fin.positions);
  std::vector<char> ok(fin.size());
  parallel_chunks(fin.size(), [&](size_t b, size_t e, int) {
    std::vector<uint32_t> idx;
    std::vector<double> d2;
    for (size_t i = b; i < e; ++i)
      ok[i] = tree.hybrid(fin.positions[i], r, min_points, idx, d2) >= min_points;
  });
  return keep_if(
      fin, [&](size_t i) { return ok[i] != 0; }, kept);
}

PointCloud transformed(const PointCloud& pc, const Eigen::Matrix4d& T, const std::string& where) {
  if (!T.allFinite() || T.row(3) != Eigen::RowVector4d(0, 0, 0, 1))
    fail(where, "expected an affine 4x4 transform (finite, last row 0 0 0 1)");
  const Eigen::Matrix3d A = T.topLeftCorner<3, 3>();
  if (!(std::abs(A.determinant()) > 1e-12)) fail(where, "the 3x3 part is singular");
  const Eigen::Vector3d t = T.topRightCorner<3, 1>();
  PointCloud o = pc;
  for (auto& p : o.positions) p = A * p + t;
  const Eigen::Matrix3f N = A.inverse().transpose().cast<float>();
  for (auto& n : o.normals) {
    const Eigen::Vector3f m = N * n;
    if (m.norm() > 0) n = m.normalized();
  }
  return o;
}

PointCloud merge(const std::vector<PointCloud>& clouds, std::vector<std::string>* dropped) {
  PointCloud o;
  if (clouds.empty()) return o;
  bool col = true, nrm = true, inten = true, las = true;
  for (const auto& c : clouds) {
    col &= c.has_colors() || c.empty();
    nrm &= c.has_normals() || c.empty();
    inten &= c.has_intensity() || c.empty();
    las &= c.las_records.size() == clouds[0].las_records.size() &&
           c.las_global_encoding == clouds[0].las_global_encoding;
    if (las)
      for (size_t i = 0; i < c.las_records.size(); ++i) {
        const auto &a = c.las_records[i], &b = clouds[0].las_records[i];
        las &= a.user_id == b.user_id && a.record_id == b.record_id && a.data == b.data;
      }
  }
  std::vector<std::string> names;
  for (const auto& f : clouds[0].fields) {
    bool all = true;
    for (const auto& c : clouds) all &= c.field(f.name) != nullptr;
    if (all) names.push_back(f.name);
  }
  std::vector<std::string> lost;
  bool any_col = false, any_nrm = false, any_inten = false, any_las = false;
  for (const auto& c : clouds) {
    any_col |= c.has_colors(), any_nrm |= c.has_normals(), any_inten |= c.has_intensity();
    any_las |= !c.las_records.empty();
    for (const auto& f : c.fields)
      if (std::find(names.begin(), names.end(), f.name) == names.end()) lost.push_back("field " + f.name);
  }
  if (!col && any_col) lost.push_back("colors");
  if (!nrm && any_nrm) lost.push_back("normals");
  if (!inten && any_inten) lost.push_back("intensity");
  if (!las && any_las) lost.push_back("LAS records (the inputs' differ)");
  std::sort(lost.begin(), lost.end());
  lost.erase(std::unique(lost.begin(), lost.end()), lost.end());
  if (dropped) *dropped = lost;
  for (const auto& n : names) o.fields.push_back({n, {}});
  for (const auto& c : clouds) {
    const uint32_t base = uint32_t(o.size());
    o.positions.insert(o.positions.end(), c.positions.begin(), c.positions.end());
    if (col) o.colors.insert(o.colors.end(), c.colors.begin(), c.colors.end());
    if (nrm) o.normals.insert(o.normals.end(), c.normals.begin(), c.normals.end());
    if (inten) o.intensity.insert(o.intensity.end(), c.intensity.begin(), c.intensity.end());
    for (auto& f : o.fields) {
      const auto& v = c.field(f.name)->values;
      f.values.insert(f.values.end(), v.begin(), v.end());
    }
    for (const auto& t : c.triangles) o.triangles.push_back({t[0] + base, t[1] + base, t[2] + base});
  }
  if (o.size() > 0xffffffffu) fail("merge", "more than 2^32 points");
  if (!col) o.colors.clear();
  if (!nrm) o.normals.clear();
  if (!inten) o.intensity.clear();
  if (las) {
    o.las_records = clouds[0].las_records;
    o.las_global_encoding = clouds[0].las_global_encoding;
  }
  o.width = uint32_t(o.size());
  return o;
}

}  // namespace px::points
