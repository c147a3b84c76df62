#include "io/point_cloud.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <limits>

#include "core/error.h"
#include "core/fs.h"
#include "core/log.h"
#include "io/bytes.h"
#include "io/points_io.h"

namespace px::io {

ScalarField* PointCloud::field(const std::string& name) {
  for (auto& f : fields)
    if (f.name == name) return &f;
  return nullptr;
}
const ScalarField* PointCloud::field(const std::string& name) const {
  return const_cast<PointCloud*>(this)->field(name);
}
ScalarField& PointCloud::add_field(const std::string& name) {
  if (auto* f = field(name)) return *f;
  fields.push_back({name, std::vector<double>(size(), 0.0)});
  return fields.back();
}

void PointCloud::validate(const std::string& where) const {
  size_t n = size();
  auto chk = [&](size_t m, const std::string& what) {
    if (m != 0 && m != n) fail(where, strf("%s: %zu values for %zu points", what.c_str(), m, n));
  };
  chk(colors.size(), "colors");
  chk(normals.size(), "normals");
  chk(intensity.size(), "intensity");
  for (auto& f : fields)
    if (f.values.size() != n)
      fail(where, strf("field %s: %zu values for %zu points", f.name.c_str(), f.values.size(), n));
  if (height > 1 && uint64_t(width) * height != n)
    fail(where, strf("organised grid %ux%u does not match %zu points", width, height, n));
  for (auto& t : triangles)
    for (uint32_t v : t)
      if (v >= n) fail(where, strf("faces: vertex index %u out of range (%zu points)", v, n));
}

PointCloud PointCloud::select(const std::vector<size_t>& idx) const {
  PointCloud o;
  o.positions.reserve(idx.size());
  for (size_t i : idx) o.positions.push_back(positions[i]);
  if (has_colors())
    for (size_t i : idx) o.colors.push_back(colors[i]);
  if (has_normals())
    for (size_t i : idx) o.normals.push_back(normals[i]);
  if (has_intensity())
    for (size_t i : idx) o.intensity.push_back(intensity[i]);
  for (auto& f : fields) {
    ScalarField g{f.name, {}};
    g.values.reserve(idx.size());
    for (size_t i : idx) g.values.push_back(f.values[i]);
    o.fields.push_back(std::move(g));
  }
  o.width = uint32_t(o.size());
  o.height = 1;
  o.las_records = las_records;
  o.las_global_encoding = las_global_encoding;
  return o;
}

PointCloud PointCloud::finite() const {
  std::vector<size_t> idx;
  idx.reserve(size());
  for (size_t i = 0; i < size(); ++i)
    if (positions[i].allFinite()) idx.push_back(i);
  if (idx.size() == size() && !organised() && triangles.empty()) return *this;
  return select(idx);
}

std::pair<Eigen::Vector3d, Eigen::Vector3d> PointCloud::bounds() const {
  constexpr double inf = std::numeric_limits<double>::infinity();
  Eigen::Vector3d lo(inf, inf, inf), hi(-inf, -inf, -inf);
  for (auto& p : positions)
    if (p.allFinite()) {
      lo = lo.cwiseMin(p);
      hi = hi.cwiseMax(p);
    }
  return {lo, hi};
}

std::vector<Eigen::Vector3f> PointCloud::recentred(Eigen::Vector3d* origin_out) const {
  auto [lo, hi] = bounds();
  Eigen::Vector3d o = lo.allFinite() ? Eigen::Vector3d(0.5 * (lo + hi)) : Eigen::Vector3d::Zero();
  if (origin_out) *origin_out = o;
  std::vector<Eigen::Vector3f> out(size());
  for (size_t i = 0; i < size(); ++i) out[i] = (positions[i] - o).cast<float>();
  return out;
}

bool has_attribute(const PointCloud& pc, const std::string& n) {
  if (n == "x" || n == "y" || n == "z") return true;
  if (n == "r" || n == "g" || n == "b") return pc.has_colors();
  if (n == "nx" || n == "ny" || n == "nz") return pc.has_normals();
  if (n == "intensity" && pc.has_intensity()) return true;
  return pc.field(n) != nullptr;
}

double attribute(const PointCloud& pc, const std::string& n, size_t i) {
  if (n.size() == 1 && n[0] >= 'x' && n[0] <= 'z') return pc.positions[i][n[0] - 'x'];
  if (pc.has_colors()) {
    if (n == "r") return pc.colors[i][0];
    if (n == "g") return pc.colors[i][1];
    if (n == "b") return pc.colors[i][2];
  }
  if (pc.has_normals() && n.size() == 2 && n[0] == 'n' && n[1] >= 'x' && n[1] <= 'z')
    return pc.normals[i][n[1] - 'x'];
  if (n == "intensity" && pc.has_intensity()) return pc.intensity[i];
  if (auto* f = pc.field(n)) return f->values[i];
  throw Error("no attribute named " + n);
}

namespace detail {
void warn_las_records_dropped(const std::string& path, const PointCloud& pc, const char* format) {
  if (pc.las_records.empty()) return;
  bool crs = false;
  for (auto& r : pc.las_records)
    crs |= r.user_id == "LASF_Projection" || (r.user_id == "liblas" && r.record_id == 2112);
  log::warn("%s: %s has no place for LAS records: dropped %zu VLR/EVLRs%s", path.c_str(), format,
            pc.las_records.size(), crs ? ", including the coordinate system" : "");
}

void save_bytes(const std::string& path, const std::vector<uint8_t>& bytes) {
  write_atomic(path, [&](const std::filesystem::path& tmp) {
    std::ofstream f(tmp, std::ios::binary);
    if (!f) fail(path, "cannot open for writing");
    f.write(reinterpret_cast<const char*>(bytes.data()), std::streamsize(bytes.size()));
    close_checked(f, path);
  });
}
}  // namespace detail

std::string points_format_of(const std::string& path) {
  std::string e = std::filesystem::path(path).extension().string();
  std::transform(e.begin(), e.end(), e.begin(), [](unsigned char c) { return std::tolower(c); });
  if (e == ".ply" || e == ".pcd" || e == ".las" || e == ".e57") return e.substr(1);
  fail(path, "unknown point-cloud extension (expected .ply .pcd .las .e57)");
}

PointCloud read_points(const std::string& path) {
  std::string f = points_format_of(path);
  if (f == "ply") return read_ply(path);
  if (f == "pcd") return read_pcd(path);
  if (f == "las") return read_las(path);
  return read_e57(path);
}

size_t write_points(const std::string& path, const PointCloud& pc) {
  pc.validate(path);
  std::string f = points_format_of(path);
  if (f == "las") return write_las(path, pc);
  if (f == "ply") write_ply(path, pc);
  else if (f == "pcd") write_pcd(path, pc);
  else write_e57(path, pc);
  return pc.size();
}

}  // namespace px::io
