#include "sfm/model_io.h"

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <sstream>

#include "core/error.h"
#include "core/fs.h"
#include "core/limits.h"
#include "core/log.h"
#include "io/bytes.h"

namespace fs = std::filesystem;

namespace px::sfm {

namespace {

using io::detail::Reader;
using io::detail::Writer;

constexpr uint64_t kNoPointBin = ~uint64_t(0);  // COLMAP's kInvalidPoint3DId

std::string file_in(const std::string& dir, const char* name) { return (fs::path(dir) / name).string(); }

// The registered images, checked so that both writers emit a readable model.
std::vector<const Image*> registered(const Reconstruction& rec, const std::string& dir) {
  std::vector<const Image*> out;
  for (const auto& [id, im] : rec.images) {
    if (!im.registered) continue;
    std::string where = strf("image %u", id);
    if (im.name.empty() || im.name.find_first_of("\n\r") != std::string::npos ||
        im.name.find('\0') != std::string::npos || std::isspace((unsigned char)im.name.front()) ||
        std::isspace((unsigned char)im.name.back()))
      fail(dir, where + ": name '" + im.name + "' cannot be stored in a COLMAP model");
    if (!rec.cameras.count(im.camera_id))
      fail(dir, where + strf(": camera %u is not in the model", im.camera_id));
    if (!im.point3D_ids.empty() && im.point3D_ids.size() != im.points2D.size())
      fail(dir,
           where + strf(": %zu point3D_ids for %zu points2D", im.point3D_ids.size(), im.points2D.size()));
    out.push_back(&im);
  }
  return out;
}

int64_t point_of(const Image& im, size_t i) { return im.point3D_ids.empty() ? kNoPoint : im.point3D_ids[i]; }

void write_text(const std::string& path, const std::string& text) {
  write_atomic(path, [&](const fs::path& tmp) {
    std::ofstream f(tmp, std::ios::binary);
    f << text;
    close_checked(f, path);
  });
}

// Every track element must point at a registered image's point2D that names the point, and
// every observation a registered image names must be in that point's track. `images` and
// `points` name the files (or the folder being written) in errors.
void check_tracks(const Reconstruction& rec, const std::string& images, const std::string& points) {
  size_t observations = 0, elements = 0;
  for (const auto& [id, im] : rec.images) {
    if (!im.registered) continue;
    for (size_t i = 0; i < im.points2D.size(); ++i) {
      int64_t pid = point_of(im, i);
      if (pid == kNoPoint) continue;
      if (!rec.points.count(pid))
        fail(images, strf("image %u: point2D %zu: POINT3D_ID %lld is not a 3D point", id, i, (long long)pid));
      ++observations;
    }
  }
  for (const auto& [pid, p] : rec.points)
    for (const TrackElement& t : p.track) {
      auto it = rec.images.find(t.image_id);
      std::string where = strf("point %lld: track (%u, %u)", (long long)pid, t.image_id, t.point2D_idx);
      if (it == rec.images.end() || !it->second.registered)
        fail(points, where + ": IMAGE_ID is not an image");
      const Image& im = it->second;
      if (t.point2D_idx >= im.points2D.size())
        fail(points, where + strf(": POINT2D_IDX is past the image's %zu points", im.points2D.size()));
      if (point_of(im, t.point2D_idx) != pid)
        fail(points,
             where + strf(": the image's point2D names point %lld", (long long)point_of(im, t.point2D_idx)));
      ++elements;
    }
  if (observations != elements)
    fail(points,
         strf("track: %zu track elements for %zu observations in the images", elements, observations));
}

int64_t next_point_id(const Reconstruction& rec) {
  return rec.points.empty() ? 1 : rec.points.rbegin()->first + 1;
}

CameraModel model_of_id(int64_t id, const std::string& file, const std::string& where) {
  if (id < 0 || id > int(CameraModel::opencv))
    fail(file, where + strf(": model id %lld is not supported", (long long)id));
  return CameraModel(id);
}

// ---------------------------------------------------------------- text parsing

// One line's whitespace-separated fields; errors name the file, line and field.
class Fields {
 public:
  Fields(const std::string& file, int line, const std::string& text)
      : file_(file), line_(line), text_(text) {}
  bool done() {
    skip();
    return pos_ >= text_.size();
  }
  double real(const char* field) {
    std::string t = token(field);
    char* end = nullptr;
    errno = 0;
    double v = std::strtod(t.c_str(), &end);
    if (*end || errno == ERANGE) bad(field, "'" + t + "' is not a number");
    return v;
  }
  int64_t integer(const char* field, int64_t lo, int64_t hi) {
    std::string t = token(field);
    char* end = nullptr;
    errno = 0;
    long long v = std::strtoll(t.c_str(), &end, 10);
    if (*end || errno == ERANGE) bad(field, "'" + t + "' is not an integer");
    if (v < lo || v > hi) bad(field, strf("%lld is out of range", v));
    return v;
  }
  std::string word(const char* field) { return token(field); }
  std::string rest(const char* field) {  // the remainder, trimmed (image names may hold spaces)
    skip();
    size_t e = text_.find_last_not_of(" \t");
    if (pos_ >= text_.size()) bad(field, "missing");
    std::string r = text_.substr(pos_, e + 1 - pos_);
    pos_ = text_.size();
    return r;
  }
  [[noreturn]] void bad(const char* field, const std::string& what) const {
    fail(file_, strf("line %d: %s: ", line_, field) + what);
  }

 private:
  void skip() {
    while (pos_ < text_.size() && (text_[pos_] == ' ' || text_[pos_] == '\t')) ++pos_;
  }
  std::string token(const char* field) {
    skip();
    if (pos_ >= text_.size()) bad(field, "missing");
    size_t s = pos_;
    while (pos_ < text_.size() && text_[pos_] != ' ' && text_[pos_] != '\t') ++pos_;
    return text_.substr(s, pos_ - s);
  }
  const std::string& file_;
  int line_;
  const std::string& text_;
  size_t pos_ = 0;
};

struct Line {
  int number;
  std::string text;
};

// All lines (CR stripped), numbered from 1.
std::vector<Line> lines_of(const std::string& file) {
  std::istringstream in(read_text(file));
  std::vector<Line> out;
  std::string s;
  for (int n = 1; std::getline(in, s); ++n) {
    if (!s.empty() && s.back() == '\r') s.pop_back();
    out.push_back({n, s});
  }
  return out;
}

bool blank_or_comment(const std::string& s) {
  size_t i = s.find_first_not_of(" \t");
  return i == std::string::npos || s[i] == '#';
}

constexpr int64_t kU32 = 0xffffffffll;

}  // namespace

// ---------------------------------------------------------------- text

void write_model_text(const std::string& dir, const Reconstruction& rec) {
  std::vector<const Image*> images = registered(rec, dir);
  check_tracks(rec, dir, dir);
  fs::create_directories(dir);
  std::string c =
      "# Camera list with one line of data per camera:\n"
      "#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n";
  c += strf("# Number of cameras: %zu\n", rec.cameras.size());
  for (const auto& [id, cam] : rec.cameras) {
    c += strf("%u %s %d %d", id, model_name(cam.model), cam.width, cam.height);
    for (double p : cam.params) c += strf(" %.17g", p);
    c += "\n";
  }
  size_t observations = 0, elements = 0;
  for (const Image* im : images)
    for (size_t i = 0; i < im->points2D.size(); ++i) observations += point_of(*im, i) != kNoPoint;
  for (const auto& [pid, p] : rec.points) elements += p.track.size();
  std::string m =
      "# Image list with two lines of data per image:\n"
      "#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n"
      "#   POINTS2D[] as (X, Y, POINT3D_ID)\n";
  m += strf("# Number of images: %zu, mean observations per image: %.17g\n", images.size(),
            images.empty() ? 0.0 : double(observations) / images.size());
  for (const Image* im : images) {
    const Eigen::Quaterniond& q = im->pose.q;
    const Vec3& t = im->pose.t;
    m += strf("%u %.17g %.17g %.17g %.17g %.17g %.17g %.17g %u %s\n", im->id, q.w(), q.x(), q.y(), q.z(),
              t.x(), t.y(), t.z(), im->camera_id, im->name.c_str());
    for (size_t i = 0; i < im->points2D.size(); ++i)
      m += strf(i ? " %.17g %.17g %lld" : "%.17g %.17g %lld", im->points2D[i].x(), im->points2D[i].y(),
                (long long)point_of(*im, i));
    m += "\n";
  }
  std::string p =
      "# 3D point list with one line of data per point:\n"
      "#   POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] as (IMAGE_ID, POINT2D_IDX)\n";
  p += strf("# Number of points: %zu, mean track length: %.17g\n", rec.points.size(),
            rec.points.empty() ? 0.0 : double(elements) / rec.points.size());
  for (const auto& [pid, pt] : rec.points) {
    p += strf("%lld %.17g %.17g %.17g %d %d %d %.17g", (long long)pid, pt.xyz.x(), pt.xyz.y(), pt.xyz.z(),
              pt.rgb[0], pt.rgb[1], pt.rgb[2], pt.error);
    for (const TrackElement& t : pt.track) p += strf(" %u %u", t.image_id, t.point2D_idx);
    p += "\n";
  }
  write_text(file_in(dir, "cameras.txt"), c);
  write_text(file_in(dir, "images.txt"), m);
  write_text(file_in(dir, "points3D.txt"), p);
}

Reconstruction read_model_text(const std::string& dir) {
  Reconstruction rec;
  const std::string cf = file_in(dir, "cameras.txt"), imf = file_in(dir, "images.txt"),
                    pf = file_in(dir, "points3D.txt");
  for (const Line& l : lines_of(cf)) {
    if (blank_or_comment(l.text)) continue;
    Fields f(cf, l.number, l.text);
    Camera c;
    c.id = uint32_t(f.integer("CAMERA_ID", 0, kU32));
    std::string model = f.word("MODEL");
    c.model = parse_model(model, strf("%s: line %d: MODEL", cf.c_str(), l.number));
    c.width = int(f.integer("WIDTH", 1, 1 << 30));
    c.height = int(f.integer("HEIGHT", 1, 1 << 30));
    for (int i = 0; i < model_params(c.model); ++i) c.params.push_back(f.real("PARAMS"));
    if (!f.done()) f.bad("PARAMS", strf("more than the %d of %s", model_params(c.model), model.c_str()));
    c.prior_focal = true;  // a model's focal has been estimated
    if (!rec.cameras.emplace(c.id, c).second) f.bad("CAMERA_ID", strf("%u appears twice", c.id));
  }
  // Two lines per image; the POINTS2D line may be empty, so only comments and blanks before a
  // header line are skipped.
  std::vector<Line> lines = lines_of(imf);
  for (size_t i = 0; i < lines.size(); ++i) {
    if (blank_or_comment(lines[i].text)) continue;
    Fields f(imf, lines[i].number, lines[i].text);
    Image im;
    im.id = uint32_t(f.integer("IMAGE_ID", 0, kU32));
    double q[4], t[3];
    const char* qn[4] = {"QW", "QX", "QY", "QZ"};
    const char* tn[3] = {"TX", "TY", "TZ"};
    for (int k = 0; k < 4; ++k) q[k] = f.real(qn[k]);
    for (int k = 0; k < 3; ++k) t[k] = f.real(tn[k]);
    im.pose.q = Eigen::Quaterniond(q[0], q[1], q[2], q[3]);
    im.pose.t = Vec3(t[0], t[1], t[2]);
    im.camera_id = uint32_t(f.integer("CAMERA_ID", 0, kU32));
    if (!rec.cameras.count(im.camera_id)) f.bad("CAMERA_ID", strf("%u is not in cameras.txt", im.camera_id));
    im.name = f.rest("NAME");
    im.registered = true;
    if (i + 1 < lines.size()) {
      const Line& l2 = lines[++i];
      Fields g(imf, l2.number, l2.text);
      while (!g.done()) {
        double x = g.real("POINTS2D.X");
        double y = g.real("POINTS2D.Y");
        im.points2D.emplace_back(x, y);
        im.point3D_ids.push_back(g.integer("POINTS2D.POINT3D_ID", -1, std::numeric_limits<int64_t>::max()));
      }
    }
    if (!rec.images.emplace(im.id, std::move(im)).second) f.bad("IMAGE_ID", "appears twice");
  }
  for (const Line& l : lines_of(pf)) {
    if (blank_or_comment(l.text)) continue;
    Fields f(pf, l.number, l.text);
    int64_t pid = f.integer("POINT3D_ID", 0, std::numeric_limits<int64_t>::max());
    Point3D p;
    p.xyz.x() = f.real("X");
    p.xyz.y() = f.real("Y");
    p.xyz.z() = f.real("Z");
    p.rgb[0] = uint8_t(f.integer("R", 0, 255));
    p.rgb[1] = uint8_t(f.integer("G", 0, 255));
    p.rgb[2] = uint8_t(f.integer("B", 0, 255));
    p.error = f.real("ERROR");
    while (!f.done()) {
      TrackElement t;
      t.image_id = uint32_t(f.integer("TRACK.IMAGE_ID", 0, kU32));
      t.point2D_idx = uint32_t(f.integer("TRACK.POINT2D_IDX", 0, kU32));
      p.track.push_back(t);
    }
    if (!rec.points.emplace(pid, std::move(p)).second) f.bad("POINT3D_ID", "appears twice");
  }
  check_tracks(rec, imf, pf);
  rec.next_point_id = next_point_id(rec);
  return rec;
}

// ---------------------------------------------------------------- binary

namespace {

Reader open_bin(const std::string& file, std::vector<uint8_t>& bytes) {
  bytes = read_file(file);
  return Reader{bytes.data(), bytes.size(), 0, file};
}

// A count of records of at least `min_bytes` each, checked against what is left before any
// allocation trusts it.
uint64_t count(Reader& r, const char* field, uint64_t min_bytes) {
  uint64_t n = r.get<uint64_t>(field);
  limits::check_count(r.file, field, n, min_bytes, r.size - r.pos);
  return n;
}

std::string cstring(Reader& r, const char* field) {
  const void* z = std::memchr(r.data + r.pos, 0, r.size - r.pos);
  if (!z) fail(r.file, std::string(field) + ": truncated (no terminating NUL)");
  size_t n = size_t(static_cast<const uint8_t*>(z) - (r.data + r.pos));
  std::string s = r.str(n, field);
  r.skip(1, field);
  return s;
}

void at_end(const Reader& r) {
  if (r.pos != r.size) fail(r.file, strf("%zu bytes of trailing data after the last record", r.size - r.pos));
}

}  // namespace

void write_model_binary(const std::string& dir, const Reconstruction& rec) {
  std::vector<const Image*> images = registered(rec, dir);
  check_tracks(rec, dir, dir);
  fs::create_directories(dir);
  Writer c;
  c.put<uint64_t>(rec.cameras.size());
  for (const auto& [id, cam] : rec.cameras) {
    c.put<uint32_t>(id);
    c.put<int32_t>(int32_t(cam.model));
    c.put<uint64_t>(uint64_t(cam.width));
    c.put<uint64_t>(uint64_t(cam.height));
    for (double p : cam.params) c.put<double>(p);
  }
  Writer m;
  m.put<uint64_t>(images.size());
  for (const Image* im : images) {
    m.put<uint32_t>(im->id);
    for (double v : {im->pose.q.w(), im->pose.q.x(), im->pose.q.y(), im->pose.q.z()}) m.put<double>(v);
    for (int k = 0; k < 3; ++k) m.put<double>(im->pose.t[k]);
    m.put<uint32_t>(im->camera_id);
    m.put_str(im->name, im->name.size() + 1);  // NUL-terminated
    m.put<uint64_t>(im->points2D.size());
    for (size_t i = 0; i < im->points2D.size(); ++i) {
      m.put<double>(im->points2D[i].x());
      m.put<double>(im->points2D[i].y());
      int64_t pid = point_of(*im, i);
      m.put<uint64_t>(pid == kNoPoint ? kNoPointBin : uint64_t(pid));
    }
  }
  Writer p;
  p.put<uint64_t>(rec.points.size());
  for (const auto& [pid, pt] : rec.points) {
    p.put<uint64_t>(uint64_t(pid));
    for (int k = 0; k < 3; ++k) p.put<double>(pt.xyz[k]);
    for (int k = 0; k < 3; ++k) p.put<uint8_t>(pt.rgb[k]);
    p.put<double>(pt.error);
    p.put<uint64_t>(pt.track.size());
    for (const TrackElement& t : pt.track) {
      p.put<uint32_t>(t.image_id);
      p.put<uint32_t>(t.point2D_idx);
    }
  }
  io::detail::save_bytes(file_in(dir, "cameras.bin"), c.buf);
  io::detail::save_bytes(file_in(dir, "images.bin"), m.buf);
  io::detail::save_bytes(file_in(dir, "points3D.bin"), p.buf);
}

Reconstruction read_model_binary(const std::string& dir) {
  Reconstruction rec;
  std::vector<uint8_t> cb, mb, pb;
  Reader c = open_bin(file_in(dir, "cameras.bin"), cb);
  for (uint64_t n = count(c, "num_cameras", 24); n--;) {
    Camera cam;
    cam.id = c.get<uint32_t>("camera_id");
    std::string where = strf("camera %u", cam.id);
    cam.model = model_of_id(c.get<int32_t>("model_id"), c.file, where);
    uint64_t w = c.get<uint64_t>("width"), h = c.get<uint64_t>("height");
    if (w < 1 || h < 1 || w > (1u << 30) || h > (1u << 30))
      fail(c.file, where + strf(": width/height %llux%llu is out of range", (unsigned long long)w,
                                (unsigned long long)h));
    cam.width = int(w), cam.height = int(h);
    for (int i = 0; i < model_params(cam.model); ++i) cam.params.push_back(c.get<double>("params"));
    cam.prior_focal = true;
    if (!rec.cameras.emplace(cam.id, cam).second) fail(c.file, where + ": camera_id appears twice");
  }
  at_end(c);

  Reader m = open_bin(file_in(dir, "images.bin"), mb);
  for (uint64_t n = count(m, "num_reg_images", 4 + 56 + 4 + 1 + 8); n--;) {
    Image im;
    im.id = m.get<uint32_t>("image_id");
    std::string where = strf("image %u", im.id);
    double q[4];
    for (double& v : q) v = m.get<double>("qvec");
    im.pose.q = Eigen::Quaterniond(q[0], q[1], q[2], q[3]);
    for (int k = 0; k < 3; ++k) im.pose.t[k] = m.get<double>("tvec");
    im.camera_id = m.get<uint32_t>("camera_id");
    if (!rec.cameras.count(im.camera_id))
      fail(m.file, where + strf(": camera_id %u is not in cameras.bin", im.camera_id));
    im.name = cstring(m, "name");
    im.registered = true;
    uint64_t n2 = count(m, "num_points2D", 24);
    im.points2D.reserve(n2);
    im.point3D_ids.reserve(n2);
    for (uint64_t i = 0; i < n2; ++i) {
      double x = m.get<double>("points2D.x"), y = m.get<double>("points2D.y");
      uint64_t pid = m.get<uint64_t>("points2D.point3D_id");
      if (pid != kNoPointBin && pid > uint64_t(std::numeric_limits<int64_t>::max()))
        fail(m.file, where + strf(": point3D_id %llu is out of range", (unsigned long long)pid));
      im.points2D.emplace_back(x, y);
      im.point3D_ids.push_back(pid == kNoPointBin ? kNoPoint : int64_t(pid));
    }
    if (!rec.images.emplace(im.id, std::move(im)).second) fail(m.file, where + ": image_id appears twice");
  }
  at_end(m);

  Reader p = open_bin(file_in(dir, "points3D.bin"), pb);
  for (uint64_t n = count(p, "num_points", 8 + 24 + 3 + 8 + 8); n--;) {
    uint64_t id = p.get<uint64_t>("point3D_id");
    if (id > uint64_t(std::numeric_limits<int64_t>::max()))
      fail(p.file, strf("point3D_id %llu is out of range", (unsigned long long)id));
    Point3D pt;
    for (int k = 0; k < 3; ++k) pt.xyz[k] = p.get<double>("xyz");
    for (int k = 0; k < 3; ++k) pt.rgb[k] = p.get<uint8_t>("rgb");
    pt.error = p.get<double>("error");
    uint64_t nt = count(p, "track_length", 8);
    pt.track.resize(nt);
    for (TrackElement& t : pt.track) {
      t.image_id = p.get<uint32_t>("track.image_id");
      t.point2D_idx = p.get<uint32_t>("track.point2D_idx");
    }
    if (!rec.points.emplace(int64_t(id), std::move(pt)).second)
      fail(p.file, strf("point %llu: point3D_id appears twice", (unsigned long long)id));
  }
  at_end(p);
  check_tracks(rec, m.file, p.file);
  rec.next_point_id = next_point_id(rec);
  return rec;
}

Reconstruction read_model(const std::string& dir) {
  if (fs::exists(file_in(dir, "cameras.txt"))) return read_model_text(dir);
  if (fs::exists(file_in(dir, "cameras.bin"))) return read_model_binary(dir);
  fail(dir, "no COLMAP model (cameras.txt or cameras.bin) in this folder");
}

// ---------------------------------------------------------------- io::CameraSet

io::CameraSet to_camera_set(const Reconstruction& rec) {
  io::CameraSet set;
  std::map<uint32_t, int> index;
  for (const auto& [id, c] : rec.cameras) {
    io::Intrinsics k;
    k.width = c.width, k.height = c.height;
    k.fx = c.fx(), k.fy = c.fy(), k.cx = c.cx(), k.cy = c.cy();
    const auto& p = c.params;
    switch (c.model) {
      case CameraModel::simple_radial:
        k.dist.k1 = p[3];
        break;
      case CameraModel::radial:
        k.dist.k1 = p[3], k.dist.k2 = p[4];
        break;
      case CameraModel::opencv:
        k.dist.k1 = p[4], k.dist.k2 = p[5], k.dist.p1 = p[6], k.dist.p2 = p[7];
        break;
      default:
        break;
    }
    index[id] = int(set.intrinsics.size());
    set.intrinsics.push_back(k);
  }
  for (const auto& [id, im] : rec.images) {
    if (!im.registered) continue;
    io::CameraView v;
    v.name = im.name;
    v.id = int(id);
    auto k = index.find(im.camera_id);
    if (k == index.end())
      throw Error(strf("image %u: camera %u is not in the reconstruction", id, im.camera_id));
    v.intrinsics = k->second;
    Eigen::Matrix4d w2c = Eigen::Matrix4d::Identity();
    w2c.topLeftCorner<3, 3>() = im.pose.R();
    w2c.topRightCorner<3, 1>() = im.pose.t;
    v.c2w = w2c.inverse();
    set.views.push_back(v);
  }
  for (const auto& [pid, p] : rec.points) {
    io::Point3 q;
    q.xyz = p.xyz;
    std::copy(p.rgb, p.rgb + 3, q.rgb);
    q.error = p.error;
    set.points.push_back(q);
  }
  return set;
}

namespace {

// The rotation taking unit vector a to unit vector b (Rodrigues); a = -b turns half a circle about
// an axis normal to a.
Mat3 rotation_between(const Vec3& a, const Vec3& b) {
  const double c = a.dot(b);
  if (c < -1 + 1e-10) {
    Vec3 axis = a.cross(Vec3::UnitX());
    if (axis.norm() < 1e-6) axis = a.cross(Vec3::UnitY());
    return Eigen::AngleAxisd(M_PI, axis.normalized()).toRotationMatrix();
  }
  return Eigen::Quaterniond::FromTwoVectors(a, b).toRotationMatrix();
}

// colmap2nerf's world (docs/formats.md): x_new = s * M * (x - c) with M the axis swap
// (x, y, z) -> (y, x, -z) then the rotation of the mean camera up onto +z, c the weighted
// closest point of approach of the optical axes, s = 4 / the mean camera distance from c.
void to_nerf_world(io::CameraSet& set) {
  const Mat3 swap = (Mat3() << 0, 1, 0, 1, 0, 0, 0, 0, -1).finished();
  Vec3 up = Vec3::Zero();
  for (const io::CameraView& v : set.views) up -= swap * v.c2w.block<3, 1>(0, 1);  // OpenCV y is down
  const Mat3 M = (up.norm() > 0 ? rotation_between(up.normalized(), Vec3::UnitZ()) : Mat3::Identity()) * swap;
  // Each pair of optical axes: the midpoint of their closest points (clamped to in front of both
  // cameras), weighted by the squared sine of the angle between them.
  Vec3 c = Vec3::Zero();
  double total = 0;
  for (size_t i = 0; i < set.views.size(); ++i)
    for (size_t j = i + 1; j < set.views.size(); ++j) {
      const Vec3 oa = set.views[i].c2w.block<3, 1>(0, 3), ob = set.views[j].c2w.block<3, 1>(0, 3);
      const Vec3 da = set.views[i].c2w.block<3, 1>(0, 2).normalized();
      const Vec3 db = set.views[j].c2w.block<3, 1>(0, 2).normalized();
      const Vec3 n = da.cross(db);
      const double w = n.squaredNorm();
      if (w <= 1e-5) continue;  // nearly parallel axes say nothing about the centre
      const Vec3 d = ob - oa;
      const double ta = std::max(0.0, d.cross(db).dot(n) / w), tb = std::max(0.0, d.cross(da).dot(n) / w);
      c += w * 0.5 * (oa + ta * da + ob + tb * db);
      total += w;
    }
  if (total > 0) c /= total;
  double mean = 0;
  for (const io::CameraView& v : set.views) mean += (v.c2w.block<3, 1>(0, 3) - c).norm() / set.views.size();
  const double s = mean > 0 ? 4.0 / mean : 1.0;
  for (io::CameraView& v : set.views) {
    v.c2w.block<3, 3>(0, 0) = M * v.c2w.block<3, 3>(0, 0);
    v.c2w.block<3, 1>(0, 3) = s * (M * (v.c2w.block<3, 1>(0, 3) - c));
  }
  for (io::Point3& p : set.points) p.xyz = s * (M * (p.xyz - c));
}

}  // namespace

void write_transforms_json(const std::string& path, const Reconstruction& rec, const std::string& image_dir) {
  io::CameraSet set = to_camera_set(rec);
  if (set.views.empty()) fail(path, "frames: no registered images");
  to_nerf_world(set);
  set.aabb_scale = 16;  // what `nerf train` assumes for a COLMAP model
  fs::path base = fs::absolute(fs::path(path)).parent_path().lexically_normal();
  std::vector<int> all;
  for (io::CameraView& v : set.views) {
    v.name = (fs::absolute(fs::path(image_dir) / v.name).lexically_normal())
                 .lexically_relative(base)
                 .generic_string();
    all.push_back(int(all.size()));
  }
  io::write_transforms_json(path, set, all);
}

}  // namespace px::sfm
