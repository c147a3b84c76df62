#pragma once
// Hash-grid NeRF (Instant-NGP style): configuration, the parameter layout,
// the model file, and a plain CPU reference of every GPU kernel (used by the
// tests and as executable documentation of the maths).
#include <array>
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "nerf/nerf_interface.h"

namespace px::nerf {

// The shader-interface records that are also host data.
using shaderio::NerfCamera;
using shaderio::NerfGrid;

using Vec3 = std::array<float, 3>;

// Where a scene's world sits in grid space (the unit cube of aabb_scale 1):
// grid = s * R * world + t. A transforms.json gives s = scale (0.33) and
// t = offset (0.5) with R = I; a COLMAP model is also centred, turned
// upright and scaled (load_dataset). Camera axes stay OpenGL.
struct WorldToGrid {
  float s = 0.33f;
  std::array<float, 9> R = {1, 0, 0, 0, 1, 0, 0, 0, 1};  // row-major rotation
  Vec3 t = {0.5f, 0.5f, 0.5f};
  Vec3 to_grid(const Vec3& w) const;
  Vec3 to_world(const Vec3& g) const;
  // A camera-to-world matrix (3x4 row-major) from world to grid space.
  void c2w_to_grid(float c2w[12]) const;
  void c2w_to_world(float c2w[12]) const;
  void check(const std::string& where) const;  // finite, s > 0, R orthonormal
};

struct Config {
  uint32_t log2_table = 19;  // T = 2^19 entries per hashed level
  uint32_t n_min = 16;       // coarsest resolution
  float aabb_scale = 1.f;    // power of two; Nmax = 2048 * aabb_scale
  uint32_t occ_res = 128;    // occupancy grid cells per axis per cascade
  float cone_angle = 0.f;    // 0 for synthetic scenes, 1/256 for large ones
  uint32_t seed = 1337;
  void check() const;
  uint32_t cascades() const;
  float min_step() const { return 1.7320508f / 1024.f; }
};

// Per-level geometry of the hash encoding (the GPU's NerfGrid).
NerfGrid make_grid(const Config& c);
inline uint32_t grid_floats(const NerfGrid& g) { return 2 * g.n_entries; }

// The whole model: parameters [grid | MLP] and the occupancy grid.
struct Model {
  Config config;
  NerfGrid grid{};
  std::vector<float> params;       // grid_floats + PX_NERF_MLP_PARAMS
  std::vector<float> occ_density;  // cascades * res^3 optical thickness (EMA)
  std::vector<uint32_t> occ_bits;  // cascades * res^3 / 32
  uint32_t step = 0;
  WorldToGrid world_to_grid;  // of the training data (render, mesh and depth map back with it)

  static Model create(const Config& c);  // random init (seeded)
  uint32_t mlp_offset() const { return grid_floats(grid); }
  void save(const std::filesystem::path& path) const;
  static Model load(const std::filesystem::path& path);
};

// ---- CPU reference ---------------------------------------------------------

// Hash-encoded features of a grid-space point (32 floats).
std::array<float, PX_NERF_ENC> encode(const Model& m, const Vec3& p);
// Adds w * dL/dfeature into grad (grid part, 2 * n_entries floats).
void encode_backward(const Model& m, const Vec3& p, const std::array<float, PX_NERF_ENC>& d_enc,
                     std::vector<float>& grad);
std::array<float, PX_NERF_SH> sh4(const Vec3& d);

// Field output: raw = (log density, rgb logits) and the activations.
struct FieldEval {
  std::array<float, PX_NERF_ENC> enc;
  std::array<float, PX_NERF_HIDDEN> hd, hc1, hc2;
  std::array<float, PX_NERF_CIN> cin;
  std::array<float, 4> raw;
};
FieldEval field_forward(const Model& m, const Vec3& p, const Vec3& dir);
// Accumulates dL/dparams (full layout) from dL/draw.
void field_backward(const Model& m, const Vec3& p, const Vec3& dir, const std::array<float, 4>& d_raw,
                    std::vector<float>& grad);

// One ray's samples for compositing.
struct RaySample {
  std::array<float, 4> raw;
  float dt, t;
};
struct Composite {
  Vec3 rgb;
  float depth, T;
  uint32_t used;
};
Composite composite(const std::vector<RaySample>& s, const Vec3& bg);
// dL/draw per sample for dL/dC (used samples only; the rest stay zero).
std::vector<std::array<float, 4>> composite_backward(const std::vector<RaySample>& s, const Vec3& bg,
                                                     const Vec3& dL_dC);

}  // namespace px::nerf
