#include "sfm/pipeline.h"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>

#include "core/error.h"
#include "core/fs.h"
#include "core/log.h"
#include "core/progress.h"
#include "core/timer.h"
#include "gpu/context.h"
#include "io/image_io.h"
#include "io/points_io.h"
#include "sfm/database.h"
#include "sfm/model_io.h"
#include "sfm/preview.h"

namespace px::sfm {

namespace fs = std::filesystem;

void PairOptions::check() const {
  check_option(overlap >= 1, "--overlap", "must be >= 1");
  check_option(mode != PairMode::list || !list.empty(), "--pairs", "is required by --matcher pairs");
  if (mode == PairMode::retrieval || loop_detection) {
    RetrievalOptions r = retrieval;
    r.neighbours = std::max(r.neighbours, 1);
    r.check();
  }
  check_option(retrieval.neighbours >= 0, "--neighbours", "must be >= 1");
}

void PipelineOptions::check() const {
  check_option(!out.empty(), "--out", "is required");
  input.check();
  sift.check();
  matching.check();
  pairs.check();
  two_view.check();
  mapper.check();
  global.check();
}

namespace {

// The images of the scan in the database (added when new; their ids kept when
// resuming), returned in scan order.
std::vector<Image> sync_images(Database& db, const ImageSet& set) {
  std::map<std::string, Image> known;
  for (Image& im : db.read_images()) known[im.name] = im;
  std::vector<Camera> cams = db.read_cameras();
  std::vector<uint32_t> cam_ids;  // ImageSet camera index -> database id
  Database::Transaction tx(db);
  for (const Camera& c : set.cameras) {
    // A resumed run finds its cameras by the images that use them.
    uint32_t id = 0;
    for (size_t i = 0; i < set.images.size() && !id; ++i)
      if (set.images[i].camera == int(cam_ids.size()) && known.count(set.images[i].name))
        id = known.at(set.images[i].name).camera_id;
    if (!id) {
      Camera fresh = c;
      fresh.id = 0;
      id = db.write_camera(fresh);
    }
    cam_ids.push_back(id);
  }
  std::vector<Image> out;
  for (const ImageEntry& e : set.images) {
    auto it = known.find(e.name);
    if (it != known.end()) {
      out.push_back(it->second);
      continue;
    }
    Image im;
    im.name = e.name;
    im.camera_id = cam_ids[size_t(e.camera)];
    im.id = db.write_image(im);
    out.push_back(im);
  }
  tx.commit();
  return out;
}

// COLMAP's masks: keypoints where the mask is 0 are dropped.
void apply_mask(FeatureSet& f, const ImageU8& mask) {
  FeatureSet kept;
  for (size_t i = 0; i < f.size(); ++i) {
    int x = std::clamp(int(f.keypoints[i].x), 0, mask.width() - 1);
    int y = std::clamp(int(f.keypoints[i].y), 0, mask.height() - 1);
    if (!mask.at(x, y)) continue;
    kept.keypoints.push_back(f.keypoints[i]);
    kept.descriptors.insert(kept.descriptors.end(), f.descriptor(i), f.descriptor(i) + 128);
  }
  f = std::move(kept);
}

fs::path db_path(const PipelineOptions& opt) { return fs::path(opt.out) / "database.db"; }

// The database a later stage reads: it must exist (features, or COLMAP's feature_extractor, wrote it).
Database open_database(const PipelineOptions& opt) {
  const fs::path p = db_path(opt);
  if (!fs::exists(p))
    fail(p.string(), "missing: run `parallax sfm features` (or COLMAP's feature_extractor) first");
  return Database::open(p.string(), true);
}

// The database's images sorted by name: the scan order, which the pair lists index.
std::vector<Image> images_by_name(const Database& db) {
  std::vector<Image> images = db.read_images();
  std::sort(images.begin(), images.end(), [](const Image& a, const Image& b) { return a.name < b.name; });
  return images;
}

// One RANSAC seed per pair from the run's seed and the pair id, so a pair's geometry does not
// depend on which other pairs were matched in the same run or batch.
uint32_t pair_seed(uint32_t seed, uint32_t id1, uint32_t id2) {
  uint64_t z = (uint64_t(seed) << 32) ^ pair_id(id1, id2);
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;  // splitmix64's finaliser
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
  return uint32_t(z ^ (z >> 31));
}

}  // namespace

void extract_features(const PipelineOptions& opt, PipelineReport& rep) {
  opt.check();
  check_option(!opt.images.empty(), "--images", "is required");
  check_out_outside_images(opt.images, opt.out);
  // The input is checked before anything is written.
  ImageSet set = scan_images(opt.images, opt.input);
  fs::create_directories(opt.out);
  if (!fs::exists(db_path(opt))) Database::create(db_path(opt).string()).close();
  Database db = Database::open(db_path(opt).string(), true);
  std::vector<Image> images = sync_images(db, set);
  std::map<uint32_t, const ImageEntry*> entry;
  for (size_t i = 0; i < images.size(); ++i) entry[images[i].id] = &set.images[i];

  // One committed image at a time, so an interrupted run resumes.
  Timer t;
  SiftExtractor sift(gpu::default_context(), opt.sift);
  Progress bar("features", images.size(), "img");
  rep.features = 0;
  for (size_t i = 0; i < images.size(); ++i) {
    const Image& im = images[i];
    std::vector<Keypoint> kps = db.read_keypoints(im.id);
    if (kps.empty()) {
      const ImageEntry& e = *entry.at(im.id);
      FeatureSet f = sift.extract(io::read_image_u8(e.path));
      if (!e.mask_path.empty()) apply_mask(f, io::read_image_u8(e.mask_path, 1));
      Database::Transaction tx(db);
      db.write_keypoints(im.id, f.keypoints);
      db.write_descriptors(im.id, f.descriptors);
      tx.commit();
      kps = std::move(f.keypoints);
    }
    rep.features += kps.size();
    bar.update(i + 1);
  }
  bar.finish();
  db.close();
  rep.images = int(images.size());
  rep.cameras = int(set.cameras.size());
  rep.features_s = t.seconds();
}

void match_features(const PipelineOptions& opt, PipelineReport& rep) {
  opt.check();
  Database db = open_database(opt);
  const std::vector<Image> images = images_by_name(db);
  std::map<uint32_t, Camera> cameras;
  for (const Camera& c : db.read_cameras()) cameras[c.id] = c;
  if (opt.force) {
    Database::Transaction tx(db);
    db.clear_matches();
    tx.commit();
  }
  std::vector<std::string> names;
  for (const Image& im : images) names.push_back(im.name);
  const uint32_t n = uint32_t(images.size());
  constexpr size_t kBatch = 16;  // pairs per transaction
  std::vector<ImagePair> pairs;
  const PairOptions& po = opt.pairs;
  if (po.mode == PairMode::exhaustive) pairs = exhaustive_pairs(n);
  if (po.mode == PairMode::sequential) pairs = sequential_pairs(n, po.overlap);
  if (po.mode == PairMode::list) pairs = read_pair_list(po.list, names);
  if (po.mode == PairMode::retrieval || po.loop_detection) {
    RetrievalOptions ro = po.retrieval;
    if (ro.neighbours == 0) ro.neighbours = po.mode == PairMode::retrieval ? 20 : 5;
    ro.seed = opt.seed;
    Timer tr;
    std::vector<ImagePair> similar = retrieval_pairs(
        n, [&](uint32_t i) { return db.read_descriptors(images[i].id); }, ro);
    log::info("sfm: retrieval: %zu pairs from %u images in %.1f s", similar.size(), n, tr.seconds());
    std::set<ImagePair> all(pairs.begin(), pairs.end());
    for (ImagePair p : similar)
      if (all.insert(p).second) pairs.push_back(p);
  }
  rep.images = int(images.size());
  rep.cameras = int(cameras.size());
  rep.pairs = int(pairs.size());

  // Matching, then two-view geometry, in batches of pairs (each batch one transaction, so an
  // interrupted run resumes at the last batch).
  Timer t;
  std::set<std::pair<uint32_t, uint32_t>> verified;
  for (auto p : db.geometry_pairs()) verified.insert(p);
  std::vector<ImagePair> todo;
  for (ImagePair p : pairs)
    if (!verified.count(std::minmax(images[p.first].id, images[p.second].id))) todo.push_back(p);
  std::vector<FeatureSet> features(n);
  std::vector<std::vector<Vec2>> points(n);
  std::vector<char> loaded(n, 0);
  auto load = [&](uint32_t i) {
    if (loaded[i]) return;
    features[i].keypoints = db.read_keypoints(images[i].id);
    features[i].descriptors = db.read_descriptors(images[i].id);
    for (const Keypoint& kp : features[i].keypoints) points[i].push_back({kp.x, kp.y});
    loaded[i] = 1;
  };
  // An image's features are freed after the last batch that needs them, so memory follows the
  // images in use (exhaustive pairs come block by block), not the whole set.
  std::vector<size_t> last_batch(n, 0);
  for (size_t k = 0; k < todo.size(); ++k)
    last_batch[todo[k].first] = last_batch[todo[k].second] = k / kBatch;
  Matcher matcher(gpu::default_context(), opt.matching);
  Progress bar("matching", pairs.size(), "pairs", pairs.size() - todo.size());
  double geometry_s = 0;
  for (size_t b = 0; b < todo.size(); b += kBatch) {
    std::span<const ImagePair> batch(todo.data() + b, std::min(kBatch, todo.size() - b));
    for (ImagePair p : batch) load(p.first), load(p.second);
    std::vector<std::vector<Match>> m = matcher.match_pairs(features, batch);
    Timer tg;
    Database::Transaction tx(db);
    for (size_t k = 0; k < batch.size(); ++k) {
      const Image& a = images[batch[k].first];
      const Image& c = images[batch[k].second];
      db.write_matches(a.id, c.id, m[k]);
      TwoViewOptions tv = opt.two_view;
      tv.ransac.seed = pair_seed(opt.seed, a.id, c.id);
      db.write_two_view_geometry(
          a.id, c.id,
          estimate_two_view(cameras.at(a.camera_id), points[batch[k].first], cameras.at(c.camera_id),
                            points[batch[k].second], m[k], tv));
    }
    tx.commit();
    for (ImagePair p : batch)
      for (uint32_t i : {p.first, p.second})
        if (last_batch[i] == b / kBatch) features[i] = {}, points[i] = {}, loaded[i] = 0;
    geometry_s += tg.seconds();
    bar.update(pairs.size() - todo.size() + b + batch.size());
  }
  bar.finish();
  db.close();
  rep.geometry_s = geometry_s;
  rep.matching_s = t.seconds() - geometry_s;
}

void map_model(const PipelineOptions& opt, PipelineReport& rep) {
  opt.check();
  check_option(!opt.images.empty(), "--images",
               "is required (the points' colours and transforms.json's paths)");
  check_out_outside_images(opt.images, opt.out);
  Database db = open_database(opt);
  Reconstruction rec;
  for (const Camera& c : db.read_cameras()) rec.cameras[c.id] = c;
  rep.features = 0;
  for (Image im : db.read_images()) {
    for (const Keypoint& kp : db.read_keypoints(im.id)) im.points2D.push_back({kp.x, kp.y});
    rep.features += im.points2D.size();
    rec.images[im.id] = std::move(im);
  }
  rep.images = int(rec.images.size());
  rep.cameras = int(rec.cameras.size());
  std::vector<VerifiedPair> verified;
  rep.matches = rep.inlier_matches = 0;
  rep.verified_pairs = 0;
  for (auto [i1, i2] : db.geometry_pairs()) {
    std::optional<TwoViewGeometry> g = db.read_two_view_geometry(i1, i2);
    rep.matches += db.read_matches(i1, i2).size();
    if (!g || g->inlier_matches.empty()) continue;
    rep.inlier_matches += g->inlier_matches.size();
    ++rep.verified_pairs;
    verified.push_back({i1, i2, g->inlier_matches});
  }
  rep.pairs = int(db.match_pairs().size());
  db.close();
  {
    Timer t;
    MapperOptions mo = opt.mapper;
    mo.seed = opt.seed;
    if (opt.deterministic) mo.ba.threads = 1;
    Progress bar("mapping", rec.images.size(), "img");
    auto tick = [&](int n, int) { bar.update(uint64_t(n)); };
    rep.mapper_kind = opt.mapper_kind;
    std::vector<Model> models;
    if (opt.mapper_kind == MapperKind::global) {
      // One model: the largest set the view graph connects.
      Model m{rec, {}};
      m.report = map_global(m.rec, verified, mo, opt.global, tick);
      if (m.report.registered > 0) models.push_back(std::move(m));
    } else {
      models = map_models(rec, verified, mo, tick);
    }
    int registered = 0;
    for (const Model& m : models) registered += m.report.registered;
    bar.finish(strf("%d / %zu registered in %zu model(s)", registered, rec.images.size(), models.size()));
    rep.mapping_s = t.seconds();
    if (models.empty())
      fail(db_path(opt).string(),
           opt.mapper_kind == MapperKind::global
               ? "no image pairs with enough verified matches for global mapping"
               : "no initial image pair: too few verified matches with a wide enough baseline");
    rep.models.clear();
    for (const Model& m : models) rep.models.push_back(m.report);
    rep.mapper = models[0].report;
    // Model N is OUT/sparse/N (a rerun's stale higher numbers go); the rest of the outputs show model 0.
    std::error_code ec;
    for (size_t k = models.size(); fs::exists(fs::path(opt.out) / "sparse" / std::to_string(k), ec); ++k)
      fs::remove_all(fs::path(opt.out) / "sparse" / std::to_string(k), ec);
    for (size_t k = 0; k < models.size(); ++k) {
      color_points(models[k].rec, opt.images);
      const fs::path sparse = fs::path(opt.out) / "sparse" / std::to_string(k);
      write_model_binary(sparse.string(), models[k].rec);
      write_model_text(sparse.string(), models[k].rec);
    }
    std::set<std::string> in_a_model;
    for (const Model& m : models)
      for (auto& [id, im] : m.rec.images)
        if (im.registered) in_a_model.insert(im.name);
    rep.unregistered.clear();
    for (auto& [id, im] : rec.images)
      if (!in_a_model.count(im.name)) rep.unregistered.push_back(im.name);
    rec = std::move(models[0].rec);
  }
  if (!rep.unregistered.empty())
    log::warn("sfm: %zu images not registered (report.json lists them)", rep.unregistered.size());
  if (rep.models.size() > 1)
    log::warn(
        "sfm: the images form %zu models (OUT/sparse/0 .. %zu); transforms.json and the previews show "
        "model 0",
        rep.models.size(), rep.models.size() - 1);
  write_transforms_json((fs::path(opt.out) / "transforms.json").string(), rec, opt.images);
  io::PointCloud pc;
  for (auto& [id, p] : rec.points) {
    pc.positions.push_back(p.xyz);
    pc.colors.push_back(Eigen::Vector3f(p.rgb[0], p.rgb[1], p.rgb[2]) / 255.f);
  }
  io::write_points((fs::path(opt.out) / "sparse.ply").string(), pc);
  write_preview((fs::path(opt.out) / "sparse.png").string(), rec);
  const std::string report = report_json(rep);
  write_atomic(fs::path(opt.out) / "report.json", [&](const fs::path& tmp) {
    std::ofstream f(tmp);
    f << report << "\n";
    close_checked(f, (fs::path(opt.out) / "report.json").string());
  });
  // OUT/images beside OUT/sparse/0 is the COLMAP dataset layout `splat train --data OUT` reads.
  const fs::path link = fs::path(opt.out) / "images";
  std::error_code ec;
  if (!fs::exists(fs::symlink_status(link)) && fs::absolute(opt.images) != fs::absolute(link))
    fs::create_directory_symlink(fs::absolute(opt.images), link, ec);
}

PipelineReport run_pipeline(const PipelineOptions& opt) {
  PipelineReport rep;
  extract_features(opt, rep);
  match_features(opt, rep);
  map_model(opt, rep);
  return rep;
}

std::string report_json(const PipelineReport& r) {
  nlohmann::json models = nlohmann::json::array();
  for (const MapperReport& m : r.models)
    models.push_back({{"registered", m.registered},
                      {"points", m.points},
                      {"mean_reprojection_error_px", m.mean_reproj_error},
                      {"mean_track_length", m.mean_track_length}});
  nlohmann::json j = {{"images", r.images},
                      {"cameras", r.cameras},
                      {"mapper", r.mapper_kind == MapperKind::global ? "global" : "incremental"},
                      {"registered", r.mapper.registered},
                      {"unregistered", r.unregistered},
                      {"models", models},
                      {"points", r.mapper.points},
                      {"features", r.features},
                      {"pairs", r.pairs},
                      {"verified_pairs", r.verified_pairs},
                      {"matches", r.matches},
                      {"inlier_matches", r.inlier_matches},
                      {"mean_reprojection_error_px", r.mapper.mean_reproj_error},
                      {"mean_track_length", r.mapper.mean_track_length},
                      {"global_bundle_adjustments", r.mapper.global_bas},
                      {"seconds",
                       {{"features", r.features_s},
                        {"matching", r.matching_s},
                        {"geometry", r.geometry_s},
                        {"mapping", r.mapping_s},
                        {"total", r.features_s + r.matching_s + r.geometry_s + r.mapping_s}}}};
  return j.dump(2);
}

}  // namespace px::sfm
