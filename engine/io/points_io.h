#pragma once
// Point-cloud files. Readers throw px::Error as "FILE: FIELD: what" on bad,
// truncated or unsupported input and never read past the buffer; writers
// write atomically (temp file + rename).
//   PLY  ascii / binary LE / binary BE, any vertex properties, faces;
//        other elements (e.g. range_grid) are skipped.
//   PCD  v0.5-v0.7 ascii / binary / binary_compressed (LZF).
//   LAS  1.0-1.4, point formats 0-10, extra bytes, EVLRs (LAZ is rejected).
//   E57  cartesian or spherical scans, float / integer / scaled-integer
//        fields, colour, intensity; every page's CRC-32C is checked.
#include <string>

#include "io/point_cloud.h"

namespace px::io {

enum class PlyFormat { ascii, binary_le, binary_be };
enum class PcdFormat { ascii, binary, binary_compressed };

PointCloud read_ply(const std::string& path);
// Positions are written as double so a round trip is lossless; colours as
// uchar; normals, intensity and scalar fields as float / double.
void write_ply(const std::string& path, const PointCloud& pc, PlyFormat fmt = PlyFormat::binary_le);

PointCloud read_pcd(const std::string& path);
// x y z as F 4 (what PCL's PointXYZ expects), rgb packed as U 4.
void write_pcd(const std::string& path, const PointCloud& pc, PcdFormat fmt = PcdFormat::binary);

struct LasInfo {
  int version_major = 0, version_minor = 0, point_format = 0, record_length = 0;
  uint64_t point_count = 0;
  Eigen::Vector3d scale{0, 0, 0}, offset{0, 0, 0};
  int vlr_count = 0, evlr_count = 0, extra_bytes = 0;
};
// Classification, return number/count, GPS time, user data, scan angle,
// point source id and named extra bytes become scalar fields; RGB colours;
// intensity the intensity channel. `info` receives the header summary.
PointCloud read_las(const std::string& path, LasInfo* info = nullptr);
// LAS 1.4 point format 6 (7 with colour); scale 1 mm unless given; scalar
// fields without a LAS slot are stored as double extra bytes.
// Non-finite points are dropped (with their count on stderr); returns the
// number of points written.
size_t write_las(const std::string& path, const PointCloud& pc, double scale = 0.001);

// All scans of the file are concatenated after applying their poses.
PointCloud read_e57(const std::string& path);
// One cartesian-float scan, with colour and intensity when present.
void write_e57(const std::string& path, const PointCloud& pc);

// By extension: .ply .pcd .las .e57 (case-insensitive).
PointCloud read_points(const std::string& path);
// Returns the number of points written (LAS drops non-finite ones).
size_t write_points(const std::string& path, const PointCloud& pc);
std::string points_format_of(const std::string& path);  // "ply", ... or throws

// Meshes (a cloud with triangles; colours and normals when present) by
// extension: .ply (write_ply), .obj (Wavefront: `v x y z [r g b]`, `vn`,
// `f a//a ...`, 1-based), .glb (binary glTF 2.0 through tinygltf: POSITION,
// NORMAL, COLOR_0 as normalised RGBA8, uint32 indices; turned to glTF's +Y
// up, positions relative to the bounds centre held in the node's
// translation). A cloud without faces or with a non-finite vertex is refused.
void write_mesh(const std::string& path, const PointCloud& mesh);
std::string mesh_format_of(const std::string& path);  // "ply", "obj", "glb" or throws

namespace detail {
// Writers of formats without a place for LAS records (the coordinate system)
// say on stderr what they drop.
void warn_las_records_dropped(const std::string& path, const PointCloud& pc, const char* format);
}  // namespace detail

}  // namespace px::io
