#include "nerf/nerf.h"

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstring>
#include <fstream>
#include <random>

#include "core/error.h"
#include "core/fs.h"

namespace px::nerf {

void Config::check() const {
  check_option(log2_table >= 10 && log2_table <= 22, "log2_table", "must be in [10, 22]");
  check_option(n_min >= 2 && n_min <= 512, "n_min", "must be in [2, 512]");
  float l = std::log2(aabb_scale);
  check_option(aabb_scale >= 1.f && aabb_scale <= 128.f && l == std::floor(l), "aabb_scale",
               "must be a power of two in [1, 128]");
  check_option(occ_res >= 8 && occ_res <= 256 && occ_res % 8 == 0, "occ_res",
               "must be a multiple of 8 in [8, 256]");
  check_option(cone_angle >= 0.f && cone_angle < 0.1f, "cone_angle", "must be in [0, 0.1)");
}

uint32_t Config::cascades() const {
  uint32_t c = uint32_t(std::lround(std::log2(aabb_scale))) + 1;
  return c > PX_NERF_MAX_CASCADES ? PX_NERF_MAX_CASCADES : c;
}

NerfGrid make_grid(const Config& c) {
  c.check();
  NerfGrid g{};
  const double n_max = 2048.0 * c.aabb_scale;
  const double b = std::exp((std::log(n_max) - std::log(double(c.n_min))) / (PX_NERF_LEVELS - 1));
  const uint64_t T = 1ull << c.log2_table;
  uint64_t off = 0;
  for (int l = 0; l < PX_NERF_LEVELS; ++l) {
    double scale = c.n_min * std::pow(b, l) - 1.0;
    uint64_t res = uint64_t(std::ceil(scale)) + 2;
    uint64_t dense = res * res * res;
    g.scale[l] = float(scale);
    g.res[l] = uint32_t(res);
    g.offset[l] = uint32_t(off);
    if (dense <= T) {
      g.dense[l] = 1;
      g.size[l] = uint32_t((dense + 7) / 8 * 8);
    } else {
      g.dense[l] = 0;
      g.size[l] = uint32_t(T);
    }
    off += g.size[l];
  }
  g.aabb_scale = c.aabb_scale;
  g.n_entries = uint32_t(off);
  return g;
}

Model Model::create(const Config& c) {
  Model m;
  m.config = c;
  m.grid = make_grid(c);
  uint32_t gf = grid_floats(m.grid);
  m.params.assign(gf + PX_NERF_MLP_PARAMS, 0.f);
  std::mt19937 rng(c.seed);
  std::uniform_real_distribution<float> u(-1.f, 1.f);
  for (uint32_t i = 0; i < gf; ++i) m.params[i] = 1e-4f * u(rng);
  auto init = [&](uint32_t off, int outs, int ins, int live_outs) {
    float a = std::sqrt(6.f / float(ins + live_outs));
    for (int o = 0; o < outs; ++o)
      for (int i = 0; i < ins; ++i) m.params[gf + off + o * ins + i] = o < live_outs ? a * u(rng) : 0.f;
  };
  init(PX_NERF_WD1, PX_NERF_HIDDEN, PX_NERF_ENC, PX_NERF_HIDDEN);
  init(PX_NERF_WD2, PX_NERF_DOUT, PX_NERF_HIDDEN, PX_NERF_DOUT);
  init(PX_NERF_WC1, PX_NERF_HIDDEN, PX_NERF_CIN, PX_NERF_HIDDEN);
  init(PX_NERF_WC2, PX_NERF_HIDDEN, PX_NERF_HIDDEN, PX_NERF_HIDDEN);
  init(PX_NERF_WC3, PX_NERF_COUT, PX_NERF_HIDDEN, 3);
  uint64_t cells = uint64_t(c.occ_res) * c.occ_res * c.occ_res * c.cascades();
  m.occ_density.assign(cells, 0.f);
  m.occ_bits.assign(cells / 32, 0xffffffffu);  // nothing pruned before the first update
  return m;
}

// ---- world to grid ------------------------------------------------------------
Vec3 WorldToGrid::to_grid(const Vec3& w) const {
  Vec3 g;
  for (int r = 0; r < 3; ++r) g[r] = s * (R[3 * r] * w[0] + R[3 * r + 1] * w[1] + R[3 * r + 2] * w[2]) + t[r];
  return g;
}
Vec3 WorldToGrid::to_world(const Vec3& g) const {
  Vec3 w;
  for (int c = 0; c < 3; ++c)
    w[c] = (R[c] * (g[0] - t[0]) + R[3 + c] * (g[1] - t[1]) + R[6 + c] * (g[2] - t[2])) / s;
  return w;
}
void WorldToGrid::c2w_to_grid(float m[12]) const {
  float o[12];
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c)
      o[4 * r + c] = R[3 * r] * m[c] + R[3 * r + 1] * m[4 + c] + R[3 * r + 2] * m[8 + c];
  Vec3 p = to_grid({m[3], m[7], m[11]});
  for (int r = 0; r < 3; ++r) o[4 * r + 3] = p[r];
  std::copy(o, o + 12, m);
}
void WorldToGrid::c2w_to_world(float m[12]) const {
  float o[12];
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) o[4 * r + c] = R[r] * m[c] + R[3 + r] * m[4 + c] + R[6 + r] * m[8 + c];
  Vec3 p = to_world({m[3], m[7], m[11]});
  for (int r = 0; r < 3; ++r) o[4 * r + 3] = p[r];
  std::copy(o, o + 12, m);
}
void WorldToGrid::check(const std::string& where) const {
  bool ok = std::isfinite(s) && s > 0;
  for (int a = 0; a < 3; ++a) {
    ok = ok && std::isfinite(t[a]);
    for (int b = 0; b < 3; ++b) {
      float d = R[3 * a] * R[3 * b] + R[3 * a + 1] * R[3 * b + 1] + R[3 * a + 2] * R[3 * b + 2];
      ok = ok && std::abs(d - (a == b ? 1.f : 0.f)) < 1e-4f;
    }
  }
  if (!ok) fail(where, "world_to_grid: needs a finite scale > 0, a rotation and a finite offset");
}

// ---- model file --------------------------------------------------------------
namespace {
constexpr char kMagic[8] = {'P', 'X', 'N', 'E', 'R', 'F', '\r', '\n'};
constexpr uint32_t kVersion = 2;

// Version 1 is the first 72 bytes (no world_to_grid: the transforms.json
// default, 0.33 and 0.5, is assumed).
struct FileHeader {
  char magic[8];
  uint32_t version, header_bytes;
  uint32_t log2_table, n_min;
  float aabb_scale;
  uint32_t occ_res;
  float cone_angle;
  uint32_t seed, step, levels;
  uint64_t n_params, n_cells;
  uint32_t checksum, pad;  // FNV-1a over everything after the header
  float w2g_s, w2g_R[9], w2g_t[3], pad2;
};
constexpr size_t kHeaderV1 = 72;
static_assert(sizeof(FileHeader) == 128 && offsetof(FileHeader, w2g_s) == kHeaderV1);

uint32_t fnv1a(const void* data, size_t n, uint32_t h = 2166136261u) {
  auto* p = static_cast<const uint8_t*>(data);
  for (size_t i = 0; i < n; ++i) h = (h ^ p[i]) * 16777619u;
  return h;
}
}  // namespace

void Model::save(const std::filesystem::path& path) const {
  FileHeader h{};
  std::memcpy(h.magic, kMagic, 8);
  h.version = kVersion;
  h.header_bytes = sizeof(FileHeader);
  h.log2_table = config.log2_table;
  h.n_min = config.n_min;
  h.aabb_scale = config.aabb_scale;
  h.occ_res = config.occ_res;
  h.cone_angle = config.cone_angle;
  h.seed = config.seed;
  h.step = step;
  h.levels = PX_NERF_LEVELS;
  h.n_params = params.size();
  h.n_cells = occ_density.size();
  uint32_t cs = fnv1a(params.data(), params.size() * 4);
  cs = fnv1a(occ_density.data(), occ_density.size() * 4, cs);
  cs = fnv1a(occ_bits.data(), occ_bits.size() * 4, cs);
  h.checksum = cs;
  h.w2g_s = world_to_grid.s;
  for (int k = 0; k < 9; ++k) h.w2g_R[k] = world_to_grid.R[k];
  for (int k = 0; k < 3; ++k) h.w2g_t[k] = world_to_grid.t[k];
  write_atomic(path, [&](const std::filesystem::path& tmp) {
    std::ofstream f(tmp, std::ios::binary);
    f.write(reinterpret_cast<const char*>(&h), sizeof h);
    f.write(reinterpret_cast<const char*>(params.data()), std::streamsize(params.size() * 4));
    f.write(reinterpret_cast<const char*>(occ_density.data()), std::streamsize(occ_density.size() * 4));
    f.write(reinterpret_cast<const char*>(occ_bits.data()), std::streamsize(occ_bits.size() * 4));
    close_checked(f, path.string());
  });
}

Model Model::load(const std::filesystem::path& path) {
  std::vector<uint8_t> bytes = read_file(path);
  const std::string p = path.string();
  if (bytes.size() < kHeaderV1)
    fail(p, "header: file is truncated (" + std::to_string(bytes.size()) + " bytes)");
  FileHeader h{};
  std::memcpy(&h, bytes.data(), kHeaderV1);
  if (std::memcmp(h.magic, kMagic, 8) != 0) fail(p, "magic: not a .pxnerf model");
  if (h.version != 1 && h.version != kVersion)
    fail(p, "version: " + std::to_string(h.version) + " is not supported (want 1 or 2)");
  const size_t header = h.version == 1 ? kHeaderV1 : sizeof(FileHeader);
  if (h.header_bytes != header) fail(p, "header_bytes: unexpected header size");
  if (bytes.size() < header)
    fail(p, "header: file is truncated (" + std::to_string(bytes.size()) + " bytes)");
  std::memcpy(&h, bytes.data(), header);
  WorldToGrid w2g;
  if (h.version >= 2) {
    w2g.s = h.w2g_s;
    for (int k = 0; k < 9; ++k) w2g.R[k] = h.w2g_R[k];
    for (int k = 0; k < 3; ++k) w2g.t[k] = h.w2g_t[k];
    w2g.check(p);
  }
  if (h.levels != PX_NERF_LEVELS) fail(p, "levels: must be 16");
  Config c;
  c.log2_table = h.log2_table;
  c.n_min = h.n_min;
  c.aabb_scale = h.aabb_scale;
  c.occ_res = h.occ_res;
  c.cone_angle = h.cone_angle;
  c.seed = h.seed;
  try {
    c.check();
  } catch (const Error& e) {
    fail(p, std::string("config: ") + e.what());
  }
  Model m;
  m.config = c;
  m.grid = make_grid(c);
  m.step = h.step;
  m.world_to_grid = w2g;
  uint64_t want_params = grid_floats(m.grid) + PX_NERF_MLP_PARAMS;
  uint64_t want_cells = uint64_t(c.occ_res) * c.occ_res * c.occ_res * c.cascades();
  if (h.n_params != want_params)
    fail(p, "n_params: " + std::to_string(h.n_params) + " does not match the config");
  if (h.n_cells != want_cells) fail(p, "n_cells: does not match the config");
  uint64_t need = header + want_params * 4 + want_cells * 4 + want_cells / 8;
  if (bytes.size() != need)
    fail(p, "size: " + std::to_string(bytes.size()) + " bytes, expected " + std::to_string(need) +
                " (truncated?)");
  const uint8_t* q = bytes.data() + header;
  if (fnv1a(q, bytes.size() - header) != h.checksum) fail(p, "checksum: the file is corrupted");
  m.params.resize(want_params);
  m.occ_density.resize(want_cells);
  m.occ_bits.resize(want_cells / 32);
  std::memcpy(m.params.data(), q, want_params * 4);
  q += want_params * 4;
  std::memcpy(m.occ_density.data(), q, want_cells * 4);
  q += want_cells * 4;
  std::memcpy(m.occ_bits.data(), q, want_cells / 8);
  for (float v : m.params)
    if (!std::isfinite(v)) fail(p, "params: non-finite weight");
  return m;
}

// ---- CPU reference -------------------------------------------------------------
namespace {
Vec3 grid_coord(const Model& m, const Vec3& p) {
  float s = m.grid.aabb_scale;
  Vec3 x;
  for (int k = 0; k < 3; ++k) x[k] = std::clamp((p[k] - (0.5f - 0.5f * s)) / s, 0.f, 1.f);
  return x;
}

uint32_t grid_index(const NerfGrid& g, int l, uint32_t cx, uint32_t cy, uint32_t cz) {
  uint32_t r = g.res[l], idx;
  if (g.dense[l]) {
    cx = std::min(cx, r - 1);
    cy = std::min(cy, r - 1);
    cz = std::min(cz, r - 1);
    idx = cx + cy * r + cz * r * r;
  } else {
    idx = (cx ^ (cy * 2654435761u) ^ (cz * 805459861u)) & (g.size[l] - 1);
  }
  return g.offset[l] + idx;
}

template <class F>
void for_corners(const Model& m, const Vec3& p, F&& f) {
  Vec3 x = grid_coord(m, p);
  for (int l = 0; l < PX_NERF_LEVELS; ++l) {
    uint32_t c[3];
    float w[3];
    for (int k = 0; k < 3; ++k) {
      float pos = x[k] * m.grid.scale[l] + 0.5f;
      float fl = std::floor(pos);
      c[k] = uint32_t(fl);
      w[k] = pos - fl;
    }
    for (int k = 0; k < 8; ++k) {
      int ox = k & 1, oy = (k >> 1) & 1, oz = (k >> 2) & 1;
      float wt = (ox ? w[0] : 1 - w[0]) * (oy ? w[1] : 1 - w[1]) * (oz ? w[2] : 1 - w[2]);
      f(l, grid_index(m.grid, l, c[0] + ox, c[1] + oy, c[2] + oz), wt);
    }
  }
}

template <size_t IN, size_t OUT>
void matvec(const float* W, const std::array<float, IN>& x, std::array<float, OUT>& y, bool relu) {
  for (size_t o = 0; o < OUT; ++o) {
    float s = 0;
    for (size_t i = 0; i < IN; ++i) s += W[o * IN + i] * x[i];
    y[o] = relu ? std::max(s, 0.f) : s;
  }
}
template <size_t IN, size_t OUT>
void matvec_t(const float* W, const std::array<float, OUT>& d, std::array<float, IN>& y) {
  y.fill(0.f);
  for (size_t o = 0; o < OUT; ++o)
    for (size_t i = 0; i < IN; ++i) y[i] += W[o * IN + i] * d[o];
}
template <size_t IN, size_t OUT>
void outer_add(float* G, const std::array<float, OUT>& d, const std::array<float, IN>& x) {
  for (size_t o = 0; o < OUT; ++o)
    for (size_t i = 0; i < IN; ++i) G[o * IN + i] += d[o] * x[i];
}
float sigmoid(float x) { return 1.f / (1.f + std::exp(-x)); }
}  // namespace

std::array<float, PX_NERF_ENC> encode(const Model& m, const Vec3& p) {
  std::array<float, PX_NERF_ENC> e{};
  for_corners(m, p, [&](int l, uint32_t idx, float w) {
    e[2 * l] += w * m.params[2 * idx];
    e[2 * l + 1] += w * m.params[2 * idx + 1];
  });
  return e;
}

void encode_backward(const Model& m, const Vec3& p, const std::array<float, PX_NERF_ENC>& d,
                     std::vector<float>& grad) {
  for_corners(m, p, [&](int l, uint32_t idx, float w) {
    grad[2 * idx] += w * d[2 * l];
    grad[2 * idx + 1] += w * d[2 * l + 1];
  });
}

std::array<float, PX_NERF_SH> sh4(const Vec3& d) {
  float x = d[0], y = d[1], z = d[2], xx = x * x, yy = y * y, zz = z * z;
  return {0.28209479177387814f,
          -0.48860251190291987f * y,
          0.48860251190291987f * z,
          -0.48860251190291987f * x,
          1.0925484305920792f * x * y,
          -1.0925484305920792f * y * z,
          0.94617469575755997f * zz - 0.31539156525251999f,
          -1.0925484305920792f * x * z,
          0.54627421529603959f * (xx - yy),
          0.59004358992664352f * y * (yy - 3 * xx),
          2.8906114426405538f * x * y * z,
          0.45704579946446572f * y * (1 - 5 * zz),
          0.3731763325901154f * z * (5 * zz - 3),
          0.45704579946446572f * x * (1 - 5 * zz),
          1.4453057213202769f * z * (xx - yy),
          0.59004358992664352f * x * (3 * yy - xx)};
}

FieldEval field_forward(const Model& m, const Vec3& p, const Vec3& dir) {
  FieldEval f;
  const float* W = m.params.data() + m.mlp_offset();
  f.enc = encode(m, p);
  matvec(W + PX_NERF_WD1, f.enc, f.hd, true);
  std::array<float, PX_NERF_DOUT> dout;
  matvec(W + PX_NERF_WD2, f.hd, dout, false);
  auto sh = sh4(dir);
  for (int i = 0; i < PX_NERF_DOUT; ++i) f.cin[i] = dout[i];
  for (int i = 0; i < PX_NERF_SH; ++i) f.cin[PX_NERF_DOUT + i] = sh[i];
  matvec(W + PX_NERF_WC1, f.cin, f.hc1, true);
  matvec(W + PX_NERF_WC2, f.hc1, f.hc2, true);
  std::array<float, PX_NERF_COUT> co;
  matvec(W + PX_NERF_WC3, f.hc2, co, false);
  f.raw = {dout[0], co[0], co[1], co[2]};
  return f;
}

void field_backward(const Model& m, const Vec3& p, const Vec3& dir, const std::array<float, 4>& d_raw,
                    std::vector<float>& grad) {
  FieldEval f = field_forward(m, p, dir);
  const float* W = m.params.data() + m.mlp_offset();
  float* G = grad.data() + m.mlp_offset();
  std::array<float, PX_NERF_COUT> d_out = {d_raw[1], d_raw[2], d_raw[3], 0.f};
  outer_add(G + PX_NERF_WC3, d_out, f.hc2);
  std::array<float, PX_NERF_HIDDEN> d2, d1, dh;
  matvec_t(W + PX_NERF_WC3, d_out, d2);
  for (int i = 0; i < PX_NERF_HIDDEN; ++i) d2[i] = f.hc2[i] > 0 ? d2[i] : 0.f;
  outer_add(G + PX_NERF_WC2, d2, f.hc1);
  matvec_t(W + PX_NERF_WC2, d2, d1);
  for (int i = 0; i < PX_NERF_HIDDEN; ++i) d1[i] = f.hc1[i] > 0 ? d1[i] : 0.f;
  outer_add(G + PX_NERF_WC1, d1, f.cin);
  std::array<float, PX_NERF_CIN> dcin;
  matvec_t(W + PX_NERF_WC1, d1, dcin);
  std::array<float, PX_NERF_DOUT> ddout;
  for (int i = 0; i < PX_NERF_DOUT; ++i) ddout[i] = dcin[i];
  ddout[0] += d_raw[0];
  outer_add(G + PX_NERF_WD2, ddout, f.hd);
  matvec_t(W + PX_NERF_WD2, ddout, dh);
  for (int i = 0; i < PX_NERF_HIDDEN; ++i) dh[i] = f.hd[i] > 0 ? dh[i] : 0.f;
  outer_add(G + PX_NERF_WD1, dh, f.enc);
  std::array<float, PX_NERF_ENC> denc;
  matvec_t(W + PX_NERF_WD1, dh, denc);
  encode_backward(m, p, denc, grad);
}

Composite composite(const std::vector<RaySample>& s, const Vec3& bg) {
  Composite c{{0, 0, 0}, 0, 1, 0};
  for (size_t i = 0; i < s.size(); ++i) {
    float sigma = std::exp(std::min(s[i].raw[0], 15.f));
    float alpha = 1 - std::exp(-sigma * s[i].dt);
    float w = c.T * alpha;
    for (int k = 0; k < 3; ++k) c.rgb[k] += w * sigmoid(s[i].raw[1 + k]);
    c.depth += w * s[i].t;
    c.T *= 1 - alpha;
    c.used = uint32_t(i + 1);
    if (c.T < 1e-4f) break;
  }
  for (int k = 0; k < 3; ++k) c.rgb[k] += c.T * bg[k];
  return c;
}

std::vector<std::array<float, 4>> composite_backward(const std::vector<RaySample>& s, const Vec3& bg,
                                                     const Vec3& dC) {
  Composite c = composite(s, bg);
  std::vector<std::array<float, 4>> g(s.size(), {0, 0, 0, 0});
  float T = 1;
  Vec3 prefix{0, 0, 0};
  for (uint32_t i = 0; i < c.used; ++i) {
    float sigma = std::exp(std::min(s[i].raw[0], 15.f));
    float alpha = 1 - std::exp(-sigma * s[i].dt);
    float w = T * alpha, Tn = T * (1 - alpha);
    float dsig = 0;
    for (int k = 0; k < 3; ++k) {
      float col = sigmoid(s[i].raw[1 + k]);
      prefix[k] += w * col;
      dsig += dC[k] * (Tn * col - (c.rgb[k] - prefix[k]));
      g[i][1 + k] = dC[k] * w * col * (1 - col);
    }
    g[i][0] = s[i].raw[0] < 15.f ? s[i].dt * dsig * sigma : 0.f;
    T = Tn;
  }
  return g;
}

}  // namespace px::nerf
