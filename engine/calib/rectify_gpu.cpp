#include "calib/rectify_gpu.h"

#include "calib/calib_interface.h"
#include "core/error.h"
#include "gpu/stream.h"

namespace px::calib {

ImageF rectify_gpu(gpu::Context& ctx, const ImageF& src, const Camera& cam, const Mat3& Rr, const Mat34& P,
                   int width, int height, float border) {
  if (src.empty() || width <= 0 || height <= 0) throw Error("rectify: empty image");
  std::vector<float> prm(PX_RECTIFY_PARAMS);
  const Mat3 Ri = Rr.transpose();
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) prm[PX_RECTIFY_RINV + 3 * r + c] = float(Ri(r, c));
  const double pv[4] = {P(0, 0), P(1, 1), P(0, 2), P(1, 2)}, kv[4] = {cam.k.fx, cam.k.fy, cam.k.cx, cam.k.cy};
  for (int i = 0; i < 4; ++i) prm[PX_RECTIFY_P + i] = float(pv[i]), prm[PX_RECTIFY_K + i] = float(kv[i]);
  for (int i = 0; i < 8; ++i) prm[PX_RECTIFY_DIST + i] = float(cam.d.c[i]);
  // Channels as planes, one dispatch each, all in one submit.
  const int C = src.channels();
  const size_t in_plane = src.pixels(), out_plane = size_t(width) * height;
  std::vector<float> pix(in_plane * C);
  for (int c = 0; c < C; ++c)
    for (int y = 0; y < src.height(); ++y)
      for (int x = 0; x < src.width(); ++x) pix[c * in_plane + size_t(y) * src.width() + x] = src.at(x, y, c);
  gpu::Buffer bs(ctx, pix.size() * 4), bd(ctx, out_plane * C * 4), bp(ctx, prm.size() * 4);
  bs.upload(pix);
  bp.upload(prm);
  auto k = ctx.kernel(shaderio::kRectify);
  gpu::Stream s(ctx);
  for (int c = 0; c < C; ++c) {
    s.dispatch(k, gpu::Extent{uint32_t(width), uint32_t(height)}, {},
               shaderio::RectifyPush{.src = bs.addr<float>(c * in_plane, in_plane),
                                     .dst = bd.addr<float>(c * out_plane, out_plane),
                                     .params = bp.address(),
                                     .src_w = uint32_t(src.width()),
                                     .src_h = uint32_t(src.height()),
                                     .dst_w = uint32_t(width),
                                     .dst_h = uint32_t(height),
                                     .border = border});
  }
  s.submit_and_wait();
  const auto out = bd.download<float>(out_plane * C);
  ImageF im(width, height, C);
  for (int c = 0; c < C; ++c)
    for (int y = 0; y < height; ++y)
      for (int x = 0; x < width; ++x) im.at(x, y, c) = out[c * out_plane + size_t(y) * width + x];
  return im;
}

}  // namespace px::calib
