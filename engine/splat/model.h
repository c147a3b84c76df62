#pragma once
// The Gaussian model on the host, and its files.
//
// Parameters are stored raw, as the reference trainer stores them: log-scales,
// quaternions w x y z (not necessarily normalised), opacity logits, and SH
// coefficients per Gaussian in coefficient-major order [K][3] (rgb inner),
// K = (sh_degree + 1)^2. The flat layout matches the GPU params buffer
// (shaders/splat/splat_interface.h).
#include <array>
#include <cstdint>
#include <string>
#include <vector>

namespace px::splat {

inline uint32_t sh_coeffs(uint32_t degree) { return (degree + 1) * (degree + 1); }
constexpr float kSH0 = 0.28209479177387814f;  // Y_0^0

struct Model {
  uint32_t sh_degree = 3;
  std::vector<float> means;      // [N][3]
  std::vector<float> scales;     // [N][3] log
  std::vector<float> quats;      // [N][4] w x y z
  std::vector<float> opacities;  // [N] logits
  std::vector<float> sh;         // [N][K][3]

  size_t size() const { return opacities.size(); }
  uint32_t coeffs() const { return sh_coeffs(sh_degree); }
  void resize(size_t n);  // zero-fills new SH, unit quats
  // Throws px::Error when array sizes disagree or a value is not finite.
  void check() const;
  // Floats in the flat params layout.
  size_t param_floats() const { return size() * (11 + 3 * size_t(coeffs())); }
  std::vector<float> flatten() const;
  void unflatten(const std::vector<float>& flat);
  // Appends Gaussian i of `src` (same SH degree).
  void push_from(const Model& src, size_t i);
  // Overwrites Gaussian j with src's Gaussian i (same SH degree; src may be *this, i != j).
  void copy_from(const Model& src, size_t i, size_t j);
  // Axis-aligned bounds of the means.
  std::array<float, 6> bounds() const;
};

// Random Gaussians in a box: isotropic scale from the point density, grey colour.
Model random_model(size_t n, const std::array<float, 6>& box, uint32_t sh_degree, uint32_t seed);
// From points (+ optional rgb in [0,1]): scales from the mean distance to the
// 3 nearest neighbours, as in the reference; opacity 0.1.
Model model_from_points(const std::vector<float>& xyz, const std::vector<float>& rgb, uint32_t sh_degree);
// The same from a point-cloud file (PLY, PCD, LAS or E57, io::read_points),
// its colours when it has them; px::Error naming the file when it has no points.
Model model_from_cloud_file(const std::string& path, uint32_t sh_degree);

// Standard 3DGS PLY (binary little-endian): x y z nx ny nz f_dc_0..2
// f_rest_0..(3(K-1)-1) opacity scale_0..2 rot_0..3, f_rest channel-major.
// Reads binary little/big endian and ascii, float or double properties; the
// SH degree follows from the number of f_rest properties.
Model read_ply(const std::string& path);
void write_ply(const std::string& path, const Model& m);
// antimatter15 .splat: 32 bytes per Gaussian (xyz float, scale float3 linear,
// rgba u8 with opacity sigmoid, quat u8 (q * 128 + 128), w x y z), sorted by
// decreasing scale * opacity.
void write_splat(const std::string& path, const Model& m);

}  // namespace px::splat
