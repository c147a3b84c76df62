// Synthetic tests: boards rendered analytically through a known camera, so
// detection, calibration and rectification are checked against the truth.
#include <catch2/catch.hpp>
#include <fstream>
#include <nlohmann/json.hpp>

#include "calib/calib_io.h"
#include "calib/chessboard.h"
#include "core/error.h"
#include "core/fs.h"
#include "synth.h"
#include "test_util.h"

using namespace px;
using namespace px::calib;

namespace {

std::vector<Vec2> project_board(const Camera& cam, const Pose& p, const std::vector<Vec3>& obj) {
  std::vector<Vec2> out;
  for (const auto& X : obj) out.push_back(cam.project(p.R() * X + p.t));
  return out;
}

// Poses spread like a real calibration session.
std::vector<Pose> session(const test::BoardScene& b, int n) {
  std::vector<Pose> p;
  for (int k = 0; k < n; ++k) {
    const double a = 2 * M_PI * k / n;
    p.push_back(test::board_pose(b, 11 + 2 * std::sin(3 * a), 0.35 * std::cos(a), 0.35 * std::sin(a),
                                 0.3 * std::sin(2 * a), 1.2 * std::cos(a), 0.8 * std::sin(a)));
  }
  return p;
}

}  // namespace

TEST_CASE("chessboard: found on rendered boards, canonical order, subpixel accuracy") {
  const test::BoardScene b;
  const Camera cam = test::test_camera();
  const test::RayCache rays(cam, 4);
  const auto obj = board_points(b.cols, b.rows, b.square);
  // Rotations past 90 and 180 degrees: the order belongs to the board, not the image.
  for (double rz : {0.1, 1.9, 3.4, -0.6}) {
    const Pose pose = test::board_pose(b, 15, 0.3, -0.25, rz);
    const ImageU8 im = rays.render(b, pose, 2.0, 7);
    const Chessboard det = detect_chessboard(im);
    INFO("rz " << rz);
    REQUIRE(det.found);
    REQUIRE(det.corners.size() == obj.size());
    const auto truth = project_board(cam, pose, obj);
    double worst = 0, mean = 0;
    for (size_t i = 0; i < truth.size(); ++i) {
      const double e = (det.corners[i] - truth[i]).norm();
      worst = std::max(worst, e);
      mean += e / truth.size();
    }
    // Noise of 2 grey levels on a contrast of 160, 19 px squares.
    CHECK(mean < 0.1);
    CHECK(worst < 0.3);
  }
}

TEST_CASE("chessboard: never a wrong board") {
  const Camera cam = test::test_camera();
  const test::RayCache rays(cam, 2);
  SECTION("no board") {
    ImageU8 flat(320, 240, 1, 100);
    CHECK_FALSE(detect_chessboard(flat).found);
  }
  SECTION("a board of another size") {
    test::BoardScene other;
    other.cols = 7, other.rows = 5;
    const ImageU8 im = rays.render(other, test::board_pose(other, 10, 0.2, 0.1, 0.05));
    CHECK_FALSE(detect_chessboard(im).found);
    ChessboardOptions o;
    o.cols = 7, o.rows = 5;
    CHECK(detect_chessboard(im, o).found);
  }
  SECTION("a larger board containing the pattern") {
    test::BoardScene big;
    big.cols = 11, big.rows = 8;
    CHECK_FALSE(detect_chessboard(rays.render(big, test::board_pose(big, 14, 0.1, 0.2, 0.1))).found);
  }
  SECTION("board partly out of view") {
    const test::BoardScene b;
    CHECK_FALSE(detect_chessboard(rays.render(b, test::board_pose(b, 10, 0.1, 0.1, 0.0, 5.5, 0))).found);
  }
  SECTION("bad options") {
    ChessboardOptions o;
    o.cols = o.rows = 6;
    CHECK_THROWS_AS(detect_chessboard(ImageU8(32, 32, 1), o), Error);
  }
}

TEST_CASE("calibrate_mono: recovers a known camera from noisy corners") {
  const test::BoardScene b;
  const Camera truth = test::test_camera(640, 480);
  const auto obj = board_points(b.cols, b.rows, b.square);
  std::mt19937 rng(3);
  std::normal_distribution<double> noise(0, 0.1);
  std::vector<View> views;
  for (const Pose& p : session(b, 12)) {
    View v{obj, project_board(truth, p, obj)};
    for (auto& q : v.image) q += Vec2(noise(rng), noise(rng));
    views.push_back(v);
  }
  const MonoCalibration c = calibrate_mono(views, 640, 480);
  // RMS of 2-D noise of sigma 0.1 per axis, less the fitted parameters.
  CHECK(c.rms > 0.11);
  CHECK(c.rms < 0.15);
  CHECK(c.view_rms.size() == views.size());
  CHECK(c.camera.k.fx == Approx(truth.k.fx).epsilon(0.005));
  CHECK(c.camera.k.fy == Approx(truth.k.fy).epsilon(0.005));
  CHECK(c.camera.k.cx == Approx(truth.k.cx).margin(2.0));
  CHECK(c.camera.k.cy == Approx(truth.k.cy).margin(2.0));
  CHECK(c.camera.d.c[0] == Approx(truth.d.c[0]).margin(0.01));
  // The fitted model maps pixels like the truth where the boards were seen.
  for (const Vec2& px : {Vec2(120, 100), Vec2(520, 110), Vec2(320, 240), Vec2(500, 380)})
    CHECK((c.camera.unproject(px) - truth.unproject(px)).norm() * truth.k.fx < 0.5);

  SECTION("flags") {
    CalibFlags f;
    f.fix_aspect = f.zero_tangent = f.fix_principal_point = f.fix_k3 = true;
    const MonoCalibration d = calibrate_mono(views, 640, 480, f);
    CHECK(d.camera.k.fx == d.camera.k.fy);
    CHECK(d.camera.k.cx == 319.5);
    CHECK(d.camera.k.cy == 239.5);
    CHECK(d.camera.d.c[2] == 0);
    CHECK(d.camera.d.c[3] == 0);
    CHECK(d.camera.d.c[4] == 0);
    CHECK(d.rms > c.rms);  // fewer freedoms, and the truth is not square-pixelled
    f = {};
    f.rational = true;
    const MonoCalibration r = calibrate_mono(views, 640, 480, f);
    CHECK(r.rms <= c.rms + 1e-9);
  }
  SECTION("bad input") {
    CHECK_THROWS_AS(calibrate_mono({views[0], views[1]}, 640, 480), Error);
    auto bad = views;
    bad[2].image.pop_back();
    CHECK_THROWS_AS(calibrate_mono(bad, 640, 480), Error);
  }
}

TEST_CASE("stereo: calibration, rectification, reprojection through Q") {
  const test::BoardScene b;
  Camera L = test::test_camera(640, 480), R = test::test_camera(640, 480);
  R.k.fx *= 1.01, R.k.fy *= 1.01, R.k.cx -= 6;
  R.d.c = {-0.08, 0.02, -0.0004, 0.0006, 0, 0, 0, 0};
  const Mat3 Rlr = geometry::rodrigues(Vec3(0.01, -0.03, 0.004));
  const Vec3 Tlr(-2.0, 0.05, 0.08);
  const auto obj = board_points(b.cols, b.rows, b.square);
  std::mt19937 rng(5);
  std::normal_distribution<double> noise(0, 0.05);
  std::vector<View> vl, vr;
  for (const Pose& p : session(b, 10)) {
    Pose pr;
    pr.r = geometry::rodrigues(Mat3(Rlr * p.R()));
    pr.t = Rlr * p.t + Tlr;
    View a{obj, project_board(L, p, obj)}, c{obj, project_board(R, pr, obj)};
    for (auto& q : a.image) q += Vec2(noise(rng), noise(rng));
    for (auto& q : c.image) q += Vec2(noise(rng), noise(rng));
    vl.push_back(a), vr.push_back(c);
  }
  const auto ml = calibrate_mono(vl, 640, 480), mr = calibrate_mono(vr, 640, 480);
  for (bool fix : {true, false}) {
    const StereoCalibration s = calibrate_stereo(vl, vr, ml, mr, fix);
    INFO("fix_intrinsics " << fix);
    CHECK(s.rms < 0.09);
    CHECK((s.T - Tlr).norm() < 0.02);
    CHECK((s.R - Rlr).norm() < 2e-3);
    CHECK(s.view_rms.size() == vl.size());
    // Epipolar constraint x_r^T F x_l = 0 on the measured corners (distortion removed).
    double worst = 0;
    for (size_t i = 0; i < obj.size(); ++i) {
      const Vec2 a = s.left.unproject(vl[0].image[i]), c = s.right.unproject(vr[0].image[i]);
      const Vec3 pa = s.left.k.K() * Vec3(a.x(), a.y(), 1), pc = s.right.k.K() * Vec3(c.x(), c.y(), 1);
      const Vec3 line = s.F * pa;
      worst = std::max(worst, std::abs(pc.dot(line)) / line.head<2>().norm());
    }
    CHECK(worst < 0.3);
  }
  // Rectify with the true parameters: rows align exactly and Q gives back depth.
  for (double alpha : {-1.0, 0.0, 1.0}) {
    RectifyOptions o;
    o.alpha = alpha;
    const Rectification r = stereo_rectify(L, R, Rlr, Tlr, o);
    INFO("alpha " << alpha);
    CHECK((r.R1 * r.R1.transpose() - Mat3::Identity()).norm() < 1e-9);
    CHECK((r.R2 * r.R2.transpose() - Mat3::Identity()).norm() < 1e-9);
    CHECK(r.roi1.width > 300);
    CHECK(r.roi1.height > 200);
    const Pose p = test::board_pose(b, 9, 0.2, 0.1, 0.1);
    for (const Vec3& X : obj) {
      const Vec3 Xl = p.R() * X + p.t, Xr = Rlr * Xl + Tlr;
      const Vec2 a = rectify_point(L, r.R1, r.P1, L.project(Xl));
      const Vec2 c = rectify_point(R, r.R2, r.P2, R.project(Xr));
      REQUIRE(std::abs(a.y() - c.y()) < 1e-6);
      const Eigen::Vector4d h = r.Q * Eigen::Vector4d(a.x(), a.y(), a.x() - c.x(), 1);
      const Vec3 Xrect = r.R1 * Xl;  // the point in the left rectified frame
      REQUIRE((h.head<3>() / h[3] - Xrect).norm() < 1e-6);
    }
  }
  CHECK_THROWS_AS(stereo_rectify(L, R, Rlr, Tlr, RectifyOptions{2.0}), Error);
}

TEST_CASE("rectify_map and remap agree with rectify_point") {
  const Camera cam = test::test_camera(160, 120);
  const Mat3 Rr = geometry::rodrigues(Vec3(0.02, -0.01, 0.03));
  Mat34 P = Mat34::Zero();
  P.leftCols<3>() = cam.k.K();
  const ImageF map = rectify_map(cam, Rr, P, 160, 120);
  // The map sends each output pixel to the source pixel that rectifies onto it.
  for (const Vec2& src : {Vec2(20.3, 30.7), Vec2(80, 60), Vec2(140.5, 100.25)}) {
    const Vec2 dst = rectify_point(cam, Rr, P, src);
    const int u = int(std::lround(dst.x())), v = int(std::lround(dst.y()));
    const Vec2 back(map.at(u, v, 0), map.at(u, v, 1));
    // Rounding dst moves the source by at most ~0.71 px times the local scale.
    CHECK((back - src).norm() < 1.0);
  }
  // A linear ramp is reproduced exactly by bilinear sampling.
  ImageF ramp(160, 120, 1);
  for (int y = 0; y < 120; ++y)
    for (int x = 0; x < 160; ++x) ramp.at(x, y) = 2.0f * x + 0.5f * y;
  const ImageF out = remap_bilinear(ramp, map, -1.f);
  int inside = 0;
  for (int y = 0; y < 120; ++y)
    for (int x = 0; x < 160; ++x) {
      const float sx = map.at(x, y, 0), sy = map.at(x, y, 1);
      if (sx >= 0 && sy >= 0 && sx <= 159 && sy <= 119) {
        ++inside;
        REQUIRE(out.at(x, y) == Approx(2 * sx + 0.5 * sy).margin(1e-3));
      } else {
        REQUIRE(out.at(x, y) == -1.f);
      }
    }
  CHECK(inside > 160 * 120 / 2);
}

TEST_CASE("calibration JSON round trip and bad files") {
  const auto dir = test::scratch("calib-json");
  StereoCalibration s;
  s.left = s.right = test::test_camera(64, 48);
  s.R = geometry::rodrigues(Vec3(0.01, 0.02, -0.01));
  s.T = Vec3(-1, 0.01, 0.02);
  s.rms = 0.2;
  const Rectification r = stereo_rectify(s.left, s.right, s.R, s.T);
  const std::string path = (dir / "c.json").string();
  write_stereo_calib(path, s, r, {9, 6, 1.0, {"a", "b"}, {"c"}});
  const StereoCalib back = load_stereo_calib(path);
  CHECK((back.R - s.R).norm() < 1e-12);
  CHECK((back.T - s.T).norm() < 1e-12);
  CHECK((back.rect.P2 - r.P2).norm() < 1e-9);
  CHECK((back.rect.Q - r.Q).norm() < 1e-9);
  CHECK(back.left.d.c == s.left.d.c);
  CHECK(load_camera(path).k.fx == s.left.k.fx);

  auto write = [&](const std::string& name, const std::string& text) {
    std::ofstream((dir / name).string()) << text;
    return (dir / name).string();
  };
  auto message = [](const std::string& p) {
    try {
      load_stereo_calib(p);
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  const std::string good = read_text(path);
  CHECK_THAT(message(write("trunc.json", good.substr(0, good.size() / 2))),
             Catch::Contains("not valid JSON"));
  std::string k8 = good;
  const auto at = k8.find("\"K\"");
  k8.insert(k8.find('[', at) + 1, "1,");
  CHECK_THAT(message(write("k.json", k8)), Catch::Contains("left.K: expected 9 numbers"));
  CHECK_THAT(message(write("fmt.json", "{\"left\": {}}")), Catch::Contains("format"));
  nlohmann::json j = nlohmann::json::parse(good);
  j.erase("right");
  CHECK_THAT(message(write("noright.json", j.dump())), Catch::Contains("right: missing"));
  j = nlohmann::json::parse(good);
  j["stereo"]["R"][0] = 5.0;
  CHECK_THAT(message(write("badR.json", j.dump())), Catch::Contains("stereo.R: not a rotation"));
  j = nlohmann::json::parse(good);
  j["left"]["dist"] = {1, 2, 3};
  CHECK_THAT(message(write("dist.json", j.dump())), Catch::Contains("left.dist"));
  CHECK_THROWS_AS(load_stereo_calib((dir / "missing.json").string()), Error);
  // Every truncation is an error naming the file, never a crash or a partial result.
  for (size_t len = 0; len < good.size(); len += 23)
    CHECK_THAT(message(write("t.json", good.substr(0, len))), Catch::Contains("t.json"));

  // OpenCV YAML round trip, and a reader that names bad fields.
  const std::string yml = (dir / "c.yml").string();
  write_opencv_yaml(yml, back);
  const StereoCalib y = read_opencv_yaml_stereo(yml);
  CHECK((y.R - s.R).norm() < 1e-12);
  CHECK((y.T - s.T).norm() < 1e-12);
  CHECK((y.rect.P2 - r.P2).norm() < 1e-9);
  CHECK(y.left.d.c == s.left.d.c);
  CHECK(read_opencv_yaml_camera(yml).k.fx == s.left.k.fx);
  auto ymsg = [](const std::string& p) {
    try {
      read_opencv_yaml_stereo(p);
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  std::string ytext = read_text(yml);
  CHECK(ymsg(write("noheader.yml", ytext.substr(10))) == "no error");  // ROS files have no %YAML line
  // cv::stereoCalibrate's sample names the cameras M1/M2.
  std::string ysample = ytext;
  ysample.replace(ysample.find("K1:"), 3, "M1:");
  ysample.replace(ysample.find("K2:"), 3, "M2:");
  CHECK(read_opencv_yaml_stereo(write("sample.yml", ysample)).right.k.fx == s.right.k.fx);
  // OpenCV's calibration sample (tagged) and ROS camera_info (untagged maps, no header) for one camera.
  CHECK(read_opencv_yaml_camera(write("cv.yml",
                                      "%YAML:1.0\n---\nimage_width: 640\nimage_height: 480\n"
                                      "camera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n"
                                      "   data: [ 500., 0., 320., 0., 510., 240., 0., 0., 1. ]\n"
                                      "distortion_coefficients: !!opencv-matrix\n   rows: 5\n   cols: 1\n"
                                      "   dt: d\n   data: [ -0.1, 0.01, 0., 0., 0. ]\n"))
            .k.fy == 510);
  const auto ros = read_opencv_yaml_camera(
      write("ros.yaml",
            "image_width: 640\nimage_height: 480\ncamera_name: narrow_stereo\ncamera_matrix:\n"
            "  rows: 3\n  cols: 3\n  data: [501, 0, 321, 0, 502, 241, 0, 0, 1]\n"
            "distortion_model: plumb_bob\ndistortion_coefficients:\n  rows: 1\n  cols: 5\n"
            "  data: [-0.2, 0.03, 0.001, 0.002, 0]\nrectification_matrix:\n  rows: 3\n  cols: 3\n"
            "  data: [1, 0, 0, 0, 1, 0, 0, 0, 1]\n"));
  CHECK(ros.k.cx == 321);
  CHECK(ros.d.c[0] == -0.2);
  CHECK(ros.width == 640);
  std::string ybad = ytext;
  ybad.replace(ybad.find("rows: 3"), 7, "rows: 2");
  CHECK_THAT(ymsg(write("rows.yml", ybad)), Catch::Contains("K1: data: expected 6 numbers"));
  // A truncation is an error naming the file, or (cut between whole matrices
  // after the required ones) a valid file with the same R and T.
  for (size_t len = 0; len < ytext.size(); len += 41) {
    const std::string p = write("ty.yml", ytext.substr(0, len));
    const std::string m = ymsg(p);
    if (m == "no error") {
      const StereoCalib t = read_opencv_yaml_stereo(p);
      CHECK((t.R - s.R).norm() < 1e-12);
      CHECK((t.T - s.T).norm() < 1e-12);
    } else {
      CHECK_THAT(m, Catch::Contains("ty.yml"));
    }
  }
  std::filesystem::remove_all(dir);
}

TEST_CASE("chessboard: blur, low contrast, steep tilt, uneven light, small squares") {
  const Camera cam = test::test_camera(320, 240);
  const test::RayCache rays(cam, 3);
  const auto obj = board_points(9, 6, 1.0);
  struct Case {
    const char* name;
    test::BoardScene b;
    double z, rx, ry, blur, gradient;
  };
  test::BoardScene low;
  low.dark = 100, low.bright = 140, low.background = 120;
  const std::vector<Case> cases = {
      {"blur 1.5 px", {}, 15, 0.2, 0.2, 1.5, 0},  {"contrast 40", low, 15, 0.2, -0.2, 0, 0},
      {"tilt 55 deg", {}, 13, 0.95, 0.1, 0, 0},   {"light 0.3-1.0", {}, 15, -0.1, 0.3, 0, 0.7},
      {"squares ~11 px", {}, 26, 0.1, 0.2, 0, 0},
  };
  for (const Case& c : cases) {
    const Pose pose = test::board_pose(c.b, c.z, c.rx, c.ry, 0.3);
    ImageU8 im = rays.render(c.b, pose, 1.5, 3);
    ImageF f(im.width(), im.height(), 1);
    for (int y = 0; y < im.height(); ++y)
      for (int x = 0; x < im.width(); ++x) f.at(x, y) = im.at(x, y) * float(1 - c.gradient * x / im.width());
    if (c.blur > 0) {
      // Separable Gaussian.
      const int r = int(3 * c.blur);
      ImageF t = f;
      for (int pass = 0; pass < 2; ++pass) {
        const ImageF s = t;
        for (int y = 0; y < s.height(); ++y)
          for (int x = 0; x < s.width(); ++x) {
            double acc = 0, w = 0;
            for (int k = -r; k <= r; ++k) {
              const int u = std::clamp(pass ? y + k : x + k, 0, (pass ? s.height() : s.width()) - 1);
              const double g = std::exp(-0.5 * k * k / (c.blur * c.blur));
              acc += g * (pass ? s.at(x, u) : s.at(u, y)), w += g;
            }
            t.at(x, y) = float(acc / w);
          }
      }
      f = t;
    }
    for (int y = 0; y < im.height(); ++y)
      for (int x = 0; x < im.width(); ++x)
        im.at(x, y) = uint8_t(std::lround(std::clamp(f.at(x, y), 0.f, 255.f)));
    const Chessboard det = detect_chessboard(im);
    INFO(c.name);
    REQUIRE(det.found);
    const auto truth = project_board(cam, pose, obj);
    double mean = 0;
    for (size_t i = 0; i < truth.size(); ++i) mean += (det.corners[i] - truth[i]).norm() / truth.size();
    CHECK(mean < 0.15);
  }
}
