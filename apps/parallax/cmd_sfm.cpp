// `parallax sfm run|features|match|map|undistort|eval`: photos or a video to posed cameras (engine/sfm).
#include <nlohmann/json.hpp>

#include <cstdio>
#include <cstdlib>
#include <filesystem>

#include "commands.h"
#include "core/error.h"
#include "core/log.h"
#include "sfm/evaluate.h"
#include "sfm/model_io.h"
#include "sfm/pipeline.h"
#include "sfm/undistort.h"
#include "sfm/video.h"

namespace px::cli {
namespace fs = std::filesystem;
using nlohmann::json;

namespace {

// The arguments of every `sfm` stage command; each command declares the option groups of the
// stages it runs, so one idea has one flag everywhere.
struct SfmArgs {
  sfm::PipelineOptions p;
  std::string video, camera_model = "SIMPLE_RADIAL", matcher = "exhaustive";
  double fps = 2;
  bool json = false;
  CLI::Option* fps_opt = nullptr;
  CLI::Option* matcher_opt = nullptr;
};

void add_images_option(CLI::App& c, SfmArgs& a, const char* help) {
  c.add_option("--images", a.p.images, help);
}

// features: the input and SIFT.
void add_feature_options(CLI::App& c, SfmArgs& a) {
  c.add_option("--video", a.video, "A video instead of --images: frames at --fps go to OUT/frames");
  a.fps_opt = c.add_option("--fps", a.fps, "With --video: frames kept per second (default 2)");
  c.add_option("--masks", a.p.input.mask_dir, "Folder of masks MASKS/<image name>.png (0 = ignore)");
  c.add_flag("--single-camera", a.p.input.single_camera, "One camera for every image");
  c.add_option("--camera-model", a.camera_model, "SIMPLE_PINHOLE|PINHOLE|SIMPLE_RADIAL|RADIAL|OPENCV");
  c.add_option("--camera-params", a.p.input.camera_params,
               "Known intrinsics in the model's COLMAP order, e.g. f,cx,cy,k");
  c.add_option("--max-features", a.p.sift.max_num_features, "SIFT features kept per image (default 8192)");
  c.add_option("--max-image-size", a.p.sift.max_image_size, "Longer side SIFT sees, pixels (default 3200)");
  c.add_flag("--upright", a.p.sift.upright, "No orientation: for upright photo sets");
}

// match: the pairs and what happens to pairs already in the database.
void add_match_options(CLI::App& c, SfmArgs& a, const char* matcher_help) {
  a.matcher_opt = c.add_option("--matcher", a.matcher, matcher_help)
                      ->check(CLI::IsMember({"exhaustive", "sequential", "retrieval", "pairs"}));
  c.add_option("--overlap", a.p.pairs.overlap, "Sequential: match each image with the next N (default 10)");
  c.add_flag("--loop-detection", a.p.pairs.loop_detection,
             "Sequential: also match each image with its most similar images (loop closures)");
  c.add_option("--neighbours", a.p.pairs.retrieval.neighbours,
               "Retrieval and --loop-detection: similar images matched per image (default 20; 5 for loops)");
  c.add_option("--pairs", a.p.pairs.list, "With --matcher pairs: text file of 'NAME1 NAME2' per line");
  c.add_flag("--force", a.p.force,
             "Drop the database's matches and two-view geometries first (else verified pairs are skipped)");
}

void add_seed_option(CLI::App& c, SfmArgs& a) {
  c.add_option("--seed", a.p.seed, "Seed of every RANSAC and the mapper (default 1)");
}

void add_map_options(CLI::App& c, SfmArgs& a) {
  c.add_option_function<std::string>(
       "--mapper",
       [&a](const std::string& m) {
         a.p.mapper_kind = m == "global" ? sfm::MapperKind::global : sfm::MapperKind::incremental;
       },
       "incremental (default; COLMAP's) or global (rotation averaging and global positioning)")
      ->check(CLI::IsMember({"incremental", "global"}));
  c.add_flag("--deterministic", a.p.deterministic,
             "Single-threaded bundle adjustment: with the same --seed, bit-identical reruns");
  c.add_flag("--refine-principal-point", a.p.mapper.refine_principal_point,
             "Refine cx, cy in the final bundle adjustment (cameras with >= 5 images)");
}

void add_out_json(CLI::App& c, SfmArgs& a, const char* out_help) {
  c.add_option("--out", a.p.out, out_help)->required();
  c.add_flag("--json", a.json, "Print the report as JSON on stdout");
}

// The flags into options; with --video, its frames become the image folder. `cmd` names the command.
void prepare_features(SfmArgs& a, const std::string& cmd) {
  if (a.fps_opt->count() && a.video.empty()) throw Error("invalid option --fps: only with --video");
  if (a.video.empty() == a.p.images.empty())
    throw Error(cmd + ": give exactly one of --images DIR or --video FILE");
  a.p.input.model = sfm::parse_model(a.camera_model, "invalid option --camera-model");
  if (!a.video.empty()) {
    // Frames of a video are one camera.
    sfm::VideoOptions vo;
    vo.fps = a.fps;
    a.p.images = (fs::path(a.p.out) / "frames").string();
    sfm::extract_frames(a.video, a.p.images, vo);
    a.p.input.single_camera = true;
  }
}

void prepare_match(SfmArgs& a) {
  a.p.pairs.mode = a.matcher == "exhaustive"   ? sfm::PairMode::exhaustive
                   : a.matcher == "sequential" ? sfm::PairMode::sequential
                   : a.matcher == "retrieval"  ? sfm::PairMode::retrieval
                                               : sfm::PairMode::list;
  if (a.p.pairs.loop_detection && a.p.pairs.mode != sfm::PairMode::sequential)
    throw Error("invalid option --loop-detection: only with --matcher sequential");
}

void finish(const SfmArgs& a, const sfm::PipelineReport& r, const char* what) {
  if (a.json) std::printf("%s\n", sfm::report_json(r).c_str());
  log::info("%s -> %s", what, a.p.out.c_str());
}

void run(SfmArgs& a) {
  prepare_features(a, "sfm run");
  prepare_match(a);
  // A video's frames are matched in sequence unless told otherwise.
  if (!a.video.empty() && !a.matcher_opt->count()) a.p.pairs.mode = sfm::PairMode::sequential;
  sfm::PipelineReport r = sfm::run_pipeline(a.p);
  finish(a, r,
         strf("sfm: %d / %d images registered, %d points, %.2f px mean reprojection error",
              r.mapper.registered, r.images, r.mapper.points, r.mapper.mean_reproj_error)
             .c_str());
}

json report_of(const sfm::PipelineReport& r) { return json::parse(sfm::report_json(r)); }

json errors_json(const sfm::PoseErrors& e) {
  return {{"truth_images", e.truth},
          {"registered", e.registered},
          {"rotation_median_deg", e.rot_median_deg},
          {"rotation_max_deg", e.rot_max_deg},
          {"center_median", e.center_median},
          {"center_max", e.center_max},
          {"center_rms", e.center_rms},
          {"scene_extent", e.scene_extent}};
}

struct BenchArgs {
  std::string data = PX_SFM_DATA_DEFAULT, out = "bench-sfm";
  std::vector<std::string> scenes = {"fountain-P11", "Herz-Jesus-P8"};
  int max_image_size = 1600, max_features = 8192;
};

// A bench scene: a folder holding images/ and its truth, either Strecha's
// gt_dense_cameras/ or a transforms.json (NeRF datasets such as fox). A name
// that is not a folder is looked up under --data.
fs::path scene_dir(const BenchArgs& b, const std::string& scene) {
  fs::path dir = fs::is_directory(scene) ? fs::path(scene) : fs::path(b.data) / scene;
  if (!fs::is_directory(dir / "images")) throw Error(dir.string() + ": no images/ folder");
  return dir;
}

// Strecha's truth sits in gt_dense_cameras/; a NeRF dataset's is the folder's transforms*.json.
std::map<std::string, sfm::TruePose> scene_truth(const fs::path& dir) {
  const fs::path strecha = dir / "gt_dense_cameras";
  return sfm::read_truth((fs::is_directory(strecha) ? strecha : dir).string());
}

json model_json(const sfm::Reconstruction& m) {
  sfm::MapperReport s;
  sfm::summarize(m, s);
  return {{"registered", s.registered},
          {"points", s.points},
          {"mean_reprojection_error_px", s.mean_reproj_error},
          {"mean_track_length", s.mean_track_length}};
}

// Ours and COLMAP (when `colmap` is on PATH) on each scene, same image size
// and feature cap: stage times, model statistics and pose errors against the truth.
void run_bench(const BenchArgs& b) {
  json all = json::array();
  bool peer = std::system("command -v colmap > /dev/null 2>&1") == 0;
  if (!peer) log::info("bench sfm: colmap not found on PATH: measuring ours only");
  for (const std::string& scene_arg : b.scenes) {
    const fs::path dir = scene_dir(b, scene_arg);
    const std::string scene = dir.filename().string();
    const auto truth = scene_truth(dir);
    json row = {{"scene", scene}, {"images", truth.size()}, {"max_image_size", b.max_image_size}};

    sfm::PipelineOptions p;
    p.images = (dir / "images").string();
    p.out = (fs::path(b.out) / scene / "parallax").string();
    fs::remove_all(p.out);
    p.input.single_camera = true;
    p.sift.max_image_size = b.max_image_size;
    p.sift.max_num_features = b.max_features;
    sfm::PipelineReport r = sfm::run_pipeline(p);
    json ours = report_of(r);
    ours["errors"] = errors_json(sfm::compare_poses(sfm::read_model(p.out + "/sparse/0"), truth));
    row["parallax"] = ours;

    if (peer) {
      std::string out = (fs::path(b.out) / scene / "colmap").string();
      fs::remove_all(out);
      std::string cmd = strf("%s/colmap_sfm.sh '%s' '%s' %d %d 1", PX_BENCH_DIR, p.images.c_str(),
                             out.c_str(), b.max_image_size, b.max_features);
      FILE* f = popen(cmd.c_str(), "r");
      if (!f) throw Error("bench sfm: cannot run " + cmd);
      json peer_j = {{"seconds", json::object()}};
      char stage[64];
      double sec = 0, total = 0;
      while (std::fscanf(f, "%63s %lf", stage, &sec) == 2) {
        peer_j["seconds"][stage] = sec;
        total += sec;
      }
      int rc = pclose(f);
      peer_j["seconds"]["total"] = total;
      if (rc == 0) {
        // COLMAP may split the scene into several models; the first is its largest.
        sfm::Reconstruction m = sfm::read_model(out + "/sparse/0");
        peer_j.update(model_json(m));
        peer_j["errors"] = errors_json(sfm::compare_poses(m, truth));
      } else {
        peer_j["failed"] = true;
      }
      row["colmap"] = peer_j;
    }
    all.push_back(row);
    auto line = [&](const char* who, const json& j) {
      if (!j.contains("errors")) return std::printf("%-14s %-8s failed\n", scene.c_str(), who), void();
      const json& e = j["errors"];
      std::printf(
          "%-14s %-8s %2d/%-2d reg  %6d pts  %.2f px  track %.1f  rot med %.3f max %.3f deg  centre med %.4f "
          "max %.4f  %7.1f s\n",
          scene.c_str(), who, e["registered"].get<int>(), e["truth_images"].get<int>(),
          j["points"].get<int>(), j["mean_reprojection_error_px"].get<double>(),
          j["mean_track_length"].get<double>(), e["rotation_median_deg"].get<double>(),
          e["rotation_max_deg"].get<double>(), e["center_median"].get<double>(),
          e["center_max"].get<double>(), j["seconds"]["total"].get<double>());
    };
    line("parallax", row["parallax"]);
    if (row.contains("colmap")) line("colmap", row["colmap"]);
  }
  std::printf("%s\n", all.dump(2).c_str());
}

}  // namespace

void add_sfm(Families& f) {
  {
    auto b = std::make_shared<BenchArgs>();
    auto* c = f.bench.add_subcommand(
        "sfm", "SfM against the ground truth (Strecha, transforms.json scenes), and COLMAP's CPU pipeline");
    c->add_option("--data", b->data, "Folder of Strecha scenes (default: ../shared/data/sfm/strecha)");
    c->add_option("--out", b->out, "Scratch folder for both pipelines' outputs (default bench-sfm)");
    c->add_option("--scenes", b->scenes,
                  "Scene folders holding images/ and gt_dense_cameras/ or transforms.json; names are under "
                  "--data (default fountain-P11 Herz-Jesus-P8)");
    c->add_option("--max-image-size", b->max_image_size, "Longer image side for both (default 1600)");
    c->add_option("--max-features", b->max_features, "Feature cap for both (default 8192)");
    c->callback([b] { run_bench(*b); });
  }
  auto* sfm = f.app.add_subcommand("sfm", "Structure from motion: photos or a video to posed cameras");
  sfm->require_subcommand(1);
  const char* images_help = "Folder of photos (JPG/PNG, searched recursively)";
  {
    auto a = std::make_shared<SfmArgs>();
    auto* cmd = sfm->add_subcommand(
        "run", "Features, matching, two-view geometry, mapping and bundle adjustment (all the stages)");
    add_images_option(*cmd, *a, images_help);
    add_feature_options(*cmd, *a);
    add_match_options(
        *cmd, *a, "exhaustive (default for photos), sequential (default for --video), retrieval or pairs");
    add_seed_option(*cmd, *a);
    add_map_options(*cmd, *a);
    add_out_json(*cmd, *a, "Output folder: database.db, sparse/0, transforms.json, sparse.ply, sparse.png");
    cmd->callback([a] { run(*a); });
  }
  {
    auto a = std::make_shared<SfmArgs>();
    auto* cmd = sfm->add_subcommand("features", "SIFT features of new images into OUT/database.db");
    add_images_option(*cmd, *a, images_help);
    add_feature_options(*cmd, *a);
    add_out_json(*cmd, *a, "Output folder: database.db (created, or new images added)");
    cmd->callback([a] {
      prepare_features(*a, "sfm features");
      sfm::PipelineReport r;
      sfm::extract_features(a->p, r);
      finish(
          *a, r,
          strf("sfm features: %d images, %llu features", r.images, (unsigned long long)r.features).c_str());
    });
  }
  {
    auto a = std::make_shared<SfmArgs>();
    auto* cmd = sfm->add_subcommand("match", "Matching and two-view geometry of OUT/database.db's images");
    add_match_options(*cmd, *a, "exhaustive (default), sequential, retrieval or pairs");
    add_seed_option(*cmd, *a);
    add_out_json(*cmd, *a, "Folder holding database.db (ours or COLMAP's)");
    cmd->callback([a] {
      prepare_match(*a);
      sfm::PipelineReport r;
      sfm::match_features(a->p, r);
      finish(*a, r, strf("sfm match: %d pairs", r.pairs).c_str());
    });
  }
  {
    auto a = std::make_shared<SfmArgs>();
    auto* cmd =
        sfm->add_subcommand("map", "Mapping and bundle adjustment from OUT/database.db, then the outputs");
    add_images_option(*cmd, *a, "The photos the database names (colours, transforms.json, OUT/images)");
    add_seed_option(*cmd, *a);
    add_map_options(*cmd, *a);
    add_out_json(*cmd, *a, "Folder holding database.db (ours or COLMAP's); sparse/0 etc. are written there");
    cmd->callback([a] {
      sfm::PipelineReport r;
      sfm::map_model(a->p, r);
      finish(*a, r,
             strf("sfm map: %d / %d images registered, %d points, %.2f px mean reprojection error",
                  r.mapper.registered, r.images, r.mapper.points, r.mapper.mean_reproj_error)
                 .c_str());
    });
  }
  {
    auto o = std::make_shared<sfm::UndistortOptions>();
    auto as_json = std::make_shared<bool>(false);
    auto* cmd = sfm->add_subcommand("undistort",
                                    "A model's images and cameras as PINHOLE (COLMAP's image_undistorter)");
    cmd->add_option("--model", o->model, "COLMAP model folder (e.g. OUT/sparse/0)")->required();
    cmd->add_option("--images", o->images, "The folder its image names are relative to")->required();
    cmd->add_option("--out", o->out, "Output folder: images/ and sparse/")->required();
    cmd->add_flag("--json", *as_json, "Print {\"images\": N} on stdout");
    cmd->callback([o, as_json] {
      int n = sfm::undistort(*o);
      if (*as_json) std::printf("%s\n", json{{"images", n}}.dump().c_str());
      log::info("sfm undistort: %d images -> %s", n, o->out.c_str());
    });
  }
  {
    auto model = std::make_shared<std::string>(), truth = std::make_shared<std::string>();
    auto as_json = std::make_shared<bool>(false);
    auto* cmd =
        sfm->add_subcommand("eval", "Pose errors of a model against ground truth (Strecha, transforms.json)");
    cmd->add_option("--model", *model, "COLMAP model folder (e.g. OUT/sparse/0)")->required();
    cmd->add_option("--truth", *truth,
                    "Folder of NAME.camera files (Strecha's gt_dense_cameras), or a transforms.json "
                    "(or a folder of transforms_*.json, as `scene render` writes)")
        ->required();
    cmd->add_flag("--json", *as_json, "Print the errors as JSON on stdout");
    cmd->callback([model, truth, as_json] {
      sfm::PoseErrors e = sfm::compare_poses(sfm::read_model(*model), sfm::read_truth(*truth));
      if (*as_json) std::printf("%s\n", errors_json(e).dump(2).c_str());
      else
        std::printf(
            "%d / %d registered; rotation median %.3f max %.3f deg; centre median %.4f max %.4f "
            "(scene extent %.2f)\n",
            e.registered, e.truth, e.rot_median_deg, e.rot_max_deg, e.center_median, e.center_max,
            e.scene_extent);
    });
  }
}

}  // namespace px::cli
