#include <catch2/catch.hpp>

#include <cmath>
#include <filesystem>
#include <fstream>

#include "core/error.h"
#include "core/fs.h"
#include "io/points_io.h"
#include "scenes.h"
#include "splat/model.h"
#include "test_util.h"

using namespace px;
using namespace px::splat;

TEST_CASE("splat PLY round-trips every parameter for SH degrees 0-3", "[splat][ply]") {
  auto dir = px::test::scratch("splat-ply");
  for (uint32_t deg = 0; deg <= 3; ++deg) {
    Model m = sc::random_scene(37, deg, 5 + deg);
    std::string path = (dir / ("m" + std::to_string(deg) + ".ply")).string();
    write_ply(path, m);
    Model r = read_ply(path);
    REQUIRE(r.sh_degree == deg);
    REQUIRE(r.size() == 37);
    CHECK(r.means == m.means);
    CHECK(r.scales == m.scales);
    CHECK(r.quats == m.quats);
    CHECK(r.opacities == m.opacities);
    CHECK(r.sh == m.sh);
  }
  std::filesystem::remove_all(dir);
}

TEST_CASE("splat PLY header is the standard 3DGS layout, f_rest channel-major", "[splat][ply]") {
  auto dir = px::test::scratch("splat-ply-layout");
  Model m = sc::random_scene(2, 3, 9);
  std::string path = (dir / "m.ply").string();
  write_ply(path, m);
  auto bytes = read_file(path);
  std::string s(bytes.begin(), bytes.end());
  size_t hdr = s.find("end_header\n") + 11;
  std::string head = s.substr(0, hdr);
  CHECK(head.find("property float x\nproperty float y\nproperty float z\nproperty float nx\n") !=
        std::string::npos);
  CHECK(head.find("property float f_rest_44\nproperty float opacity\nproperty float scale_0") !=
        std::string::npos);
  CHECK(head.find("property float rot_3\nend_header") != std::string::npos);
  // Vertex 0: 62 floats; f_rest_0 is (k = 1, red), f_rest_15 is (k = 1, green).
  const float* v = reinterpret_cast<const float*>(bytes.data() + hdr);
  CHECK(v[9] == m.sh[1 * 3 + 0]);
  CHECK(v[9 + 15] == m.sh[1 * 3 + 1]);
  CHECK(v[9 + 14] == m.sh[15 * 3 + 0]);
  CHECK(v[54] == m.opacities[0]);
  CHECK(v[58] == m.quats[0]);
  std::filesystem::remove_all(dir);
}

TEST_CASE("splat PLY reader rejects truncated and malformed files with the file named", "[splat][ply]") {
  auto dir = px::test::scratch("splat-ply-bad");
  Model m = sc::random_scene(10, 1, 3);
  std::string path = (dir / "m.ply").string();
  write_ply(path, m);
  auto bytes = read_file(path);
  std::string cut = (dir / "cut.ply").string();
  {
    std::ofstream f(cut, std::ios::binary);
    f.write(reinterpret_cast<const char*>(bytes.data()), std::streamsize(bytes.size() - 7));
  }
  CHECK_THROWS_WITH(read_ply(cut), Catch::Contains("cut.ply") && Catch::Contains("truncated"));
  std::string s(bytes.begin(), bytes.end());
  std::string nodc = s;
  nodc.replace(nodc.find("f_dc_1"), 6, "f_xx_1");
  std::string p2 = (dir / "nodc.ply").string();
  std::ofstream(p2, std::ios::binary) << nodc;
  CHECK_THROWS_WITH(read_ply(p2), Catch::Contains("f_dc_1"));
  std::string p3 = (dir / "junk.ply").string();
  std::ofstream(p3) << "hello";
  CHECK_THROWS_AS(read_ply(p3), px::Error);
  std::filesystem::remove_all(dir);
}

TEST_CASE("splat PLY reads ascii files with double properties", "[splat][ply]") {
  auto dir = px::test::scratch("splat-ply-ascii");
  std::string p = (dir / "a.ply").string();
  std::ofstream f(p);
  f << "ply\nformat ascii 1.0\nelement vertex 1\n";
  for (const char* n : {"x", "y", "z", "f_dc_0", "f_dc_1", "f_dc_2", "opacity", "scale_0", "scale_1",
                        "scale_2", "rot_0", "rot_1", "rot_2", "rot_3"})
    f << "property double " << n << "\n";
  f << "end_header\n1 2 3 0.1 0.2 0.3 -1 -2 -3 -4 1 0 0 0\n";
  f.close();
  Model m = read_ply(p);
  REQUIRE(m.size() == 1);
  CHECK(m.sh_degree == 0);
  CHECK(m.means[2] == 3.f);
  CHECK(m.sh[1] == 0.2f);
  CHECK(m.scales[2] == -4.f);
  std::filesystem::remove_all(dir);
}

TEST_CASE("splat .splat export writes 32 bytes per Gaussian, largest first", "[splat][ply]") {
  auto dir = px::test::scratch("splat-splat");
  Model m = sc::random_scene(5, 0, 1);
  m.scales[3 * 3] = m.scales[3 * 3 + 1] = m.scales[3 * 3 + 2] = 1.f;
  m.opacities[3] = 5.f;
  std::string p = (dir / "m.splat").string();
  write_splat(p, m);
  auto b = read_file(p);
  REQUIRE(b.size() == 5 * 32);
  float x;
  std::memcpy(&x, b.data(), 4);
  CHECK(x == m.means[3 * 3]);
  std::filesystem::remove_all(dir);
}

TEST_CASE("splat initialisation from points uses the 3-NN mean distance", "[splat][model]") {
  // A regular grid with spacing 0.5: every point's 3 nearest neighbours are at 0.5.
  std::vector<float> xyz;
  for (int i = 0; i < 6; ++i)
    for (int j = 0; j < 6; ++j)
      for (int k = 0; k < 6; ++k) xyz.insert(xyz.end(), {i * 0.5f, j * 0.5f, k * 0.5f});
  Model m = model_from_points(xyz, {}, 2);
  REQUIRE(m.size() == 216);
  for (size_t i = 0; i < m.size(); ++i) REQUIRE(std::exp(m.scales[i * 3]) == Approx(0.5f).epsilon(1e-4));
  CHECK(1 / (1 + std::exp(-m.opacities[0])) == Approx(0.1f));
}

TEST_CASE("splat initialisation from a point-cloud file keeps positions and colours", "[splat][model]") {
  auto dir = test::scratch("splat-cloud");
  std::filesystem::create_directories(dir);
  io::PointCloud pc;
  for (int i = 0; i < 20; ++i) {
    pc.positions.emplace_back(0.1 * i, std::sin(0.3 * i), 0.05 * i * i);
    pc.colors.emplace_back(0.05f * i, 1.f - 0.05f * i, 0.25f);
  }
  io::write_ply((dir / "c.ply").string(), pc);
  Model m = model_from_cloud_file((dir / "c.ply").string(), 1);
  REQUIRE(m.size() == 20);
  for (size_t i = 0; i < 20; ++i) {
    for (int a = 0; a < 3; ++a) REQUIRE(m.means[3 * i + a] == Approx(pc.positions[i][a]).margin(1e-6));
    // DC coefficient: colour = 0.5 + C0 * f_dc (the PLY stores 8-bit colours)
    for (int c = 0; c < 3; ++c)
      REQUIRE(0.5f + 0.28209479f * m.sh[i * m.coeffs() * 3 + c] ==
              Approx(pc.colors[i][c]).margin(0.5 / 255 + 1e-5));
  }
  io::PointCloud empty;
  io::write_ply((dir / "e.ply").string(), empty);
  REQUIRE_THROWS_WITH(model_from_cloud_file((dir / "e.ply").string(), 1), Catch::Contains("e.ply"));
  std::filesystem::remove_all(dir);
}

TEST_CASE("A 3DGS PLY whose vertex count lies is refused before allocating", "[splat][limits]") {
  auto dir = test::scratch("splat-lie");
  std::string h = "ply\nformat binary_little_endian 1.0\nelement vertex 1152921504606846976\n";
  for (const char* p : {"x", "y", "z", "f_dc_0", "f_dc_1", "f_dc_2", "opacity", "scale_0", "scale_1",
                        "scale_2", "rot_0", "rot_1", "rot_2", "rot_3"})
    h += std::string("property float ") + p + "\n";
  h += "end_header\n";
  std::string body(56 * 3, '\0');
  const auto p = (dir / "lie.ply").string();
  std::ofstream(p, std::ios::binary) << h << body;
  // 2^60 vertices: the old reader sized the model first (bad_alloc, exit 1).
  REQUIRE_THROWS_WITH(read_ply(p), Catch::Contains("lie.ply") && Catch::Contains("element vertex"));
  // ASCII: at least two bytes per property.
  std::string a = h;
  a.replace(a.find("binary_little_endian"), 20, "ascii");
  std::ofstream(p, std::ios::binary) << a << "0 0 0 0 0 0 0 0 0 0 1 0 0 0\n";
  REQUIRE_THROWS_WITH(read_ply(p), Catch::Contains("element vertex"));
  std::filesystem::remove_all(dir);
}
