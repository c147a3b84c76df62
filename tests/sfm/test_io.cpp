// The inputs and files of structure from motion: image folders with EXIF and
// masks, video frames, the COLMAP database and sparse model.
#include <sqlite3.h>

#include <array>
#include <catch2/catch.hpp>
#include <cmath>
#include <cstring>
#include <exiv2/exiv2.hpp>
#include <filesystem>
#include <fstream>
#include <functional>
#include <nlohmann/json.hpp>
#include <random>

#include "core/error.h"
#include "core/fs.h"
#include "core/log.h"
#include "io/cameras.h"
#include "io/image_io.h"
#include "io/video.h"
#include "sfm/database.h"
#include "sfm/image_set.h"
#include "sfm/model_io.h"
#include "sfm/undistort.h"
#include "sfm/video.h"
#include "test_util.h"

extern "C" {
#include <libavcodec/avcodec.h>
#include <libavformat/avformat.h>
}

using namespace px;
using namespace px::sfm;
namespace fs = std::filesystem;

namespace {

void write_image(const fs::path& p, int w, int h) {
  fs::create_directories(p.parent_path());
  ImageU8 im(w, h, 3);
  for (size_t i = 0; i < im.size(); ++i) im.data()[i] = uint8_t(i * 7);
  std::string e = p.extension().string();
  if (e == ".png") io::write_png(p.string(), im);
  else io::write_jpg(p.string(), im);
}

void write_bytes(const fs::path& p, const std::vector<uint8_t>& b) {
  std::ofstream(p, std::ios::binary)
      .write(reinterpret_cast<const char*>(b.data()), std::streamsize(b.size()));
}

void write_text(const fs::path& p, const std::string& s) { std::ofstream(p, std::ios::binary) << s; }

// Raw SQL on a database file, for what the API cannot write (foreign schemas, corrupt rows).
void sql(const fs::path& db, const std::string& statements) {
  sqlite3* h = nullptr;
  REQUIRE(sqlite3_open(db.c_str(), &h) == SQLITE_OK);
  char* err = nullptr;
  int rc = sqlite3_exec(h, statements.c_str(), nullptr, nullptr, &err);
  INFO((err ? err : ""));
  sqlite3_free(err);
  sqlite3_close(h);
  REQUIRE(rc == SQLITE_OK);
}

// One blob or integer cell.
std::vector<uint8_t> cell(const fs::path& db, const std::string& query) {
  sqlite3* h = nullptr;
  REQUIRE(sqlite3_open_v2(db.c_str(), &h, SQLITE_OPEN_READONLY, nullptr) == SQLITE_OK);
  sqlite3_stmt* s = nullptr;
  REQUIRE(sqlite3_prepare_v2(h, query.c_str(), -1, &s, nullptr) == SQLITE_OK);
  REQUIRE(sqlite3_step(s) == SQLITE_ROW);
  std::vector<uint8_t> out;
  if (sqlite3_column_type(s, 0) == SQLITE_INTEGER) {
    int64_t v = sqlite3_column_int64(s, 0);
    out.resize(8);
    std::memcpy(out.data(), &v, 8);
  } else {
    auto* p = static_cast<const uint8_t*>(sqlite3_column_blob(s, 0));
    out.assign(p, p + sqlite3_column_bytes(s, 0));
  }
  sqlite3_finalize(s);
  sqlite3_close(h);
  return out;
}
int64_t cell_int(const fs::path& db, const std::string& query) {
  auto b = cell(db, query);
  int64_t v = 0;
  std::memcpy(&v, b.data(), 8);
  return v;
}
template <class T>
std::vector<T> cell_as(const fs::path& db, const std::string& query) {
  auto b = cell(db, query);
  std::vector<T> v(b.size() / sizeof(T));
  std::memcpy(v.data(), b.data(), v.size() * sizeof(T));
  return v;
}

// A JPEG with the given EXIF tags, written by exiv2 itself.
void write_exif_jpeg(const fs::path& p, int w, int h, const std::function<void(Exiv2::ExifData&)>& tags) {
  write_image(p, w, h);
  auto image = Exiv2::ImageFactory::open(p.string());
  image->readMetadata();
  Exiv2::ExifData exif;
  tags(exif);
  image->setExifData(exif);
  image->writeMetadata();
}

}  // namespace

// ---------------------------------------------------------------- image folders

TEST_CASE("sfm image folder: recursive sorted scan, sizes, per-folder cameras, default focal") {
  fs::path dir = test::scratch("sfm-scan");
  write_image(dir / "b.png", 8, 6);
  write_image(dir / "a.png", 8, 6);
  write_image(dir / "sub" / "c.JPG", 16, 12);
  write_image(dir / "sub" / "deeper" / "d.jpeg", 8, 6);
  write_image(dir / "sub" / "deeper" / "e.Png", 10, 6);
  write_text(dir / "notes.txt", "not an image");

  ImageSet set = scan_images(dir.string());
  REQUIRE(set.images.size() == 5);
  std::vector<std::string> names;
  for (auto& e : set.images) names.push_back(e.name);
  CHECK(names ==
        std::vector<std::string>{"a.png", "b.png", "sub/c.JPG", "sub/deeper/d.jpeg", "sub/deeper/e.Png"});
  CHECK(set.images[2].width == 16);
  CHECK(set.images[2].height == 12);
  CHECK(set.images[4].width == 10);
  CHECK(set.images[2].path == (dir / "sub" / "c.JPG").string());
  // a and b share the root's camera; sub, and each size in sub/deeper, have their own.
  REQUIRE(set.cameras.size() == 4);
  CHECK(set.images[0].camera == set.images[1].camera);
  CHECK(set.images[3].camera != set.images[4].camera);
  const Camera& c0 = set.cameras[size_t(set.images[0].camera)];
  CHECK(c0.id == 1);
  CHECK(c0.model == CameraModel::simple_radial);
  CHECK(c0.params == std::vector<double>{9.6, 4, 3, 0});  // 1.2 * max(8, 6), centre, no distortion
  CHECK_FALSE(c0.prior_focal);
  CHECK(set.cameras[size_t(set.images[2].camera)].params[0] == Approx(19.2));
  for (auto& e : set.images) CHECK(e.mask_path.empty());

  ImageSetOptions single;
  single.single_camera = true;
  CHECK_THROWS_WITH(scan_images(dir.string(), single),
                    Catch::Contains("sub/c.JPG") && Catch::Contains("single_camera"));
  fs::remove_all(dir / "sub");
  ImageSet one = scan_images(dir.string(), single);
  CHECK(one.cameras.size() == 1);

  ImageSetOptions fixed;
  fixed.model = CameraModel::pinhole;
  fixed.camera_params = "100, 101,4,3";
  ImageSet f = scan_images(dir.string(), fixed);
  CHECK(f.cameras[0].params == std::vector<double>{100, 101, 4, 3});
  CHECK(f.cameras[0].prior_focal);
  fixed.camera_params = "100,4,3";
  CHECK_THROWS_WITH(fixed.check(), Catch::Contains("camera_params") && Catch::Contains("PINHOLE takes 4"));
  fixed.camera_params = "100,x,4,3";
  CHECK_THROWS_WITH(fixed.check(), Catch::Contains("'x' is not a number"));

  // A file with an image extension must be an image.
  write_text(dir / "broken.jpg", "definitely not a jpeg");
  CHECK_THROWS_WITH(scan_images(dir.string()), Catch::Contains("broken.jpg"));
  fs::path empty = test::scratch("sfm-scan-empty");
  CHECK_THROWS_WITH(scan_images(empty.string()), Catch::Contains("no images"));
  CHECK_THROWS_WITH(scan_images((dir / "nope").string()), Catch::Contains("nope: not a folder"));
  fs::remove_all(dir);
  fs::remove_all(empty);
}

TEST_CASE("sfm EXIF focal prior from the focal-plane resolution or the 35 mm equivalent") {
  fs::path dir = test::scratch("sfm-exif");
  // 50 mm at 2 pixels per mm of focal plane (unit mm), full width 64 = this file's: 100 px.
  write_exif_jpeg(dir / "plane.jpg", 64, 48, [](Exiv2::ExifData& e) {
    e["Exif.Image.Make"] = "Parallax";
    e["Exif.Image.Model"] = "Test One";
    e["Exif.Photo.FocalLength"] = Exiv2::URational(50, 1);
    e["Exif.Photo.FocalPlaneXResolution"] = Exiv2::URational(2, 1);
    e["Exif.Photo.FocalPlaneResolutionUnit"] = uint16_t(4);
    e["Exif.Photo.PixelXDimension"] = uint32_t(64);
  });
  // 72 mm equivalent: twice the 36 mm frame's width, so f = 2 * max(w, h).
  write_exif_jpeg(dir / "ff35.jpg", 64, 48, [](Exiv2::ExifData& e) {
    e["Exif.Image.Make"] = "Parallax";
    e["Exif.Image.Model"] = "Test Two";
    e["Exif.Photo.FocalLengthIn35mmFilm"] = uint16_t(72);
  });
  write_image(dir / "plain.jpg", 64, 48);

  ExifInfo x = read_exif((dir / "plane.jpg").string());
  CHECK(x.make == "Parallax");
  CHECK(x.model == "Test One");
  REQUIRE(x.focal_mm);
  CHECK(*x.focal_mm == 50);
  REQUIRE(exif_focal(x, 64, 48));
  CHECK(*exif_focal(x, 64, 48) == Approx(100));
  // The same camera's image halved: half the pixels per mm.
  CHECK(*exif_focal(x, 32, 24) == Approx(50));
  x.plane_unit = 2;  // inch: 2 px per inch
  CHECK(*exif_focal(x, 64, 48) == Approx(50 * 2 / 25.4));
  x.plane_unit = 1;  // no unit: falls through to nothing
  CHECK_FALSE(exif_focal(x, 64, 48));
  CHECK(read_exif((dir / "plain.jpg").string()).focal_mm == std::nullopt);

  ImageSet set = scan_images(dir.string());
  REQUIRE(set.images.size() == 3);
  REQUIRE(set.cameras.size() == 3);  // same folder and size, different make/model or none
  auto cam = [&](const char* name) {
    for (auto& e : set.images)
      if (e.name == name) return set.cameras[size_t(e.camera)];
    FAIL("no image " << name);
    return Camera{};
  };
  CHECK(cam("plane.jpg").params[0] == Approx(100));
  CHECK(cam("plane.jpg").prior_focal);
  CHECK(cam("ff35.jpg").params[0] == Approx(72.0 / 36 * 64));
  CHECK(cam("ff35.jpg").prior_focal);
  CHECK(cam("plain.jpg").params[0] == Approx(1.2 * 64));
  CHECK_FALSE(cam("plain.jpg").prior_focal);
  fs::remove_all(dir);
}

TEST_CASE("sfm masks: MASKS/<name>.png of the image's size") {
  fs::path dir = test::scratch("sfm-masks");
  write_image(dir / "img" / "a.png", 8, 6);
  write_image(dir / "img" / "sub" / "b.jpg", 8, 6);
  write_image(dir / "img" / "c.png", 8, 6);
  write_image(dir / "masks" / "a.png.png", 8, 6);
  write_image(dir / "masks" / "sub" / "b.jpg.png", 8, 6);
  ImageSetOptions opt;
  opt.mask_dir = (dir / "masks").string();
  ImageSet set = scan_images((dir / "img").string(), opt);
  REQUIRE(set.images.size() == 3);
  CHECK(set.images[0].mask_path == (dir / "masks" / "a.png.png").string());
  CHECK(set.images[2].mask_path == (dir / "masks" / "sub" / "b.jpg.png").string());
  CHECK(set.images[1].mask_path.empty());  // c.png has none
  write_image(dir / "masks" / "sub" / "b.jpg.png", 6, 8);
  CHECK_THROWS_WITH(scan_images((dir / "img").string(), opt),
                    Catch::Contains("b.jpg.png") && Catch::Contains("mask is 6x8") && Catch::Contains("8x6"));
  // Masks kept inside the image folder are not scanned as images.
  fs::rename(dir / "masks", dir / "img" / "masks");
  write_image(dir / "img" / "masks" / "sub" / "b.jpg.png", 8, 6);
  opt.mask_dir = (dir / "img" / "masks").string();
  CHECK(scan_images((dir / "img").string(), opt).images.size() == 3);
  opt.mask_dir = (dir / "none").string();
  CHECK_THROWS_WITH(opt.check(), Catch::Contains("mask_dir"));
  fs::remove_all(dir);
}

// ---------------------------------------------------------------- database

namespace {
std::vector<Keypoint> some_keypoints(int n, float seed) {
  std::vector<Keypoint> k(static_cast<size_t>(n));
  for (int i = 0; i < n; ++i) k[size_t(i)] = {seed + i * 1.5f, 2.25f * i, 1.0f + 0.5f * i, -3.0f + 0.7f * i};
  return k;
}
}  // namespace

TEST_CASE("sfm database: every table round-trips in COLMAP's schema and pair convention") {
  fs::path dir = test::scratch("sfm-db");
  fs::path path = dir / "database.db";
  std::mt19937 rng(7);
  std::vector<uint8_t> desc(3 * 128);
  for (auto& d : desc) d = uint8_t(rng());
  TwoViewGeometry g;
  g.config = TwoViewConfig::calibrated;
  g.inlier_matches = {{0, 1}, {2, 0}};
  g.F << 0, -1e-3, 0.2, 1e-3, 0, -0.3, -0.2, 0.3, 1;
  g.E << 0, -1, 2, 1, 0, -3, -2, 3, 0;
  g.H << 1, 0.1, 5, 0, 1.2, -3, 1e-4, 0, 1;
  g.cam2_from_cam1.q = Eigen::Quaterniond(Eigen::AngleAxisd(0.3, Vec3(1, 2, 3).normalized()));
  g.cam2_from_cam1.t = Vec3(0.5, -0.25, 1);
  {
    Database db = Database::create(path.string());
    Database::Transaction tx(db);
    Camera c1 = Camera::make(CameraModel::simple_radial, 640, 480, 500);
    c1.params[3] = -0.05;
    c1.prior_focal = true;
    CHECK(db.write_camera(c1) == 1);
    Camera c2 = Camera::make(CameraModel::opencv, 320, 240, 300);
    c2.id = 7;
    CHECK(db.write_camera(c2) == 7);
    sfm::Image a, b, c;
    a.name = "a.jpg", a.camera_id = 1;
    b.name = "sub/b.jpg", b.camera_id = 1;
    c.name = "c.jpg", c.camera_id = 7;
    CHECK(db.write_image(a) == 1);
    CHECK(db.write_image(b) == 2);
    CHECK(db.write_image(c) == 3);
    db.write_keypoints(1, some_keypoints(3, 0.5f));
    db.write_keypoints(2, some_keypoints(2, 10.f));
    db.write_keypoints(3, some_keypoints(3, 20.f));
    db.write_descriptors(1, desc);
    db.write_matches(1, 2, {{0, 1}, {2, 0}});
    db.write_matches(3, 2, {{1, 0}, {2, 1}, {0, 1}});  // stored as (2, 3), columns swapped
    db.write_two_view_geometry(3, 1, g);               // stored inverted, as pair (1, 3)
    tx.commit();
    CHECK_FALSE(fs::exists(path));  // only whole databases appear
    db.close();
  }
  REQUIRE(fs::exists(path));
  for (auto& e : fs::directory_iterator(dir)) CHECK(e.path().filename() == "database.db");

  // COLMAP's layout, read with SQLite directly.
  CHECK(pair_id(1, 2) == 2147483647ull + 2);
  CHECK(pair_id(3, 2) == 2 * 2147483647ull + 3);
  CHECK(pair_images(pair_id(3, 2)) == std::pair<uint32_t, uint32_t>(2, 3));
  CHECK(cell_int(path, "SELECT COUNT(*) FROM matches WHERE pair_id = 2147483649") == 1);
  CHECK(cell_as<uint32_t>(path, "SELECT data FROM matches WHERE pair_id = 4294967297") ==
        std::vector<uint32_t>{0, 1, 1, 2, 1, 0});
  CHECK(cell_int(path, "SELECT cols FROM keypoints WHERE image_id = 1") == 6);
  std::vector<float> kp = cell_as<float>(path, "SELECT data FROM keypoints WHERE image_id = 1");
  REQUIRE(kp.size() == 18);
  Keypoint k1 = some_keypoints(3, 0.5f)[1];
  CHECK(kp[6] == k1.x);
  CHECK(kp[8] == Approx(k1.scale * std::cos(k1.orientation)));   // a11
  CHECK(kp[9] == Approx(-k1.scale * std::sin(k1.orientation)));  // a12
  CHECK(cell_as<double>(path, "SELECT params FROM cameras WHERE camera_id = 1") ==
        std::vector<double>{500, 320, 240, -0.05});
  TwoViewGeometry gi = g.inverted();  // what pair (1, 3) holds
  std::vector<double> F = cell_as<double>(path, "SELECT F FROM two_view_geometries");
  REQUIRE(F.size() == 9);
  CHECK(F[1] == gi.F(0, 1));  // row-major
  CHECK(F[3] == gi.F(1, 0));
  CHECK(cell_as<double>(path, "SELECT qvec FROM two_view_geometries")[0] == gi.cam2_from_cam1.q.w());
  CHECK(cell_int(path, "SELECT config FROM two_view_geometries") == 2);

  Database db = Database::open(path.string());
  std::vector<Camera> cams = db.read_cameras();
  REQUIRE(cams.size() == 2);
  CHECK(cams[0].id == 1);
  CHECK(cams[0].model == CameraModel::simple_radial);
  CHECK(cams[0].params == std::vector<double>{500, 320, 240, -0.05});
  CHECK(cams[0].prior_focal);
  CHECK(cams[1].id == 7);
  CHECK(cams[1].model == CameraModel::opencv);
  CHECK(cams[1].width == 320);
  CHECK_FALSE(cams[1].prior_focal);
  std::vector<sfm::Image> ims = db.read_images();
  REQUIRE(ims.size() == 3);
  CHECK(ims[1].name == "sub/b.jpg");
  CHECK(ims[2].camera_id == 7);
  std::vector<Keypoint> k = db.read_keypoints(1), want = some_keypoints(3, 0.5f);
  REQUIRE(k.size() == 3);
  for (size_t i = 0; i < 3; ++i) {
    CHECK(k[i].x == want[i].x);
    CHECK(k[i].y == want[i].y);
    CHECK(k[i].scale == Approx(want[i].scale).epsilon(1e-5));
    CHECK(std::remainder(k[i].orientation - want[i].orientation, 2 * M_PI) == Approx(0).margin(1e-5));
  }
  CHECK(db.read_descriptors(1) == desc);
  CHECK(db.read_descriptors(2).empty());
  auto same = [](const std::vector<Match>& a, const std::vector<std::pair<uint32_t, uint32_t>>& b) {
    if (a.size() != b.size()) return false;
    for (size_t i = 0; i < a.size(); ++i)
      if (a[i].i1 != b[i].first || a[i].i2 != b[i].second) return false;
    return true;
  };
  CHECK(same(db.read_matches(1, 2), {{0, 1}, {2, 0}}));
  CHECK(same(db.read_matches(2, 1), {{1, 0}, {0, 2}}));
  CHECK(same(db.read_matches(3, 2), {{1, 0}, {2, 1}, {0, 1}}));
  CHECK(db.read_matches(1, 3).empty());
  using P = std::pair<uint32_t, uint32_t>;
  CHECK(db.match_pairs() == std::vector<P>{{1, 2}, {2, 3}});
  CHECK(db.geometry_pairs() == std::vector<P>{{1, 3}});
  auto back = db.read_two_view_geometry(3, 1);
  REQUIRE(back);
  CHECK(back->config == TwoViewConfig::calibrated);
  CHECK(same(back->inlier_matches, {{0, 1}, {2, 0}}));
  CHECK((back->F - g.F).norm() < 1e-15);
  CHECK((back->E - g.E).norm() < 1e-15);
  CHECK((back->H - g.H).norm() < 1e-12);
  CHECK(back->cam2_from_cam1.q.angularDistance(g.cam2_from_cam1.q) < 1e-12);
  CHECK((back->cam2_from_cam1.t - g.cam2_from_cam1.t).norm() < 1e-12);
  auto fwd = db.read_two_view_geometry(1, 3);
  REQUIRE(fwd);
  CHECK(same(fwd->inlier_matches, {{1, 0}, {0, 2}}));
  CHECK((fwd->F - g.F.transpose()).norm() < 1e-15);
  // The inverse pose maps camera 3's frame back: composing both is the identity.
  Vec3 x(0.3, -1, 4);
  CHECK((fwd->cam2_from_cam1.apply(g.cam2_from_cam1.apply(x)) - x).norm() < 1e-12);
  CHECK_FALSE(db.read_two_view_geometry(1, 2));
  CHECK_THROWS_WITH(db.write_matches(1, 2, {}), Catch::Contains("readonly"));
  fs::remove_all(dir);
}

TEST_CASE("sfm database: transactions, unclosed databases, COLMAP's other keypoint widths") {
  fs::path dir = test::scratch("sfm-db-tx");
  fs::path path = dir / "database.db";
  {
    Database db = Database::create(path.string());
    CHECK(db.write_camera(Camera::make(CameraModel::pinhole, 10, 10, 5)) == 1);
  }  // never closed: nothing appears
  CHECK(fs::is_empty(dir));
  {
    Database db = Database::create(path.string());
    db.write_camera(Camera::make(CameraModel::pinhole, 10, 10, 5));
    {
      Database::Transaction tx(db);
      db.write_camera(Camera::make(CameraModel::pinhole, 20, 20, 5));
    }  // rolled back
    sfm::Image im;
    im.name = "x.png", im.camera_id = 1;
    db.write_image(im);
    im.name = "y.png", im.camera_id = 9;
    CHECK_THROWS_WITH(db.write_image(im), Catch::Contains("table images") && Catch::Contains("FOREIGN KEY"));
    im.camera_id = 1, im.name = "x.png";
    CHECK_THROWS_WITH(db.write_image(im), Catch::Contains("UNIQUE"));
    db.write_keypoints(1, some_keypoints(4, 0));
    db.write_keypoints(1, some_keypoints(2, 0));  // replaces
    db.close();
    CHECK_THROWS_WITH(db.read_cameras(), Catch::Contains("closed"));
  }
  Database rd = Database::open(path.string());
  CHECK(rd.read_cameras().size() == 1);
  CHECK(rd.read_keypoints(1).size() == 2);
  // Keypoints as COLMAP's 4-column (x y scale orientation) and 2-column blobs.
  float four[8] = {1, 2, 3, 0.5f, 4, 5, 6, -0.5f};
  std::string hex;
  for (size_t i = 0; i < sizeof four; ++i) hex += strf("%02x", reinterpret_cast<uint8_t*>(four)[i]);
  sql(path, "UPDATE keypoints SET rows = 2, cols = 4, data = x'" + hex + "' WHERE image_id = 1");
  std::vector<Keypoint> k = Database::open(path.string()).read_keypoints(1);
  REQUIRE(k.size() == 2);
  CHECK(k[1].x == 4);
  CHECK(k[1].scale == 6);
  CHECK(k[1].orientation == -0.5f);
  sql(path, "UPDATE keypoints SET rows = 4, cols = 2 WHERE image_id = 1");
  CHECK(Database::open(path.string()).read_keypoints(1)[3].y == -0.5f);
  // A row whose blob is shorter than rows x cols claims.
  sql(path, "UPDATE keypoints SET rows = 1000000 WHERE image_id = 1");
  CHECK_THROWS_WITH(Database::open(path.string()).read_keypoints(1),
                    Catch::Contains("database.db: table keypoints: image 1") && Catch::Contains("blob"));
  sql(path, "UPDATE keypoints SET rows = 2, cols = 5 WHERE image_id = 1");
  CHECK_THROWS_WITH(Database::open(path.string()).read_keypoints(1), Catch::Contains("5 columns"));
  sql(path, "UPDATE cameras SET params = x'00' WHERE camera_id = 1");
  CHECK_THROWS_WITH(Database::open(path.string()).read_cameras(),
                    Catch::Contains("table cameras: camera 1: params"));
  fs::remove_all(dir);
}

TEST_CASE("sfm database: foreign schemas and files are rejected naming the file and table") {
  fs::path dir = test::scratch("sfm-db-bad");
  fs::path p = dir / "other.db";
  sql(p,
      "CREATE TABLE cameras (camera_id INTEGER PRIMARY KEY, model INTEGER, width INTEGER, height INTEGER, "
      "params BLOB, prior_focal_length INTEGER);");
  CHECK_THROWS_WITH(Database::open(p.string()), Catch::Contains("other.db: table images: missing"));
  fs::path q = dir / "old.db";
  Database::create(q.string()).close();
  sql(q, "ALTER TABLE two_view_geometries DROP COLUMN qvec;");
  CHECK_THROWS_WITH(Database::open(q.string()),
                    Catch::Contains("old.db: table two_view_geometries: column qvec"));
  write_text(dir / "text.db", std::string(4096, 'x'));
  CHECK_THROWS_WITH(Database::open((dir / "text.db").string()), Catch::Contains("text.db"));
  CHECK_THROWS_WITH(Database::open((dir / "none.db").string()), Catch::Contains("none.db: no such database"));
  fs::remove_all(dir);
}

// ---------------------------------------------------------------- sparse model

namespace {
// Two cameras, three registered images and one unregistered, points with consistent tracks.
Reconstruction sample_model() {
  Reconstruction rec;
  Camera a = Camera::make(CameraModel::simple_radial, 640, 480, 512.25);
  a.id = 1, a.params[3] = -0.0123456789;
  Camera b = Camera::make(CameraModel::opencv, 320, 200, 250.5);
  b.id = 4, b.params = {250.5, 251.5, 160.25, 99.75, 0.01, -0.002, 1e-4, -3e-5};
  rec.cameras = {{1, a}, {4, b}};
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-1, 1);
  for (uint32_t id : {2u, 5u, 9u, 11u}) {
    sfm::Image im;
    im.id = id;
    im.camera_id = id == 9 ? 4 : 1;
    im.name = "frames/img_" + std::to_string(id) + ".jpg";
    im.registered = id != 11;
    im.pose.q = Eigen::Quaterniond(Eigen::AngleAxisd(u(rng) * 3, Vec3(u(rng), u(rng), u(rng)).normalized()));
    im.pose.t = Vec3(u(rng), u(rng), u(rng)) * 3;
    for (int i = 0; i < 6; ++i) {
      im.points2D.emplace_back(100 * (u(rng) + 1) + 1.0 / 3, 100 * (u(rng) + 1));
      im.point3D_ids.push_back(kNoPoint);
    }
    rec.images[id] = im;
  }
  const int64_t ids[3] = {1, 2, 7};
  for (uint32_t k = 0; k < 3; ++k) {
    const int64_t pid = ids[k];
    Point3D p;
    p.xyz = Vec3(u(rng), u(rng), u(rng) + 5) * 1.1;
    p.rgb[0] = uint8_t(pid * 30), p.rgb[1] = 255, p.rgb[2] = 3;
    p.error = 0.1 * pid + 1e-9;
    for (uint32_t id : {2u, 5u, 9u}) {
      if (pid == 7 && id == 5) continue;
      uint32_t idx = k + 3 * (id % 2);  // distinct per image
      rec.images[id].point3D_ids[idx] = pid;
      p.track.push_back({id, idx});
    }
    rec.points[pid] = p;
  }
  rec.next_point_id = 8;
  return rec;
}

void check_same(const Reconstruction& got, const Reconstruction& want) {
  REQUIRE(got.cameras.size() == want.cameras.size());
  for (auto& [id, c] : want.cameras) {
    const Camera& g = got.cameras.at(id);
    CHECK(g.model == c.model);
    CHECK(g.width == c.width);
    CHECK(g.height == c.height);
    CHECK(g.params == c.params);
  }
  size_t registered = 0;
  for (auto& [id, im] : want.images) {
    if (!im.registered) {
      CHECK_FALSE(got.images.count(id));
      continue;
    }
    ++registered;
    const sfm::Image& g = got.images.at(id);
    CHECK(g.name == im.name);
    CHECK(g.camera_id == im.camera_id);
    CHECK(g.registered);
    CHECK(g.pose.q.coeffs() == im.pose.q.coeffs());
    CHECK(g.pose.t == im.pose.t);
    CHECK(g.points2D == im.points2D);
    CHECK(g.point3D_ids == im.point3D_ids);
  }
  CHECK(got.images.size() == registered);
  REQUIRE(got.points.size() == want.points.size());
  for (auto& [id, p] : want.points) {
    const Point3D& g = got.points.at(id);
    CHECK(g.xyz == p.xyz);
    CHECK(std::equal(g.rgb, g.rgb + 3, p.rgb));
    CHECK(g.error == p.error);
    REQUIRE(g.track.size() == p.track.size());
    for (size_t i = 0; i < p.track.size(); ++i) {
      CHECK(g.track[i].image_id == p.track[i].image_id);
      CHECK(g.track[i].point2D_idx == p.track[i].point2D_idx);
    }
  }
  CHECK(got.next_point_id == want.next_point_id);
}
}  // namespace

TEST_CASE("sfm model: text and binary round-trip exactly; binary is byte-stable") {
  fs::path dir = test::scratch("sfm-model");
  Reconstruction rec = sample_model();
  write_model_text((dir / "txt").string(), rec);
  write_model_binary((dir / "bin").string(), rec);
  check_same(read_model_text((dir / "txt").string()), rec);
  Reconstruction bin = read_model_binary((dir / "bin").string());
  check_same(bin, rec);
  check_same(read_model((dir / "bin").string()), rec);
  write_model_binary((dir / "bin2").string(), bin);
  write_model_binary((dir / "bin3").string(), read_model_text((dir / "txt").string()));
  for (const char* f : {"cameras.bin", "images.bin", "points3D.bin"}) {
    auto bytes = read_file(dir / "bin" / f);
    CHECK(bytes == read_file(dir / "bin2" / f));
    CHECK(bytes == read_file(dir / "bin3" / f));
  }
  // COLMAP's layout: images.bin starts with the registered count, then image 2's id and qw.
  auto img = read_file(dir / "bin" / "images.bin");
  uint64_t n = 0;
  uint32_t id = 0;
  double qw = 0;
  std::memcpy(&n, img.data(), 8);
  std::memcpy(&id, img.data() + 8, 4);
  std::memcpy(&qw, img.data() + 12, 8);
  CHECK(n == 3);
  CHECK(id == 2);
  CHECK(qw == rec.images[2].pose.q.w());
  CHECK(read_file(dir / "bin" / "cameras.bin").size() == 8 + (24 + 4 * 8) + (24 + 8 * 8));
  std::string images_txt = read_text(dir / "txt" / "images.txt");
  CHECK(images_txt.find(" -1") != std::string::npos);  // untriangulated points2D
  CHECK(images_txt.find("img_11") == std::string::npos);

  // io::read_colmap (what splat/nerf training use) reads both.
  for (const char* sub : {"txt", "bin"}) {
    io::CameraSet set = io::read_colmap((dir / sub).string());
    REQUIRE(set.views.size() == 3);
    CHECK(set.points.size() == 3);
    CHECK(set.views[2].name == "frames/img_9.jpg");
    const io::Intrinsics& k = set.of(set.views[2]);
    CHECK(k.fy == 251.5);
    CHECK(k.dist.p1 == 1e-4);
    CHECK(set.of(set.views[0]).dist.k1 == -0.0123456789);
    Vec3 c = rec.images[5].pose.center();
    CHECK((set.views[1].c2w.topRightCorner<3, 1>() - c).norm() < 1e-9);
  }
  io::CameraSet mine = to_camera_set(rec);
  REQUIRE(mine.views.size() == 3);
  CHECK(mine.views[1].id == 5);
  CHECK((mine.views[1].c2w.topLeftCorner<3, 3>() - rec.images[5].pose.R().transpose()).norm() < 1e-12);

  // Writers refuse models they could not read back.
  Reconstruction bad = rec;
  bad.points[1].track.push_back({11, 0});  // unregistered image
  CHECK_THROWS_WITH(write_model_binary((dir / "bad").string(), bad),
                    Catch::Contains("point 1: track (11, 0)"));
  bad = rec;
  bad.images[2].name = "two\nlines.jpg";
  CHECK_THROWS_WITH(write_model_text((dir / "bad").string(), bad), Catch::Contains("image 2: name"));
  fs::remove_all(dir);
}

TEST_CASE("sfm model: truncated and corrupted files are errors naming the file and field") {
  fs::path dir = test::scratch("sfm-model-bad");
  Reconstruction rec = sample_model();
  write_model_binary((dir / "ok").string(), rec);
  fs::path cut = dir / "cut";
  size_t tried = 0;
  for (const char* f : {"cameras.bin", "images.bin", "points3D.bin"}) {
    fs::remove_all(cut);
    fs::copy(dir / "ok", cut);
    auto full = read_file(dir / "ok" / f);
    for (size_t keep = 0; keep < full.size(); keep += 3) {
      write_bytes(cut / f, std::vector<uint8_t>(full.begin(), full.begin() + long(keep)));
      CHECK_THROWS_WITH(read_model_binary(cut.string()), Catch::Contains(f));
      ++tried;
    }
    auto longer = full;
    longer.push_back(0);
    write_bytes(cut / f, longer);
    CHECK_THROWS_WITH(read_model_binary(cut.string()), Catch::Contains(f) && Catch::Contains("trailing"));
  }
  CHECK(tried > 300);

  // 88 bytes claiming 2^60 points2D: refused before anything is allocated.
  std::vector<uint8_t> b;
  auto put = [&](const void* p, size_t n) { b.insert(b.end(), (const uint8_t*)p, (const uint8_t*)p + n); };
  uint64_t one = 1, huge = uint64_t(1) << 60;
  uint32_t id = 2, cam = 1;
  double q[7] = {1, 0, 0, 0, 0, 0, 0};
  put(&one, 8), put(&id, 4), put(q, 56), put(&cam, 4), put("a.jpg", 6), put(&huge, 8);
  b.resize(88);
  fs::remove_all(cut);
  fs::copy(dir / "ok", cut);
  write_bytes(cut / "images.bin", b);
  CHECK_THROWS_WITH(read_model_binary(cut.string()),
                    Catch::Contains("images.bin: num_points2D") && Catch::Contains("1152921504606846976"));
  auto cams = read_file(dir / "ok" / "cameras.bin");
  std::memcpy(cams.data(), &huge, 8);
  write_bytes(cut / "cameras.bin", cams);
  CHECK_THROWS_WITH(read_model_binary(cut.string()), Catch::Contains("cameras.bin: num_cameras"));
  auto pts = read_file(dir / "ok" / "points3D.bin");
  uint64_t track_len = 1000;
  std::memcpy(pts.data() + 8 + 8 + 24 + 3 + 8, &track_len, 8);  // the first point's track_length
  fs::copy_file(dir / "ok" / "cameras.bin", cut / "cameras.bin", fs::copy_options::overwrite_existing);
  fs::copy_file(dir / "ok" / "images.bin", cut / "images.bin", fs::copy_options::overwrite_existing);
  write_bytes(cut / "points3D.bin", pts);
  CHECK_THROWS_WITH(read_model_binary(cut.string()), Catch::Contains("points3D.bin: track_length"));

  // Text: a bad field names the line and field; broken tracks name the point.
  write_model_text((dir / "txt").string(), rec);
  std::string images = read_text(dir / "txt" / "images.txt");
  std::string cams_txt = read_text(dir / "txt" / "cameras.txt");
  std::string points = read_text(dir / "txt" / "points3D.txt");
  auto with = [&](const char* file, const std::string& text) {
    fs::remove_all(cut);
    fs::copy(dir / "txt", cut);
    write_text(cut / file, text);
    return cut.string();
  };
  std::string bad = images;
  bad.replace(bad.find("frames/img_2.jpg") - 2, 1, "x");  // CAMERA_ID "1" -> "x"
  CHECK_THROWS_WITH(read_model_text(with("images.txt", bad)),
                    Catch::Contains("images.txt: line 5: CAMERA_ID"));
  bad = cams_txt;
  bad.replace(bad.find("SIMPLE_RADIAL"), 13, "FISHEYE");
  CHECK_THROWS_WITH(read_model_text(with("cameras.txt", bad)), Catch::Contains("cameras.txt: line 4: MODEL"));
  bad = points;
  bad.replace(bad.rfind('\n', bad.size() - 2), 1, " 2 0\n");  // an extra track element
  CHECK_THROWS_WITH(read_model_text(with("points3D.txt", bad)),
                    Catch::Contains("points3D.txt: point 2: track"));
  bad = points;
  bad.replace(bad.find("\n1 "), 3, "\n3 ");  // point 1 renamed: the images name a missing point
  CHECK_THROWS_WITH(read_model_text(with("points3D.txt", bad)), Catch::Contains("POINT3D_ID 1"));
  fs::remove(cut / "points3D.txt");
  CHECK_THROWS_WITH(read_model_text(cut.string()), Catch::Contains("points3D.txt"));
  fs::remove_all(dir);
}

TEST_CASE("sfm model: image names with spaces round-trip in every reader") {
  fs::path dir = test::scratch("sfm-spaces");
  Reconstruction rec = sample_model();
  rec.images[2].name = "my photos/img  2 (copy).jpg";
  write_model_text((dir / "txt").string(), rec);
  write_model_binary((dir / "bin").string(), rec);
  for (const Reconstruction& r :
       {read_model_text((dir / "txt").string()), read_model_binary((dir / "bin").string())})
    CHECK(r.images.at(2).name == "my photos/img  2 (copy).jpg");
  for (const io::CameraSet& set :
       {io::read_colmap_text((dir / "txt").string()), io::read_colmap_binary((dir / "bin").string())}) {
    REQUIRE(set.views.size() == 3);
    CHECK(set.views[0].name == "my photos/img  2 (copy).jpg");
    CHECK(set.views[1].name == "frames/img_5.jpg");  // the POINTS2D line after a spaced name is skipped
  }
  fs::remove_all(dir);
}

namespace {
// Cameras on a circle of radius 3 around `target`, 1 above it, each looking at it (OpenCV axes,
// world y down as COLMAP's usual gauge), as a one-camera reconstruction.
Reconstruction ring_model(const Vec3& target, int n) {
  Reconstruction rec;
  Camera c = Camera::make(CameraModel::simple_radial, 640, 480, 500);
  c.id = 1, c.params[3] = 0.01;
  rec.cameras[1] = c;
  for (int i = 0; i < n; ++i) {
    const double a = 2 * M_PI * i / n;
    const Vec3 centre = target + Vec3(3 * std::cos(a), -1, 3 * std::sin(a));
    const Vec3 z = (target - centre).normalized(), x = Vec3(0, 1, 0).cross(z).normalized(), y = z.cross(x);
    Mat3 R;  // world-to-camera: rows are the camera axes
    R.row(0) = x, R.row(1) = y, R.row(2) = z;
    sfm::Image im;
    im.id = uint32_t(i + 1), im.camera_id = 1, im.registered = true;
    im.name = strf("img%d.jpg", i);
    im.pose.q = Eigen::Quaterniond(R);
    im.pose.t = -(R * centre);
    rec.images[im.id] = im;
  }
  return rec;
}
}  // namespace

TEST_CASE("sfm model: transforms.json in colmap2nerf's world, per-frame intrinsics for several cameras") {
  fs::path dir = test::scratch("sfm-tj");
  fs::create_directories(dir / "out");
  const std::string tj = (dir / "out" / "transforms.json").string();
  {
    // Several cameras: each frame carries its own intrinsics.
    Reconstruction rec = sample_model();
    write_transforms_json(tj, rec, (dir / "images").string());
    io::CameraSet set = io::read_transforms_json(tj);
    REQUIRE(set.views.size() == 3);
    CHECK(set.views[0].name == "../images/frames/img_2.jpg");
    REQUIRE(set.intrinsics.size() == 2);
    CHECK(set.of(set.views[0]).fx == 512.25);
    CHECK(set.of(set.views[0]).dist.k1 == -0.0123456789);
    CHECK(set.of(set.views[2]).fy == 251.5);
    CHECK(set.of(set.views[2]).dist.p2 == -3e-5);
    CHECK(set.of(set.views[2]).width == 320);
    // The world moves by one similarity: relative poses keep their rotation, distances one scale.
    const Eigen::Matrix4d a = set.views[0].c2w, b = set.views[1].c2w;
    const Mat3 rel = a.topLeftCorner<3, 3>().transpose() * b.topLeftCorner<3, 3>();
    const Mat3 want = rec.images[2].pose.R() * rec.images[5].pose.R().transpose();
    CHECK((rel - want).norm() < 1e-9);
  }
  {
    // A ring looking at (1, 2, 3): recentred on it, mean distance 4, up (-y in COLMAP's world) on +z.
    Reconstruction rec = ring_model(Vec3(1, 2, 3), 8);
    write_transforms_json(tj, rec, (dir / "images").string());
    io::CameraSet set = io::read_transforms_json(tj);
    REQUIRE(set.views.size() == 8);
    REQUIRE(set.intrinsics.size() == 1);
    CHECK(set.intrinsics[0].dist.k1 == 0.01);
    CHECK(set.aabb_scale == 16);
    double mean = 0;
    for (const io::CameraView& v : set.views) {
      const Vec3 o = v.c2w.block<3, 1>(0, 3), d = v.c2w.block<3, 1>(0, 2);  // OpenCV: looks down +z
      mean += o.norm() / 8;
      CHECK((o - o.dot(d) * d).norm() < 1e-9);   // the optical axis passes through the origin
      CHECK(o.dot(d) < 0);                       // which is in front of the camera
      const Vec3 up = -v.c2w.block<3, 1>(0, 1);  // OpenCV y is down
      CHECK(up.dot(Vec3::UnitZ()) > 0.9);
    }
    CHECK(std::abs(mean - 4) < 1e-9);
    // The file holds OpenGL axes: -z is the viewing direction.
    nlohmann::json j = nlohmann::json::parse(read_text(tj));
    const auto& m = j["frames"][0]["transform_matrix"];
    const Vec3 o(m[0][3].get<double>(), m[1][3].get<double>(), m[2][3].get<double>());
    const Vec3 back(m[0][2].get<double>(), m[1][2].get<double>(), m[2][2].get<double>());
    CHECK((o.normalized() - back).norm() < 1e-9);
    for (const char* f : {"fl_x", "fl_y", "cx", "cy", "w", "h", "k1", "k2", "p1", "p2", "aabb_scale"})
      CHECK(j.contains(f));
  }
  fs::remove_all(dir);
}

TEST_CASE("sfm undistort: PINHOLE cameras, points moved to their undistorted pixels, images resampled") {
  // Strong distortion in every model (still one-to-one over the image): distort(undistort(p)) == p
  // everywhere.
  for (CameraModel m : {CameraModel::simple_radial, CameraModel::radial, CameraModel::opencv}) {
    Camera c = Camera::make(m, 320, 240, 250);
    if (m == CameraModel::simple_radial) c.params[3] = -0.12;
    if (m == CameraModel::radial) c.params[3] = 0.2, c.params[4] = -0.05;
    if (m == CameraModel::opencv) c.params = {250, 260, 150.5, 125.25, -0.2, 0.05, 0.003, -0.002};
    double worst = 0;
    for (int y = 0; y <= 240; y += 8)
      for (int x = 0; x <= 320; x += 8)
        worst = std::max(worst, (c.project(c.unproject(Vec2(x, y))) - Vec2(x, y)).norm());
    INFO(model_name(m));
    CHECK(worst < 1e-9);
    CHECK(pinhole_of(c).model == CameraModel::pinhole);
    CHECK(pinhole_of(c).params == std::vector<double>{c.fx(), c.fy(), c.cx(), c.cy()});
  }

  // A blob drawn where the distorted camera sees a ray lands where the pinhole one does.
  Camera c = Camera::make(CameraModel::simple_radial, 160, 120, 120);
  c.id = 1, c.params[3] = -0.15;
  const Vec2 xn(0.5, -0.35);
  const Vec2 pd = c.project(xn), pu = pinhole_of(c).project(xn);
  REQUIRE((pd - pu).norm() > 3);  // the test would not notice a missing undistortion otherwise
  ImageU8 im(160, 120, 3);
  for (int y = 0; y < 120; ++y)
    for (int x = 0; x < 160; ++x) {
      const double r2 = (Vec2(x + 0.5, y + 0.5) - pd).squaredNorm();
      for (int k = 0; k < 3; ++k) im.at(x, y, k) = uint8_t(250 * std::exp(-r2 / 8) * (k + 1) / 3);
    }
  ImageU8 und = undistort_image(im, c);
  REQUIRE(und.channels() == 3);
  Vec2 centroid = Vec2::Zero();
  double total = 0;
  for (int y = 0; y < 120; ++y)
    for (int x = 0; x < 160; ++x)
      centroid += und.at(x, y, 2) * Vec2(x + 0.5, y + 0.5), total += und.at(x, y, 2);
  centroid /= total;
  CHECK((centroid - pu).norm() < 0.3);

  // The model: a point's undistorted observation is its PINHOLE projection.
  Reconstruction rec;
  rec.cameras[1] = c;
  sfm::Image view;
  view.id = 3, view.camera_id = 1, view.registered = true, view.name = "sub/a b.png";
  const Vec3 X(0.4, -0.2, 2.5);
  view.points2D = {c.project(Vec2(X.x() / X.z(), X.y() / X.z())), Vec2(10, 12)};
  view.point3D_ids = {1, kNoPoint};
  rec.images[3] = view;
  Point3D p;
  p.xyz = X;
  p.track = {{3, 0}};
  rec.points[1] = p;
  Reconstruction u = undistort_model(rec);
  CHECK(u.cameras.at(1).model == CameraModel::pinhole);
  CHECK((u.images.at(3).points2D[0] - pinhole_of(c).project(Vec2(X.x() / X.z(), X.y() / X.z()))).norm() <
        1e-9);
  CHECK((c.project(pinhole_of(c).unproject(u.images.at(3).points2D[1])) - Vec2(10, 12)).norm() < 1e-9);

  // End to end: OUT/images in the input's format and size, OUT/sparse as PINHOLE.
  fs::path dir = test::scratch("sfm-undistort");
  fs::create_directories(dir / "in" / "sub");
  io::write_png((dir / "in" / "sub" / "a b.png").string(), im);
  write_model_text((dir / "model").string(), rec);
  UndistortOptions o{(dir / "model").string(), (dir / "in").string(), (dir / "out").string()};
  CHECK(undistort(o) == 1);
  ImageU8 back = io::read_image_u8((dir / "out" / "images" / "sub" / "a b.png").string());
  CHECK(back.width() == 160);
  CHECK(back.at(int(pu.x()), int(pu.y()), 2) == und.at(int(pu.x()), int(pu.y()), 2));
  for (const Reconstruction& r : {read_model_text((dir / "out" / "sparse").string()),
                                  read_model_binary((dir / "out" / "sparse").string())}) {
    CHECK(r.cameras.at(1).model == CameraModel::pinhole);
    CHECK((r.images.at(3).points2D[0] - u.images.at(3).points2D[0]).norm() < 1e-9);
  }
  // Bad input names the file or option; nothing is written for it.
  CHECK_THROWS_WITH(undistort({o.model, o.images, (dir / "in" / "x").string()}),
                    Catch::Contains("--out") && Catch::Contains("inside"));
  fs::remove(dir / "in" / "sub" / "a b.png");
  io::write_png((dir / "in" / "sub" / "a b.png").string(), ImageU8(80, 60, 3));
  CHECK_THROWS_WITH(undistort({o.model, o.images, (dir / "out2").string()}),
                    Catch::Contains("a b.png") && Catch::Contains("80x60"));
  CHECK(!fs::exists(dir / "out2" / "sparse"));
  fs::remove_all(dir);
}

// ---------------------------------------------------------------- video

namespace {
// Frame i of the test clip: one flat colour.
std::array<int, 3> clip_colour(int i) { return {20 + 20 * i, 200 - 15 * i, 60 + (i % 2) * 120}; }

// A 10-frame 10 fps MPEG-4 AVI of flat colours, encoded with libavcodec.
void write_clip(const fs::path& path, int frames, int w, int h) {
  AVFormatContext* oc = nullptr;
  REQUIRE(avformat_alloc_output_context2(&oc, nullptr, nullptr, path.c_str()) >= 0);
  const AVCodec* codec = avcodec_find_encoder(AV_CODEC_ID_MPEG4);
  REQUIRE(codec);
  AVStream* st = avformat_new_stream(oc, nullptr);
  AVCodecContext* c = avcodec_alloc_context3(codec);
  c->width = w, c->height = h;
  c->time_base = {1, 10};
  c->framerate = {10, 1};
  c->pix_fmt = AV_PIX_FMT_YUV420P;
  c->flags |= AV_CODEC_FLAG_QSCALE;
  c->global_quality = FF_QP2LAMBDA * 2;
  if (oc->oformat->flags & AVFMT_GLOBALHEADER) c->flags |= AV_CODEC_FLAG_GLOBAL_HEADER;
  REQUIRE(avcodec_open2(c, codec, nullptr) >= 0);
  REQUIRE(avcodec_parameters_from_context(st->codecpar, c) >= 0);
  st->time_base = c->time_base;
  REQUIRE(avio_open(&oc->pb, path.c_str(), AVIO_FLAG_WRITE) >= 0);
  REQUIRE(avformat_write_header(oc, nullptr) >= 0);
  AVPacket* pkt = av_packet_alloc();
  auto pump = [&](AVFrame* f) {
    REQUIRE(avcodec_send_frame(c, f) >= 0);
    while (avcodec_receive_packet(c, pkt) >= 0) {
      av_packet_rescale_ts(pkt, c->time_base, st->time_base);
      pkt->stream_index = st->index;
      REQUIRE(av_interleaved_write_frame(oc, pkt) >= 0);
    }
  };
  for (int i = 0; i < frames; ++i) {
    AVFrame* f = av_frame_alloc();
    f->format = c->pix_fmt, f->width = w, f->height = h;
    REQUIRE(av_frame_get_buffer(f, 0) >= 0);
    auto [r, g, b] = clip_colour(i);  // BT.601 limited range, libswscale's default
    int y = int(std::lround(16 + 0.257 * r + 0.504 * g + 0.098 * b));
    int cb = int(std::lround(128 - 0.148 * r - 0.291 * g + 0.439 * b));
    int cr = int(std::lround(128 + 0.439 * r - 0.368 * g - 0.071 * b));
    for (int row = 0; row < h; ++row) std::memset(f->data[0] + row * f->linesize[0], y, size_t(w));
    for (int row = 0; row < h / 2; ++row) {
      std::memset(f->data[1] + row * f->linesize[1], cb, size_t(w / 2));
      std::memset(f->data[2] + row * f->linesize[2], cr, size_t(w / 2));
    }
    f->pts = i;
    pump(f);
    av_frame_free(&f);
  }
  pump(nullptr);
  av_write_trailer(oc);
  av_packet_free(&pkt);
  avcodec_free_context(&c);
  avio_closep(&oc->pb);
  avformat_free_context(oc);
}

// The clip frame whose colour `im` shows, or -1.
int which_frame(const ImageU8& im, int frames) {
  for (int i = 0; i < frames; ++i) {
    auto c = clip_colour(i);
    bool all = true;
    for (int y = 0; y < im.height(); y += 7)
      for (int x = 0; x < im.width(); x += 7)
        for (int k = 0; k < 3; ++k) all = all && std::abs(im.at(x, y, k) - c[size_t(k)]) <= 6;
    if (all) return i;
  }
  return -1;
}
}  // namespace

TEST_CASE("sfm video: frames picked by timestamp, written as numbered images") {
  fs::path dir = test::scratch("sfm-video");
  fs::path clip = dir / "clip.avi";
  write_clip(clip, 10, 64, 48);
  VideoOptions opt;
  opt.fps = 5;  // every other frame of the 10 fps clip
  std::vector<std::string> frames = extract_frames(clip.string(), (dir / "f5").string(), opt);
  REQUIRE(frames.size() == 5);
  CHECK(frames[0] == (dir / "f5" / "frame_000001.jpg").string());
  for (size_t i = 0; i < frames.size(); ++i) {
    ImageU8 im = io::read_image_u8(frames[i]);
    CHECK(im.width() == 64);
    CHECK(im.height() == 48);
    CHECK(which_frame(im, 10) == int(2 * i));
  }
  opt.fps = 0;
  opt.ext = "png";
  frames = extract_frames(clip.string(), (dir / "all").string(), opt);
  REQUIRE(frames.size() == 10);
  CHECK(frames[9] == (dir / "all" / "frame_000010.png").string());
  CHECK(which_frame(io::read_image_u8(frames[7]), 10) == 7);
  opt.fps = 100;  // above the clip's rate: every frame once
  opt.max_frames = 4;
  CHECK(extract_frames(clip.string(), (dir / "max").string(), opt).size() == 4);
  opt.fps = 2.5;
  opt.max_frames = 0;
  frames = extract_frames(clip.string(), (dir / "f2").string(), opt);
  REQUIRE(frames.size() == 3);  // t = 0, 0.4, 0.8
  CHECK(which_frame(io::read_image_u8(frames[2]), 10) == 8);

  CHECK_THROWS_WITH(extract_frames((dir / "none.mp4").string(), (dir / "x").string()),
                    Catch::Contains("none.mp4: no such video file"));
  write_text(dir / "junk.mp4", std::string(5000, 'j'));
  CHECK_THROWS_WITH(extract_frames((dir / "junk.mp4").string(), (dir / "x").string()),
                    Catch::Contains("junk.mp4"));
  auto bytes = read_file(clip);
  bytes.resize(bytes.size() / 3);
  write_bytes(dir / "short.avi", bytes);
  // A cut file still yields its first frames or names itself; it never crashes.
  VideoOptions all;
  all.fps = 0;
  try {
    size_t n = extract_frames((dir / "short.avi").string(), (dir / "s").string(), all).size();
    CHECK(n < 10);
  } catch (const Error& e) {
    CHECK_THAT(e.what(), Catch::Contains("short.avi"));
  }
  opt.ext = "bmp";
  CHECK_THROWS_WITH(opt.check(), Catch::Contains("--frame-format"));
  fs::remove_all(dir);
}

TEST_CASE("io video: renders written as H.264 MP4 decode back to the same frames") {
  fs::path dir = test::scratch("io-video");
  const int frames = 10;
  {
    io::VideoWriter w((dir / "clip.mp4").string(), 10);
    for (int i = 0; i < frames; ++i) {
      const auto c = clip_colour(i);
      ImageU8 im(63, 47, 3);  // odd: padded to 64x48 for 4:2:0
      for (int y = 0; y < 47; ++y)
        for (int x = 0; x < 63; ++x)
          for (int k = 0; k < 3; ++k) im.at(x, y, k) = uint8_t(c[size_t(k)]);
      w.add(im);
    }
    CHECK_THROWS_WITH(w.add(ImageU8(20, 20, 3)), Catch::Contains("differs from the first frame"));
    w.finish();
  }
  VideoOptions all;
  all.fps = 0;
  all.ext = "png";
  std::vector<std::string> got = extract_frames((dir / "clip.mp4").string(), (dir / "f").string(), all);
  REQUIRE(got.size() == size_t(frames));
  for (int i = 0; i < frames; ++i) CHECK(which_frame(io::read_image_u8(got[size_t(i)]), frames) == i);
  // An unfinished writer leaves nothing behind, not even its temp file.
  {
    io::VideoWriter w((dir / "cut.mp4").string(), 10);
    w.add(ImageU8(16, 16, 3, 100));
  }
  for (auto& e : fs::directory_iterator(dir)) CHECK(e.path().filename().string().rfind("cut.mp4", 0) != 0);
  fs::remove_all(dir);
}
