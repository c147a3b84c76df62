#include "active/decode_gpu.h"

#include <algorithm>
#include <cmath>
#include <span>

#include "active/active_interface.h"
#include "core/error.h"
#include "core/log.h"
#include "gpu/stream.h"

namespace px::active {
namespace {

void check_images(const std::vector<ImageF>& ims, const char* what) {
  for (size_t i = 0; i < ims.size(); ++i)
    if (ims[i].channels() != 1 || ims[i].width() != ims[0].width() || ims[i].height() != ims[0].height())
      throw Error(strf("%s: image %zu: expected 1 channel and the size of image 0", what, i));
}

// Images interleaved pixel-major: a pixel's values adjacent. Pixels
// [p0, p0 + n) of images [first, first + count); n = 0: all.
std::vector<float> interleave(const std::vector<ImageF>& ims, size_t first, size_t count, size_t p0 = 0,
                              size_t n = 0) {
  if (n == 0) n = ims[0].pixels() - p0;
  std::vector<float> v(n * count);
  for (size_t k = 0; k < count; ++k) {
    const float* src = ims[first + k].data() + p0;
    for (size_t i = 0; i < n; ++i) v[i * count + k] = src[i];
  }
  return v;
}

ImageF channel(const std::vector<float>& v, int stride, int c, int w, int h) {
  ImageF im(w, h, 1);
  for (size_t i = 0; i < im.size(); ++i) im.data()[i] = v[i * stride + c];
  return im;
}

// Bytes one chunk's binding may cover: the device's range, or less (tests).
uint64_t binding_limit(gpu::Context& ctx, uint64_t max_binding) {
  const uint64_t range = ctx.features().max_storage_buffer_range;
  return max_binding ? std::min(max_binding, range) : range;
}

}  // namespace

SlResult decode_gpu(gpu::Context& ctx, const std::vector<ImageF>& cap, const DecodeOptions& o,
                    const SlGeometry& geo, uint64_t max_binding) {
  o.check();
  if (int(cap.size()) != o.steps + o.gray_bits)
    throw Error(strf("sl decode: expected %d captures (%d phase + %d Gray), got %zu", o.steps + o.gray_bits,
                     o.steps, o.gray_bits, cap.size()));
  check_images(cap, "sl decode");
  const int w = cap[0].width(), h = cap[0].height();
  const uint32_t n = uint32_t(cap[0].pixels());
  std::vector<float> prm(PX_SL_PARAMS, 0.f);
  uint32_t flags = 0;
  if (geo.rig) {
    const ProjectorCamera& r = *geo.rig;
    if (r.camera.width != w || r.camera.height != h)
      throw Error(
          strf("sl decode: rig camera is %dx%d, the captures %dx%d", r.camera.width, r.camera.height, w, h));
    const double cam[4] = {r.camera.k.fx, r.camera.k.fy, r.camera.k.cx, r.camera.k.cy};
    for (int i = 0; i < 4; ++i) prm[PX_SL_CAM + i] = float(cam[i]);
    for (int i = 0; i < 8; ++i) prm[PX_SL_DIST + i] = float(r.camera.d.c[size_t(i)]);
    for (int i = 0; i < 9; ++i) prm[PX_SL_R + i] = float(r.R(i / 3, i % 3));
    for (int i = 0; i < 3; ++i) prm[PX_SL_T + i] = float(r.T(i));
    prm[PX_SL_PROJ] = float(r.projector.fx), prm[PX_SL_PROJ + 1] = float(r.projector.cx);
    for (int i = 0; i < 8; ++i) prm[PX_SL_PDIST + i] = float(r.projector_distortion.c[size_t(i)]);
    flags |= PX_SL_DEPTH;
  }
  if (geo.reference) {
    if (geo.reference->width() != w || geo.reference->height() != h || geo.reference->channels() != 1)
      throw Error("sl height: object and reference phase maps differ in size");
    check_option(geo.plane.L > 0 && geo.plane.f0 > 0 && geo.plane.d != 0, "reference plane",
                 "needs L > 0, f0 > 0, d != 0");
    prm[PX_SL_PLANE] = float(geo.plane.L), prm[PX_SL_PLANE + 1] = float(geo.plane.d);
    prm[PX_SL_PLANE + 2] = float(geo.plane.f0);
    flags |= PX_SL_HEIGHT;
  }
  // Rows in chunks that fit one binding each (captures K floats, phase
  // 4 floats per pixel): any image size decodes, one submit per chunk.
  const size_t K = cap.size();
  const uint64_t lim = binding_limit(ctx, max_binding);
  const uint64_t row_bytes = uint64_t(w) * 4 * std::max<size_t>(K, 4);
  if (row_bytes > lim)
    throw Error(strf(
        "sl decode: one row (%d pixels x %zu captures) exceeds the GPU's storage-buffer range (%.0f MiB)", w,
        K, lim / 1048576.0));
  const int rows = int(std::min<uint64_t>(uint64_t(h), lim / row_bytes));
  const uint64_t cn_max = uint64_t(rows) * w;
  gpu::Buffer bc(ctx, cn_max * K * 4), bp(ctx, cn_max * 16);
  gpu::Buffer br(ctx, geo.reference ? cn_max * 4 : 16), bg(ctx, flags ? cn_max * 8 : 16),
      bprm(ctx, prm.size() * 4);
  bprm.upload(prm);
  auto k = ctx.kernel(shaderio::kSlDecode);
  std::vector<float> ph(size_t(n) * 4), g(flags ? size_t(n) * 2 : 0);
  for (int r0 = 0; r0 < h; r0 += rows) {
    const size_t p0 = size_t(r0) * w, cn = size_t(std::min(rows, h - r0)) * w;
    bc.upload(interleave(cap, 0, K, p0, cn));
    if (geo.reference) br.upload(std::span<const float>(geo.reference->data() + p0, cn));
    gpu::Stream s(ctx);
    s.dispatch(k, cn,
               {gpu::Bind(bc, 0, cn * K * 4), gpu::Bind(bp, 0, cn * 16), gpu::Bind(br), gpu::Bind(bg),
                gpu::Bind(bprm)},
               shaderio::SlDecodePush{.n = uint32_t(cn),
                                      .width = uint32_t(w),
                                      .steps = uint32_t(o.steps),
                                      .bits = uint32_t(o.gray_bits),
                                      .min_modulation = o.min_modulation,
                                      .period = float(o.period),
                                      .flags = flags,
                                      .first = uint32_t(p0)});
    s.submit_and_wait();
    bp.read(ph.data() + p0 * 4, cn * 16);
    if (flags) bg.read(g.data() + p0 * 2, cn * 8);
  }
  SlResult res{
      {channel(ph, 4, 0, w, h), channel(ph, 4, 1, w, h), channel(ph, 4, 2, w, h), channel(ph, 4, 3, w, h)},
      {},
      {}};
  if (flags) {
    if (geo.rig) res.depth = channel(g, 2, 0, w, h);
    if (geo.reference) res.height = channel(g, 2, 1, w, h);
  }
  return res;
}

Decoded decode_gpu(gpu::Context& ctx, const std::vector<ImageF>& cap, const DecodeOptions& o) {
  return decode_gpu(ctx, cap, o, SlGeometry{}).phase;
}

ToFDepth tof_depth_gpu(gpu::Context& ctx, const std::vector<ImageF>& q1, const std::vector<ImageF>& q2,
                       const ToFDepthOptions& o, uint64_t max_binding) {
  o.check();
  const bool dual = o.f2 > 0;
  std::vector<ImageF> all = q1;
  if (dual) all.insert(all.end(), q2.begin(), q2.end());
  if (q1.size() != 4 || (dual && q2.size() != 4))
    throw Error(strf("tof decode: expected 4 phase images (0/90/180/270) per frequency, got %zu and %zu",
                     q1.size(), q2.size()));
  check_images(all, "tof decode");
  const int w = all[0].width(), h = all[0].height();
  const size_t n = all[0].pixels();
  const uint32_t freqs = dual ? 2 : 1;
  // Row chunks that fit one binding (the correlations: 16 bytes per pixel
  // and frequency), each decoded with a one-row halo so the flying-pixel
  // filter sees its neighbours; one submit per chunk.
  const uint64_t lim = binding_limit(ctx, max_binding);
  const uint64_t row_bytes = uint64_t(w) * 16 * freqs;
  const int halo = o.flying ? 2 : 0;
  if (uint64_t(1 + halo) * row_bytes > lim)
    throw Error(strf("tof decode: %d rows of %d pixels exceed the GPU's storage-buffer range (%.0f MiB)",
                     1 + halo, w, lim / 1048576.0));
  const int rows = int(std::min<uint64_t>(uint64_t(h), lim / row_bytes - halo));  // output rows per chunk
  const uint64_t in_max = uint64_t(std::min(h, rows + halo)) * w;
  gpu::Buffer bq(ctx, in_max * 16 * freqs), bf(ctx, in_max * 16), bd(ctx, in_max * 4);
  gpu::Buffer out(ctx, o.flying ? uint64_t(rows) * w * 4 : 16), count(ctx, 16);
  const shaderio::TofDecodePush base{
      .n = 0,
      .freqs = freqs,
      .scale1 = float(kLightSpeed / (4 * M_PI * o.f1)),
      .scale2 = float(dual ? kLightSpeed / (4 * M_PI * o.f2) : 0),
      .r1 = float(unambiguous_range(o.f1)),
      .r2 = float(dual ? unambiguous_range(o.f2) : 0),
      .range = float(dual ? DualFreqOptions{o.f1, o.f2, o.max_range}.range() : 0),
      .min_amplitude = o.min_amplitude};
  std::vector<float> f(n * 4), d(n);
  for (int r0 = 0; r0 < h; r0 += rows) {
    const int r1 = std::min(h, r0 + rows);
    const int a = o.flying ? std::max(0, r0 - 1) : r0, b = o.flying ? std::min(h, r1 + 1) : r1;
    const size_t cn = size_t(b - a) * w, p0 = size_t(a) * w;
    bq.upload(interleave(q1, 0, 4, p0, cn));
    if (dual) bq.upload(interleave(q2, 0, 4, p0, cn), cn * 4);
    shaderio::TofDecodePush push = base;
    push.n = uint32_t(cn);
    gpu::Stream s(ctx);
    if (r0 == 0) s.fill(count, 0);
    s.dispatch(ctx.kernel(shaderio::kTofDecode), cn,
               {gpu::Bind(bq, 0, cn * 16 * freqs), gpu::Bind(bf, 0, cn * 16), gpu::Bind(bd, 0, cn * 4)},
               push);
    const size_t on = size_t(r1 - r0) * w;
    if (o.flying)
      s.dispatch(ctx.kernel(shaderio::kTofFlying), on,
                 {gpu::Bind(bd, 0, cn * 4), gpu::Bind(out, 0, on * 4), gpu::Bind(count)},
                 shaderio::TofFlyingPush{.width = uint32_t(w),
                                         .height = uint32_t(h),
                                         .abs_m = o.flying_abs,
                                         .rel = o.flying_rel,
                                         .y0 = uint32_t(a),
                                         .in_rows = uint32_t(b - a),
                                         .out_first = uint32_t(r0 - a),
                                         .out_rows = uint32_t(r1 - r0)});
    s.submit_and_wait();
    // The chunk's own rows (the halo rows belong to the neighbouring chunks).
    const size_t own = size_t(r0 - a) * w;
    bf.read(f.data() + size_t(r0) * w * 4, on * 16, own * 16);
    if (o.flying) out.read(d.data() + size_t(r0) * w, on * 4);
    else bd.read(d.data() + size_t(r0) * w, on * 4, own * 4);
  }
  return {{channel(f, 4, 0, w, h), channel(f, 4, 1, w, h), channel(f, 4, 2, w, h), channel(f, 4, 3, w, h)},
          channel(d, 1, 0, w, h),
          o.flying ? int(count.download<uint32_t>(1)[0]) : 0};
}

ToFFrame demodulate4_gpu(gpu::Context& ctx, const std::vector<ImageF>& q, double f) {
  if (q.size() != 4)
    throw Error(strf("tof decode: expected 4 phase images (0/90/180/270), got %zu", q.size()));
  check_option(f > 0, "freq", "must be positive");
  ToFDepthOptions o;
  o.f1 = f;
  return tof_depth_gpu(ctx, q, {}, o).first;
}

}  // namespace px::active
