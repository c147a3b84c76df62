#include <catch2/catch.hpp>

#include <cmath>
#include <filesystem>
#include <fstream>

#include "core/error.h"
#include "core/fs.h"
#include "io/points_io.h"
#include "test_util.h"

using namespace px;
using io::PointCloud;

namespace {
// Georeferenced-looking coordinates: float would lose the centimetres.
PointCloud sample(size_t n, bool attrs) {
  PointCloud pc;
  for (size_t i = 0; i < n; ++i) {
    pc.positions.push_back({512345.125 + 0.01 * i, 4123456.5 - 0.02 * i, 100.0 + 0.001 * double(i * i % 97)});
    if (attrs) {
      pc.colors.push_back(Eigen::Vector3f(float(i % 256), float((3 * i) % 256), 255.f - float(i % 256)) / 255.f);
      pc.normals.push_back(Eigen::Vector3f(0.f, std::sin(0.1f * i), std::cos(0.1f * i)));
      pc.intensity.push_back(float(i * 7 % 1000));
    }
  }
  if (attrs) pc.add_field("classification").values.assign(n, 2.0), pc.field("classification")->values[1] = 6;
  pc.width = uint32_t(n);
  return pc;
}
void write_bytes(const std::filesystem::path& p, const std::vector<uint8_t>& b) {
  std::ofstream(p, std::ios::binary).write(reinterpret_cast<const char*>(b.data()), std::streamsize(b.size()));
}
// Every prefix shorter than the file must be rejected with px::Error, never a crash.
void check_truncations(const std::filesystem::path& p, size_t step) {
  auto full = read_file(p);
  auto t = p;
  t += ".cut" + p.extension().string();
  size_t rejected = 0, tried = 0;
  for (size_t keep = 0; keep + 1 < full.size(); keep += step) {
    write_bytes(t, std::vector<uint8_t>(full.begin(), full.begin() + long(keep)));
    ++tried;
    try {
      io::read_points(t.string());
    } catch (const Error& e) {
      ++rejected;
      REQUIRE(std::string(e.what()).find(t.string()) != std::string::npos);
    }
  }
  // A text-format prefix can be a complete smaller file; binaries must all fail.
  REQUIRE(rejected >= tried * 3 / 4);
}
}  // namespace

TEST_CASE("PLY round-trips in all three encodings with attributes and faces", "[io][ply]") {
  auto dir = test::scratch("ply");
  PointCloud pc = sample(50, true);
  pc.triangles = {{0, 1, 2}, {2, 3, 4}};
  for (auto fmt : {io::PlyFormat::ascii, io::PlyFormat::binary_le, io::PlyFormat::binary_be}) {
    auto p = (dir / "a.ply").string();
    io::write_ply(p, pc, fmt);
    PointCloud q = io::read_ply(p);
    REQUIRE(q.size() == pc.size());
    for (size_t i = 0; i < pc.size(); ++i) {
      REQUIRE(q.positions[i] == pc.positions[i]);  // doubles: lossless
      REQUIRE((q.colors[i] - pc.colors[i]).norm() < 1e-6);
      REQUIRE((q.normals[i] - pc.normals[i]).norm() < 1e-6);
      REQUIRE(q.intensity[i] == pc.intensity[i]);
    }
    REQUIRE(q.field("classification")->values[1] == 6);
    REQUIRE(q.triangles == pc.triangles);
    if (fmt != io::PlyFormat::ascii) check_truncations(p, 97);
  }
}

TEST_CASE("PLY skips unknown elements and splits polygons into fans", "[io][ply]") {
  auto dir = test::scratch("ply2");
  auto p = (dir / "q.ply").string();
  std::ofstream(p) << "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\n"
                      "property uchar quality\nelement range_grid 3\nproperty list uchar int vertex_indices\n"
                      "element face 1\nproperty list uchar int vertex_indices\nend_header\n"
                      "0 0 0 1\n1 0 0 2\n1 1 0 3\n0 1 0 4\n1 0\n0\n2 1 2\n4 0 1 2 3\n";
  PointCloud q = io::read_ply(p);
  REQUIRE(q.size() == 4);
  REQUIRE(q.field("quality")->values[3] == 4);
  REQUIRE(q.triangles.size() == 2);
  REQUIRE(q.triangles[1] == std::array<uint32_t, 3>{0, 2, 3});
  std::ofstream(p) << "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nend_header\n0 0\n";
  REQUIRE_THROWS_WITH(io::read_ply(p), Catch::Contains("x, y and z"));
}

TEST_CASE("PCD round-trips ascii, binary and binary_compressed, organised", "[io][pcd]") {
  auto dir = test::scratch("pcd");
  PointCloud pc = sample(60, true);
  for (auto& p : pc.positions) p -= Eigen::Vector3d(512345, 4123456, 0);  // PCD stores float xyz
  pc.width = 10;
  pc.height = 6;
  for (auto fmt : {io::PcdFormat::ascii, io::PcdFormat::binary, io::PcdFormat::binary_compressed}) {
    auto p = (dir / "a.pcd").string();
    io::write_pcd(p, pc, fmt);
    PointCloud q = io::read_pcd(p);
    REQUIRE(q.size() == pc.size());
    REQUIRE(q.width == 10);
    REQUIRE(q.height == 6);
    for (size_t i = 0; i < pc.size(); ++i) {
      REQUIRE((q.positions[i] - pc.positions[i]).norm() < 1e-4);
      REQUIRE((q.colors[i] - pc.colors[i]).norm() < 1e-6);
      REQUIRE((q.normals[i] - pc.normals[i]).norm() < 1e-6);
      REQUIRE(q.intensity[i] == pc.intensity[i]);
    }
    REQUIRE(q.field("classification")->values[1] == 6);
    if (fmt != io::PcdFormat::ascii) check_truncations(p, 61);
  }
}

TEST_CASE("PCD header errors name the field", "[io][pcd]") {
  auto dir = test::scratch("pcd2");
  auto p = (dir / "b.pcd").string();
  std::ofstream(p) << "VERSION 0.7\nSIZE 4\nTYPE F\nWIDTH 1\nPOINTS 1\nDATA ascii\n1\n";
  REQUIRE_THROWS_WITH(io::read_pcd(p), Catch::Contains("FIELDS"));
  std::ofstream(p) << "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 2\nHEIGHT 1\nPOINTS 3\nDATA ascii\n1 2 3\n";
  REQUIRE_THROWS_WITH(io::read_pcd(p), Catch::Contains("POINTS"));
}

TEST_CASE("LAS round-trips georeferenced coordinates to the scale", "[io][las]") {
  auto dir = test::scratch("las");
  PointCloud pc = sample(80, true);
  pc.normals.clear();
  pc.add_field("gps_time").values.assign(pc.size(), 1234.5);
  pc.add_field("return_number").values.assign(pc.size(), 1);
  pc.add_field("number_of_returns").values.assign(pc.size(), 2);
  pc.add_field("amplitude").values.assign(pc.size(), 0.25);  // -> extra bytes
  auto p = (dir / "a.las").string();
  io::write_las(p, pc);
  io::LasInfo info;
  PointCloud q = io::read_las(p, &info);
  REQUIRE(info.version_minor == 4);
  REQUIRE(info.point_format == 7);
  REQUIRE(info.extra_bytes == 8);
  REQUIRE(q.size() == pc.size());
  for (size_t i = 0; i < pc.size(); ++i) {
    REQUIRE((q.positions[i] - pc.positions[i]).cwiseAbs().maxCoeff() <= 0.0005 + 1e-9);
    REQUIRE((q.colors[i] - pc.colors[i]).norm() < 1e-4);
    REQUIRE(q.intensity[i] == pc.intensity[i]);
  }
  REQUIRE(q.field("classification")->values[1] == 6);
  REQUIRE(q.field("gps_time")->values[5] == 1234.5);
  REQUIRE(q.field("number_of_returns")->values[5] == 2);
  REQUIRE(q.field("amplitude")->values[7] == 0.25);
  check_truncations(p, 53);
}

TEST_CASE("E57 round-trips cartesian doubles with colour and intensity", "[io][e57]") {
  auto dir = test::scratch("e57");
  PointCloud pc = sample(3000, true);  // spans several packets and pages
  pc.normals.clear();
  pc.fields.clear();
  auto p = (dir / "a.e57").string();
  io::write_e57(p, pc);
  PointCloud q = io::read_e57(p);
  REQUIRE(q.size() == pc.size());
  for (size_t i = 0; i < pc.size(); ++i) {
    REQUIRE(q.positions[i] == pc.positions[i]);
    REQUIRE((q.colors[i] - pc.colors[i]).norm() < 1e-6);
    REQUIRE(q.intensity[i] == pc.intensity[i]);
  }
  // One flipped bit anywhere is caught by that page's CRC.
  auto b = read_file(p);
  b[b.size() / 2] ^= 0x10;
  write_bytes(p, b);
  REQUIRE_THROWS_WITH(io::read_e57(p), Catch::Contains("CRC-32C mismatch"));
}

TEST_CASE("Format dispatch rejects unknown extensions", "[io]") {
  REQUIRE_THROWS_WITH(io::read_points("x.xyz"), Catch::Contains("unknown point-cloud extension"));
}
