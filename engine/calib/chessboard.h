#pragma once
// Chessboard inner-corner detection with subpixel refinement.
//
// Pipeline: ChESS X-corner response -> non-maximum suppression -> grid growth
// from strong seeds (linear extrapolation along rows and columns) -> checks
// that every corner is an X-junction and that cell colours alternate ->
// canonical ordering -> cornerSubPix-style refinement. A board is reported
// only when exactly cols x rows corners form a grid that cannot be extended;
// anything ambiguous is "not found" rather than a wrong board.
#include <vector>

#include "core/image.h"
#include "geometry/camera.h"

namespace px::calib {

using geometry::Vec2;

struct ChessboardOptions {
  int cols = 9;         // inner corners along the board's long side
  int rows = 6;         // inner corners along the short side
  int subpix_half = 5;  // refinement window (2*half+1)^2, like cv::cornerSubPix winSize 11x11
  bool refine = true;
  void check() const;
};

struct Chessboard {
  bool found = false;
  // cols*rows corners, row-major (index j*cols + i), pixel centres at integers.
  // Ordering is canonical: i runs along the long side, (i, j) is right-handed in
  // the image (x right, y down), and the cell between corners 0, 1, cols,
  // cols+1 is dark. Two cameras viewing the same board get the same order.
  std::vector<Vec2> corners;
  int cols = 0, rows = 0;
};

// gray: 1 channel (more channels are averaged).
Chessboard detect_chessboard(const ImageU8& gray, const ChessboardOptions& opt = {});

// Iterative subpixel corner refinement (Foerstner / cv::cornerSubPix): each
// point moves to where the image gradients in its window are orthogonal to the
// vector from the point. `img` is a float grayscale image.
void refine_corners(const ImageF& img, std::vector<Vec2>& pts, int half, int max_iter = 40,
                    double eps = 1e-3);

}  // namespace px::calib
