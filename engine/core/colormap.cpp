#include "core/colormap.h"

#include <algorithm>
#include <cmath>

namespace px {

ImageU8 colorize(const ImageF& v, float lo, float hi) {
  ImageU8 out(v.width(), v.height(), 3, 0);
  // Dark blue, blue, cyan, yellow, red, dark red.
  const float stops[6][3] = {{0.19f, 0.07f, 0.23f}, {0.27f, 0.51f, 0.96f}, {0.1f, 0.9f, 0.7f},
                             {0.95f, 0.85f, 0.2f},  {0.95f, 0.35f, 0.1f},  {0.48f, 0.02f, 0.01f}};
  for (int y = 0; y < v.height(); ++y)
    for (int x = 0; x < v.width(); ++x) {
      float d = v.at(x, y);
      if (!std::isfinite(d)) continue;
      float t = std::clamp((d - lo) / std::max(hi - lo, 1e-6f), 0.0f, 1.0f) * 5;
      int i = std::min(int(t), 4);
      float f = t - i;
      for (int c = 0; c < 3; ++c)
        out.at(x, y, c) = uint8_t(std::lround(255 * (stops[i][c] * (1 - f) + stops[i + 1][c] * f)));
    }
  return out;
}

}  // namespace px
