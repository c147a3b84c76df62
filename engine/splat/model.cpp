#include "splat/model.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <fstream>
#include <random>
#include <sstream>
#include <unordered_map>

#include "core/error.h"
#include "core/fs.h"
#include "core/limits.h"
#include "core/log.h"
#include "io/points_io.h"

namespace px::splat {

void Model::resize(size_t n) {
  size_t old = size();
  means.resize(n * 3, 0.f);
  scales.resize(n * 3, 0.f);
  quats.resize(n * 4, 0.f);
  for (size_t i = old; i < n; ++i) quats[i * 4] = 1.f;
  opacities.resize(n, 0.f);
  sh.resize(n * coeffs() * 3, 0.f);
}

void Model::check() const {
  size_t n = size(), k = coeffs();
  if (sh_degree > 3) throw Error(strf("splat model: sh_degree %u > 3", sh_degree));
  if (means.size() != n * 3 || scales.size() != n * 3 || quats.size() != n * 4 || sh.size() != n * k * 3)
    throw Error("splat model: parameter arrays disagree in size");
}

std::vector<float> Model::flatten() const {
  check();
  std::vector<float> f;
  f.reserve(param_floats());
  f.insert(f.end(), means.begin(), means.end());
  f.insert(f.end(), scales.begin(), scales.end());
  f.insert(f.end(), quats.begin(), quats.end());
  f.insert(f.end(), opacities.begin(), opacities.end());
  f.insert(f.end(), sh.begin(), sh.end());
  return f;
}

void Model::unflatten(const std::vector<float>& f) {
  if (f.size() != param_floats()) throw Error("splat model: flat parameter size mismatch");
  size_t n = size(), o = 0;
  auto take = [&](std::vector<float>& v, size_t c) {
    std::copy(f.begin() + o, f.begin() + o + c, v.begin());
    o += c;
  };
  take(means, n * 3);
  take(scales, n * 3);
  take(quats, n * 4);
  take(opacities, n);
  take(sh, sh.size());
}

void Model::push_from(const Model& s, size_t i) {
  means.insert(means.end(), s.means.begin() + i * 3, s.means.begin() + i * 3 + 3);
  scales.insert(scales.end(), s.scales.begin() + i * 3, s.scales.begin() + i * 3 + 3);
  quats.insert(quats.end(), s.quats.begin() + i * 4, s.quats.begin() + i * 4 + 4);
  opacities.push_back(s.opacities[i]);
  size_t k = s.coeffs() * 3;
  sh.insert(sh.end(), s.sh.begin() + i * k, s.sh.begin() + (i + 1) * k);
}

void Model::copy_from(const Model& s, size_t i, size_t j) {
  std::copy_n(s.means.begin() + i * 3, 3, means.begin() + j * 3);
  std::copy_n(s.scales.begin() + i * 3, 3, scales.begin() + j * 3);
  std::copy_n(s.quats.begin() + i * 4, 4, quats.begin() + j * 4);
  opacities[j] = s.opacities[i];
  size_t k = s.coeffs() * 3;
  std::copy_n(s.sh.begin() + i * k, k, sh.begin() + j * k);
}

std::array<float, 6> Model::bounds() const {
  std::array<float, 6> b = {1e30f, 1e30f, 1e30f, -1e30f, -1e30f, -1e30f};
  for (size_t i = 0; i < size(); ++i)
    for (int a = 0; a < 3; ++a) {
      b[a] = std::min(b[a], means[i * 3 + a]);
      b[3 + a] = std::max(b[3 + a], means[i * 3 + a]);
    }
  return b;
}

namespace {
float inv_sigmoid(float x) { return std::log(x / (1.f - x)); }

// Mean distance to the 3 nearest neighbours, with a uniform grid.
std::vector<float> knn3_mean(const std::vector<float>& xyz) {
  size_t n = xyz.size() / 3;
  std::vector<float> out(n, 0.01f);
  if (n < 2) return out;
  float lo[3] = {1e30f, 1e30f, 1e30f}, hi[3] = {-1e30f, -1e30f, -1e30f};
  for (size_t i = 0; i < n; ++i)
    for (int a = 0; a < 3; ++a)
      lo[a] = std::min(lo[a], xyz[i * 3 + a]), hi[a] = std::max(hi[a], xyz[i * 3 + a]);
  double vol = 1;
  for (int a = 0; a < 3; ++a) vol *= std::max(1e-6f, hi[a] - lo[a]);
  float cell = float(std::cbrt(vol / double(n) * 4.0));
  auto key = [&](int x, int y, int z) {
    return (int64_t(x) * 73856093) ^ (int64_t(y) * 19349663) ^ (int64_t(z) * 83492791);
  };
  std::unordered_multimap<int64_t, uint32_t> grid;
  grid.reserve(n);
  auto cellof = [&](size_t i, int a) { return int(std::floor((xyz[i * 3 + a] - lo[a]) / cell)); };
  for (size_t i = 0; i < n; ++i) grid.emplace(key(cellof(i, 0), cellof(i, 1), cellof(i, 2)), uint32_t(i));
  for (size_t i = 0; i < n; ++i) {
    float best[3] = {1e30f, 1e30f, 1e30f};
    int cx = cellof(i, 0), cy = cellof(i, 1), cz = cellof(i, 2);
    for (int r = 1; r <= 4; ++r) {
      for (int dx = -r; dx <= r; ++dx)
        for (int dy = -r; dy <= r; ++dy)
          for (int dz = -r; dz <= r; ++dz) {
            if (std::max({std::abs(dx), std::abs(dy), std::abs(dz)}) != r && r > 1) continue;
            auto [b, e] = grid.equal_range(key(cx + dx, cy + dy, cz + dz));
            for (auto it = b; it != e; ++it) {
              size_t j = it->second;
              if (j == i) continue;
              float d2 = 0;
              for (int a = 0; a < 3; ++a)
                d2 += (xyz[i * 3 + a] - xyz[j * 3 + a]) * (xyz[i * 3 + a] - xyz[j * 3 + a]);
              if (d2 < best[2]) {
                best[2] = d2;
                std::sort(best, best + 3);
              }
            }
          }
      if (best[2] < 1e29f && std::sqrt(best[2]) <= r * cell) break;
    }
    float s = 0;
    int c = 0;
    for (float b : best)
      if (b < 1e29f) s += std::sqrt(b), ++c;
    out[i] = c ? std::max(1e-7f, s / c) : cell;
  }
  return out;
}
}  // namespace

Model model_from_points(const std::vector<float>& xyz, const std::vector<float>& rgb, uint32_t sh_degree) {
  Model m;
  m.sh_degree = sh_degree;
  size_t n = xyz.size() / 3;
  m.resize(n);
  m.means = xyz;
  auto d = knn3_mean(xyz);
  for (size_t i = 0; i < n; ++i) {
    for (int a = 0; a < 3; ++a) m.scales[i * 3 + a] = std::log(d[i]);
    m.opacities[i] = inv_sigmoid(0.1f);
    for (int c = 0; c < 3; ++c) {
      float col = rgb.size() == xyz.size() ? rgb[i * 3 + c] : 0.5f;
      m.sh[i * m.coeffs() * 3 + c] = (col - 0.5f) / kSH0;
    }
  }
  return m;
}

Model model_from_cloud_file(const std::string& path, uint32_t sh_degree) {
  io::PointCloud pc = io::read_points(path);
  if (pc.empty()) throw Error(path + ": points: the cloud has none to start from");
  std::vector<float> xyz, rgb;
  xyz.reserve(pc.size() * 3);
  for (const auto& p : pc.positions) xyz.insert(xyz.end(), {float(p.x()), float(p.y()), float(p.z())});
  for (const auto& c : pc.colors) rgb.insert(rgb.end(), {c.x(), c.y(), c.z()});
  return model_from_points(xyz, rgb, sh_degree);
}

Model random_model(size_t n, const std::array<float, 6>& box, uint32_t sh_degree, uint32_t seed) {
  std::mt19937 rng(seed);
  std::vector<float> xyz(n * 3), rgb(n * 3);
  for (size_t i = 0; i < n; ++i)
    for (int a = 0; a < 3; ++a) {
      xyz[i * 3 + a] = std::uniform_real_distribution<float>(box[a], box[3 + a])(rng);
      rgb[i * 3 + a] = std::uniform_real_distribution<float>(0.f, 1.f)(rng);
    }
  return model_from_points(xyz, rgb, sh_degree);
}

// ---------------------------------------------------------------- PLY

namespace {
struct PlyProp {
  std::string name, type;
  int size = 4;
};

int type_size(const std::string& path, const std::string& t) {
  if (t == "char" || t == "uchar" || t == "int8" || t == "uint8") return 1;
  if (t == "short" || t == "ushort" || t == "int16" || t == "uint16") return 2;
  if (t == "int" || t == "uint" || t == "float" || t == "int32" || t == "uint32" || t == "float32") return 4;
  if (t == "double" || t == "float64") return 8;
  fail(path, "property type '" + t + "' unsupported");
}

double read_value(const uint8_t* p, const std::string& t, int sz, bool swap) {
  uint8_t b[8];
  std::memcpy(b, p, sz);
  if (swap) std::reverse(b, b + sz);
  if (t == "float" || t == "float32") {
    float f;
    std::memcpy(&f, b, 4);
    return f;
  }
  if (t == "double" || t == "float64") {
    double d;
    std::memcpy(&d, b, 8);
    return d;
  }
  if (t == "uchar" || t == "uint8") return b[0];
  if (t == "char" || t == "int8") return int8_t(b[0]);
  if (t == "ushort" || t == "uint16") {
    uint16_t v;
    std::memcpy(&v, b, 2);
    return v;
  }
  if (t == "short" || t == "int16") {
    int16_t v;
    std::memcpy(&v, b, 2);
    return v;
  }
  if (t == "uint" || t == "uint32") {
    uint32_t v;
    std::memcpy(&v, b, 4);
    return v;
  }
  int32_t v;
  std::memcpy(&v, b, 4);
  return v;
}
}  // namespace

Model read_ply(const std::string& path) {
  std::vector<uint8_t> bytes = read_file(path);
  std::string head(reinterpret_cast<const char*>(bytes.data()), std::min<size_t>(bytes.size(), 65536));
  size_t end = head.find("end_header\n");
  if (head.rfind("ply", 0) != 0) fail(path, "not a PLY file (no 'ply' magic)");
  if (end == std::string::npos) fail(path, "header: no end_header");
  std::istringstream hs(head.substr(0, end));
  std::string line, format;
  size_t count = 0;
  bool in_vertex = false, seen_vertex = false;
  std::vector<PlyProp> props;
  while (std::getline(hs, line)) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    std::istringstream ls(line);
    std::string w;
    ls >> w;
    if (w == "format") ls >> format;
    else if (w == "element") {
      std::string name;
      long long c = -1;
      ls >> name >> c;
      if (seen_vertex && name != "vertex") break;  // later elements are ignored
      in_vertex = name == "vertex";
      if (in_vertex) {
        if (c < 0) fail(path, "element vertex: bad count");  // checked against the file's size below
        count = size_t(c), seen_vertex = true;
      } else if (!seen_vertex) fail(path, "element '" + name + "' before vertex unsupported");
    } else if (w == "property" && in_vertex) {
      PlyProp p;
      ls >> p.type;
      if (p.type == "list") fail(path, "vertex property lists unsupported");
      ls >> p.name;
      p.size = type_size(path, p.type);
      props.push_back(p);
    }
  }
  if (!seen_vertex) fail(path, "no vertex element");
  bool ascii = format == "ascii", big = format == "binary_big_endian";
  if (!ascii && !big && format != "binary_little_endian") fail(path, "format '" + format + "' unsupported");
  std::unordered_map<std::string, size_t> idx;
  for (size_t i = 0; i < props.size(); ++i) idx[props[i].name] = i;
  auto need = [&](const std::string& n) {
    auto it = idx.find(n);
    if (it == idx.end()) fail(path, "vertex property '" + n + "' missing");
    return it->second;
  };
  size_t rest = 0;
  while (idx.count("f_rest_" + std::to_string(rest))) ++rest;
  uint32_t deg = 0;
  if (rest == 0) deg = 0;
  else if (rest == 9) deg = 1;
  else if (rest == 24) deg = 2;
  else if (rest == 45) deg = 3;
  else fail(path, strf("f_rest: %zu properties is no SH degree (0, 9, 24 or 45)", rest));
  // The claimed count against the bytes after the header, before any allocation:
  // a binary vertex takes the row's bytes, an ASCII one at least a digit and a
  // separator per property.
  const size_t body = bytes.size() - std::min(bytes.size(), end + 11);
  size_t row_bytes = 0;
  for (const auto& p : props) row_bytes += format == "ascii" ? 2 : p.size;
  limits::check_count(path, "element vertex", count, row_bytes, body);
  Model m;
  m.sh_degree = deg;
  m.resize(count);
  const uint32_t K = m.coeffs();
  std::vector<size_t> col(17 + rest);
  const char* fixed[] = {"x",       "y",       "z",       "f_dc_0", "f_dc_1", "f_dc_2", "opacity",
                         "scale_0", "scale_1", "scale_2", "rot_0",  "rot_1",  "rot_2",  "rot_3"};
  for (int i = 0; i < 14; ++i) col[i] = need(fixed[i]);
  for (size_t r = 0; r < rest; ++r) col[14 + r] = need("f_rest_" + std::to_string(r));
  std::vector<size_t> offs(props.size());
  size_t stride = 0;
  for (size_t i = 0; i < props.size(); ++i) offs[i] = stride, stride += props[i].size;
  std::vector<double> row(props.size());
  size_t pos = end + 11;
  std::istringstream as;
  if (ascii) as.str(std::string(reinterpret_cast<const char*>(bytes.data()) + pos, bytes.size() - pos));
  else if (bytes.size() - pos < stride * count)
    fail(path, strf("truncated: %zu vertices need %zu bytes, %zu present", count, stride * count,
                    bytes.size() - pos));
  for (size_t v = 0; v < count; ++v) {
    if (ascii) {
      for (auto& x : row)
        if (!(as >> x)) fail(path, strf("vertex %zu: truncated or bad number", v));
    } else {
      const uint8_t* p = bytes.data() + pos + v * stride;
      for (size_t i = 0; i < props.size(); ++i)
        row[i] = read_value(p + offs[i], props[i].type, props[i].size, big);
    }
    for (int a = 0; a < 3; ++a) {
      m.means[v * 3 + a] = float(row[col[a]]);
      m.scales[v * 3 + a] = float(row[col[7 + a]]);
      m.sh[v * K * 3 + a] = float(row[col[3 + a]]);
    }
    for (int a = 0; a < 4; ++a) m.quats[v * 4 + a] = float(row[col[10 + a]]);
    m.opacities[v] = float(row[col[6]]);
    for (uint32_t c = 0; c < 3; ++c)
      for (uint32_t k = 1; k < K; ++k)
        m.sh[(v * K + k) * 3 + c] = float(row[col[14 + c * (K - 1) + (k - 1)]]);
  }
  return m;
}

void write_ply(const std::string& path, const Model& m) {
  m.check();
  const uint32_t K = m.coeffs();
  const size_t n = m.size(), rest = 3 * (K - 1);
  std::string h = "ply\nformat binary_little_endian 1.0\nelement vertex " + std::to_string(n) + "\n";
  for (const char* p : {"x", "y", "z", "nx", "ny", "nz", "f_dc_0", "f_dc_1", "f_dc_2"})
    h += std::string("property float ") + p + "\n";
  for (size_t r = 0; r < rest; ++r) h += "property float f_rest_" + std::to_string(r) + "\n";
  for (const char* p : {"opacity", "scale_0", "scale_1", "scale_2", "rot_0", "rot_1", "rot_2", "rot_3"})
    h += std::string("property float ") + p + "\n";
  h += "end_header\n";
  const size_t per = 17 + rest;
  std::vector<float> data(n * per);
  for (size_t v = 0; v < n; ++v) {
    float* r = &data[v * per];
    for (int a = 0; a < 3; ++a) r[a] = m.means[v * 3 + a], r[3 + a] = 0.f, r[6 + a] = m.sh[v * K * 3 + a];
    for (uint32_t c = 0; c < 3; ++c)
      for (uint32_t k = 1; k < K; ++k) r[9 + c * (K - 1) + (k - 1)] = m.sh[(v * K + k) * 3 + c];
    float* t = r + 9 + rest;
    t[0] = m.opacities[v];
    for (int a = 0; a < 3; ++a) t[1 + a] = m.scales[v * 3 + a];
    for (int a = 0; a < 4; ++a) t[4 + a] = m.quats[v * 4 + a];
  }
  write_atomic(path, [&](const std::filesystem::path& tmp) {
    std::ofstream f(tmp, std::ios::binary);
    f.write(h.data(), std::streamsize(h.size()));
    f.write(reinterpret_cast<const char*>(data.data()), std::streamsize(data.size() * 4));
    close_checked(f, path);
  });
}

void write_splat(const std::string& path, const Model& m) {
  m.check();
  const size_t n = m.size();
  const uint32_t K = m.coeffs();
  auto sig = [](float x) { return 1.f / (1.f + std::exp(-x)); };
  std::vector<uint32_t> order(n);
  std::vector<float> imp(n);
  for (size_t i = 0; i < n; ++i) {
    order[i] = uint32_t(i);
    imp[i] = -std::exp(m.scales[i * 3] + m.scales[i * 3 + 1] + m.scales[i * 3 + 2]) * sig(m.opacities[i]);
  }
  std::stable_sort(order.begin(), order.end(), [&](uint32_t a, uint32_t b) { return imp[a] < imp[b]; });
  std::vector<uint8_t> out(n * 32);
  for (size_t o = 0; o < n; ++o) {
    size_t i = order[o];
    uint8_t* p = &out[o * 32];
    float f[6];
    for (int a = 0; a < 3; ++a) f[a] = m.means[i * 3 + a], f[3 + a] = std::exp(m.scales[i * 3 + a]);
    std::memcpy(p, f, 24);
    for (int c = 0; c < 3; ++c)
      p[24 + c] = uint8_t(std::clamp(0.5f + kSH0 * m.sh[i * K * 3 + c], 0.f, 1.f) * 255.f + 0.5f);
    p[27] = uint8_t(std::clamp(sig(m.opacities[i]), 0.f, 1.f) * 255.f + 0.5f);
    const float* q = &m.quats[i * 4];
    float qn = std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
    if (qn == 0) qn = 1;
    for (int a = 0; a < 4; ++a) p[28 + a] = uint8_t(std::clamp(q[a] / qn * 128.f + 128.f, 0.f, 255.f));
  }
  write_atomic(path, [&](const std::filesystem::path& tmp) {
    std::ofstream f(tmp, std::ios::binary);
    f.write(reinterpret_cast<const char*>(out.data()), std::streamsize(out.size()));
    close_checked(f, path);
  });
}

}  // namespace px::splat
