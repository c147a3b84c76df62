#include "active/decode_gpu.h"

#include <cmath>

#include "active/active_interface.h"
#include "core/error.h"
#include "core/log.h"
#include "gpu/stream.h"

namespace px::active {
namespace {

// Images stacked capture-major into one float array.
std::vector<float> stack(const std::vector<ImageF>& ims, const char* what) {
  std::vector<float> v;
  v.reserve(ims.size() * ims[0].pixels());
  for (size_t i = 0; i < ims.size(); ++i) {
    if (ims[i].channels() != 1 || ims[i].width() != ims[0].width() || ims[i].height() != ims[0].height())
      throw Error(strf("%s: image %zu: expected 1 channel and the size of image 0", what, i));
    for (int y = 0; y < ims[i].height(); ++y) v.insert(v.end(), ims[i].row(y), ims[i].row(y) + ims[i].width());
  }
  return v;
}

ImageF unstack(const gpu::Buffer& b, int w, int h) {
  const auto v = b.download<float>(size_t(w) * h);
  ImageF im(w, h, 1);
  for (int y = 0; y < h; ++y) std::copy(v.begin() + size_t(y) * w, v.begin() + size_t(y + 1) * w, im.row(y));
  return im;
}

}  // namespace

Decoded decode_gpu(gpu::Context& ctx, const std::vector<ImageF>& cap, const DecodeOptions& o) {
  o.check();
  if (int(cap.size()) != o.steps + o.gray_bits)
    throw Error(strf("sl decode: expected %d captures (%d phase + %d Gray), got %zu", o.steps + o.gray_bits,
                     o.steps, o.gray_bits, cap.size()));
  const auto all = stack(cap, "sl decode");
  const int w = cap[0].width(), h = cap[0].height();
  const uint32_t n = uint32_t(cap[0].pixels());
  gpu::Buffer bc(ctx, all.size() * 4), bw(ctx, n * 4), bu(ctx, n * 4), bm(ctx, n * 4), bo(ctx, n * 4);
  bc.upload(all);
  const auto& k = ctx.kernel({"active/sl_decode", 0, sizeof(SlDecodePush)});
  gpu::Stream s(ctx);
  s.dispatch(k, gpu::grid_1d(ctx, (n + PX_ACTIVE_WG - 1) / PX_ACTIVE_WG), {},
             SlDecodePush{bc.address(), bw.address(), bu.address(), bm.address(), bo.address(), n,
                          uint32_t(o.steps), uint32_t(o.gray_bits), o.min_modulation});
  s.submit_and_wait();
  return {unstack(bw, w, h), unstack(bu, w, h), unstack(bm, w, h), unstack(bo, w, h)};
}

ToFFrame demodulate4_gpu(gpu::Context& ctx, const std::vector<ImageF>& q, double f) {
  if (q.size() != 4) throw Error(strf("tof decode: expected 4 phase images (0/90/180/270), got %zu", q.size()));
  check_option(f > 0, "freq", "must be positive");
  const auto all = stack(q, "tof decode");
  const int w = q[0].width(), h = q[0].height();
  const uint32_t n = uint32_t(q[0].pixels());
  gpu::Buffer bq(ctx, all.size() * 4), bp(ctx, n * 4), ba(ctx, n * 4), bo(ctx, n * 4), bd(ctx, n * 4);
  bq.upload(all);
  const auto& k = ctx.kernel({"active/tof_decode", 0, sizeof(TofDecodePush)});
  gpu::Stream s(ctx);
  s.dispatch(k, gpu::grid_1d(ctx, (n + PX_ACTIVE_WG - 1) / PX_ACTIVE_WG), {},
             TofDecodePush{bq.address(), bp.address(), ba.address(), bo.address(), bd.address(), n,
                           float(kLightSpeed / (4 * M_PI * f))});
  s.submit_and_wait();
  return {unstack(bp, w, h), unstack(ba, w, h), unstack(bo, w, h), unstack(bd, w, h)};
}

}  // namespace px::active
