// PLY (Turk 1994): header of elements and typed properties, then ascii or
// binary data. The vertex element feeds the point cloud, "face" the
// triangles; every other element is parsed only to be skipped.
#include <algorithm>
#include <charconv>
#include <cmath>
#include <sstream>

#include "core/error.h"
#include "core/fs.h"
#include "core/limits.h"
#include "core/log.h"
#include "io/bytes.h"
#include "io/points_io.h"

namespace px::io {
using detail::Reader;
namespace {

enum class T { i8, u8, i16, u16, i32, u32, f32, f64 };

bool parse_type(const std::string& s, T& t) {
  static const std::pair<const char*, T> names[] = {
      {"char", T::i8},   {"int8", T::i8},     {"uchar", T::u8},   {"uint8", T::u8},
      {"short", T::i16}, {"int16", T::i16},   {"ushort", T::u16}, {"uint16", T::u16},
      {"int", T::i32},   {"int32", T::i32},   {"uint", T::u32},   {"uint32", T::u32},
      {"float", T::f32}, {"float32", T::f32}, {"double", T::f64}, {"float64", T::f64}};
  for (auto& [n, v] : names)
    if (s == n) {
      t = v;
      return true;
    }
  return false;
}

size_t type_bytes(T t) {
  switch (t) {
    case T::i8:
    case T::u8:
      return 1;
    case T::i16:
    case T::u16:
      return 2;
    case T::f64:
      return 8;
    default:
      return 4;
  }
}

struct Prop {
  std::string name;
  T type = T::f32;
  bool list = false;
  T count_type = T::u8;
};
struct Element {
  std::string name;
  uint64_t count = 0;
  std::vector<Prop> props;
};

// Reads one value of a type from ascii tokens or binary bytes.
struct Source {
  bool ascii;
  Reader r;
  const char* p = nullptr;
  const char* end = nullptr;

  double next(T t, const char* what) {
    if (ascii) {
      while (p < end && (*p == ' ' || *p == '\t' || *p == '\n' || *p == '\r')) ++p;
      if (p >= end) fail(r.file, strf("%s: truncated ascii data", what));
      double v;
      auto res = std::from_chars(p, end, v);
      if (res.ec != std::errc())
        fail(r.file,
             strf("%s: bad number near byte %zu", what, size_t(p - reinterpret_cast<const char*>(r.data))));
      p = res.ptr;
      return v;
    }
    switch (t) {
      case T::i8:
        return r.get<int8_t>(what);
      case T::u8:
        return r.get<uint8_t>(what);
      case T::i16:
        return r.get<int16_t>(what);
      case T::u16:
        return r.get<uint16_t>(what);
      case T::i32:
        return r.get<int32_t>(what);
      case T::u32:
        return r.get<uint32_t>(what);
      case T::f32:
        return r.get<float>(what);
      case T::f64:
        return r.get<double>(what);
    }
    return 0;
  }
};

double colour_scale(T t) {
  switch (t) {
    case T::u8:
    case T::i8:
      return 1.0 / 255.0;
    case T::u16:
    case T::i16:
      return 1.0 / 65535.0;
    case T::u32:
    case T::i32:
      return 1.0 / 4294967295.0;
    default:
      return 1.0;
  }
}

}  // namespace

PointCloud read_ply(const std::string& path) {
  auto bytes = read_file(path);
  std::string_view all(reinterpret_cast<const char*>(bytes.data()), bytes.size());
  if (all.substr(0, 3) != "ply") fail(path, "header: not a PLY file (no 'ply' magic)");
  size_t hdr_end = all.find("end_header");
  if (hdr_end == std::string::npos) fail(path, "header: end_header missing");
  size_t data_start = all.find('\n', hdr_end);
  data_start = data_start == std::string::npos ? bytes.size() : data_start + 1;

  std::istringstream hs{std::string(all.substr(0, hdr_end))};
  std::string line, fmt;
  std::vector<Element> els;
  while (std::getline(hs, line)) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    std::istringstream ls(line);
    std::string kw;
    ls >> kw;
    if (kw == "format") {
      ls >> fmt;
    } else if (kw == "element") {
      Element e;
      if (!(ls >> e.name >> e.count)) fail(path, "header: element: bad line '" + line + "'");
      els.push_back(e);
    } else if (kw == "property") {
      if (els.empty()) fail(path, "header: property before any element");
      Prop pr;
      std::string a;
      ls >> a;
      if (a == "list") {
        std::string ct, it;
        ls >> ct >> it >> pr.name;
        pr.list = true;
        if (!parse_type(ct, pr.count_type) || !parse_type(it, pr.type))
          fail(path, "header: property: bad list type in '" + line + "'");
      } else {
        ls >> pr.name;
        if (!parse_type(a, pr.type)) fail(path, "header: property: unknown type '" + a + "'");
      }
      if (pr.name.empty()) fail(path, "header: property: missing name");
      els.back().props.push_back(pr);
    }
  }
  Source src{fmt == "ascii",
             Reader{bytes.data(), bytes.size(), data_start, path, fmt == "binary_big_endian"}};
  if (fmt != "ascii" && fmt != "binary_little_endian" && fmt != "binary_big_endian")
    fail(path, "header: format: '" + fmt + "' is not ascii/binary_little_endian/binary_big_endian");
  src.p = all.data() + data_start;
  src.end = all.data() + all.size();

  PointCloud pc;
  for (auto& e : els) {
    // Absurd counts are refused before reserving (core/limits.h): a binary record takes its
    // properties' bytes (a list at least its count), an ASCII one two bytes a property.
    uint64_t min_bytes = 0;
    for (const Prop& pr : e.props)
      min_bytes += fmt == "ascii" ? 2 : type_bytes(pr.list ? pr.count_type : pr.type);
    limits::check_count(path, "element " + e.name, e.count, min_bytes,
                        bytes.size() - std::min(bytes.size(), data_start));
    bool vertex = e.name == "vertex", face = e.name == "face";
    if (vertex) {
      enum Sink { X, Y, Z, NX, NY, NZ, R, G, B, I, F, SKIP };
      std::vector<int> sink(e.props.size());
      std::vector<double> cscale(e.props.size(), 1.0);
      std::vector<size_t> field_of(e.props.size());
      bool have[3] = {false, false, false}, col = false, nrm = false, inten = false;
      for (size_t k = 0; k < e.props.size(); ++k) {
        auto& n = e.props[k].name;
        int s = SKIP;
        if (e.props[k].list) s = SKIP;
        else if (n == "x") s = X;
        else if (n == "y") s = Y;
        else if (n == "z") s = Z;
        else if (n == "nx" || n == "normal_x") s = NX;
        else if (n == "ny" || n == "normal_y") s = NY;
        else if (n == "nz" || n == "normal_z") s = NZ;
        else if (n == "red" || n == "r" || n == "diffuse_red") s = R;
        else if (n == "green" || n == "g" || n == "diffuse_green") s = G;
        else if (n == "blue" || n == "b" || n == "diffuse_blue") s = B;
        else if (n == "intensity") s = I;
        else {
          s = F;
          field_of[k] = pc.fields.size();
          pc.fields.push_back({n, {}});
        }
        if (s <= Z) have[s] = true;
        if (s >= NX && s <= NZ) nrm = true;
        if (s >= R && s <= B) {
          col = true;
          cscale[k] = colour_scale(e.props[k].type);
        }
        if (s == I) inten = true;
        sink[k] = s;
      }
      if (!have[0] || !have[1] || !have[2]) fail(path, "element vertex: properties x, y and z are required");
      size_t n = e.count;
      pc.positions.assign(n, Eigen::Vector3d::Zero());
      if (col) pc.colors.assign(n, Eigen::Vector3f::Zero());
      if (nrm) pc.normals.assign(n, Eigen::Vector3f::Zero());
      if (inten) pc.intensity.assign(n, 0.f);
      for (auto& f : pc.fields) f.values.assign(n, 0.0);
      for (size_t i = 0; i < n; ++i) {
        for (size_t k = 0; k < e.props.size(); ++k) {
          const Prop& pr = e.props[k];
          if (pr.list) {
            double c = src.next(pr.count_type, "element vertex: list count");
            if (c < 0 || c > 1e6) fail(path, "element vertex: bad list count");
            for (int j = 0; j < int(c); ++j) src.next(pr.type, "element vertex: list");
            continue;
          }
          double v = src.next(pr.type, "element vertex");
          switch (sink[k]) {
            case X:
            case Y:
            case Z:
              pc.positions[i][sink[k] - X] = v;
              break;
            case NX:
            case NY:
            case NZ:
              pc.normals[i][sink[k] - NX] = float(v);
              break;
            case R:
            case G:
            case B:
              pc.colors[i][sink[k] - R] = float(v * cscale[k]);
              break;
            case I:
              pc.intensity[i] = float(v);
              break;
            case F:
              pc.fields[field_of[k]].values[i] = v;
              break;
            default:
              break;
          }
        }
      }
    } else {
      int idx_prop = -1;
      if (face)
        for (size_t k = 0; k < e.props.size(); ++k)
          if (e.props[k].list && (e.props[k].name == "vertex_indices" || e.props[k].name == "vertex_index"))
            idx_prop = int(k);
      std::string what = "element " + e.name;
      std::vector<uint32_t> poly;
      for (uint64_t i = 0; i < e.count; ++i) {
        for (size_t k = 0; k < e.props.size(); ++k) {
          const Prop& pr = e.props[k];
          if (!pr.list) {
            src.next(pr.type, what.c_str());
            continue;
          }
          double c = src.next(pr.count_type, what.c_str());
          if (c < 0 || c > 1e6) fail(path, what + ": bad list count");
          poly.clear();
          for (int j = 0; j < int(c); ++j) {
            double v = src.next(pr.type, what.c_str());
            if (int(k) == idx_prop) {
              if (v < 0 || v >= 4294967295.0) fail(path, what + ": negative or huge vertex index");
              poly.push_back(uint32_t(v));
            }
          }
          for (size_t j = 2; int(k) == idx_prop && j < poly.size(); ++j)
            pc.triangles.push_back({poly[0], poly[j - 1], poly[j]});
        }
      }
    }
  }
  pc.width = uint32_t(pc.size());
  pc.validate(path);
  return pc;
}

void write_ply(const std::string& path, const PointCloud& pc, PlyFormat fmt) {
  pc.validate(path);
  detail::warn_las_records_dropped(path, pc, "PLY");
  std::string h = "ply\nformat ";
  h += fmt == PlyFormat::ascii       ? "ascii"
       : fmt == PlyFormat::binary_le ? "binary_little_endian"
                                     : "binary_big_endian";
  h += " 1.0\ncomment written by parallax\n";
  h += strf("element vertex %zu\nproperty double x\nproperty double y\nproperty double z\n", pc.size());
  if (pc.has_normals()) h += "property float nx\nproperty float ny\nproperty float nz\n";
  if (pc.has_colors()) h += "property uchar red\nproperty uchar green\nproperty uchar blue\n";
  if (pc.has_intensity()) h += "property float intensity\n";
  for (auto& f : pc.fields) {
    if (f.name.find_first_of(" \t\n") != std::string::npos)
      fail(path, "field '" + f.name + "': name contains whitespace");
    h += "property double " + f.name + "\n";
  }
  if (!pc.triangles.empty())
    h += strf("element face %zu\nproperty list uchar int vertex_indices\n", pc.triangles.size());
  h += "end_header\n";

  std::vector<uint8_t> out(h.begin(), h.end());
  bool be = fmt == PlyFormat::binary_be;
  auto put = [&](auto v) {
    if (be) v = detail::Reader::swap(v);
    uint8_t b[sizeof(v)];
    std::memcpy(b, &v, sizeof(v));
    out.insert(out.end(), b, b + sizeof(v));
  };
  auto q8 = [](float c) { return uint8_t(std::lround(std::clamp(c, 0.f, 1.f) * 255.f)); };
  std::string line;
  for (size_t i = 0; i < pc.size(); ++i) {
    const auto& p = pc.positions[i];
    if (fmt == PlyFormat::ascii) {
      line = strf("%.17g %.17g %.17g", p.x(), p.y(), p.z());
      if (pc.has_normals())
        line += strf(" %.9g %.9g %.9g", pc.normals[i].x(), pc.normals[i].y(), pc.normals[i].z());
      if (pc.has_colors())
        line += strf(" %d %d %d", q8(pc.colors[i].x()), q8(pc.colors[i].y()), q8(pc.colors[i].z()));
      if (pc.has_intensity()) line += strf(" %.9g", pc.intensity[i]);
      for (auto& f : pc.fields) line += strf(" %.17g", f.values[i]);
      line += '\n';
      out.insert(out.end(), line.begin(), line.end());
      continue;
    }
    put(p.x());
    put(p.y());
    put(p.z());
    if (pc.has_normals()) {
      put(pc.normals[i].x());
      put(pc.normals[i].y());
      put(pc.normals[i].z());
    }
    if (pc.has_colors()) {
      put(q8(pc.colors[i].x()));
      put(q8(pc.colors[i].y()));
      put(q8(pc.colors[i].z()));
    }
    if (pc.has_intensity()) put(pc.intensity[i]);
    for (auto& f : pc.fields) put(f.values[i]);
  }
  for (auto& t : pc.triangles) {
    if (fmt == PlyFormat::ascii) {
      line = strf("3 %u %u %u\n", t[0], t[1], t[2]);
      out.insert(out.end(), line.begin(), line.end());
    } else {
      put(uint8_t(3));
      put(int32_t(t[0]));
      put(int32_t(t[1]));
      put(int32_t(t[2]));
    }
  }
  detail::save_bytes(path, out);
}

}  // namespace px::io
