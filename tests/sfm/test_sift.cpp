// SIFT: every GPU stage against the CPU reference (sift_reference.h) on
// awkward sizes, the whole pipeline against the CPU one, determinism, the
// options, and invariance to a 90-degree rotation and a 2x scale.
#include <algorithm>
#include <catch2/catch.hpp>
#include <cmath>
#include <cstring>

#include "core/error.h"
#include "sfm/sift.h"
#include "sfm/sift_reference.h"
#include "synth.h"

using namespace px;
using namespace px::sfm;

namespace {

constexpr double kTwoPi = 6.2831853071795864;

double angle_diff(double a, double b) {
  const double d = std::fmod(std::abs(a - b), kTwoPi);
  return std::min(d, kTwoPi - d);
}

ImageF test_image(int w, int h, double noise) {
  return test::render_blobs(test::random_blobs(w, h, std::max(1, w * h / 300), unsigned(w * 131 + h)), w, h,
                            1.0, noise);
}

// Runs the GPU extractor with a trace and checks each stage against the CPU
// reference fed with the GPU's own inputs of that stage. Returns the first
// octave's extrema count.
size_t check_stages(const ImageF& im, const SiftOptions& opt) {
  SiftExtractor ex(gpu::default_context(), opt);
  sift::Trace trace;
  const FeatureSet fs = ex.extract(im, &trace);
  const sift::Plan plan = sift::make_plan(im.width(), im.height(), opt);
  REQUIRE(trace.octaves.size() == plan.octaves.size());
  const int S = plan.levels;
  size_t slots = 0;
  for (size_t k = 0; k < plan.octaves.size(); ++k) {
    const sift::OctaveTrace& t = trace.octaves[k];
    INFO("octave " << t.octave << " " << plan.octaves[k].w << "x" << plan.octaves[k].h);
    REQUIRE(int(t.gauss.size()) == S + 3);
    // Blur (and the up/downsampling before it): same taps, same summation order.
    const ImageF base =
        k == 0 ? sift::first_level(im, plan) : sift::downsample2(trace.octaves[k - 1].gauss[S]);
    const std::vector<ImageF> cpu = sift::octave_levels(base, plan);
    float blur_err = 0;
    for (int p = 0; p < S + 3; ++p)
      for (size_t i = 0; i < cpu[p].size(); ++i)
        blur_err = std::max(blur_err, std::abs(cpu[p].data()[i] - t.gauss[p].data()[i]));
    CHECK(blur_err <= 1e-6f);
    // DoG extrema: exact comparisons of the same floats, so the same set.
    std::vector<sift::Candidate> got = t.candidates;
    std::sort(got.begin(), got.end(),
              [](const auto& a, const auto& b) { return std::tie(a.s, a.y, a.x) < std::tie(b.s, b.y, b.x); });
    REQUIRE(got == sift::find_extrema(t.gauss, plan.extrema_threshold));
    // Refinement: float on the GPU, double on the CPU; a rare candidate on a threshold may flip.
    size_t flips = 0, valid = 0, ori_flips = 0;
    int desc_max = 0;
    double desc_sum = 0;
    size_t desc_n = 0;
    for (size_t i = 0; i < t.candidates.size(); ++i) {
      const sift::Refined r = sift::refine(t.gauss, t.candidates[i], plan, opt), g = t.refined[i];
      if (r.valid != g.valid) {
        ++flips;
        continue;
      }
      if (!g.valid) continue;
      ++valid;
      REQUIRE(g.ix == r.ix);
      REQUIRE(g.iy == r.iy);
      REQUIRE(g.level == r.level);
      REQUIRE(g.x == Approx(r.x).margin(2e-3));
      REQUIRE(g.y == Approx(r.y).margin(2e-3));
      REQUIRE(g.s == Approx(r.s).margin(2e-3));
      REQUIRE(g.sigma == Approx(r.sigma).epsilon(1e-3));
      // Orientations from the GPU's keypoint.
      std::vector<float> ga;
      for (float a : t.orientations[i])
        if (a >= 0) ga.push_back(a);
      const std::vector<float> ca =
          opt.upright ? std::vector<float>{0.f} : sift::orientations(t.gauss, g, opt.max_num_orientations);
      if (opt.upright) ga = {0.f};
      // Two peaks of almost equal height may come in either order, or a third may take the place of one.
      bool same = ga.size() == ca.size();
      for (size_t j = 0; j < ga.size() && same; ++j)
        same = std::any_of(ca.begin(), ca.end(), [&](float a) { return angle_diff(a, ga[j]) < 2e-3; });
      if (!same) {
        ++ori_flips;
        continue;
      }
      for (size_t j = 0; j < ga.size(); ++j) {
        // Descriptor from the GPU's keypoint and angle.
        const auto cd = sift::finish_descriptor(sift::raw_descriptor(t.gauss, g, ga[j]), opt.normalization);
        const uint8_t* gd = &t.descriptors[(i * t.max_ori + j) * 128];
        for (int b = 0; b < 128; ++b) {
          const int d = std::abs(int(cd[b]) - int(gd[b]));
          desc_max = std::max(desc_max, d);
          desc_sum += d;
        }
        ++desc_n;
        ++slots;
      }
    }
    CHECK(flips <= std::max<size_t>(1, t.candidates.size() / 100));
    CHECK(ori_flips <= std::max<size_t>(1, valid / 50));
    CHECK(desc_max <= 2);
    if (desc_n) CHECK(desc_sum / (desc_n * 128.0) < 0.05);
  }
  // The features are the refined, oriented slots (no cap reached here).
  CHECK(fs.size() >= slots);
  CHECK(fs.descriptors.size() == fs.size() * 128);
  return trace.octaves.empty() ? 0 : trace.octaves[0].candidates.size();
}

}  // namespace

TEST_CASE("sift options are checked, naming the field", "[sift]") {
  auto bad = [](auto edit) {
    SiftOptions o;
    edit(o);
    return o;
  };
  CHECK_NOTHROW(SiftOptions{}.check());
  CHECK_THROWS_WITH(bad([](SiftOptions& o) { o.first_octave = -2; }).check(),
                    Catch::Contains("first_octave"));
  CHECK_THROWS_WITH(bad([](SiftOptions& o) { o.octave_resolution = 0; }).check(),
                    Catch::Contains("octave_resolution"));
  CHECK_THROWS_WITH(bad([](SiftOptions& o) { o.peak_threshold = 0; }).check(),
                    Catch::Contains("peak_threshold"));
  CHECK_THROWS_WITH(bad([](SiftOptions& o) { o.max_num_orientations = 5; }).check(),
                    Catch::Contains("max_num_orientations"));
  CHECK_THROWS_WITH(bad([](SiftOptions& o) { o.max_num_features = 0; }).check(),
                    Catch::Contains("max_num_features"));
  CHECK_THROWS_AS(SiftExtractor(gpu::default_context(), bad([](SiftOptions& o) { o.max_image_size = 1; })),
                  Error);
  SiftExtractor ex(gpu::default_context());
  CHECK_THROWS_AS(ex.extract(ImageF(8, 8, 3)), Error);
}

TEST_CASE("sift scale-space plan follows VLFeat's incremental sigmas", "[sift]") {
  const sift::Plan p = sift::make_plan(640, 480, SiftOptions{});
  REQUIRE(p.octaves.size() == 4);
  CHECK(p.octaves[0].w == 1280);
  CHECK(p.octaves[3].h == 120);
  CHECK(p.sigma0 == Approx(1.6 * std::pow(2.0, 1.0 / 3)));
  REQUIRE(p.taps.size() == 6);
  // Blurring level s-1 by taps[1 + s] gives sigma0 2^(s/3): the variances add up.
  for (int s = 0; s <= 4; ++s) {
    const auto& t = p.taps[1 + s];
    double var = 0, sum = t[0];
    for (size_t j = 1; j < t.size(); ++j) var += 2 * t[j] * double(j * j), sum += 2 * t[j];
    CHECK(sum == Approx(1).epsilon(1e-6));
    const double want =
        std::pow(p.sigma0 * std::pow(2.0, s / 3.0), 2) - std::pow(p.sigma0 * std::pow(2.0, (s - 1) / 3.0), 2);
    CHECK(var == Approx(want).epsilon(0.02));
  }
  CHECK(sift::make_plan(7, 5, SiftOptions{}).octaves.size() == 2);  // 14x10, 7x5; 3x2 is too small
  CHECK(sift::make_plan(1, 1, SiftOptions{}).octaves.empty());
}

TEST_CASE("sift GPU stages match the CPU reference on awkward sizes", "[sift][gpu]") {
  for (auto [w, h] : {std::pair{1, 1}, std::pair{7, 5}, std::pair{37, 129}, std::pair{257, 191}}) {
    INFO(w << "x" << h);
    check_stages(test_image(w, h, 0.03), SiftOptions{});
  }
  // Dense texture: more extrema than the first guess of room (256x256 / 128 = 512), so the octave reruns.
  CHECK(check_stages(test::block_noise(128, 128, 3, 5), SiftOptions{}) > 512);
  SiftOptions o;
  o.first_octave = 0;
  o.octave_resolution = 2;
  o.max_num_orientations = 4;
  o.normalization = SiftOptions::Normalization::l2;
  check_stages(test_image(131, 77, 0.03), o);
  o.upright = true;
  check_stages(test_image(131, 77, 0.03), o);
  CHECK(gpu::default_context().validation_errors() == 0);
}

TEST_CASE("sift on the GPU equals the CPU pipeline and reruns bit-identically", "[sift][gpu]") {
  const ImageF im = test_image(160, 120, 0.0);
  SiftExtractor ex(gpu::default_context());
  const FeatureSet a = ex.extract(im), b = ex.extract(im);
  REQUIRE(a.size() > 30);
  REQUIRE(a.size() == b.size());
  CHECK(std::memcmp(a.keypoints.data(), b.keypoints.data(), a.size() * sizeof(Keypoint)) == 0);
  CHECK(a.descriptors == b.descriptors);
  const FeatureSet c = sift::extract_cpu(im, ex.options());
  CHECK(std::abs(double(c.size()) - double(a.size())) <= 0.02 * a.size() + 1);
  size_t same = 0;
  for (size_t i = 0; i < a.size(); ++i)
    for (size_t j = 0; j < c.size(); ++j) {
      const Keypoint &p = a.keypoints[i], &q = c.keypoints[j];
      if (std::abs(p.x - q.x) > 1e-2 || std::abs(p.y - q.y) > 1e-2 ||
          angle_diff(p.orientation, q.orientation) > 1e-2)
        continue;
      int l1 = 0;
      for (int k = 0; k < 128; ++k) l1 += std::abs(int(a.descriptor(i)[k]) - int(c.descriptor(j)[k]));
      if (l1 <= 64) ++same;
      break;
    }
  CHECK(same >= 0.97 * a.size());
  for (const Keypoint& k : a.keypoints) {
    REQUIRE(k.x > 0);
    REQUIRE(k.x < im.width());
    REQUIRE(k.y > 0);
    REQUIRE(k.y < im.height());
    REQUIRE(k.orientation >= 0);
    REQUIRE(k.orientation < kTwoPi);
  }
}

TEST_CASE("sift caps features by scale and downscales large images", "[sift][gpu]") {
  const ImageF im = test_image(200, 150, 0.0);
  SiftOptions o;
  SiftExtractor all(gpu::default_context(), o);
  const FeatureSet a = all.extract(im);
  o.max_num_features = 40;
  SiftExtractor capped(gpu::default_context(), o);
  const FeatureSet c = capped.extract(im);
  REQUIRE(a.size() > 40);
  REQUIRE(c.size() == 40);
  // The 40 largest scales of the full set, in the same (key) order.
  std::vector<float> scales;
  for (const Keypoint& k : a.keypoints) scales.push_back(k.scale);
  std::sort(scales.rbegin(), scales.rend());
  size_t next = 0;
  for (size_t i = 0; i < c.size(); ++i) {
    CHECK(c.keypoints[i].scale >= scales[39]);
    while (next < a.size() && std::memcmp(&a.keypoints[next], &c.keypoints[i], sizeof(Keypoint))) ++next;
    REQUIRE(next < a.size());
    CHECK(std::equal(c.descriptor(i), c.descriptor(i) + 128, a.descriptor(next)));
  }
  // max_image_size: the same as extracting from the half-size image, in original pixels.
  const ImageF big = test::render_blobs(test::random_blobs(100, 75, 40, 3), 400, 300, 4.0);
  o = SiftOptions{};
  o.max_image_size = 200;
  SiftExtractor lim(gpu::default_context(), o);
  const FeatureSet fb = lim.extract(big);
  std::array<double, 2> scale;
  const ImageF half = sift::limit_size(big, 200, scale);
  REQUIRE(half.width() == 200);
  REQUIRE(half.height() == 150);
  const FeatureSet fh = lim.extract(half);
  REQUIRE(fb.size() == fh.size());
  REQUIRE(fb.size() > 10);
  for (size_t i = 0; i < fb.size(); ++i) {
    CHECK(fb.keypoints[i].x == Approx(2 * fh.keypoints[i].x));
    CHECK(fb.keypoints[i].scale == Approx(2 * fh.keypoints[i].scale));
  }
}

namespace {

// Fraction of `a`'s keypoints (mapped by f) with a keypoint of `b` at the same
// place (within tol pixels), scale (20%) and orientation (0.2 rad); and the
// fraction of those whose descriptor's nearest neighbour in b is that keypoint.
template <class F>
std::pair<double, double> repeatability(const FeatureSet& a, const FeatureSet& b, F map, double tol) {
  size_t rep = 0, nn = 0;
  for (size_t i = 0; i < a.size(); ++i) {
    const Keypoint m = map(a.keypoints[i]);
    long hit = -1;
    for (size_t j = 0; j < b.size() && hit < 0; ++j) {
      const Keypoint& q = b.keypoints[j];
      if (std::hypot(q.x - m.x, q.y - m.y) <= tol && std::abs(std::log(q.scale / m.scale)) < std::log(1.2) &&
          angle_diff(q.orientation, m.orientation) < 0.2)
        hit = long(j);
    }
    if (hit < 0) continue;
    ++rep;
    long best = -1, best_d = 0;
    for (size_t j = 0; j < b.size(); ++j) {
      long d = 0;
      for (int k = 0; k < 128; ++k) {
        const long e = long(a.descriptor(i)[k]) - long(b.descriptor(j)[k]);
        d += e * e;
      }
      if (best < 0 || d < best_d) best = long(j), best_d = d;
    }
    // Keypoints at one place with another orientation share the descriptor's neighbourhood.
    const Keypoint& q = b.keypoints[best];
    if (std::hypot(q.x - m.x, q.y - m.y) <= tol) ++nn;
  }
  return {double(rep) / std::max<size_t>(1, a.size()), double(nn) / std::max<size_t>(1, rep)};
}

}  // namespace

TEST_CASE("sift keypoints survive a 90-degree rotation and a 2x scale", "[sift][gpu]") {
  const int w = 192, h = 144;
  const auto blobs = test::random_blobs(w, h, 110, 11);
  SiftOptions o;
  o.num_octaves = 5;
  SiftExtractor ex(gpu::default_context(), o);
  const ImageF im = test::render_blobs(blobs, w, h, 1.0);
  const FeatureSet a = ex.extract(im);
  REQUIRE(a.size() > 50);
  // Rotation: (x, y) -> (h - y, x) in COLMAP's continuous pixels; angles turn by pi / 2.
  const FeatureSet r = ex.extract(test::rotate90(im));
  const auto [rep_r, nn_r] = repeatability(
      a, r,
      [&](Keypoint k) {
        return Keypoint{float(h) - k.y, k.x, k.scale, float(std::fmod(k.orientation + kTwoPi / 4, kTwoPi))};
      },
      1.0);
  INFO("rotation: repeatability " << rep_r << ", descriptor nearest neighbour " << nn_r);
  CHECK(rep_r > 0.6);
  CHECK(nn_r > 0.8);
  // Scale: the pattern drawn at twice the size.
  const FeatureSet s = ex.extract(test::render_blobs(blobs, 2 * w, 2 * h, 2.0));
  const auto [rep_s, nn_s] = repeatability(
      a, s,
      [](Keypoint k) {
        return Keypoint{2 * k.x, 2 * k.y, 2 * k.scale, k.orientation};
      },
      2.0);
  INFO("scale: repeatability " << rep_s << ", descriptor nearest neighbour " << nn_s);
  CHECK(rep_s > 0.6);
  CHECK(nn_s > 0.8);
}
