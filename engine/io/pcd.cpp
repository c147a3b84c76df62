// PCD (PCL) v0.5-0.7. binary_compressed stores two uint32 sizes and one LZF
// block whose payload is column-major: all values of field 1, then field 2...
#include <lzf.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <sstream>

#include "core/error.h"
#include "core/fs.h"
#include "core/log.h"
#include "io/bytes.h"
#include "io/points_io.h"

namespace px::io {
using detail::Reader;
namespace {

struct Field {
  std::string name;
  int size = 4;
  char type = 'F';
  int count = 1;
};

double decode(const uint8_t* p, const Field& f) {
  switch (f.type) {
    case 'F':
      if (f.size == 4) {
        float v;
        std::memcpy(&v, p, 4);
        return v;
      }
      {
        double v;
        std::memcpy(&v, p, 8);
        return v;
      }
    case 'U':
      switch (f.size) {
        case 1:
          return *p;
        case 2: {
          uint16_t v;
          std::memcpy(&v, p, 2);
          return v;
        }
        case 4: {
          uint32_t v;
          std::memcpy(&v, p, 4);
          return v;
        }
        default: {
          uint64_t v;
          std::memcpy(&v, p, 8);
          return double(v);
        }
      }
    default:
      switch (f.size) {
        case 1:
          return int8_t(*p);
        case 2: {
          int16_t v;
          std::memcpy(&v, p, 2);
          return v;
        }
        case 4: {
          int32_t v;
          std::memcpy(&v, p, 4);
          return v;
        }
        default: {
          int64_t v;
          std::memcpy(&v, p, 8);
          return double(v);
        }
      }
  }
}

Eigen::Vector3f unpack_rgb(uint32_t v) {
  return Eigen::Vector3f(float((v >> 16) & 255), float((v >> 8) & 255), float(v & 255)) / 255.f;
}

}  // namespace

PointCloud read_pcd(const std::string& path) {
  auto bytes = read_file(path);
  std::vector<Field> fields;
  uint64_t width = 0, height = 1, points = 0;
  bool have_points = false, have_width = false;
  std::string data;
  size_t pos = 0;
  // Header: keyword lines until DATA.
  while (pos < bytes.size() && data.empty()) {
    size_t nl = pos;
    while (nl < bytes.size() && bytes[nl] != '\n') ++nl;
    std::string line(bytes.begin() + long(pos), bytes.begin() + long(nl));
    pos = std::min(nl + 1, bytes.size());
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.empty() || line[0] == '#') continue;
    std::istringstream ls(line);
    std::string kw;
    ls >> kw;
    std::vector<std::string> vals;
    for (std::string v; ls >> v;) vals.push_back(v);
    auto num = [&](const std::string& s, const char* what) {
      uint64_t v = 0;
      auto r = std::from_chars(s.data(), s.data() + s.size(), v);
      if (r.ec != std::errc() || r.ptr != s.data() + s.size())
        fail(path, std::string("header: ") + what + ": bad number '" + s + "'");
      return v;
    };
    if (kw == "FIELDS" || kw == "COLUMNS") {
      fields.clear();
      for (auto& v : vals) fields.push_back({v});
    } else if (kw == "SIZE" || kw == "TYPE" || kw == "COUNT") {
      if (fields.empty()) fail(path, "header: FIELDS: missing before " + kw);
      if (vals.size() != fields.size())
        fail(path, "header: " + kw + ": " + std::to_string(vals.size()) + " entries for " +
                       std::to_string(fields.size()) + " fields");
      for (size_t k = 0; k < vals.size(); ++k) {
        if (kw == "TYPE") {
          if (vals[k].size() != 1 || std::string("FUI").find(vals[k][0]) == std::string::npos)
            fail(path, "header: TYPE: '" + vals[k] + "' is not F, U or I");
          fields[k].type = vals[k][0];
        } else {
          uint64_t v = num(vals[k], kw.c_str());
          if (kw == "SIZE") {
            if (v != 1 && v != 2 && v != 4 && v != 8)
              fail(path, "header: SIZE: " + vals[k] + " is not 1, 2, 4 or 8");
            fields[k].size = int(v);
          } else {
            if (v < 1 || v > 4096) fail(path, "header: COUNT: " + vals[k] + " out of range");
            fields[k].count = int(v);
          }
        }
      }
    } else if (kw == "WIDTH") {
      if (vals.empty()) fail(path, "header: WIDTH: missing value");
      width = num(vals[0], "WIDTH");
      have_width = true;
    } else if (kw == "HEIGHT") {
      if (vals.empty()) fail(path, "header: HEIGHT: missing value");
      height = num(vals[0], "HEIGHT");
    } else if (kw == "POINTS") {
      if (vals.empty()) fail(path, "header: POINTS: missing value");
      points = num(vals[0], "POINTS");
      have_points = true;
    } else if (kw == "DATA") {
      if (vals.empty()) fail(path, "header: DATA: missing value");
      data = vals[0];
    }
  }
  if (fields.empty()) fail(path, "header: FIELDS: missing");
  if (data.empty()) fail(path, "header: DATA: missing");
  if (!have_points) points = width * height;
  if (!have_width && !have_points) fail(path, "header: WIDTH/POINTS: missing");
  if (width * height != points)
    fail(path, strf("header: WIDTH*HEIGHT (%llu*%llu) != POINTS (%llu)", (unsigned long long)width,
                    (unsigned long long)height, (unsigned long long)points));
  for (auto& f : fields)
    if ((f.type == 'F' && f.size != 4 && f.size != 8))
      fail(path, "header: SIZE: float field " + f.name + " must be 4 or 8 bytes");

  size_t rec = 0;
  std::vector<size_t> off(fields.size());
  for (size_t k = 0; k < fields.size(); ++k) {
    off[k] = rec;
    rec += size_t(fields[k].size) * fields[k].count;
  }
  // Bound allocations by what the data section can hold before allocating:
  // >= 1 byte per ascii value, rec bytes per binary record, and LZF expands
  // at most ~100x.
  size_t values = 0;
  for (auto& f : fields) values += size_t(f.count);
  size_t avail = bytes.size() - std::min(pos, bytes.size());
  double need = data == "ascii" ? double(points) * double(values) : double(points) * double(rec);
  double cap = data == "binary_compressed" ? 128.0 * double(avail) + 4096 : double(avail);
  if (need > cap)
    fail(path, strf("header: POINTS: %llu points of %zu bytes cannot fit in %zu data bytes",
                    (unsigned long long)points, rec, avail));

  // Where each field goes.
  enum Sink { X, Y, Z, NX, NY, NZ, RGB, I, F, SKIP };
  PointCloud pc;
  std::vector<int> sink(fields.size());
  std::vector<size_t> fidx(fields.size());
  bool have[3] = {};
  for (size_t k = 0; k < fields.size(); ++k) {
    auto& n = fields[k].name;
    int s;
    if (n == "x") s = X;
    else if (n == "y") s = Y;
    else if (n == "z") s = Z;
    else if (n == "normal_x") s = NX;
    else if (n == "normal_y") s = NY;
    else if (n == "normal_z") s = NZ;
    else if ((n == "rgb" || n == "rgba") && fields[k].size == 4) s = RGB;
    else if (n == "intensity") s = I;
    else if (n == "_") s = SKIP;  // PCL padding
    else {
      s = F;
      fidx[k] = pc.fields.size();
      for (int c = 0; c < fields[k].count; ++c)
        pc.fields.push_back(
            {fields[k].count == 1 ? n : n + "_" + std::to_string(c), std::vector<double>(points)});
    }
    if (s <= Z) have[s] = true;
    if (s != F && s != SKIP && fields[k].count != 1)
      fail(path, "header: COUNT: field " + n + " must have count 1");
    sink[k] = s;
  }
  if (!have[0] || !have[1] || !have[2]) fail(path, "header: FIELDS: x, y and z are required");
  pc.positions.assign(points, Eigen::Vector3d::Zero());
  for (int s : sink) {
    if (s >= NX && s <= NZ) pc.normals.assign(points, Eigen::Vector3f::Zero());
    if (s == RGB) pc.colors.assign(points, Eigen::Vector3f::Zero());
    if (s == I) pc.intensity.assign(points, 0.f);
  }
  auto store = [&](size_t i, size_t k, int c, const uint8_t* p) {
    const Field& f = fields[k];
    switch (sink[k]) {
      case X:
      case Y:
      case Z:
        pc.positions[i][sink[k]] = decode(p, f);
        break;
      case NX:
      case NY:
      case NZ:
        pc.normals[i][sink[k] - NX] = float(decode(p, f));
        break;
      case RGB: {
        uint32_t v;
        std::memcpy(&v, p, 4);
        pc.colors[i] = unpack_rgb(v);
        break;
      }
      case I:
        pc.intensity[i] = float(decode(p, f));
        break;
      case F:
        pc.fields[fidx[k] + c].values[i] = decode(p, f);
        break;
      default:
        break;
    }
  };

  if (data == "ascii") {
    const char* p = reinterpret_cast<const char*>(bytes.data()) + pos;
    const char* end = reinterpret_cast<const char*>(bytes.data()) + bytes.size();
    uint8_t tmp[8];
    for (size_t i = 0; i < points; ++i)
      for (size_t k = 0; k < fields.size(); ++k)
        for (int c = 0; c < fields[k].count; ++c) {
          while (p < end && (*p == ' ' || *p == '\t' || *p == '\n' || *p == '\r')) ++p;
          if (p >= end)
            fail(path, strf("data: truncated at point %zu of %llu", i, (unsigned long long)points));
          const Field& f = fields[k];
          double v;
          std::from_chars_result r;
          if (end - p >= 3 && (!std::strncmp(p, "nan", 3) || !std::strncmp(p, "NaN", 3))) {
            v = NAN;
            r = {p + 3, std::errc()};
          } else r = std::from_chars(p, end, v);
          if (r.ec != std::errc())
            fail(path, strf("data: bad number for field %s at point %zu", f.name.c_str(), i));
          p = r.ptr;
          if (sink[k] == RGB) {
            // ascii rgb is the float whose bits hold 0x00RRGGBB (or a plain integer for U).
            uint32_t u;
            if (f.type == 'F') {
              float fv = float(v);
              std::memcpy(&u, &fv, 4);
            } else u = uint32_t(v);
            std::memcpy(tmp, &u, 4);
            store(i, k, c, tmp);
          } else if (sink[k] == F) {
            pc.fields[fidx[k] + c].values[i] = v;
          } else {
            switch (sink[k]) {
              case X:
              case Y:
              case Z:
                pc.positions[i][sink[k]] = v;
                break;
              case NX:
              case NY:
              case NZ:
                pc.normals[i][sink[k] - NX] = float(v);
                break;
              case I:
                pc.intensity[i] = float(v);
                break;
              default:
                break;
            }
          }
        }
  } else if (data == "binary") {
    if ((bytes.size() - pos) / std::max<size_t>(rec, 1) < points)
      fail(path,
           strf("data: truncated: %llu points of %zu bytes need %llu bytes, %zu present",
                (unsigned long long)points, rec, (unsigned long long)(points * rec), bytes.size() - pos));
    for (size_t i = 0; i < points; ++i) {
      const uint8_t* r = bytes.data() + pos + i * rec;
      for (size_t k = 0; k < fields.size(); ++k)
        for (int c = 0; c < fields[k].count; ++c) store(i, k, c, r + off[k] + size_t(c) * fields[k].size);
    }
  } else if (data == "binary_compressed") {
    Reader rd{bytes.data(), bytes.size(), pos, path};
    uint32_t csize = rd.get<uint32_t>("data: compressed size");
    uint32_t usize = rd.get<uint32_t>("data: uncompressed size");
    rd.need(csize, "data: compressed block");
    if (uint64_t(usize) != points * rec)
      fail(path, strf("data: uncompressed size %u != %llu points * %zu bytes", usize,
                      (unsigned long long)points, rec));
    std::vector<uint8_t> u(usize);
    if (usize) {
      unsigned got = lzf_decompress(bytes.data() + rd.pos, csize, u.data(), usize);
      if (got != usize) fail(path, strf("data: LZF decompression failed (%u of %u bytes)", got, usize));
    }
    // Column-major: field k occupies [points * off[k], points * (off[k] + size*count)).
    for (size_t k = 0; k < fields.size(); ++k) {
      size_t fs = size_t(fields[k].size) * fields[k].count;
      const uint8_t* base = u.data() + points * off[k];
      for (size_t i = 0; i < points; ++i)
        for (int c = 0; c < fields[k].count; ++c) store(i, k, c, base + i * fs + size_t(c) * fields[k].size);
    }
  } else {
    fail(path, "header: DATA: '" + data + "' is not ascii, binary or binary_compressed");
  }
  pc.width = uint32_t(width);
  pc.height = uint32_t(height);
  if (height == 1) pc.width = uint32_t(points);
  pc.validate(path);
  return pc;
}

void write_pcd(const std::string& path, const PointCloud& pc, PcdFormat fmt) {
  pc.validate(path);
  detail::warn_las_records_dropped(path, pc, "PCD");
  std::vector<Field> f = {{"x", 4, 'F', 1}, {"y", 4, 'F', 1}, {"z", 4, 'F', 1}};
  if (pc.has_colors()) f.push_back({"rgb", 4, 'U', 1});
  if (pc.has_normals())
    for (const char* n : {"normal_x", "normal_y", "normal_z"}) f.push_back({n, 4, 'F', 1});
  if (pc.has_intensity()) f.push_back({"intensity", 4, 'F', 1});
  for (auto& s : pc.fields) {
    if (s.name.find_first_of(" \t\n") != std::string::npos)
      fail(path, "field '" + s.name + "': name contains whitespace");
    f.push_back({s.name, 8, 'F', 1});
  }
  std::string h = "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS";
  for (auto& x : f) h += " " + x.name;
  h += "\nSIZE";
  for (auto& x : f) h += " " + std::to_string(x.size);
  h += "\nTYPE";
  for (auto& x : f) h += std::string(" ") + x.type;
  h += "\nCOUNT";
  for (size_t k = 0; k < f.size(); ++k) h += " 1";
  uint32_t w = pc.organised() ? pc.width : uint32_t(pc.size()), hh = pc.organised() ? pc.height : 1;
  h += strf("\nWIDTH %u\nHEIGHT %u\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS %zu\nDATA %s\n", w, hh, pc.size(),
            fmt == PcdFormat::ascii    ? "ascii"
            : fmt == PcdFormat::binary ? "binary"
                                       : "binary_compressed");
  std::vector<uint8_t> out(h.begin(), h.end());
  auto rgb = [&](size_t i) {
    auto q = [](float c) { return uint32_t(std::lround(std::clamp(c, 0.f, 1.f) * 255.f)); };
    return (q(pc.colors[i].x()) << 16) | (q(pc.colors[i].y()) << 8) | q(pc.colors[i].z());
  };
  // Values of field k at point i, as written.
  auto value = [&](size_t k, size_t i) -> double {
    size_t j = 3;
    if (k < 3) return pc.positions[i][k];
    if (pc.has_colors() && k == j++) return rgb(i);
    if (pc.has_normals()) {
      if (k < j + 3) return pc.normals[i][k - j];
      j += 3;
    }
    if (pc.has_intensity() && k == j++) return pc.intensity[i];
    return pc.fields[k - j].values[i];
  };
  auto encode = [&](std::vector<uint8_t>& dst, size_t k, size_t i) {
    double v = value(k, i);
    if (f[k].type == 'U') {
      uint32_t u = uint32_t(v);
      dst.insert(dst.end(), (uint8_t*)&u, (uint8_t*)&u + 4);
    } else if (f[k].size == 4) {
      float x = float(v);
      dst.insert(dst.end(), (uint8_t*)&x, (uint8_t*)&x + 4);
    } else dst.insert(dst.end(), (uint8_t*)&v, (uint8_t*)&v + 8);
  };
  if (fmt == PcdFormat::ascii) {
    std::string line;
    for (size_t i = 0; i < pc.size(); ++i) {
      line.clear();
      for (size_t k = 0; k < f.size(); ++k) {
        double v = value(k, i);
        if (k) line += ' ';
        line += f[k].type == 'U' ? strf("%u", uint32_t(v))
                : f[k].size == 4 ? strf("%.9g", float(v))
                                 : strf("%.17g", v);
      }
      line += '\n';
      out.insert(out.end(), line.begin(), line.end());
    }
  } else if (fmt == PcdFormat::binary) {
    for (size_t i = 0; i < pc.size(); ++i)
      for (size_t k = 0; k < f.size(); ++k) encode(out, k, i);
  } else {
    std::vector<uint8_t> col;
    for (size_t k = 0; k < f.size(); ++k)
      for (size_t i = 0; i < pc.size(); ++i) encode(col, k, i);
    if (col.size() > 0xffffffffu) fail(path, "binary_compressed: cloud exceeds 4 GiB");
    // LZF can expand incompressible data slightly; give it headroom.
    std::vector<uint8_t> comp(col.size() + col.size() / 16 + 64);
    unsigned n =
        col.empty() ? 0 : lzf_compress(col.data(), unsigned(col.size()), comp.data(), unsigned(comp.size()));
    if (!col.empty() && n == 0) fail(path, "binary_compressed: LZF compression failed");
    uint32_t sizes[2] = {n, uint32_t(col.size())};
    out.insert(out.end(), (uint8_t*)sizes, (uint8_t*)sizes + 8);
    out.insert(out.end(), comp.begin(), comp.begin() + n);
  }
  detail::save_bytes(path, out);
}

}  // namespace px::io
