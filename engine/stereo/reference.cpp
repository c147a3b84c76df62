// Plain CPU reference of the GPU costs and SGM aggregation: the same integer
// arithmetic, written as readable loops. Tests require the GPU to match it
// exactly. Not optimised; meant for small images.
#include <algorithm>
#include <cstdlib>
#include <limits>

#include "core/error.h"
#include "stereo/stereo.h"

namespace px::stereo {

namespace {

struct Features {
  int W, H;
  std::vector<uint32_t> gray;                    // 8-bit scale
  std::vector<std::pair<uint32_t, uint32_t>> f;  // census words or BT packs
};

Features features(const ImageU16& im, int bits, const Options& o) {
  const int W = im.width(), H = im.height(), C = im.channels();
  const int shift = bits == 16 ? 8 : 0;
  auto full = [&](int x, int y) -> uint32_t {
    x = std::clamp(x, 0, W - 1);
    y = std::clamp(y, 0, H - 1);
    const uint16_t* p = &im.at(x, y);
    if (C < 3) return p[0];
    return (uint32_t(p[0]) * 299u + uint32_t(p[1]) * 587u + uint32_t(p[2]) * 114u + 500u) / 1000u;
  };
  auto g8 = [&](int x, int y) { return full(x, y) >> shift; };
  auto sobel = [&](int x, int y) -> uint32_t {
    int g = int(g8(x + 1, y - 1)) - int(g8(x - 1, y - 1)) + 2 * (int(g8(x + 1, y)) - int(g8(x - 1, y))) +
            int(g8(x + 1, y + 1)) - int(g8(x - 1, y + 1));
    return uint32_t(std::clamp(g, -o.bt_cap, o.bt_cap) + o.bt_cap);
  };
  auto pack = [](uint32_t c, uint32_t l, uint32_t r) {
    uint32_t hl = (c + l) >> 1, hr = (c + r) >> 1;
    return c | (std::min({c, hl, hr}) << 8) | (std::max({c, hl, hr}) << 16);
  };
  Features F{W, H, std::vector<uint32_t>(size_t(W) * H),
             std::vector<std::pair<uint32_t, uint32_t>>(size_t(W) * H)};
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x) {
      size_t i = size_t(y) * W + x;
      F.gray[i] = g8(x, y);
      uint32_t a = 0, b = 0;
      if (o.cost == Cost::census) {
        uint32_t c = full(x, y), bit = 0;
        for (int v = -o.census_h / 2; v <= o.census_h / 2; ++v)
          for (int u = -o.census_w / 2; u <= o.census_w / 2; ++u) {
            if (u == 0 && v == 0) continue;
            if (full(x + u, y + v) < c) (bit < 32 ? a : b) |= 1u << (bit & 31);
            ++bit;
          }
      } else {
        a = pack(g8(x, y), g8(x - 1, y), g8(x + 1, y));
        b = pack(sobel(x, y), sobel(x - 1, y), sobel(x + 1, y));
      }
      F.f[i] = {a, b};
    }
  return F;
}

uint32_t bt(uint32_t a, uint32_t b) {
  int u = a & 255, u0 = (a >> 8) & 255, u1 = a >> 16;
  int v = b & 255, v0 = (b >> 8) & 255, v1 = b >> 16;
  int c0 = std::max({0, u - v1, v0 - u});
  int c1 = std::max({0, v - u1, u0 - v});
  return uint32_t(std::min(c0, c1));
}

}  // namespace

std::vector<uint16_t> reference_sgm(const ImageU16& left, const ImageU16& right, int bits, const Options& o,
                                    Image<int32_t>* wta) {
  o.check();
  const Features L = features(left, bits, o), R = features(right, bits, o);
  const int W = L.W, H = L.H, D = o.ndisp();
  const uint32_t P1 = o.p1_value(), P2 = o.p2_value();
  // Matching cost C(x, y, k) for disparity min_disp + k.
  std::vector<uint32_t> cost(size_t(W) * H * D);
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x)
      for (int k = 0; k < D; ++k) {
        int xr = x - o.min_disp - k;
        uint32_t c = o.cost_max();
        if (xr >= 0 && xr < W) {
          auto fl = L.f[size_t(y) * W + x], fr = R.f[size_t(y) * W + xr];
          c = o.cost == Cost::census
                  ? __builtin_popcount(fl.first ^ fr.first) + __builtin_popcount(fl.second ^ fr.second)
                  : bt(fl.second, fr.second) + (bt(fl.first, fr.first) >> 2);
        }
        cost[(size_t(y) * W + x) * D + k] = c;
      }
  std::vector<uint32_t> sum(cost.size(), 0);
  std::vector<uint32_t> Lr(cost.size());
  auto dirs = path_directions(o.paths);
  std::vector<std::pair<int, int>> all;
  for (auto [dx, dy] : dirs) {
    all.push_back({dx, dy});
    all.push_back({-dx, -dy});
  }
  for (auto [dx, dy] : all) {
    // Visit pixels so that p - r is always done before p: order rows by dy, columns by dx.
    for (int yi = 0; yi < H; ++yi) {
      int y = dy >= 0 ? yi : H - 1 - yi;
      for (int xi = 0; xi < W; ++xi) {
        int x = dx >= 0 ? xi : W - 1 - xi;
        size_t p = size_t(y) * W + x;
        int px = x - dx, py = y - dy;
        bool start = px < 0 || px >= W || py < 0 || py >= H;
        if (start) {
          for (int k = 0; k < D; ++k) Lr[p * D + k] = cost[p * D + k];
        } else {
          size_t q = size_t(py) * W + px;
          uint32_t minp = *std::min_element(&Lr[q * D], &Lr[q * D] + D);
          uint32_t p2 = P2;
          if (o.adaptive_p2)
            p2 = std::max(P1, P2 / (uint32_t(std::abs(int(L.gray[p]) - int(L.gray[q]))) + 1u));
          for (int k = 0; k < D; ++k) {
            uint32_t best = Lr[q * D + k];
            if (k > 0) best = std::min(best, Lr[q * D + k - 1] + P1);
            if (k + 1 < D) best = std::min(best, Lr[q * D + k + 1] + P1);
            best = std::min(best, minp + p2);
            Lr[p * D + k] = cost[p * D + k] + best - minp;
          }
        }
        for (int k = 0; k < D; ++k) sum[p * D + k] += Lr[p * D + k];
      }
    }
  }
  std::vector<uint16_t> out(sum.size());
  for (size_t i = 0; i < sum.size(); ++i) {
    if (sum[i] > 65535) throw Error("reference_sgm: sum overflow");
    out[i] = uint16_t(sum[i]);
  }
  if (wta) {
    *wta = Image<int32_t>(W, H, 1);
    for (size_t p = 0; p < size_t(W) * H; ++p) {
      int bi = int(std::min_element(&out[p * D], &out[p * D] + D) - &out[p * D]);
      wta->data()[p] = bi + o.min_disp;
    }
  }
  return out;
}

}  // namespace px::stereo
