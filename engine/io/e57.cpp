// ASTM E57. The file is a sequence of 1024-byte pages, each 1020 payload
// bytes plus a CRC-32C (Castagnoli, reflected, init/xorout 0xFFFFFFFF) of
// the payload, stored big-endian as libE57Format writes it. Offsets in the
// header and XML are physical (with CRCs); we verify every page, strip the
// CRCs into a logical buffer and translate. Point data is a
// CompressedVector: packets of per-field bytestreams, bit-packed integers
// (LSB first, ceil(log2(max-min+1)) bits) and raw IEEE floats.
#include <tinyxml2.h>

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <map>
#include <memory>
#include <random>

#include "core/error.h"
#include "core/fs.h"
#include "core/log.h"
#include "io/bytes.h"
#include "io/points_io.h"

namespace px::io {
using detail::Reader;
namespace {

constexpr size_t kPage = 1024, kPayload = 1020;

uint32_t crc32c(const uint8_t* p, size_t n) {
  static const auto table = [] {
    std::array<uint32_t, 256> t{};
    for (uint32_t i = 0; i < 256; ++i) {
      uint32_t c = i;
      for (int k = 0; k < 8; ++k) c = (c & 1) ? (c >> 1) ^ 0x82F63B78u : c >> 1;
      t[i] = c;
    }
    return t;
  }();
  uint32_t c = 0xFFFFFFFFu;
  for (size_t i = 0; i < n; ++i) c = table[(c ^ p[i]) & 255] ^ (c >> 8);
  return c ^ 0xFFFFFFFFu;
}

uint64_t logical_of(uint64_t phys) { return phys / kPage * kPayload + phys % kPage; }
uint64_t physical_of(uint64_t log) { return log / kPayload * kPage + log % kPayload; }

struct Node {
  std::string name;
  std::map<std::string, std::string> attr;
  std::string text;
  std::vector<std::unique_ptr<Node>> kids;
  const Node* child(const std::string& n) const {
    for (auto& k : kids)
      if (k->name == n) return k.get();
    return nullptr;
  }
  std::string type() const {
    auto it = attr.find("type");
    return it == attr.end() ? "" : it->second;
  }
};

// E57 names may carry a namespace prefix ("e57:x"); the reader matches local names.
std::unique_ptr<Node> to_node(const tinyxml2::XMLElement& e) {
  auto node = std::make_unique<Node>();
  std::string nm = e.Name();
  auto colon = nm.find(':');
  node->name = colon == std::string::npos ? nm : nm.substr(colon + 1);
  for (const tinyxml2::XMLAttribute* a = e.FirstAttribute(); a; a = a->Next())
    node->attr[a->Name()] = a->Value();
  for (const tinyxml2::XMLNode* c = e.FirstChild(); c; c = c->NextSibling()) {
    if (const tinyxml2::XMLText* t = c->ToText()) node->text += t->Value();
    else if (const tinyxml2::XMLElement* k = c->ToElement()) node->kids.push_back(to_node(*k));
  }
  return node;
}

std::unique_ptr<Node> parse_xml(const std::string& path, const char* p, size_t n) {
  tinyxml2::XMLDocument doc;
  if (doc.Parse(p, n) != tinyxml2::XML_SUCCESS)
    fail(path, strf("xml: %s at line %d", doc.ErrorName(), doc.ErrorLineNum()));
  const tinyxml2::XMLElement* root = doc.RootElement();
  if (!root) fail(path, "xml: no root element");
  return to_node(*root);
}

double num(const std::string& path, const Node* n, const char* what, double dflt) {
  if (!n) return dflt;
  // An empty Integer/Float element holds the type's default, 0.
  if (n->text.find_first_not_of(" \t\r\n") == std::string::npos) return 0;
  char* end = nullptr;
  double v = std::strtod(n->text.c_str(), &end);
  if (end == n->text.c_str()) fail(path, std::string("xml: ") + what + ": bad number '" + n->text + "'");
  return v;
}
double attr_num(const std::string& path, const Node& n, const char* a, double dflt) {
  auto it = n.attr.find(a);
  if (it == n.attr.end()) return dflt;
  char* end = nullptr;
  double v = std::strtod(it->second.c_str(), &end);
  if (end == it->second.c_str()) fail(path, "xml: " + n.name + "@" + a + ": bad number '" + it->second + "'");
  return v;
}

// One prototype field and its decoder state.
struct Stream {
  std::string name;
  enum Kind { f32, f64, integer } kind = f64;
  double min = 0, scale = 1, offset = 0;
  int bits = 0;
  std::vector<uint8_t> bytes;  // this field's bytestream, concatenated over packets
  double value(size_t i, const std::string& path) const {
    if (kind == f32) {
      if ((i + 1) * 4 > bytes.size()) fail(path, "points: " + name + ": bytestream shorter than recordCount");
      float v;
      std::memcpy(&v, bytes.data() + i * 4, 4);
      return v;
    }
    if (kind == f64) {
      if ((i + 1) * 8 > bytes.size()) fail(path, "points: " + name + ": bytestream shorter than recordCount");
      double v;
      std::memcpy(&v, bytes.data() + i * 8, 8);
      return v;
    }
    uint64_t raw = 0;
    if (bits) {
      uint64_t bit = uint64_t(i) * bits;
      if ((bit + bits + 7) / 8 > bytes.size())
        fail(path, "points: " + name + ": bytestream shorter than recordCount");
      for (int b = 0; b < bits; ++b, ++bit) raw |= uint64_t((bytes[bit >> 3] >> (bit & 7)) & 1) << b;
    }
    return (min + double(raw)) * scale + offset;
  }
};

}  // namespace

PointCloud read_e57(const std::string& path) {
  auto file = read_file(path);
  if (file.size() < 48 || std::memcmp(file.data(), "ASTM-E57", 8))
    fail(path, "header: signature is not ASTM-E57");
  Reader h{file.data(), file.size(), 8, path};
  uint32_t major = h.get<uint32_t>("header: version");
  h.get<uint32_t>("header: version");
  uint64_t phys_len = h.get<uint64_t>("header: physical length");
  uint64_t xml_off = h.get<uint64_t>("header: xml offset");
  uint64_t xml_len = h.get<uint64_t>("header: xml length");
  uint64_t page = h.get<uint64_t>("header: page size");
  if (major != 1) fail(path, strf("header: version %u is not 1", major));
  if (page != kPage) fail(path, strf("header: page size %llu is not 1024", (unsigned long long)page));
  if (phys_len != file.size())
    fail(path, strf("header: physical length %llu != file size %zu (truncated?)",
                    (unsigned long long)phys_len, file.size()));
  if (file.size() % kPage) fail(path, "file size is not a whole number of 1024-byte pages");
  size_t pages = file.size() / kPage;
  std::vector<uint8_t> log(pages * kPayload);
  for (size_t p = 0; p < pages; ++p) {
    const uint8_t* pg = file.data() + p * kPage;
    uint32_t want =
        (uint32_t(pg[1020]) << 24) | (uint32_t(pg[1021]) << 16) | (uint32_t(pg[1022]) << 8) | pg[1023];
    uint32_t got = crc32c(pg, kPayload);
    if (got != want)
      fail(path, strf("page %zu: CRC-32C mismatch (stored %08x, computed %08x)", p, want, got));
    std::memcpy(log.data() + p * kPayload, pg, kPayload);
  }
  uint64_t xl = logical_of(xml_off);
  if (xl > log.size() || log.size() - xl < xml_len)
    fail(path, "header: xml section lies past the end of the file");
  auto root = parse_xml(path, reinterpret_cast<const char*>(log.data() + xl), xml_len);
  const Node* data3d = root->child("data3D");
  if (!data3d) fail(path, "xml: data3D: missing");
  if (data3d->kids.empty()) fail(path, "xml: data3D: the file holds no scans");

  PointCloud pc;
  bool any_color = false, any_int = false;
  for (auto& scan : data3d->kids) {
    const Node* pts = scan->child("points");
    if (!pts || pts->type() != "CompressedVector")
      fail(path, "xml: data3D/" + scan->name + "/points: missing CompressedVector");
    const double count_d = attr_num(path, *pts, "recordCount", 0);
    const double off_d = attr_num(path, *pts, "fileOffset", 0);
    if (!(count_d >= 0 && count_d <= 9e15) || count_d != std::floor(count_d))
      fail(path, strf("xml: points@recordCount: %g is not a count", count_d));
    if (!(off_d >= 0 && off_d <= double(file.size())))
      fail(path, strf("xml: points@fileOffset: %g is outside the file", off_d));
    uint64_t count = uint64_t(count_d);
    uint64_t off = uint64_t(off_d);
    const Node* proto = pts->child("prototype");
    if (!proto) fail(path, "xml: points/prototype: missing");
    if (count == 0) continue;
    std::vector<Stream> st;
    for (auto& f : proto->kids) {
      Stream s;
      s.name = f->name;
      std::string t = f->type();
      if (t == "Float") {
        auto it = f->attr.find("precision");
        s.kind = it != f->attr.end() && it->second == "single" ? Stream::f32 : Stream::f64;
      } else if (t == "Integer" || t == "ScaledInteger") {
        s.kind = Stream::integer;
        double mn = attr_num(path, *f, "minimum", -9.2233720368547758e18),
               mx = attr_num(path, *f, "maximum", 9.2233720368547758e18);
        if (mx < mn) fail(path, "xml: prototype/" + s.name + ": maximum < minimum");
        s.min = mn;
        double range = mx - mn;
        s.bits = 0;
        while (s.bits < 64 && std::ldexp(1.0, s.bits) < range + 1) ++s.bits;
        if (t == "ScaledInteger") {
          s.scale = attr_num(path, *f, "scale", 1);
          s.offset = attr_num(path, *f, "offset", 0);
        }
      } else {
        fail(path, "xml: prototype/" + s.name + ": unsupported type '" + t + "'");
      }
      st.push_back(std::move(s));
    }
    // Every record takes its fields' bits in the file: a count the file cannot
    // hold is refused before the points are allocated. All-constant fields
    // (0 bits) would let a 1 KB file claim any count.
    uint64_t record_bits = 0;
    for (const Stream& s : st)
      record_bits += s.kind == Stream::f32 ? 32 : s.kind == Stream::f64 ? 64 : s.bits;
    if (record_bits == 0)
      fail(path, strf("xml: points@recordCount: %llu records whose fields all take 0 bits (every "
                      "prototype field is constant)",
                      (unsigned long long)count));
    if (count > uint64_t(file.size()) * 8 / record_bits)
      fail(path, strf("xml: points@recordCount: %llu records of %llu bits do not fit the %zu-byte file",
                      (unsigned long long)count, (unsigned long long)record_bits, file.size()));
    // Binary section header, then packets up to the section's logical length.
    uint64_t sec = logical_of(off);
    Reader r{log.data(), log.size(), 0, path};
    r.seek(sec, "points: section header");
    if (r.get<uint8_t>("points: section id") != 1)
      fail(path, "points: section id is not 1 (CompressedVector)");
    r.skip(7, "points: section header");
    uint64_t sec_len = r.get<uint64_t>("points: section length");
    uint64_t data_phys = r.get<uint64_t>("points: data offset");
    if (sec_len > log.size() - sec) fail(path, "points: section runs past the end of the file");
    uint64_t sec_end = sec + sec_len;
    r.seek(logical_of(data_phys), "points: data offset");
    while (r.pos + 4 <= sec_end) {
      size_t start = r.pos;
      uint8_t type = r.get<uint8_t>("points: packet type");
      r.skip(1, "points: packet flags");
      size_t len = size_t(r.get<uint16_t>("points: packet length")) + 1;
      if (start + len > sec_end) fail(path, "points: packet runs past the section end");
      if (type == 1) {
        uint16_t nstreams = r.get<uint16_t>("points: bytestream count");
        if (nstreams != st.size())
          fail(path,
               strf("points: packet has %u bytestreams, prototype has %zu fields", nstreams, st.size()));
        std::vector<uint16_t> lens(nstreams);
        for (auto& l : lens) l = r.get<uint16_t>("points: bytestream length");
        for (size_t k = 0; k < nstreams; ++k) {
          r.need(lens[k], "points: bytestream");
          if (r.pos + lens[k] > start + len) fail(path, "points: bytestream runs past its packet");
          st[k].bytes.insert(st[k].bytes.end(), r.data + r.pos, r.data + r.pos + lens[k]);
          r.pos += lens[k];
        }
      } else if (type != 0 && type != 2) {
        fail(path, strf("points: unknown packet type %u", type));
      }
      r.seek(start + len, "points: packet");
    }
    auto idx = [&](const char* n) -> int {
      for (size_t k = 0; k < st.size(); ++k)
        if (st[k].name == n) return int(k);
      return -1;
    };
    int cx = idx("cartesianX"), cy = idx("cartesianY"), cz = idx("cartesianZ");
    int sr = idx("sphericalRange"), sa = idx("sphericalAzimuth"), se = idx("sphericalElevation");
    bool cart = cx >= 0 && cy >= 0 && cz >= 0;
    if (!cart && !(sr >= 0 && sa >= 0 && se >= 0))
      fail(path, "xml: prototype: neither cartesianX/Y/Z nor sphericalRange/Azimuth/Elevation");
    int inv = idx(cart ? "cartesianInvalidState" : "sphericalInvalidState");
    int cr = idx("colorRed"), cg = idx("colorGreen"), cb = idx("colorBlue"), in = idx("intensity");
    // Colour normalisation: colorLimits when given, else the field's own range.
    auto limits = [&](const char* group, const char* lo, const char* hi, int k, double& a, double& b) {
      a = 0, b = 1;
      if (k < 0) return;
      const Node& f = *proto->kids[size_t(k)];
      a = attr_num(path, f, "minimum", 0);
      b = attr_num(path, f, "maximum", 1);
      if (const Node* g = scan->child(group)) {
        a = num(path, g->child(lo), lo, a);
        b = num(path, g->child(hi), hi, b);
      }
      if (!(b > a)) b = a + 1;
    };
    double c0[3], c1[3];
    limits("colorLimits", "colorRedMinimum", "colorRedMaximum", cr, c0[0], c1[0]);
    limits("colorLimits", "colorGreenMinimum", "colorGreenMaximum", cg, c0[1], c1[1]);
    limits("colorLimits", "colorBlueMinimum", "colorBlueMaximum", cb, c0[2], c1[2]);
    Eigen::Quaterniond q = Eigen::Quaterniond::Identity();
    Eigen::Vector3d t = Eigen::Vector3d::Zero();
    if (const Node* pose = scan->child("pose")) {
      if (const Node* rot = pose->child("rotation"))
        q = Eigen::Quaterniond(num(path, rot->child("w"), "pose/rotation/w", 1),
                               num(path, rot->child("x"), "pose/rotation/x", 0),
                               num(path, rot->child("y"), "pose/rotation/y", 0),
                               num(path, rot->child("z"), "pose/rotation/z", 0))
                .normalized();
      if (const Node* tr = pose->child("translation"))
        t = {num(path, tr->child("x"), "pose/translation/x", 0),
             num(path, tr->child("y"), "pose/translation/y", 0),
             num(path, tr->child("z"), "pose/translation/z", 0)};
    }
    Eigen::Matrix3d R = q.toRotationMatrix();
    bool col = cr >= 0 && cg >= 0 && cb >= 0;
    size_t base = pc.size();
    // Pad attributes of earlier scans that lacked colour/intensity.
    if (col && !any_color) pc.colors.assign(base, Eigen::Vector3f::Zero());
    if (in >= 0 && !any_int) pc.intensity.assign(base, 0.f);
    any_color |= col;
    any_int |= in >= 0;
    for (uint64_t i = 0; i < count; ++i) {
      if (inv >= 0 && st[size_t(inv)].value(i, path) != 0) continue;
      Eigen::Vector3d p;
      if (cart) {
        p = {st[size_t(cx)].value(i, path), st[size_t(cy)].value(i, path), st[size_t(cz)].value(i, path)};
      } else {
        double rr = st[size_t(sr)].value(i, path), az = st[size_t(sa)].value(i, path),
               el = st[size_t(se)].value(i, path);
        p = {rr * std::cos(el) * std::cos(az), rr * std::cos(el) * std::sin(az), rr * std::sin(el)};
      }
      pc.positions.push_back(R * p + t);
      if (any_color) {
        Eigen::Vector3f c = Eigen::Vector3f::Zero();
        if (col) {
          int ks[3] = {cr, cg, cb};
          for (int k = 0; k < 3; ++k)
            c[k] = float((st[size_t(ks[k])].value(i, path) - c0[k]) / (c1[k] - c0[k]));
        }
        pc.colors.push_back(c);
      }
      if (any_int) pc.intensity.push_back(in >= 0 ? float(st[size_t(in)].value(i, path)) : 0.f);
    }
  }
  pc.width = uint32_t(pc.size());
  pc.validate(path);
  return pc;
}

void write_e57(const std::string& path, const PointCloud& pc) {
  pc.validate(path);
  detail::warn_las_records_dropped(path, pc, "E57");
  size_t n = pc.size();
  bool col = pc.has_colors(), in = pc.has_intensity();
  std::vector<int> width = {8, 8, 8};  // bytes per record per stream; colours are 8-bit integers
  if (col) width.insert(width.end(), {1, 1, 1});
  if (in) width.push_back(4);
  int rec = 0;
  for (int w : width) rec += w;
  size_t chunk = std::max<size_t>(1, 60000 / size_t(rec));

  detail::Writer L;  // logical bytes
  L.buf.resize(48, 0);
  size_t sec = L.buf.size();
  L.buf.resize(sec + 32, 0);
  auto q8 = [](float c) { return uint8_t(std::lround(std::clamp(c, 0.f, 1.f) * 255.f)); };
  for (size_t s = 0; s < n; s += chunk) {
    size_t m = std::min(chunk, n - s);
    size_t start = L.buf.size();
    size_t ns = width.size();
    size_t len = 6 + 2 * ns + m * size_t(rec);
    size_t padded = (len + 3) / 4 * 4;
    L.put<uint8_t>(1);
    L.put<uint8_t>(0);
    L.put<uint16_t>(uint16_t(padded - 1));
    L.put<uint16_t>(uint16_t(ns));
    for (int w : width) L.put<uint16_t>(uint16_t(m * size_t(w)));
    for (int k = 0; k < 3; ++k)
      for (size_t i = s; i < s + m; ++i) L.put<double>(pc.positions[i][k]);
    if (col)
      for (int k = 0; k < 3; ++k)
        for (size_t i = s; i < s + m; ++i) L.put<uint8_t>(q8(pc.colors[i][k]));
    if (in)
      for (size_t i = s; i < s + m; ++i) L.put<float>(pc.intensity[i]);
    L.buf.resize(start + padded, 0);
  }
  size_t sec_len = L.buf.size() - sec;
  L.put_at<uint8_t>(sec, 1);
  L.put_at<uint64_t>(sec + 8, sec_len);
  L.put_at<uint64_t>(sec + 16, physical_of(sec + 32));
  L.put_at<uint64_t>(sec + 24, 0);

  auto [lo, hi] = pc.bounds();
  std::mt19937_64 rng(std::random_device{}());
  auto guid = [&] {
    return strf("{%08llX-%04llX-%04llX-%04llX-%012llX}", (unsigned long long)(rng() & 0xffffffff),
                (unsigned long long)(rng() & 0xffff), (unsigned long long)((rng() & 0x0fff) | 0x4000),
                (unsigned long long)((rng() & 0x3fff) | 0x8000),
                (unsigned long long)(rng() & 0xffffffffffffULL));
  };
  std::string x =
      "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<e57Root type=\"Structure\" "
      "xmlns=\"http://www.astm.org/COMMIT/E57/2010-e57-v1.0\">\n";
  x += "<formatName type=\"String\"><![CDATA[ASTM E57 3D Imaging Data File]]></formatName>\n";
  x += "<guid type=\"String\"><![CDATA[" + guid() + "]]></guid>\n";
  x += "<versionMajor type=\"Integer\">1</versionMajor>\n<versionMinor type=\"Integer\">0</versionMinor>\n";
  x += "<e57LibraryVersion type=\"String\"><![CDATA[parallax]]></e57LibraryVersion>\n";
  x += "<coordinateMetadata type=\"String\"></coordinateMetadata>\n";
  x += "<data3D type=\"Vector\" allowHeterogeneousChildren=\"1\">\n<vectorChild type=\"Structure\">\n";
  x += "<guid type=\"String\"><![CDATA[" + guid() + "]]></guid>\n";
  if (n) {
    x += "<cartesianBounds type=\"Structure\">";
    const char* ax[3] = {"x", "y", "z"};
    for (int k = 0; k < 3; ++k)
      x += strf("<%sMinimum type=\"Float\">%.17g</%sMinimum><%sMaximum type=\"Float\">%.17g</%sMaximum>",
                ax[k], lo[k], ax[k], ax[k], hi[k], ax[k]);
    x += "</cartesianBounds>\n";
  }
  if (col) {
    x += "<colorLimits type=\"Structure\">";
    for (const char* c : {"Red", "Green", "Blue"})
      x += strf(
          "<color%sMinimum type=\"Integer\">0</color%sMinimum><color%sMaximum "
          "type=\"Integer\">255</color%sMaximum>",
          c, c, c, c);
    x += "</colorLimits>\n";
  }
  x += strf(
      "<points type=\"CompressedVector\" fileOffset=\"%llu\" recordCount=\"%zu\">\n<prototype "
      "type=\"Structure\">\n",
      (unsigned long long)physical_of(sec), n);
  for (const char* c : {"cartesianX", "cartesianY", "cartesianZ"}) x += strf("<%s type=\"Float\"/>\n", c);
  if (col)
    for (const char* c : {"colorRed", "colorGreen", "colorBlue"})
      x += strf("<%s type=\"Integer\" minimum=\"0\" maximum=\"255\"/>\n", c);
  if (in) x += "<intensity type=\"Float\" precision=\"single\"/>\n";
  x += "</prototype>\n<codecs type=\"Vector\" "
       "allowHeterogeneousChildren=\"1\"></codecs>\n</points>\n</vectorChild>\n</data3D>\n";
  x += "<images2D type=\"Vector\" allowHeterogeneousChildren=\"1\"></images2D>\n</e57Root>\n";
  size_t xml_at = L.buf.size();
  L.buf.insert(L.buf.end(), x.begin(), x.end());
  size_t pages = (L.buf.size() + kPayload - 1) / kPayload;
  L.buf.resize(pages * kPayload, 0);
  std::memcpy(L.buf.data(), "ASTM-E57", 8);
  L.put_at<uint32_t>(8, 1);
  L.put_at<uint32_t>(12, 0);
  L.put_at<uint64_t>(16, pages * kPage);
  L.put_at<uint64_t>(24, physical_of(xml_at));
  L.put_at<uint64_t>(32, x.size());
  L.put_at<uint64_t>(40, kPage);
  std::vector<uint8_t> out(pages * kPage);
  for (size_t p = 0; p < pages; ++p) {
    uint8_t* pg = out.data() + p * kPage;
    std::memcpy(pg, L.buf.data() + p * kPayload, kPayload);
    uint32_t c = crc32c(pg, kPayload);
    pg[1020] = uint8_t(c >> 24), pg[1021] = uint8_t(c >> 16), pg[1022] = uint8_t(c >> 8),
    pg[1023] = uint8_t(c);
  }
  detail::save_bytes(path, out);
}

}  // namespace px::io
