#include "points/tsdf_gpu.h"

#include <bit>
#include <cmath>

#include "core/error.h"
#include "core/log.h"
#include "gpu/buffer.h"
#include "gpu/stream.h"
#include "points/points_interface.h"

namespace px::points {
namespace {

constexpr uint64_t kVoxels = PX_TSDF_BLOCK * PX_TSDF_BLOCK * PX_TSDF_BLOCK;
constexpr uint64_t kPlaneBytes = kVoxels * 4;  // one float per voxel of a block
constexpr uint32_t kOne = 0x3f800000u;         // 1.0f: unobserved tsdf

}  // namespace

struct TsdfVolumeGpu::Impl {
  gpu::Context& ctx;
  TsdfOptions o;
  double trunc = 0;
  uint32_t cap = 0, max_blocks = 0, capacity = 0, blocks = 0, frame = 0;
  bool colored = false, have_origin = false;
  Eigen::Vector3i origin = Eigen::Vector3i::Zero();  // block of the first camera
  gpu::Buffer keys, slot_block, stamp, list, counters, block_key, depth, color;
  gpu::Buffer planes[5];  // tsdf, weight, red, green, blue: [capacity * 512] float
  explicit Impl(gpu::Context& c) : ctx(c) {}

  // Grows the voxel planes to hold `need` blocks (plus half as many again),
  // new voxels unobserved. Fresh memory is the cost (lavapipe: ~2.5 ms per
  // MiB, page faults), so the planes are first sized by the first frame.
  void reserve(gpu::Stream& s, uint32_t need) {
    if (need <= capacity) return;
    uint32_t nc = uint32_t(std::min<uint64_t>(max_blocks, need + need / 2));
    for (int p = 0; p < 5; ++p) {
      gpu::Buffer nb(ctx, nc * kPlaneBytes);
      if (capacity) s.copy(planes[p], nb, capacity * kPlaneBytes);
      s.fill(nb, p == 0 ? kOne : 0u, capacity * kPlaneBytes);
      s.retire(std::move(planes[p]));
      planes[p] = std::move(nb);
    }
    capacity = nc;
  }
};

TsdfVolumeGpu::TsdfVolumeGpu(gpu::Context& ctx, const TsdfOptions& o) : impl_(std::make_unique<Impl>(ctx)) {
  o.check();
  Impl& m = *impl_;
  m.o = o;
  m.trunc = o.trunc > 0 ? o.trunc : 4 * o.voxel;
  const auto& f = ctx.features();
  uint64_t range = std::min(f.max_storage_buffer_range, f.max_allocation);
  m.max_blocks = uint32_t(std::min<uint64_t>(range / kPlaneBytes, 1u << 21));
  m.cap = std::bit_ceil(2 * m.max_blocks);  // load <= 1/2: short probes
  m.keys = gpu::Buffer(ctx, 4ull * m.cap);
  m.slot_block = gpu::Buffer(ctx, 4ull * m.cap);
  m.stamp = gpu::Buffer(ctx, 4ull * m.cap);
  m.list = gpu::Buffer(ctx, 4ull * m.cap);
  m.counters = gpu::Buffer(ctx, 16);
  m.block_key = gpu::Buffer(ctx, 4ull * m.max_blocks);
  gpu::Stream s(ctx);
  s.fill(m.keys, PX_TSDF_EMPTY);
  s.fill(m.stamp, 0);
  s.fill(m.counters, 0);
  s.submit_and_wait();
}
TsdfVolumeGpu::~TsdfVolumeGpu() = default;
size_t TsdfVolumeGpu::block_count() const { return impl_->blocks; }

void TsdfVolumeGpu::integrate(const ImageF& depth, const ImageF* color, const Intrinsics& K,
                              const Eigen::Matrix4d& cam_to_world) {
  Impl& m = *impl_;
  check_frame(depth, color, K);
  uint32_t W = uint32_t(depth.width()), H = uint32_t(depth.height());
  uint64_t px = uint64_t(W) * H;
  if (12 * px > m.ctx.features().max_storage_buffer_range)
    throw Error(strf("tsdf: a %ux%u depth map exceeds the GPU's binding range; use the CPU volume", W, H));
  m.colored |= color != nullptr;
  double bs = PX_TSDF_BLOCK * m.o.voxel;
  Eigen::Matrix3d R = cam_to_world.block<3, 3>(0, 0);
  Eigen::Vector3d t = cam_to_world.block<3, 1>(0, 3);
  if (!m.have_origin) m.origin = (t / bs).array().floor().cast<int>(), m.have_origin = true;
  // Kernels work about the origin block's corner, so float coordinates stay small.
  Eigen::Vector3d trel = t - m.origin.cast<double>() * bs;

  std::vector<float> d(px), c(color ? 3 * px : 0);
  for (uint32_t y = 0; y < H; ++y)
    for (uint32_t x = 0; x < W; ++x) {
      d[y * W + x] = depth.at(int(x), int(y));
      if (color)
        for (int k = 0; k < 3; ++k) c[3 * (y * W + x) + uint32_t(k)] = color->at(int(x), int(y), k);
    }
  if (m.depth.size() < 4 * px) m.depth = gpu::Buffer(m.ctx, 4 * px);
  if (color && m.color.size() < 12 * px) m.color = gpu::Buffer(m.ctx, 12 * px);
  m.depth.upload(d);
  if (color) m.color.upload(c);

  shaderio::TsdfAllocPush ap{};
  shaderio::TsdfIntegratePush ip{};
  Eigen::Matrix3d Rt = R.transpose();
  Eigen::Vector3d tc = -Rt * trel;
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) ap.r[4 * i + j] = float(R(i, j)), ip.r[4 * i + j] = float(Rt(i, j));
    ap.r[4 * i + 3] = float(trel[i]), ip.r[4 * i + 3] = float(tc[i]);
  }
  ap.fx = ip.fx = float(K.fx), ap.fy = ip.fy = float(K.fy), ap.cx = ip.cx = float(K.cx),
  ap.cy = ip.cy = float(K.cy);
  ap.trunc = ip.trunc = float(m.trunc), ap.max_depth = ip.max_depth = float(m.o.max_depth);
  ap.block_size = float(bs), ip.voxel = float(m.o.voxel);
  ap.width = ip.width = W, ap.height = ip.height = H;
  ap.frame = ++m.frame, ap.cap_mask = m.cap - 1, ap.max_blocks = m.max_blocks;

  gpu::Stream s(m.ctx);
  s.fill(m.counters, 0, 4, 8);  // list and out-of-range counts; the block count persists
  s.dispatch(m.ctx.kernel(shaderio::kTsdfAlloc), px,
             {gpu::Bind(m.depth), gpu::Bind(m.keys), gpu::Bind(m.slot_block), gpu::Bind(m.stamp),
              gpu::Bind(m.list), gpu::Bind(m.counters), gpu::Bind(m.block_key)},
             ap);
  s.submit_and_wait();
  auto cnt = m.counters.download<uint32_t>(3);
  if (cnt[PX_TSDF_COUNT_RANGE])
    throw Error(
        strf("tsdf: %u block insertions fall outside the GPU hash's key range (+-1023 x/y, +-511 z blocks of "
             "the first camera); "
             "use a larger voxel, a smaller max_depth or the CPU volume",
             cnt[PX_TSDF_COUNT_RANGE]));
  if (cnt[PX_TSDF_COUNT_BLOCKS] > m.max_blocks)
    throw Error(
        strf("tsdf: the volume needs %u blocks, more than the GPU's %u; use a larger voxel or the CPU volume",
             cnt[PX_TSDF_COUNT_BLOCKS], m.max_blocks));
  m.blocks = cnt[PX_TSDF_COUNT_BLOCKS];
  uint32_t n_list = cnt[PX_TSDF_COUNT_LIST];
  if (n_list == 0) return;

  gpu::Stream s2(m.ctx);
  m.reserve(s2, m.blocks);
  ip.n_list = n_list, ip.colored = color ? 1u : 0u;
  s2.dispatch(m.ctx.kernel(shaderio::kTsdfIntegrate), uint64_t(n_list) * kVoxels,
              {gpu::Bind(m.slot_block), gpu::Bind(m.list), gpu::Bind(m.block_key), gpu::Bind(m.depth),
               gpu::Bind(color ? m.color : m.depth), gpu::Bind(m.planes[0]), gpu::Bind(m.planes[1]),
               gpu::Bind(m.planes[2]), gpu::Bind(m.planes[3]), gpu::Bind(m.planes[4])},
              ip);
  s2.submit_and_wait();
}

TsdfVolume TsdfVolumeGpu::download() const {
  const Impl& m = *impl_;
  TsdfVolume vol(m.o);
  if (!m.blocks) return vol;
  auto keys = m.block_key.download<uint32_t>(m.blocks);
  std::vector<float> planes[5];
  for (int p = 0; p < (m.colored ? 5 : 2); ++p) planes[p] = m.planes[p].download<float>(m.blocks * kVoxels);
  std::vector<float> rgb(m.colored ? 3 * kVoxels : 0);
  for (uint32_t b = 0; b < m.blocks; ++b) {
    uint32_t k = keys[b];
    Eigen::Vector3i key(int(k & 2047u) - PX_TSDF_BIAS_XY, int((k >> 11) & 2047u) - PX_TSDF_BIAS_XY,
                        int(k >> 22) - PX_TSDF_BIAS_Z);
    auto plane = [&](int p) { return std::span<const float>(planes[p].data() + b * kVoxels, kVoxels); };
    if (m.colored)
      for (int c = 0; c < 3; ++c)
        std::copy_n(planes[2 + c].data() + b * kVoxels, kVoxels, rgb.data() + c * kVoxels);
    vol.set_block(key + m.origin, plane(0), plane(1), rgb);
  }
  return vol;
}

}  // namespace px::points
