// ASPRS LAS 1.0-1.4. Coordinates are int32 * scale + offset. Formats 0-5
// share the legacy 20-byte core, 6-10 the 30-byte 1.4 core; bytes past the
// standard record are extra bytes, named by the LASF_Spec/4 VLR when present.
#include <algorithm>
#include <cmath>

#include "core/error.h"
#include "core/fs.h"
#include "core/log.h"
#include "io/bytes.h"
#include "io/points_io.h"

namespace px::io {
using detail::Reader;
namespace {

// Standard record size per point format.
constexpr int kRecord[11] = {20, 28, 26, 34, 57, 63, 30, 36, 38, 59, 67};

struct Extra {
  std::string name;
  int type = 0;  // 1..10 as in the spec; 0 = undocumented bytes
  int size = 0;
  int offset = 0;  // within the extra bytes
  double scale = 1, add = 0;
};

int extra_type_size(int t) {
  static const int s[11] = {0, 1, 1, 2, 2, 4, 4, 8, 8, 4, 8};
  return t >= 1 && t <= 10 ? s[t] : 0;
}

double extra_value(const uint8_t* p, int t) {
  switch (t) {
    case 1:
      return *p;
    case 2:
      return int8_t(*p);
    case 3: {
      uint16_t v;
      std::memcpy(&v, p, 2);
      return v;
    }
    case 4: {
      int16_t v;
      std::memcpy(&v, p, 2);
      return v;
    }
    case 5: {
      uint32_t v;
      std::memcpy(&v, p, 4);
      return v;
    }
    case 6: {
      int32_t v;
      std::memcpy(&v, p, 4);
      return v;
    }
    case 7: {
      uint64_t v;
      std::memcpy(&v, p, 8);
      return double(v);
    }
    case 8: {
      int64_t v;
      std::memcpy(&v, p, 8);
      return double(v);
    }
    case 9: {
      float v;
      std::memcpy(&v, p, 4);
      return v;
    }
    default: {
      double v;
      std::memcpy(&v, p, 8);
      return v;
    }
  }
}

void parse_extra_vlr(Reader& r, size_t len, std::vector<Extra>& out) {
  size_t end = r.pos + len;
  int off = 0;
  while (r.pos + 192 <= end) {
    size_t base = r.pos;
    r.skip(2, "extra bytes VLR");
    int type = r.get<uint8_t>("extra bytes VLR: data_type");
    int options = r.get<uint8_t>("extra bytes VLR: options");
    std::string name = r.str(32, "extra bytes VLR: name");
    Extra e;
    e.name = name;
    e.offset = off;
    if (type == 0) {
      e.size = options;  // undocumented: options holds the byte count
    } else if (type <= 10) {
      e.type = type;
      e.size = extra_type_size(type);
      double scale, add;
      std::memcpy(&scale, r.data + base + 112, 8);
      std::memcpy(&add, r.data + base + 136, 8);
      if (options & 0x08) e.scale = scale;
      if (options & 0x10) e.add = add;
    } else {
      // Deprecated array types 11-30 (2- and 3-element): keep as name_0.. fields.
      int dim = (type - 1) / 10 + 1, base_t = (type - 1) % 10 + 1;
      e.size = dim * extra_type_size(base_t);
      for (int d = 0; d < dim; ++d) {
        Extra c{name + "_" + std::to_string(d), base_t, extra_type_size(base_t),
                off + d * extra_type_size(base_t)};
        out.push_back(c);
      }
      off += e.size;
      r.seek(base + 192, "extra bytes VLR");
      continue;
    }
    out.push_back(e);
    off += e.size;
    r.seek(base + 192, "extra bytes VLR");
  }
}

}  // namespace

PointCloud read_las(const std::string& path, LasInfo* info_out) {
  auto bytes = read_file(path);
  Reader r{bytes.data(), bytes.size(), 0, path};
  if (r.str(4, "header: signature") != "LASF") fail(path, "header: signature is not LASF");
  LasInfo info;
  info.version_major = r.get_at<uint8_t>(24, "header: version");
  info.version_minor = r.get_at<uint8_t>(25, "header: version");
  if (info.version_major != 1 || info.version_minor > 4)
    fail(path, strf("header: version %d.%d is not LAS 1.0-1.4", info.version_major, info.version_minor));
  uint16_t global_encoding = r.get_at<uint16_t>(6, "header: global encoding");
  uint16_t header_size = r.get_at<uint16_t>(94, "header: header size");
  uint32_t data_offset = r.get_at<uint32_t>(96, "header: offset to point data");
  info.vlr_count = int(r.get_at<uint32_t>(100, "header: number of VLRs"));
  uint8_t fmt_byte = r.get_at<uint8_t>(104, "header: point data format");
  if (fmt_byte & 0xC0) fail(path, "header: point data format: LAZ-compressed data is not supported");
  info.point_format = fmt_byte;
  if (info.point_format > 10) fail(path, strf("header: point data format %d is not 0-10", info.point_format));
  info.record_length = r.get_at<uint16_t>(105, "header: point record length");
  info.point_count = r.get_at<uint32_t>(107, "header: number of points");
  for (int k = 0; k < 3; ++k) {
    info.scale[k] = r.get_at<double>(131 + 8 * k, "header: scale");
    info.offset[k] = r.get_at<double>(155 + 8 * k, "header: offset");
  }
  uint64_t evlr_start = 0;
  if (info.version_minor >= 4 && header_size >= 375) {
    evlr_start = r.get_at<uint64_t>(235, "header: start of EVLRs");
    info.evlr_count = int(r.get_at<uint32_t>(243, "header: number of EVLRs"));
    uint64_t n64 = r.get_at<uint64_t>(247, "header: number of point records");
    if (n64) info.point_count = n64;
  }
  int std_len = kRecord[info.point_format];
  if (info.record_length < std_len)
    fail(path, strf("header: point record length %d < %d for format %d", info.record_length, std_len,
                    info.point_format));
  info.extra_bytes = info.record_length - std_len;
  for (int k = 0; k < 3; ++k)
    if (!(info.scale[k] != 0) || !std::isfinite(info.scale[k]))
      fail(path, "header: scale factor is zero or not finite");

  // VLRs (after the header) and EVLRs (after the points): only extra-bytes descriptors matter here.
  std::vector<Extra> extras;
  std::vector<LasRecord> records;
  // Extra-bytes descriptors are regenerated by the writer; waveform packet
  // descriptors (100-354) and the superseded record (7) describe data the
  // writer does not store. Everything else (GeoTIFF keys, WKT, ...) is kept.
  auto keep = [&](const std::string& user, uint16_t rid, bool extended, const std::string& desc, size_t len) {
    if (user == "LASF_Spec" && (rid == 4 || rid == 7 || (rid >= 100 && rid < 355))) return;
    records.push_back(
        {user, desc, rid, extended, std::vector<uint8_t>(r.data + r.pos, r.data + r.pos + len)});
  };
  r.seek(header_size, "VLRs");
  for (int v = 0; v < info.vlr_count; ++v) {
    r.skip(2, "VLR header");
    std::string user = r.str(16, "VLR header: user id");
    uint16_t rid = r.get<uint16_t>("VLR header: record id");
    uint16_t len = r.get<uint16_t>("VLR header: record length");
    std::string desc = r.str(32, "VLR header: description");
    r.need(len, "VLR payload");
    keep(user, rid, false, desc, len);
    if (user == "LASF_Spec" && rid == 4) parse_extra_vlr(r, len, extras);
    r.seek(r.pos + len, "VLR payload");
  }
  if (info.evlr_count && evlr_start) {
    r.seek(evlr_start, "EVLRs");
    for (int v = 0; v < info.evlr_count; ++v) {
      r.skip(2, "EVLR header");
      std::string user = r.str(16, "EVLR header: user id");
      uint16_t rid = r.get<uint16_t>("EVLR header: record id");
      uint64_t len = r.get<uint64_t>("EVLR header: record length");
      std::string desc = r.str(32, "EVLR header: description");
      r.need(len, "EVLR payload");
      keep(user, rid, true, desc, len);
      if (user == "LASF_Spec" && rid == 4) parse_extra_vlr(r, len, extras);
      r.pos += len;
    }
  }
  extras.erase(
      std::remove_if(extras.begin(), extras.end(),
                     [&](const Extra& e) { return e.type == 0 || e.offset + e.size > info.extra_bytes; }),
      extras.end());

  if (data_offset > bytes.size()) fail(path, "header: offset to point data is past the end");
  if ((bytes.size() - data_offset) / info.record_length < info.point_count)
    fail(path, strf("points: truncated: %llu records of %d bytes need %llu bytes, %zu present",
                    (unsigned long long)info.point_count, info.record_length,
                    (unsigned long long)(info.point_count * info.record_length), bytes.size() - data_offset));

  size_t n = info.point_count;
  int f = info.point_format;
  bool legacy = f <= 5;
  bool gps = f == 1 || f >= 3;
  bool rgb = f == 2 || f == 3 || f == 5 || f == 7 || f == 8 || f == 10;
  int rgb_at = f == 2 ? 20 : f == 3 || f == 5 ? 28 : 30;
  PointCloud pc;
  pc.positions.resize(n);
  pc.intensity.resize(n);
  auto add = [&](const char* name) {
    return &pc.fields.emplace_back(ScalarField{name, std::vector<double>(n)}).values;
  };
  pc.fields.reserve(10 + extras.size());
  auto* cls = add("classification");
  auto* ret = add("return_number");
  auto* nret = add("number_of_returns");
  auto* user = add("user_data");
  auto* angle = add("scan_angle");
  auto* src = add("point_source_id");
  std::vector<double>* gpst = gps ? add("gps_time") : nullptr;
  std::vector<double>* nir = f == 8 || f == 10 ? add("nir") : nullptr;
  std::vector<std::vector<double>*> ex;
  for (auto& e : extras) ex.push_back(add(e.name.c_str()));
  if (rgb) pc.colors.resize(n);
  uint16_t max_rgb = 0;
  for (size_t i = 0; i < n; ++i) {
    const uint8_t* p = bytes.data() + data_offset + i * info.record_length;
    auto u16 = [&](int o) {
      uint16_t v;
      std::memcpy(&v, p + o, 2);
      return v;
    };
    int32_t xyz[3];
    std::memcpy(xyz, p, 12);
    for (int k = 0; k < 3; ++k) pc.positions[i][k] = xyz[k] * info.scale[k] + info.offset[k];
    pc.intensity[i] = u16(12);
    if (legacy) {
      (*ret)[i] = p[14] & 7;
      (*nret)[i] = (p[14] >> 3) & 7;
      (*cls)[i] = p[15] & 31;
      (*angle)[i] = int8_t(p[16]);
      (*user)[i] = p[17];
      (*src)[i] = u16(18);
      if (gps) std::memcpy(&(*gpst)[i], p + 20, 8);
    } else {
      (*ret)[i] = p[14] & 15;
      (*nret)[i] = p[14] >> 4;
      (*cls)[i] = p[16];
      (*user)[i] = p[17];
      (*angle)[i] = int16_t(u16(18)) * 0.006;  // degrees
      (*src)[i] = u16(20);
      std::memcpy(&(*gpst)[i], p + 22, 8);
    }
    if (rgb) {
      uint16_t c[3] = {u16(rgb_at), u16(rgb_at + 2), u16(rgb_at + 4)};
      max_rgb = std::max({max_rgb, c[0], c[1], c[2]});
      pc.colors[i] = Eigen::Vector3f(c[0], c[1], c[2]);
    }
    if (nir) (*nir)[i] = u16(36);
    for (size_t e = 0; e < extras.size(); ++e)
      (*ex[e])[i] =
          extra_value(p + std_len + extras[e].offset, extras[e].type) * extras[e].scale + extras[e].add;
  }
  // The spec asks for 16-bit colour, but many writers store 8-bit values; scale those by 255.
  float cs = max_rgb <= 255 ? 1.f / 255.f : 1.f / 65535.f;
  for (auto& c : pc.colors) c *= cs;
  pc.width = uint32_t(n);
  pc.las_records = std::move(records);
  pc.las_global_encoding = global_encoding;
  if (info_out) *info_out = info;
  return pc;
}

size_t write_las(const std::string& path, const PointCloud& pc_in, double scale) {
  pc_in.validate(path);
  if (!(scale > 0)) fail(path, "scale must be positive");
  // LAS stores integers: a non-finite point has no value to store (an
  // organised cloud's holes would land on the offset), so it is dropped.
  PointCloud finite_pc = pc_in.finite();
  const PointCloud& pc = finite_pc;
  if (pc.size() != pc_in.size())
    log::warn("%s: dropped %zu of %zu points with non-finite coordinates (LAS cannot store them)",
              path.c_str(), pc_in.size() - pc.size(), pc_in.size());
  if (pc.empty() && !pc_in.empty()) fail(path, "positions: no finite points to write");
  auto [lo, hi] = pc.bounds();
  Eigen::Vector3d offset = pc.empty() ? Eigen::Vector3d::Zero() : Eigen::Vector3d(lo.array().floor());
  for (int k = 0; k < 3; ++k)
    if (!pc.empty() && (hi[k] - offset[k]) / scale > 2147483647.0)
      fail(path, strf("positions: extent %.1f does not fit int32 at scale %g", hi[k] - offset[k], scale));
  bool rgb = pc.has_colors();
  int fmt = rgb ? 7 : 6, std_len = kRecord[fmt];
  static const char* known[] = {"classification", "return_number",   "number_of_returns", "user_data",
                                "scan_angle",     "point_source_id", "gps_time"};
  std::vector<const ScalarField*> extra;
  for (auto& f : pc.fields)
    if (std::find_if(std::begin(known), std::end(known), [&](const char* k) { return f.name == k; }) ==
        std::end(known)) {
      if (f.name.size() > 32)
        fail(path, "field " + f.name + ": LAS extra-byte names are at most 32 characters");
      extra.push_back(&f);
    }
  int rec_len = std_len + 8 * int(extra.size());
  // The source's records: VLRs stay VLRs, EVLRs (and any too long for a VLR) go after the points.
  std::vector<const LasRecord*> vlrs, evlrs;
  for (auto& v : pc.las_records) (v.extended || v.data.size() > 65535 ? evlrs : vlrs).push_back(&v);
  if (!extra.empty() && 192 * extra.size() > 65535)
    fail(path, strf("fields: %zu extra-byte fields do not fit one VLR", extra.size()));
  detail::Writer w;
  w.buf.resize(375, 0);
  size_t vlr_len = extra.empty() ? 0 : 54 + 192 * extra.size();
  for (auto* v : vlrs) vlr_len += 54 + v->data.size();
  if (375 + vlr_len > 0xffffffffu) fail(path, "VLRs: too large for the header's 32-bit offset");
  uint32_t data_off = uint32_t(375 + vlr_len);
  std::memcpy(w.buf.data(), "LASF", 4);
  w.buf[24] = 1;
  w.buf[25] = 4;
  std::memcpy(w.buf.data() + 26, "parallax", 8);
  std::memcpy(w.buf.data() + 58, "parallax", 8);
  w.put_at<uint16_t>(94, 375);
  w.put_at<uint32_t>(96, data_off);
  w.put_at<uint32_t>(100, uint32_t(vlrs.size() + (extra.empty() ? 0 : 1)));
  w.buf[104] = uint8_t(fmt);
  w.put_at<uint16_t>(105, uint16_t(rec_len));
  // Global encoding: the WKT bit, as 1.4 requires for formats 6-10; a LAS
  // source's own bit is kept (clear: its CRS is GeoTIFF keys, and a reader
  // told "WKT" would find none), with its GPS time type (bit 0).
  uint16_t ge = pc.las_global_encoding >= 0 ? uint16_t(pc.las_global_encoding & 0x11) : 0x10;
  w.put_at<uint16_t>(6, ge);
  for (int k = 0; k < 3; ++k) {
    w.put_at<double>(131 + 8 * k, scale);
    w.put_at<double>(155 + 8 * k, offset[k]);
    w.put_at<double>(179 + 16 * k, pc.empty() ? 0 : hi[k]);
    w.put_at<double>(187 + 16 * k, pc.empty() ? 0 : lo[k]);
  }
  w.put_at<uint64_t>(247, pc.size());
  if (pc.size() <= 0xffffffffu) w.put_at<uint32_t>(107, 0);  // legacy count must be 0 for formats 6-10
  for (auto* v : vlrs) {
    w.put<uint16_t>(0);
    w.put_str(v->user_id, 16);
    w.put<uint16_t>(v->record_id);
    w.put<uint16_t>(uint16_t(v->data.size()));
    w.put_str(v->description, 32);
    w.buf.insert(w.buf.end(), v->data.begin(), v->data.end());
  }
  if (!extra.empty()) {
    w.put<uint16_t>(0);
    w.put_str("LASF_Spec", 16);
    w.put<uint16_t>(4);
    w.put<uint16_t>(uint16_t(192 * extra.size()));
    w.put_str("extra bytes", 32);
    for (auto* f : extra) {
      size_t at = w.buf.size();
      w.buf.resize(at + 192, 0);
      w.buf[at + 2] = 10;  // double
      std::memcpy(w.buf.data() + at + 4, f->name.data(), f->name.size());
    }
  }
  const ScalarField* fs[7];
  for (int k = 0; k < 7; ++k) fs[k] = pc.field(known[k]);
  auto fv = [&](int k, size_t i) { return fs[k] ? fs[k]->values[i] : 0.0; };
  std::vector<uint64_t> by_return(15, 0);
  for (size_t i = 0; i < pc.size(); ++i) {
    for (int k = 0; k < 3; ++k)
      w.put<int32_t>(int32_t(std::llround((pc.positions[i][k] - offset[k]) / scale)));
    w.put<uint16_t>(pc.has_intensity() ? uint16_t(std::clamp(pc.intensity[i], 0.f, 65535.f)) : 0);
    int rn = std::clamp(int(fv(1, i)), 0, 15), nr = std::clamp(int(fv(2, i)), 0, 15);
    if (rn >= 1) by_return[rn - 1]++;
    w.put<uint8_t>(uint8_t(rn | (nr << 4)));
    w.put<uint8_t>(0);
    w.put<uint8_t>(uint8_t(std::clamp(fv(0, i), 0.0, 255.0)));
    w.put<uint8_t>(uint8_t(std::clamp(fv(3, i), 0.0, 255.0)));
    w.put<int16_t>(int16_t(std::clamp(std::lround(fv(4, i) / 0.006), -30000L, 30000L)));
    w.put<uint16_t>(uint16_t(std::clamp(fv(5, i), 0.0, 65535.0)));
    w.put<double>(fv(6, i));
    if (rgb)
      for (int k = 0; k < 3; ++k)
        w.put<uint16_t>(uint16_t(std::lround(std::clamp(pc.colors[i][k], 0.f, 1.f) * 65535.f)));
    for (auto* f : extra) w.put<double>(f->values[i]);
  }
  if (!evlrs.empty()) {
    w.put_at<uint64_t>(235, w.buf.size());
    w.put_at<uint32_t>(243, uint32_t(evlrs.size()));
    for (auto* v : evlrs) {
      w.put<uint16_t>(0);
      w.put_str(v->user_id, 16);
      w.put<uint16_t>(v->record_id);
      w.put<uint64_t>(v->data.size());
      w.put_str(v->description, 32);
      w.buf.insert(w.buf.end(), v->data.begin(), v->data.end());
    }
  }
  for (int k = 0; k < 15; ++k) w.put_at<uint64_t>(255 + 8 * k, by_return[k]);
  for (int k = 0; k < 5; ++k) w.put_at<uint32_t>(111 + 4 * k, 0);
  detail::save_bytes(path, w.buf);
  return pc.size();
}

}  // namespace px::io
