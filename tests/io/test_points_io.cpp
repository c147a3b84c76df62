#include <catch2/catch.hpp>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>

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
      pc.colors.push_back(Eigen::Vector3f(float(i % 256), float((3 * i) % 256), 255.f - float(i % 256)) /
                          255.f);
      pc.normals.push_back(Eigen::Vector3f(0.f, std::sin(0.1f * i), std::cos(0.1f * i)));
      pc.intensity.push_back(float(i * 7 % 1000));
    }
  }
  if (attrs) pc.add_field("classification").values.assign(n, 2.0), pc.field("classification")->values[1] = 6;
  pc.width = uint32_t(n);
  return pc;
}
void write_bytes(const std::filesystem::path& p, const std::vector<uint8_t>& b) {
  std::ofstream(p, std::ios::binary)
      .write(reinterpret_cast<const char*>(b.data()), std::streamsize(b.size()));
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
  std::ofstream(p)
      << "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\n"
         "property uchar quality\nelement range_grid 3\nproperty list uchar int vertex_indices\n"
         "element face 1\nproperty list uchar int vertex_indices\nend_header\n"
         "0 0 0 1\n1 0 0 2\n1 1 0 3\n0 1 0 4\n1 0\n0\n2 1 2\n4 0 1 2 3\n";
  PointCloud q = io::read_ply(p);
  REQUIRE(q.size() == 4);
  REQUIRE(q.field("quality")->values[3] == 4);
  REQUIRE(q.triangles.size() == 2);
  REQUIRE(q.triangles[1] == std::array<uint32_t, 3>{0, 2, 3});
  std::ofstream(p)
      << "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nend_header\n0 0\n";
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
  std::ofstream(p) << "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 2\nHEIGHT 1\nPOINTS 3\nDATA "
                      "ascii\n1 2 3\n";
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

TEST_CASE("LAS drops non-finite points instead of storing them at the offset", "[io][las]") {
  auto dir = test::scratch("las-nan");
  PointCloud pc = sample(40, true);
  pc.normals.clear();
  const double nan = std::numeric_limits<double>::quiet_NaN();
  for (size_t i = 0; i < pc.size(); i += 4) pc.positions[i] = {nan, nan, nan};
  pc.positions[1].z() = std::numeric_limits<double>::infinity();
  pc.width = 8, pc.height = 5;  // organised, as a PCD with holes
  auto p = (dir / "a.las").string();
  io::write_las(p, pc);
  PointCloud q = io::read_las(p);
  REQUIRE(q.size() == 40 - 10 - 1);
  auto [lo, hi] = q.bounds();
  auto [plo, phi] = pc.bounds();
  REQUIRE((lo - plo).cwiseAbs().maxCoeff() < 1e-3);
  REQUIRE((hi - phi).cwiseAbs().maxCoeff() < 1e-3);
  REQUIRE((q.positions[0] - pc.positions[2]).norm() < 1e-3);
  REQUIRE(q.intensity[0] == pc.intensity[2]);
}

TEST_CASE("LAS to LAS keeps VLRs, EVLRs and the global encoding", "[io][las]") {
  auto dir = test::scratch("las-vlr");
  PointCloud pc = sample(10, true);
  pc.normals.clear();
  pc.add_field("amplitude").values.assign(pc.size(), 0.5);  // its extra-bytes VLR sits beside them
  pc.las_global_encoding = 0x1;                             // GeoTIFF CRS, adjusted GPS time
  pc.las_records.push_back({"LASF_Projection", "GeoKeyDirectoryTag", 34735, false, {1, 0, 1, 0, 2, 0, 3, 4}});
  pc.las_records.push_back({"LASF_Projection", "OGC WKT", 2112, true, std::vector<uint8_t>(70000, 'w')});
  auto p = (dir / "a.las").string();
  io::write_las(p, pc);
  io::LasInfo info;
  PointCloud q = io::read_las(p, &info);
  REQUIRE(info.vlr_count == 2);  // GeoKey + extra bytes
  REQUIRE(info.evlr_count == 1);
  REQUIRE(q.las_global_encoding == 0x1);
  REQUIRE(q.las_records.size() == 2);
  REQUIRE(q.las_records[0].user_id == "LASF_Projection");
  REQUIRE(q.las_records[0].record_id == 34735);
  REQUIRE(q.las_records[0].description == "GeoKeyDirectoryTag");
  REQUIRE(q.las_records[0].data == pc.las_records[0].data);
  REQUIRE(q.las_records[1].extended);
  REQUIRE(q.las_records[1].data.size() == 70000);
  REQUIRE(q.field("amplitude")->values[3] == 0.5);
  // Records survive the filters' select(); a cloud not from LAS gets the WKT bit.
  REQUIRE(q.select({0, 1}).las_records.size() == 2);
  io::write_las(p, sample(3, false));
  REQUIRE(io::read_las(p).las_global_encoding == 0x10);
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

namespace {
// A hand-built LAS file: one point per format with known field values.
std::vector<uint8_t> make_las(int fmt, int minor) {
  static const int rec[11] = {20, 28, 26, 34, 57, 63, 30, 36, 38, 59, 67};
  int hdr = minor >= 4 ? 375 : 227, len = rec[fmt] + 3;  // + 3 undocumented extra bytes
  std::vector<uint8_t> b(size_t(hdr + len), 0);
  auto put = [&](size_t at, auto v) { std::memcpy(b.data() + at, &v, sizeof v); };
  std::memcpy(b.data(), "LASF", 4);
  b[24] = 1, b[25] = uint8_t(minor);
  put(94, uint16_t(hdr));
  put(96, uint32_t(hdr));
  b[104] = uint8_t(fmt);
  put(105, uint16_t(len));
  put(107, uint32_t(fmt >= 6 ? 0 : 1));
  for (int k = 0; k < 3; ++k) put(131 + 8 * k, 0.01), put(155 + 8 * k, 1000.0 * (k + 1));
  if (minor >= 4) put(247, uint64_t(1));
  uint8_t* p = b.data() + hdr;
  auto pp = [&](int at, auto v) { std::memcpy(p + at, &v, sizeof v); };
  pp(0, int32_t(150)), pp(4, int32_t(-250)), pp(8, int32_t(12345));
  pp(12, uint16_t(777));
  if (fmt <= 5) {
    p[14] = uint8_t(2 | (3 << 3));  // return 2 of 3
    p[15] = 6;                      // building
    p[16] = uint8_t(int8_t(-12));
    pp(18, uint16_t(42));
    if (fmt == 1 || fmt >= 3) pp(20, 98765.25);
    int rgb = fmt == 2 ? 20 : 28;
    if (fmt == 2 || fmt == 3 || fmt == 5)
      pp(rgb, uint16_t(65535)), pp(rgb + 2, uint16_t(32768)), pp(rgb + 4, uint16_t(0));
  } else {
    p[14] = uint8_t(2 | (3 << 4));
    p[16] = 6;
    pp(18, int16_t(-2000));  // -12 degrees at 0.006
    pp(20, uint16_t(42));
    pp(22, 98765.25);
    if (fmt == 7 || fmt == 8 || fmt == 10)
      pp(30, uint16_t(65535)), pp(32, uint16_t(32768)), pp(34, uint16_t(0));
    if (fmt == 8 || fmt == 10) pp(36, uint16_t(1234));
  }
  return b;
}
}  // namespace

TEST_CASE("LAS point formats 0-10 decode every standard field", "[io][las]") {
  auto dir = test::scratch("las-fmt");
  for (int fmt = 0; fmt <= 10; ++fmt) {
    INFO("format " << fmt);
    auto p = dir / ("f" + std::to_string(fmt) + ".las");
    write_bytes(p, make_las(fmt, fmt >= 6 ? 4 : 2));
    io::LasInfo info;
    PointCloud pc = io::read_las(p.string(), &info);
    REQUIRE(info.point_format == fmt);
    REQUIRE(info.extra_bytes == 3);
    REQUIRE(pc.size() == 1);
    REQUIRE((pc.positions[0] - Eigen::Vector3d(1001.5, 2000 - 2.5, 3000 + 123.45)).norm() < 1e-9);
    REQUIRE(pc.intensity[0] == 777.f);
    REQUIRE(pc.field("return_number")->values[0] == 2);
    REQUIRE(pc.field("number_of_returns")->values[0] == 3);
    REQUIRE(pc.field("classification")->values[0] == 6);
    REQUIRE(pc.field("point_source_id")->values[0] == 42);
    REQUIRE(pc.field("scan_angle")->values[0] == Approx(-12));
    bool gps = fmt == 1 || fmt >= 3,
         rgb = fmt == 2 || fmt == 3 || fmt == 5 || fmt == 7 || fmt == 8 || fmt == 10;
    REQUIRE((pc.field("gps_time") != nullptr) == gps);
    if (gps) REQUIRE(pc.field("gps_time")->values[0] == 98765.25);
    REQUIRE(pc.has_colors() == rgb);
    if (rgb) REQUIRE((pc.colors[0] - Eigen::Vector3f(1.f, 32768.f / 65535.f, 0.f)).norm() < 1e-6);
    REQUIRE((pc.field("nir") != nullptr) == (fmt == 8 || fmt == 10));
  }
  // LAZ and bad versions are refused by name.
  auto b = make_las(3, 2);
  b[104] |= 0x80;
  write_bytes(dir / "z.las", b);
  REQUIRE_THROWS_WITH(io::read_las((dir / "z.las").string()), Catch::Contains("LAZ"));
  b = make_las(3, 2);
  b[25] = 7;
  write_bytes(dir / "v.las", b);
  REQUIRE_THROWS_WITH(io::read_las((dir / "v.las").string()), Catch::Contains("version"));
}

namespace {
uint32_t crc32c(const uint8_t* p, size_t n) {
  uint32_t c = 0xFFFFFFFFu;
  for (size_t i = 0; i < n; ++i) {
    c ^= p[i];
    for (int k = 0; k < 8; ++k) c = (c & 1) ? (c >> 1) ^ 0x82F63B78u : c >> 1;
  }
  return c ^ 0xFFFFFFFFu;
}
// LSB-first bit packing, as E57's bitpack codec.
std::vector<uint8_t> pack(const std::vector<uint64_t>& v, int bits) {
  std::vector<uint8_t> out((v.size() * size_t(bits) + 7) / 8, 0);
  size_t bit = 0;
  for (uint64_t x : v)
    for (int b = 0; b < bits; ++b, ++bit)
      if ((x >> b) & 1) out[bit / 8] |= uint8_t(1 << (bit % 8));
  return out;
}
// One-scan E57 with the given prototype XML and bytestreams; data packet
// placed so that it straddles a page boundary.
std::vector<uint8_t> make_e57(const std::string& proto, const std::string& pose,
                              const std::vector<std::vector<uint8_t>>& streams, size_t n) {
  std::vector<uint8_t> L(48 + 32 + 1000, 0);  // padding pushes the packet across page 0/1
  size_t sec = 48, pkt = L.size();
  std::vector<uint8_t> p = {1, 0, 0, 0, uint8_t(streams.size()), 0};
  for (auto& s : streams) p.push_back(uint8_t(s.size())), p.push_back(uint8_t(s.size() >> 8));
  for (auto& s : streams) p.insert(p.end(), s.begin(), s.end());
  while (p.size() % 4) p.push_back(0);
  uint16_t lm1 = uint16_t(p.size() - 1);
  std::memcpy(p.data() + 2, &lm1, 2);
  L.insert(L.end(), p.begin(), p.end());
  auto phys = [](uint64_t l) { return l / 1020 * 1024 + l % 1020; };
  L[sec] = 1;
  uint64_t v = L.size() - sec;
  std::memcpy(L.data() + sec + 8, &v, 8);
  v = phys(pkt);
  std::memcpy(L.data() + sec + 16, &v, 8);
  std::string x =
      "<?xml version=\"1.0\"?><e57Root type=\"Structure\" "
      "xmlns=\"http://www.astm.org/COMMIT/E57/2010-e57-v1.0\">"
      "<data3D type=\"Vector\"><vectorChild type=\"Structure\">" +
      pose + "<points type=\"CompressedVector\" fileOffset=\"" + std::to_string(phys(sec)) +
      "\" recordCount=\"" + std::to_string(n) + "\"><prototype type=\"Structure\">" + proto +
      "</prototype><codecs type=\"Vector\"/></points></vectorChild></data3D></e57Root>";
  size_t xat = L.size();
  L.insert(L.end(), x.begin(), x.end());
  size_t pages = (L.size() + 1019) / 1020;
  L.resize(pages * 1020, 0);
  std::memcpy(L.data(), "ASTM-E57", 8);
  uint32_t one = 1;
  std::memcpy(L.data() + 8, &one, 4);
  uint64_t hv[4] = {pages * 1024, phys(xat), x.size(), 1024};
  std::memcpy(L.data() + 16, hv, 32);
  std::vector<uint8_t> out(pages * 1024);
  for (size_t i = 0; i < pages; ++i) {
    std::memcpy(out.data() + i * 1024, L.data() + i * 1020, 1020);
    uint32_t c = crc32c(out.data() + i * 1024, 1020);
    for (int k = 0; k < 4; ++k) out[i * 1024 + 1020 + size_t(k)] = uint8_t(c >> (24 - 8 * k));
  }
  return out;
}
}  // namespace

TEST_CASE("E57 spherical scans with scaled-integer, integer and float fields, invalid points and a pose",
          "[io][e57]") {
  auto dir = test::scratch("e57s");
  std::vector<double> range = {1.0, 2.5, 10.0, 7.0, 0.5}, az = {0, 0.5 * M_PI, M_PI, 1.0, -0.3},
                      el = {0, 0, 0.25 * M_PI, 0.1, -0.2};
  std::vector<uint64_t> rq, inten = {0, 100, 4095, 7, 9}, state = {0, 0, 0, 2, 0};
  for (double r : range) rq.push_back(uint64_t(std::llround(r / 0.001)));
  std::vector<uint8_t> fa, fe;
  for (double a : az) {
    float f = float(a);
    fa.insert(fa.end(), (uint8_t*)&f, (uint8_t*)&f + 4);
  }
  for (double e : el) fe.insert(fe.end(), (uint8_t*)&e, (uint8_t*)&e + 8);
  std::string proto =
      "<sphericalRange type=\"ScaledInteger\" minimum=\"0\" maximum=\"100000\" scale=\"0.001\"/>"
      "<sphericalAzimuth type=\"Float\" precision=\"single\"/><sphericalElevation type=\"Float\"/>"
      "<intensity type=\"Integer\" minimum=\"0\" maximum=\"4095\"/><sphericalInvalidState type=\"Integer\" "
      "minimum=\"0\" maximum=\"2\"/>";
  // Pose: 90 deg about z, then translate (10, 20, 30).
  std::string pose =
      "<pose type=\"Structure\"><rotation type=\"Structure\"><w type=\"Float\">0.70710678118654752</w><x "
      "type=\"Float\"/>"
      "<y type=\"Float\"/><z type=\"Float\">0.70710678118654752</z></rotation><translation "
      "type=\"Structure\">"
      "<x type=\"Float\">10</x><y type=\"Float\">20</y><z type=\"Float\">30</z></translation></pose>";
  auto p = dir / "s.e57";
  write_bytes(p, make_e57(proto, pose, {pack(rq, 17), fa, fe, pack(inten, 12), pack(state, 2)}, 5));
  PointCloud pc = io::read_e57(p.string());
  REQUIRE(pc.size() == 4);  // the invalid point is dropped
  size_t j = 0;
  for (size_t i = 0; i < 5; ++i) {
    if (state[i]) continue;
    double a = double(float(az[i]));
    Eigen::Vector3d local(range[i] * std::cos(el[i]) * std::cos(a), range[i] * std::cos(el[i]) * std::sin(a),
                          range[i] * std::sin(el[i]));
    Eigen::Vector3d world(-local.y() + 10, local.x() + 20, local.z() + 30);
    REQUIRE((pc.positions[j] - world).norm() < 1e-6);
    REQUIRE(pc.intensity[j] == float(inten[i]));
    ++j;
  }
  // recordCount beyond the data is an error, not a read past the buffer.
  write_bytes(p, make_e57(proto, pose, {pack(rq, 17), fa, fe, pack(inten, 12), pack(state, 2)}, 6));
  REQUIRE_THROWS_WITH(io::read_e57(p.string()), Catch::Contains("shorter than recordCount"));
}

TEST_CASE("Corrupted bytes give a cloud or px::Error, never a crash or a huge allocation", "[io][fuzz]") {
  auto dir = test::scratch("fuzz");
  PointCloud pc = sample(40, true);
  pc.triangles = {{0, 1, 2}};
  std::vector<std::string> files;
  io::write_ply((dir / "a.ply").string(), pc, io::PlyFormat::binary_le);
  io::write_ply((dir / "b.ply").string(), pc, io::PlyFormat::ascii);
  io::write_pcd((dir / "c.pcd").string(), pc, io::PcdFormat::binary_compressed);
  io::write_pcd((dir / "d.pcd").string(), pc, io::PcdFormat::ascii);
  io::write_las((dir / "e.las").string(), pc);
  std::mt19937 rng(11);
  size_t errors = 0, runs = 0;
  for (const char* name : {"a.ply", "b.ply", "c.pcd", "d.pcd", "e.las"}) {
    auto orig = read_file(dir / name);
    for (int trial = 0; trial < 300; ++trial) {
      auto b = orig;
      // Mostly the header, where counts and sizes live.
      int flips = 1 + int(rng() % 4);
      for (int k = 0; k < flips; ++k) {
        size_t at = rng() % std::min<size_t>(b.size(), trial % 2 ? b.size() : 400);
        b[at] = uint8_t(trial % 3 == 0 ? '9' : rng());
      }
      auto p = dir / (std::string("f_") + name);
      write_bytes(p, b);
      ++runs;
      try {
        io::read_points(p.string()).validate(p.string());
      } catch (const Error&) {
        ++errors;
      }
    }
  }
  REQUIRE(errors > runs / 10);  // the corruption is noticed, and nothing else escaped
}

TEST_CASE("E57 with malformed XML names the file and the XML error", "[io][e57]") {
  auto dir = test::scratch("e57x");
  auto p = dir / "x.e57";
  write_bytes(p, make_e57("<cartesianX type=\"Float\"><cartesianY type=\"Float\"/>", "", {},
                          0));  // cartesianX never closed
  REQUIRE_THROWS_WITH(io::read_e57(p.string()),
                      Catch::Contains("x.e57") && Catch::Contains("xml: ") && Catch::Contains("line"));
}

TEST_CASE("E57 whose fields take 0 bits cannot claim any recordCount", "[io][e57][limits]") {
  auto dir = test::scratch("e57zero");
  auto p = dir / "z.e57";
  // Constant integer coordinates: 0 bits per value, so no bytestream bounds the count.
  const std::string proto =
      "<cartesianX type=\"Integer\" minimum=\"0\" maximum=\"0\"/><cartesianY type=\"Integer\" minimum=\"0\" "
      "maximum=\"0\"/><cartesianZ type=\"Integer\" minimum=\"0\" maximum=\"0\"/>";
  write_bytes(p, make_e57(proto, "", {{}, {}, {}}, 100000000));
  REQUIRE_THROWS_WITH(io::read_e57(p.string()), Catch::Contains("recordCount") && Catch::Contains("0 bits"));
  // 17-bit fields: 100 M records need 637 MB, the file has 2 KB.
  const std::string proto17 =
      "<cartesianX type=\"Integer\" minimum=\"0\" maximum=\"100000\"/><cartesianY type=\"Integer\" "
      "minimum=\"0\" maximum=\"100000\"/><cartesianZ type=\"Integer\" minimum=\"0\" maximum=\"100000\"/>";
  write_bytes(p, make_e57(proto17, "", {pack({1}, 17), pack({2}, 17), pack({3}, 17)}, 100000000));
  REQUIRE_THROWS_WITH(io::read_e57(p.string()),
                      Catch::Contains("recordCount") && Catch::Contains("do not fit"));
  std::filesystem::remove_all(dir);
}
