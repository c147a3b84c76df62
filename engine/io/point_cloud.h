#pragma once
// The point-cloud data model shared by the readers, writers and engine/points.
// Positions are double: georeferenced LAS/E57 coordinates (1e5-1e7 m) lose
// centimetres in float. Code that computes in float (GPU kernels) first
// subtracts an origin with recentred().
#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <string>
#include <vector>

namespace px::io {

// A per-point attribute the model has no dedicated slot for (LAS
// classification, GPS time, PLY "quality", PCD "curvature", ...).
struct ScalarField {
  std::string name;
  std::vector<double> values;  // one per point
};

// A LAS variable-length record (VLR, or EVLR after the points) kept as read
// so that LAS to LAS keeps the coordinate system (GeoTIFF keys, WKT) and the
// rest of the file's metadata.
struct LasRecord {
  std::string user_id, description;
  uint16_t record_id = 0;
  bool extended = false;  // an EVLR
  std::vector<uint8_t> data;
};

struct PointCloud {
  std::vector<Eigen::Vector3d> positions;
  std::vector<Eigen::Vector3f> colors;   // empty or one per point, RGB in [0,1]
  std::vector<Eigen::Vector3f> normals;  // empty or one per point
  std::vector<float> intensity;          // empty or one per point, as stored
  std::vector<ScalarField> fields;
  // Mesh faces (PLY); polygons are split into triangle fans on read.
  std::vector<std::array<uint32_t, 3>> triangles;
  // Organised clouds (PCD WIDTH x HEIGHT, E57 grids) keep their grid:
  // point (col, row) is at index row * width + col. height == 1: unorganised.
  uint32_t width = 0, height = 1;
  // Metadata of a LAS source: its VLRs/EVLRs (without the extra-bytes
  // descriptors, which the writer regenerates) and its global encoding
  // (-1: not from LAS). Kept by select(); only write_las stores it.
  std::vector<LasRecord> las_records;
  int las_global_encoding = -1;

  size_t size() const { return positions.size(); }
  bool empty() const { return positions.empty(); }
  bool has_colors() const { return !colors.empty(); }
  bool has_normals() const { return !normals.empty(); }
  bool has_intensity() const { return !intensity.empty(); }
  bool organised() const { return height > 1; }

  ScalarField* field(const std::string& name);
  const ScalarField* field(const std::string& name) const;
  // Creates the field (zero-filled) when absent.
  ScalarField& add_field(const std::string& name);

  // Throws px::Error (naming `where`) when an attribute's length differs
  // from the point count or the grid does not match it.
  void validate(const std::string& where) const;

  // Keeps the listed points (any order, repeats allowed) and every
  // attribute with them; the result is unorganised and has no faces.
  PointCloud select(const std::vector<size_t>& idx) const;
  // Drops points with a non-finite coordinate (unorganised result).
  PointCloud finite() const;

  // Axis-aligned bounds of the finite points; {+inf,-inf} when none.
  std::pair<Eigen::Vector3d, Eigen::Vector3d> bounds() const;
  // Float positions relative to `origin` (centre of bounds when omitted).
  std::vector<Eigen::Vector3f> recentred(Eigen::Vector3d* origin_out = nullptr) const;
};

// Value of field/attribute `name` at point i for pass-through filters:
// x y z, r g b, nx ny nz, intensity, or any scalar field. Throws when absent.
double attribute(const PointCloud& pc, const std::string& name, size_t i);
bool has_attribute(const PointCloud& pc, const std::string& name);

}  // namespace px::io
