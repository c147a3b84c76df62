#pragma once
// Image<T>: an owned, interleaved W x H x C raster with a row stride (in
// elements, >= W*C) so rows can be padded for GPU uploads.
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <vector>

#include "core/error.h"

namespace px {

template <class T>
class Image {
 public:
  Image() = default;
  Image(int w, int h, int c, T fill = T{}) : Image(w, h, c, size_t(w) * c, fill) {}
  Image(int w, int h, int c, size_t stride, T fill) : w_(w), h_(h), c_(c), stride_(stride) {
    if (w < 0 || h < 0 || c <= 0 || stride < size_t(w) * c) throw Error("Image: invalid shape");
    data_.assign(stride_ * size_t(h), fill);
  }

  int width() const { return w_; }
  int height() const { return h_; }
  int channels() const { return c_; }
  size_t stride() const { return stride_; }  // elements per row
  bool empty() const { return w_ == 0 || h_ == 0; }
  size_t pixels() const { return size_t(w_) * h_; }
  bool contiguous() const { return stride_ == size_t(w_) * c_; }

  T* row(int y) { return data_.data() + size_t(y) * stride_; }
  const T* row(int y) const { return data_.data() + size_t(y) * stride_; }
  T& at(int x, int y, int ch = 0) { return row(y)[size_t(x) * c_ + ch]; }
  const T& at(int x, int y, int ch = 0) const { return row(y)[size_t(x) * c_ + ch]; }

  T* data() { return data_.data(); }
  const T* data() const { return data_.data(); }
  size_t size() const { return data_.size(); }  // elements, including padding
  std::vector<T>& storage() { return data_; }
  const std::vector<T>& storage() const { return data_; }

 private:
  int w_ = 0, h_ = 0, c_ = 1;
  size_t stride_ = 0;
  std::vector<T> data_;
};

using ImageU8 = Image<uint8_t>;
using ImageU16 = Image<uint16_t>;
using ImageF = Image<float>;

// Straight (not premultiplied) RGBA, as PNG viewers and compositors expect,
// from colour rendered over black and its opacity (channel `ac` of `alpha`).
inline ImageF straight_rgba(const ImageF& over_black, const ImageF& alpha, int ac = 0) {
  ImageF out(over_black.width(), over_black.height(), 4);
  for (int y = 0; y < out.height(); ++y)
    for (int x = 0; x < out.width(); ++x) {
      const float a = std::clamp(alpha.at(x, y, ac), 0.f, 1.f);
      for (int k = 0; k < 3; ++k) out.at(x, y, k) = a > 0 ? std::min(1.f, over_black.at(x, y, k) / a) : 0.f;
      out.at(x, y, 3) = a;
    }
  return out;
}

// [0, 1] floats to 8 bits: the first `channels` channels (0 = all), clamped, inf and NaN -> 0.
inline ImageU8 to_u8(const ImageF& im, int channels = 0) {
  const int c = channels > 0 ? std::min(channels, im.channels()) : im.channels();
  ImageU8 u(im.width(), im.height(), c);
  for (int y = 0; y < im.height(); ++y)
    for (int x = 0; x < im.width(); ++x)
      for (int k = 0; k < c; ++k) {
        const float v = im.at(x, y, k);
        u.at(x, y, k) = uint8_t(std::lround(std::clamp(std::isfinite(v) ? v : 0.f, 0.f, 1.f) * 255.f));
      }
  return u;
}
ImageU8 to_u8(const ImageF& im, bool) = delete;  // a channel count, not an alpha flag

}  // namespace px
