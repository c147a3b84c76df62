// Checkpoints: the optimizer state beside a saved model (docs/formats.md).
#include "nerf/gpu_field.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <fstream>

#include "core/error.h"
#include "core/fs.h"
#include "core/log.h"
#include "core/timer.h"
#include "nerf/gpu_field_internal.h"

namespace px::nerf {
using gpu::Bind;
using gpu::Buffer;
using gpu::Stream;

namespace {
// v2 adds the grid's per-float Adam step counts; v1 files load with every
// count set to the step, which is how v1 debiased them.
constexpr char kStateMagic[8] = {'P', 'X', 'N', 'A', 'D', 'A', 'M', '2'};
constexpr char kStateMagicV1[8] = {'P', 'X', 'N', 'A', 'D', 'A', 'M', '1'};
constexpr size_t kStateHeader = 32;
}  // namespace

void GpuField::save_state(const std::filesystem::path& path) {
  const uint64_t n = model_.params.size(), step = model_.step;
  const uint32_t rays[2] = {n_rays_, 0};
  auto mv = b_->mv.download<float>(2 * n);
  auto params = b_->params.download<float>(n);
  auto steps = b_->steps.download<uint16_t>(grid_floats(model_.grid));
  write_atomic(path, [&](const std::filesystem::path& tmp) {
    std::ofstream f(tmp, std::ios::binary);
    f.write(kStateMagic, 8);
    f.write(reinterpret_cast<const char*>(&n), 8);
    f.write(reinterpret_cast<const char*>(&step), 8);
    f.write(reinterpret_cast<const char*>(rays), 8);
    f.write(reinterpret_cast<const char*>(mv.data()), std::streamsize(mv.size() * 4));
    f.write(reinterpret_cast<const char*>(params.data()), std::streamsize(params.size() * 4));
    f.write(reinterpret_cast<const char*>(steps.data()), std::streamsize(steps.size() * 2));
    close_checked(f, path.string());
  });
}

void GpuField::load_state(const std::filesystem::path& path) {
  const std::string p = path.string();
  if (!n_cameras_) throw Error("nerf: load_state() before set_data()");
  const std::vector<uint8_t> b = read_file(path);
  const bool v1 = b.size() >= kStateHeader && std::memcmp(b.data(), kStateMagicV1, 8) == 0;
  if (b.size() < kStateHeader || (!v1 && std::memcmp(b.data(), kStateMagic, 8) != 0))
    fail(p, "magic: not a Parallax NeRF optimizer state (PXNADAM2 or PXNADAM1)");
  uint64_t n, step;
  uint32_t rays;
  std::memcpy(&n, b.data() + 8, 8);
  std::memcpy(&step, b.data() + 16, 8);
  std::memcpy(&rays, b.data() + 24, 4);
  if (n != model_.params.size())
    fail(p, strf("n: %llu parameters, the model has %zu (another model's state?)", (unsigned long long)n,
                 model_.params.size()));
  if (step != model_.step)
    fail(p, strf("step: %llu, the model is at step %u (files from different checkpoints?)",
                 (unsigned long long)step, model_.step));
  if (rays < 1 || rays > opt_.max_rays) fail(p, strf("n_rays: %u is outside [1, %u]", rays, opt_.max_rays));
  const uint64_t gf = grid_floats(model_.grid);
  const uint64_t size = kStateHeader + 12 * n + (v1 ? 0 : 2 * gf);
  if (b.size() != size) fail(p, strf("size: %zu bytes, expected %llu", b.size(), (unsigned long long)size));
  b_->mv.write(b.data() + kStateHeader, 8 * n);
  b_->params.write(b.data() + kStateHeader + 8 * n, 4 * n);  // the model holds the inference (EMA) weights
  if (v1) b_->steps.upload(std::vector<uint16_t>(gf, uint16_t(std::min<uint64_t>(step, 65535))));
  else b_->steps.write(b.data() + kStateHeader + 12 * n, 2 * gf);
  n_rays_ = rays;
  if (half_on_) refresh_half();
}

}  // namespace px::nerf
