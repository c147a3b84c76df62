#include "calib/pipeline.h"

#include <filesystem>

#include "core/error.h"
#include "core/log.h"
#include "core/progress.h"
#include "io/image_io.h"

namespace px::calib {
namespace {

Chessboard detect_file(const std::string& path, const ChessboardOptions& board, int& w, int& h) {
  const ImageU8 im = io::read_image_u8(path, 1);
  if (w == 0) w = im.width(), h = im.height();
  if (im.width() != w || im.height() != h)
    fail(path, strf("size: %dx%d differs from the first image's %dx%d", im.width(), im.height(), w, h));
  return detect_chessboard(im, board);
}

}  // namespace

DetectedViews detect_views(const std::vector<std::string>& paths, const ChessboardOptions& board,
                           double square) {
  board.check();
  check_option(square > 0, "square", "must be positive");
  DetectedViews out;
  const auto obj = board_points(board.cols, board.rows, square);
  Progress prog("detect", paths.size(), "img");
  for (size_t i = 0; i < paths.size(); ++i) {
    const Chessboard c = detect_file(paths[i], board, out.width, out.height);
    if (c.found) {
      out.left.push_back({obj, c.corners});
      out.used.push_back(paths[i]);
    } else {
      out.rejected.push_back(paths[i]);
      log::debug("no board in %s", paths[i].c_str());
    }
    prog.update(i + 1);
  }
  prog.finish();
  return out;
}

DetectedViews detect_stereo_views(const std::vector<std::string>& left, const std::vector<std::string>& right,
                                  const ChessboardOptions& board, double square) {
  board.check();
  check_option(square > 0, "square", "must be positive");
  if (left.size() != right.size())
    throw Error(strf("calib stereo: %zu left images but %zu right images", left.size(), right.size()));
  DetectedViews out;
  const auto obj = board_points(board.cols, board.rows, square);
  Progress prog("detect", left.size(), "pair");
  for (size_t i = 0; i < left.size(); ++i) {
    const Chessboard a = detect_file(left[i], board, out.width, out.height);
    const Chessboard b = detect_file(right[i], board, out.width, out.height);
    const std::string name = left[i] + "|" + right[i];
    if (a.found && b.found) {
      out.left.push_back({obj, a.corners});
      out.right.push_back({obj, b.corners});
      out.used.push_back(name);
    } else {
      out.rejected.push_back(name);
      log::debug("no board in %s", (a.found ? right[i] : left[i]).c_str());
    }
    prog.update(i + 1);
  }
  prog.finish();
  return out;
}

double rectified_row_error(const Camera& left, const Camera& right, const Rectification& r,
                           const std::vector<View>& vl, const std::vector<View>& vr) {
  double sum = 0;
  size_t n = 0;
  const int axis = r.vertical ? 0 : 1;
  for (size_t v = 0; v < vl.size() && v < vr.size(); ++v)
    for (size_t i = 0; i < vl[v].image.size() && i < vr[v].image.size(); ++i) {
      const Vec2 a = rectify_point(left, r.R1, r.P1, vl[v].image[i]);
      const Vec2 b = rectify_point(right, r.R2, r.P2, vr[v].image[i]);
      sum += std::abs(a[axis] - b[axis]);
      ++n;
    }
  return n ? sum / n : 0;
}

}  // namespace px::calib
