// `parallax sfm run|eval`: photos or a video to posed cameras (engine/sfm).
#include <nlohmann/json.hpp>

#include <cstdio>
#include <filesystem>

#include "commands.h"
#include "core/error.h"
#include "core/log.h"
#include "sfm/evaluate.h"
#include "sfm/model_io.h"
#include "sfm/pipeline.h"
#include "sfm/video.h"

namespace px::cli {
namespace fs = std::filesystem;
using nlohmann::json;

namespace {

struct RunArgs {
  sfm::PipelineOptions p;
  std::string video, camera_model = "SIMPLE_RADIAL", matcher = "exhaustive";
  double fps = 2;
  bool json = false;
};

json report_json(const sfm::PipelineReport& r) {
  return {{"images", r.images},
          {"cameras", r.cameras},
          {"registered", r.mapper.registered},
          {"points", r.mapper.points},
          {"features", r.features},
          {"pairs", r.pairs},
          {"verified_pairs", r.verified_pairs},
          {"matches", r.matches},
          {"inlier_matches", r.inlier_matches},
          {"mean_reprojection_error_px", r.mapper.mean_reproj_error},
          {"mean_track_length", r.mapper.mean_track_length},
          {"global_bundle_adjustments", r.mapper.global_bas},
          {"seconds", {{"features", r.features_s}, {"matching", r.matching_s}, {"geometry", r.geometry_s},
                       {"mapping", r.mapping_s}}}};
}

void run(RunArgs& a) {
  if (a.video.empty() == a.p.images.empty()) throw Error("sfm run: give exactly one of --images DIR or --video FILE");
  a.p.input.model = sfm::parse_model(a.camera_model, "invalid option --camera-model");
  if (a.matcher == "exhaustive") a.p.matching.mode = sfm::PairMode::exhaustive;
  else if (a.matcher == "sequential") a.p.matching.mode = sfm::PairMode::sequential;
  else a.p.matching.mode = sfm::PairMode::list;
  if (a.p.matching.mode == sfm::PairMode::list && a.p.matching.pair_list.empty())
    throw Error("invalid option --matcher pairs: needs --pairs FILE");
  if (!a.video.empty()) {
    // Frames of a video are one camera, matched in sequence unless told otherwise.
    sfm::VideoOptions vo;
    vo.fps = a.fps;
    a.p.images = (fs::path(a.p.out) / "frames").string();
    sfm::extract_frames(a.video, a.p.images, vo);
    a.p.input.single_camera = true;
  }
  sfm::PipelineReport r = sfm::run_pipeline(a.p);
  json j = report_json(r);
  if (a.json) std::printf("%s\n", j.dump(2).c_str());
  log::info("sfm: %d / %d images registered, %d points, %.2f px mean reprojection error -> %s", r.mapper.registered,
            r.images, r.mapper.points, r.mapper.mean_reproj_error, a.p.out.c_str());
}

}  // namespace

void add_sfm(Families& f) {
  auto* sfm = f.app.add_subcommand("sfm", "Structure from motion: photos or a video to posed cameras");
  sfm->require_subcommand(1);
  {
    auto a = std::make_shared<RunArgs>();
    auto* cmd = sfm->add_subcommand("run", "Features, matching, two-view geometry, mapping and bundle adjustment");
    cmd->add_option("--images", a->p.images, "Folder of photos (JPG/PNG, searched recursively)");
    cmd->add_option("--video", a->video, "A video instead of --images: frames at --fps go to OUT/frames");
    cmd->add_option("--fps", a->fps, "With --video: frames kept per second (default 2)");
    cmd->add_option("--out", a->p.out, "Output folder: database.db, sparse/0, transforms.json, sparse.ply, sparse.png")
        ->required();
    cmd->add_option("--masks", a->p.input.mask_dir, "Folder of masks MASKS/<image name>.png (0 = ignore)");
    cmd->add_flag("--single-camera", a->p.input.single_camera, "One camera for every image");
    cmd->add_option("--camera-model", a->camera_model, "SIMPLE_PINHOLE|PINHOLE|SIMPLE_RADIAL|RADIAL|OPENCV");
    cmd->add_option("--camera-params", a->p.input.camera_params,
                    "Known intrinsics in the model's COLMAP order, e.g. f,cx,cy,k");
    cmd->add_option("--max-features", a->p.sift.max_features, "SIFT features kept per image (default 8192)");
    cmd->add_option("--max-image-size", a->p.sift.max_image_size, "Longer side SIFT sees, pixels (default 3200)");
    cmd->add_flag("--upright", a->p.sift.upright, "No orientation: for upright photo sets");
    cmd->add_option("--matcher", a->matcher, "exhaustive (default), sequential (video) or pairs (--pairs)")
        ->check(CLI::IsMember({"exhaustive", "sequential", "pairs"}));
    cmd->add_option("--overlap", a->p.matching.overlap, "Sequential: match each image with the next N (default 10)");
    cmd->add_option("--pairs", a->p.matching.pair_list, "Text file of image pairs 'NAME1 NAME2' per line");
    cmd->add_flag("--deterministic", a->p.deterministic, "Bit-identical reruns (single-threaded bundle adjustment)");
    cmd->add_flag("--json", a->json, "Print the report as JSON on stdout");
    cmd->callback([a] { run(*a); });
  }
  {
    auto model = std::make_shared<std::string>(), truth = std::make_shared<std::string>();
    auto as_json = std::make_shared<bool>(false);
    auto* cmd = sfm->add_subcommand("eval", "Pose errors of a model against Strecha-format ground truth");
    cmd->add_option("--model", *model, "COLMAP model folder (e.g. OUT/sparse/0)")->required();
    cmd->add_option("--truth", *truth, "Folder of NAME.camera files (Strecha's gt_dense_cameras)")->required();
    cmd->add_flag("--json", *as_json, "Print the errors as JSON on stdout");
    cmd->callback([model, truth, as_json] {
      sfm::PoseErrors e = sfm::compare_poses(sfm::read_model(*model), sfm::read_strecha_cameras(*truth));
      json j = {{"truth_images", e.truth},      {"registered", e.registered},
                {"rotation_median_deg", e.rot_median_deg}, {"rotation_max_deg", e.rot_max_deg},
                {"center_median", e.center_median},       {"center_max", e.center_max},
                {"center_rms", e.center_rms},             {"scene_extent", e.scene_extent}};
      if (*as_json) std::printf("%s\n", j.dump(2).c_str());
      else
        std::printf("%d / %d registered; rotation median %.3f max %.3f deg; centre median %.4f max %.4f "
                    "(scene extent %.2f)\n",
                    e.registered, e.truth, e.rot_median_deg, e.rot_max_deg, e.center_median, e.center_max,
                    e.scene_extent);
    });
  }
}

}  // namespace px::cli
