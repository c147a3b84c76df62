// Every file under shared/data/points loads (or, for the broken E57 files,
// fails with a clear error), with spot checks against known contents.
#include <catch2/catch.hpp>

#include <filesystem>

#include "core/error.h"
#include "io/points_io.h"
#include "test_util.h"

using namespace px;

TEST_CASE("Every point file in the dataset loads or fails clearly", "[io][dataset]") {
  size_t loaded = 0;
  for (auto& e : std::filesystem::recursive_directory_iterator(test::data("points"))) {
    std::string p = e.path().string(), name = e.path().filename().string();
    std::string ext = e.path().extension().string();
    if (ext != ".ply" && ext != ".pcd" && ext != ".las" && ext != ".e57") continue;
    INFO(p);
    if (name == "bad-crc.e57") {
      REQUIRE_THROWS_WITH(io::read_points(p), Catch::Contains("CRC-32C mismatch"));
    } else if (name == "empty.e57") {
      REQUIRE_THROWS_AS(io::read_points(p), Error);
    } else {
      io::PointCloud pc = io::read_points(p);
      pc.validate(p);
      if (name == "ZeroPoints.e57") REQUIRE(pc.size() == 0);
      else REQUIRE(pc.size() > 0);
      ++loaded;
    }
  }
  REQUIRE(loaded >= 25);
}

TEST_CASE("Dataset spot checks", "[io][dataset]") {
  auto bun = io::read_points(test::data("points/bunny-scans/bun000.ply"));
  REQUIRE(bun.size() == 40256);
  auto office = io::read_points(test::data("points/pcl/office1.pcd"));
  REQUIRE(office.width == 640);
  REQUIRE(office.height == 480);
  REQUIRE(office.has_colors());
  auto mug = io::read_points(test::data("points/pcl/table_scene_mug_stereo_textured.pcd"));
  REQUIRE(mug.size() == 307200);
  auto cube = io::read_points(test::data("points/pcl/cube.ply"));
  REQUIRE(cube.size() == 24);
  REQUIRE(cube.triangles.size() == 12);
  io::LasInfo info;
  auto las = io::read_las(test::data("points/las/simple.las"), &info);
  REQUIRE(las.size() == info.point_count);
  REQUIRE(las.has_colors());
  REQUIRE(las.field("gps_time"));
  auto e57 = io::read_points(test::data("points/e57/bunnyDouble.e57"));
  auto e57i = io::read_points(test::data("points/e57/bunnyInt32.e57"));
  REQUIRE(e57.size() == e57i.size());
  // The scaled-integer copy must agree with the double one to its quantum.
  double worst = 0;
  for (size_t i = 0; i < e57.size(); ++i)
    worst = std::max(worst, (e57.positions[i] - e57i.positions[i]).norm());
  REQUIRE(worst < 1e-3);
}
