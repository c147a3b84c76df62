#include <catch2/catch.hpp>

#include <fstream>

#include "core/error.h"
#include "core/fs.h"
#include "core/image.h"
#include "core/log.h"
#include "test_util.h"

TEST_CASE("Image addresses rows through the stride", "[core]") {
  px::Image<float> im(5, 3, 2, 12, 0.f);
  REQUIRE(im.stride() == 12);
  REQUIRE(!im.contiguous());
  im.at(4, 2, 1) = 7.f;
  REQUIRE(im.row(2)[9] == 7.f);
  REQUIRE_THROWS_AS(px::Image<float>(5, 3, 2, 9, 0.f), px::Error);
}

TEST_CASE("strf formats like printf", "[core]") {
  REQUIRE(px::strf("%d-%s-%.2f", 3, "x", 1.5) == "3-x-1.50");
  REQUIRE(px::strf("%s", std::string(300, 'a').c_str()).size() == 300);
}

TEST_CASE("write_atomic leaves nothing behind on failure", "[core]") {
  auto dir = px::test::scratch("atomic");
  auto out = dir / "out.txt";
  REQUIRE_THROWS(px::write_atomic(out, [](const std::filesystem::path& tmp) {
    std::ofstream(tmp) << "partial";
    throw px::Error("boom");
  }));
  REQUIRE(!std::filesystem::exists(out));
  REQUIRE(std::distance(std::filesystem::directory_iterator(dir), {}) == 0);
  px::write_atomic(out, [](const std::filesystem::path& tmp) { std::ofstream(tmp) << "ok"; });
  REQUIRE(px::read_text(out) == "ok");
  std::filesystem::remove_all(dir);
}

TEST_CASE("read_file names the missing file", "[core]") {
  try {
    px::read_file("/nonexistent/file.bin");
    FAIL("no throw");
  } catch (const px::Error& e) {
    REQUIRE(std::string(e.what()).find("/nonexistent/file.bin") != std::string::npos);
  }
}
