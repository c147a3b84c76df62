// `parallax eval images --pred DIR --gt DIR [--bg black|white] [--json] [--error-maps DIR]`:
// PSNR and SSIM of rendered views against ground truth (shared by splat and NeRF).
#include <nlohmann/json.hpp>

#include <cstdio>

#include "commands.h"
#include "learn/metrics.h"
#include "run_files.h"

namespace px::cli {

void add_eval(Families& fam) {
  auto* eval = fam.app.add_subcommand("eval", "Score results against ground truth");
  eval->require_subcommand(1);
  auto* cmd = eval->add_subcommand("images", "PSNR and SSIM of images paired by file name");
  struct Opts {
    std::string pred, gt, error_maps;
    BackgroundArg bg;
    bool json = false;
  };
  auto o = std::make_shared<Opts>();
  cmd->add_option("--pred", o->pred, "Folder of rendered images")->required();
  cmd->add_option("--gt", o->gt, "Folder of ground-truth images (same file names)")->required();
  add_background_option(
      *cmd, o->bg, "the one the predictions were rendered over, read where the ground truth is transparent");
  cmd->add_flag("--json", o->json, "Machine-readable output on stdout");
  cmd->add_option("--error-maps", o->error_maps,
                  "Also write NAME_error.png per image here: mean |pred - gt| over channels, "
                  "colour-mapped over [0, 0.25]");
  cmd->callback([o] {
    const std::string asked = o->bg.chosen();
    float used = 0;
    auto scores = learn::eval_image_dirs(o->pred, o->gt,
                                         asked.empty()      ? -1.f
                                         : asked == "white" ? 1.f
                                                            : 0.f,
                                         o->error_maps, &used);
    const std::string bg = used < 0 ? "none" : used > 0.5f ? "white" : "black";
    const std::string how = used < 0 ? "the ground truth is opaque" : asked.empty() ? "detected" : "as asked";
    double mp = 0, ms = 0;
    for (auto& s : scores) {
      mp += s.psnr;
      ms += s.ssim;
    }
    mp /= scores.size();
    ms /= scores.size();
    if (o->json) {
      nlohmann::json j;
      for (auto& s : scores) j["images"].push_back({{"name", s.name}, {"psnr", s.psnr}, {"ssim", s.ssim}});
      j["mean"] = {{"psnr", mp}, {"ssim", ms}, {"count", scores.size()}};
      j["background"] = bg;
      std::printf("%s\n", j.dump(2).c_str());
      return;
    }
    for (auto& s : scores) std::printf("%-32s PSNR %7.3f dB  SSIM %.4f\n", s.name.c_str(), s.psnr, s.ssim);
    std::printf("mean over %zu images: PSNR %.3f dB  SSIM %.4f (background %s: %s)\n", scores.size(), mp, ms,
                bg.c_str(), how.c_str());
  });
}

}  // namespace px::cli
