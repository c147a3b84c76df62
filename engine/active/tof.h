#pragma once
// Time of flight.
//   iToF: four correlation samples per pixel at 0, 90, 180, 270 degrees,
//     Q_k = offset + amplitude * cos(phi - k pi/2),
//     phi = atan2(Q90 - Q270, Q0 - Q180), amplitude = |(Q0 - Q180, Q90 - Q270)| / 2,
//     depth = c phi / (4 pi f), unambiguous up to c / (2 f).
//   Dual frequency: the pair of wrap counts that makes both depths agree
//     extends the range to c / (2 gcd(f1, f2)).
//   dToF: a histogram of photon arrival times; depth = c t / 2 at the peak.
#include <vector>

#include "core/image.h"

namespace px::active {

constexpr double kLightSpeed = 299792458.0;  // m/s

struct ToFFrame {
  ImageF phase;      // [0, 2 pi)
  ImageF amplitude;  // confidence
  ImageF offset;     // ambient + mean signal
  ImageF depth;      // metres, in [0, c / 2f)
};

// q: the 0, 90, 180, 270 degree images, same size, 1 channel.
ToFFrame demodulate4(const std::vector<ImageF>& q, double freq_hz);

inline double unambiguous_range(double freq_hz) { return kLightSpeed / (2 * freq_hz); }

struct DualFreqOptions {
  double f1 = 0, f2 = 0;  // Hz
  double max_range = 0;   // metres; 0 = c / (2 gcd(f1, f2)) (frequencies rounded to 1 kHz)
  void check() const;
  double range() const;  // max_range, or the gcd rule when 0
};

// Unwraps two wrapped depth maps of the same scene; NaN where either is NaN.
ImageF unwrap_dual(const ImageF& depth1, const ImageF& depth2, const DualFreqOptions& opt);

// NaN where amplitude < min_amplitude.
void mask_low_amplitude(ImageF& depth, const ImageF& amplitude, float min_amplitude);

// Flying (mixed) pixels at depth edges: a pixel whose two neighbours along
// any of the 4 axes through it (horizontal, vertical, diagonals) both differ
// from it by more than max(abs_m, rel * depth) is set to NaN. Pixels on either
// side of a clean edge keep one close neighbour on every axis and survive.
// Returns the number of pixels removed.
int filter_flying_pixels(ImageF& depth, float abs_m = 0.05f, float rel = 0.02f);

// The whole per-pixel iToF chain: demodulate one or two frequencies, unwrap,
// mask low amplitude (the first frequency's), remove flying pixels.
struct ToFDepthOptions {
  double f1 = 0, f2 = 0;    // Hz; f2 = 0: one frequency, no unwrapping
  double max_range = 0;     // two frequencies: as DualFreqOptions
  float min_amplitude = 0;  // 0: no mask
  bool flying = false;
  float flying_abs = 0.05f, flying_rel = 0.02f;
  void check() const;
};
struct ToFDepth {
  ToFFrame first;  // the first frequency's demodulation
  ImageF depth;    // metres, NaN where masked or removed
  int flying_removed = 0;
};
// CPU reference for tof_depth_gpu (decode_gpu.h); q2 empty with one frequency.
ToFDepth tof_depth(const std::vector<ImageF>& q1, const std::vector<ImageF>& q2, const ToFDepthOptions& opt);

struct Histogram {
  std::vector<double> counts;
  double bin_s = 1e-10;  // bin width, seconds
  double t0_s = 0;       // time of the first bin's start
};

struct DToFResult {
  double depth = 0;    // metres; NaN when no return stands above the ambient
  double time_s = 0;   // round-trip time of the peak
  double signal = 0;   // counts above ambient near the peak
  double ambient = 0;  // median counts per bin
};

// Peak above the ambient (median) level, refined by an iterated centroid
// over +-3 bins. NaN depth when the peak holds fewer than min_signal counts.
DToFResult dtof_depth(const Histogram& h, double min_signal = 5);

}  // namespace px::active
