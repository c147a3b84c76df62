#include "scene/scene.h"

#include <Eigen/Geometry>
#include <cmath>
#include <filesystem>
#include <map>
#include <nlohmann/json.hpp>

#include "core/error.h"
#include "core/fs.h"
#include "core/log.h"
#include "io/image_io.h"
#include "scene/gltf_loader.h"
#include "scene/primitives.h"

namespace fs = std::filesystem;
using json = nlohmann::json;

namespace px::scene {

size_t Scene::triangle_count() const {
  size_t n = 0;
  for (auto& o : objects) n += o.indices.size() / 3;
  return n;
}

namespace {

constexpr double kPi = 3.14159265358979323846;

// JSON access that names the file and the field on every failure.
struct Ctx {
  std::string src, base;
  [[noreturn]] void bad(const std::string& field, const std::string& what) const {
    fail(src, field + ": " + what);
  }
  const json& req(const json& j, const std::string& path, const char* key) const {
    if (!j.is_object() || !j.contains(key)) bad(path + key, "missing");
    return j[key];
  }
  std::string req_str(const json& j, const std::string& path, const char* key) const {
    const json& v = req(j, path, key);
    if (!v.is_string()) bad(path + key, "expected a string");
    return v.get<std::string>();
  }
  double number(const json& j, const std::string& field) const {
    if (!j.is_number()) bad(field, "expected a number");
    return j.get<double>();
  }
  double num(const json& j, const std::string& path, const char* key, double dflt) const {
    if (!j.contains(key)) return dflt;
    return number(j[key], path + key);
  }
  int integer(const json& j, const std::string& path, const char* key, int dflt) const {
    if (!j.contains(key)) return dflt;
    if (!j[key].is_number_integer()) bad(path + key, "expected an integer");
    return j[key].get<int>();
  }
  std::string str(const json& j, const std::string& path, const char* key, const std::string& dflt) const {
    if (!j.contains(key)) return dflt;
    if (!j[key].is_string()) bad(path + key, "expected a string");
    return j[key].get<std::string>();
  }
  Eigen::Vector3d vec3(const json& j, const std::string& field) const {
    if (!j.is_array() || j.size() != 3) bad(field, "expected [x, y, z]");
    return {number(j[0], field), number(j[1], field), number(j[2], field)};
  }
  Eigen::Vector3d vec3(const json& j, const std::string& path, const char* key, Eigen::Vector3d dflt) const {
    if (!j.contains(key)) return dflt;
    return vec3(j[key], path + key);
  }
  // A colour: [r, g, b] in 0..1 or a grey number.
  Eigen::Vector3f color(const json& j, const std::string& path, const char* key, Eigen::Vector3f dflt) const {
    if (!j.contains(key)) return dflt;
    const json& c = j[key];
    if (c.is_number()) return Eigen::Vector3f::Constant(float(c.get<double>()));
    return vec3(c, path + key).cast<float>();
  }
  void check_keys(const json& j, const std::string& path, std::initializer_list<const char*> allowed) const {
    if (!j.is_object())
      bad(path.empty() ? "top level" : path.substr(0, path.size() - 1), "expected an object");
    for (auto it = j.begin(); it != j.end(); ++it) {
      bool ok = false;
      for (const char* a : allowed) ok = ok || it.key() == a;
      if (!ok) bad(path + it.key(), "unknown field");
    }
  }
};

Eigen::Matrix4d transform_of(const Ctx& c, const json& j, const std::string& path) {
  Eigen::Vector3d t = c.vec3(j, path, "position", Eigen::Vector3d::Zero());
  Eigen::Vector3d r = c.vec3(j, path, "rotate", Eigen::Vector3d::Zero()) * kPi / 180.0;
  Eigen::Vector3d s = Eigen::Vector3d::Ones();
  if (j.contains("scale")) {
    if (j["scale"].is_number()) s.setConstant(j["scale"].get<double>());
    else s = c.vec3(j["scale"], path + "scale");
  }
  Eigen::Matrix3d R = (Eigen::AngleAxisd(r.z(), Eigen::Vector3d::UnitZ()) *
                       Eigen::AngleAxisd(r.y(), Eigen::Vector3d::UnitY()) *
                       Eigen::AngleAxisd(r.x(), Eigen::Vector3d::UnitX()))
                          .toRotationMatrix();
  Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
  m.topLeftCorner<3, 3>() = R * s.asDiagonal();
  m.topRightCorner<3, 1>() = t;
  return m;
}

Material parse_material(const Ctx& c, const json& j, const std::string& name, Scene& sc) {
  std::string p = "materials." + name + ".";
  c.check_keys(j, p, {"type", "color", "color2", "scale", "detail", "file"});
  Material m;
  m.name = name;
  std::string t = c.str(j, p, "type", "noise");
  static const std::map<std::string, MaterialType> types = {
      {"constant", MaterialType::constant}, {"texture", MaterialType::texture},
      {"checker", MaterialType::checker},   {"noise", MaterialType::noise},
      {"bricks", MaterialType::bricks},     {"speckle", MaterialType::speckle}};
  auto it = types.find(t);
  if (it == types.end())
    c.bad(p + "type", "'" + t + "' is not constant|texture|checker|noise|bricks|speckle");
  m.type = it->second;
  m.color = c.color(j, p, "color", m.color);
  m.color2 = c.color(j, p, "color2", m.color2);
  m.scale = float(c.num(j, p, "scale", m.type == MaterialType::texture ? 1.0 : m.scale));
  m.detail = float(c.num(j, p, "detail", m.type == MaterialType::constant ? 0.0 : m.detail));
  if (m.type == MaterialType::texture) {
    std::string file = c.req_str(j, p, "file");
    fs::path fp = fs::path(c.base) / file;
    if (!fs::is_regular_file(fp)) c.bad(p + "file", "texture '" + fp.string() + "' not found");
    m.texture = int(sc.textures.size());
    sc.textures.push_back(io::read_image_u8(fp.string(), 4));
    if (!j.contains("color")) m.color = Eigen::Vector3f::Ones();
  }
  return m;
}

Rig parse_rig(const Ctx& c, const json& j, const std::string& p, bool stereo) {
  c.check_keys(j, p,
               {"type", "views", "target", "radius", "elevation", "min_elevation", "max_elevation",
                "position", "baseline", "keyframes"});
  Rig r;
  std::string t = c.str(j, p, "type", stereo ? "stereo" : "orbit");
  if (t == "orbit") r.type = Rig::Type::orbit;
  else if (t == "hemisphere") r.type = Rig::Type::hemisphere;
  else if (t == "stereo") r.type = Rig::Type::stereo;
  else if (t == "path") r.type = Rig::Type::path;
  else c.bad(p + "type", "'" + t + "' is not orbit|hemisphere|stereo|path");
  if (stereo && r.type != Rig::Type::stereo) c.bad(p + "type", "the stereo rig must have type stereo");
  r.views = c.integer(j, p, "views", r.type == Rig::Type::stereo ? 2 : r.views);
  if (r.views < 1 || r.views > 100000) c.bad(p + "views", "must be 1..100000");
  r.target = c.vec3(j, p, "target", r.target);
  r.radius = c.num(j, p, "radius", r.radius);
  if (r.radius <= 0) c.bad(p + "radius", "must be > 0");
  r.elevation_deg = c.num(j, p, "elevation", r.elevation_deg);
  r.min_elevation_deg = c.num(j, p, "min_elevation", r.min_elevation_deg);
  r.max_elevation_deg = c.num(j, p, "max_elevation", r.max_elevation_deg);
  r.position = c.vec3(j, p, "position", r.position);
  r.baseline = c.num(j, p, "baseline", r.baseline);
  if (r.type == Rig::Type::stereo && r.baseline <= 0) c.bad(p + "baseline", "must be > 0");
  if (r.type == Rig::Type::stereo) r.views = 2;
  if (r.type == Rig::Type::path) {
    const json& k = c.req(j, p, "keyframes");
    if (!k.is_array() || k.size() < 2)
      c.bad(p + "keyframes", "expected an array of at least 2 {position, target}");
    for (size_t i = 0; i < k.size(); ++i) {
      std::string kp = p + "keyframes[" + std::to_string(i) + "].";
      c.check_keys(k[i], kp, {"position", "target"});
      r.keyframes.emplace_back(c.vec3(c.req(k[i], kp, "position"), kp + "position"),
                               c.vec3(k[i], kp, "target", r.target));
    }
  }
  return r;
}

io::Intrinsics parse_intrinsics(const Ctx& c, const json& j, const std::string& p) {
  c.check_keys(j, p, {"width", "height", "fov", "fx", "fy", "cx", "cy", "distortion"});
  int w = c.integer(j, p, "width", 320), h = c.integer(j, p, "height", 240);
  if (w < 1 || w > 8192) c.bad(p + "width", "must be 1..8192");
  if (h < 1 || h > 8192) c.bad(p + "height", "must be 1..8192");
  io::Intrinsics k;
  if (j.contains("fx")) {
    k.width = w, k.height = h;
    k.fx = c.num(j, p, "fx", 0);
    k.fy = c.num(j, p, "fy", k.fx);
    k.cx = c.num(j, p, "cx", 0.5 * w);
    k.cy = c.num(j, p, "cy", 0.5 * h);
    if (k.fx <= 0 || k.fy <= 0) c.bad(p + "fx", "must be > 0");
  } else {
    double fov = c.num(j, p, "fov", 50.0);
    if (fov <= 1 || fov >= 179) c.bad(p + "fov", "must be 1..179 degrees (horizontal)");
    k = io::Intrinsics::from_fov(w, h, fov * kPi / 180.0);
  }
  if (j.contains("distortion")) {
    const json& d = j["distortion"];
    if (!d.is_array() || (d.size() != 4 && d.size() != 5))
      c.bad(p + "distortion", "expected [k1, k2, p1, p2] or [k1, k2, p1, p2, k3]");
    std::string f = p + "distortion";
    k.dist.k1 = c.number(d[0], f), k.dist.k2 = c.number(d[1], f);
    k.dist.p1 = c.number(d[2], f), k.dist.p2 = c.number(d[3], f);
    if (d.size() == 5) k.dist.k3 = c.number(d[4], f);
  }
  return k;
}

Projector parse_projector(const Ctx& c, const json& j) {
  const std::string p = "projector.";
  c.check_keys(j, p, {"position", "target", "camera", "pattern", "color", "intensity"});
  Projector pr;
  const Eigen::Vector3d eye = c.vec3(c.req(j, p, "position"), p + "position");
  const Eigen::Vector3d target = c.vec3(c.req(j, p, "target"), p + "target");
  if ((target - eye).norm() == 0) c.bad(p + "target", "must differ from position");
  pr.c2w = look_at(eye, target);
  pr.intrinsics = parse_intrinsics(c, j.contains("camera") ? j["camera"] : json::object(), p + "camera.");
  if (pr.intrinsics.dist.any()) c.bad(p + "camera.distortion", "the projector is distortion-free");
  pr.color = c.color(j, p, "color", pr.color) * float(c.num(j, p, "intensity", 1.0));
  if (j.contains("pattern")) {
    const fs::path fp = fs::path(c.base) / c.req_str(j, p, "pattern");
    if (!fs::is_regular_file(fp)) c.bad(p + "pattern", "image '" + fp.string() + "' not found");
    const ImageF im = io::read_image_f(fp.string());
    if (im.width() != pr.intrinsics.width || im.height() != pr.intrinsics.height)
      c.bad(p + "pattern", strf("image is %dx%d, the projector camera %dx%d", im.width(), im.height(),
                                pr.intrinsics.width, pr.intrinsics.height));
    // Grey: the mean of the colour channels (alpha ignored).
    const int nc = std::min(3, im.channels());
    pr.pattern = ImageF(im.width(), im.height(), 1);
    for (int y = 0; y < im.height(); ++y)
      for (int x = 0; x < im.width(); ++x) {
        float v = 0;
        for (int ch = 0; ch < nc; ++ch) v += im.at(x, y, ch);
        pr.pattern.at(x, y) = v / nc;
      }
  }
  return pr;
}

}  // namespace

Scene parse_scene(const std::string& text, const std::string& source, const std::string& base_dir) {
  Ctx c{source, base_dir};
  json j;
  try {
    j = json::parse(text);
  } catch (const json::exception& e) {
    fail(source, std::string("not valid JSON: ") + e.what());
  }
  c.check_keys(j, "",
               {"name", "description", "materials", "objects", "lights", "ambient", "background", "camera",
                "views", "stereo", "supersample", "projector"});
  Scene sc;
  sc.source = source;
  sc.name = c.str(j, "", "name", fs::path(source).stem().string());
  sc.description = c.str(j, "", "description", "");
  sc.supersample = c.integer(j, "", "supersample", 2);
  if (sc.supersample < 1 || sc.supersample > 4) c.bad("supersample", "must be 1..4");
  // Materials: an object of name -> material. "default" always exists.
  std::map<std::string, int> mat_index;
  sc.materials.push_back(Material{.name = "default"});
  mat_index["default"] = 0;
  if (j.contains("materials")) {
    const json& ms = j["materials"];
    if (!ms.is_object()) c.bad("materials", "expected an object of name: material");
    for (auto it = ms.begin(); it != ms.end(); ++it) {
      Material m = parse_material(c, it.value(), it.key(), sc);
      if (mat_index.count(it.key())) sc.materials[size_t(mat_index[it.key()])] = m;
      else {
        mat_index[it.key()] = int(sc.materials.size());
        sc.materials.push_back(m);
      }
    }
  }
  const json& objs = c.req(j, "", "objects");
  if (!objs.is_array() || objs.empty()) c.bad("objects", "expected a non-empty array");
  for (size_t i = 0; i < objs.size(); ++i) {
    const json& o = objs[i];
    std::string p = "objects[" + std::to_string(i) + "].";
    c.check_keys(o, p,
                 {"name", "shape", "material", "position", "rotate", "scale", "size", "radius", "height",
                  "segments", "file"});
    std::string shape = c.req_str(o, p, "shape");
    Object obj;
    obj.name = c.str(o, p, "name", shape + std::to_string(i));
    std::string mname = c.str(o, p, "material", "default");
    auto mi = mat_index.find(mname);
    if (mi == mat_index.end()) c.bad(p + "material", "'" + mname + "' is not defined in materials");
    obj.material = mi->second;
    Eigen::Matrix4d T = transform_of(c, o, p);
    MeshBuilder mb;
    if (shape == "plane") {
      Eigen::Vector3d s(4, 4, 0);
      if (o.contains("size")) {
        const json& sz = o["size"];
        if (!sz.is_array() || sz.size() != 2) c.bad(p + "size", "expected [sx, sy]");
        s = {c.number(sz[0], p + "size"), c.number(sz[1], p + "size"), 0};
      }
      make_plane(mb, s.x(), s.y());
    } else if (shape == "box") {
      make_box(mb, c.vec3(o, p, "size", Eigen::Vector3d(1, 1, 1)));
    } else if (shape == "sphere") {
      make_sphere(mb, c.num(o, p, "radius", 0.5), c.integer(o, p, "segments", 24));
    } else if (shape == "cylinder") {
      make_cylinder(mb, c.num(o, p, "radius", 0.5), c.num(o, p, "height", 1.0),
                    c.integer(o, p, "segments", 32));
    } else if (shape == "mesh") {
      std::string file = c.req_str(o, p, "file");
      fs::path fp = fs::path(base_dir) / file;
      if (!fs::is_regular_file(fp)) c.bad(p + "file", "mesh '" + fp.string() + "' not found");
      GltfMesh g = load_gltf(fp.string());
      // Materials from the glTF, unless the object names one explicitly.
      int first = int(sc.materials.size());
      for (auto& gm : g.materials) {
        Material m;
        m.name = obj.name + "/" + gm.name;
        m.color = gm.base_color;
        m.detail = 0;
        m.scale = 1;  // glTF uvs are texture coordinates
        if (gm.texture.empty()) m.type = MaterialType::constant;
        else {
          m.type = MaterialType::texture;
          m.texture = int(sc.textures.size());
          sc.textures.push_back(gm.texture);
        }
        sc.materials.push_back(m);
      }
      mb.v = std::move(g.vertices);
      mb.idx = std::move(g.indices);
      if (!o.contains("material")) {
        obj.tri_material.resize(g.tri_material.size());
        for (size_t t = 0; t < g.tri_material.size(); ++t) obj.tri_material[t] = first + g.tri_material[t];
      }
    } else {
      c.bad(p + "shape", "'" + shape + "' is not plane|box|sphere|cylinder|mesh");
    }
    Eigen::Matrix3d N = T.topLeftCorner<3, 3>().inverse().transpose();
    for (auto& v : mb.v) {
      Eigen::Vector4d q = T * Eigen::Vector4d(v.p.x(), v.p.y(), v.p.z(), 1.0);
      v.p = q.head<3>().cast<float>();
      v.n = (N * v.n.cast<double>()).normalized().cast<float>();
    }
    obj.vertices = std::move(mb.v);
    obj.indices = std::move(mb.idx);
    sc.objects.push_back(std::move(obj));
  }
  if (sc.objects.size() > 65535) c.bad("objects", "at most 65535 objects");
  if (sc.materials.size() > 65535) c.bad("materials", "at most 65535 materials");
  if (j.contains("lights")) {
    const json& ls = j["lights"];
    if (!ls.is_array()) c.bad("lights", "expected an array");
    if (ls.size() > 4) c.bad("lights", "at most 4 directional lights");
    for (size_t i = 0; i < ls.size(); ++i) {
      std::string p = "lights[" + std::to_string(i) + "].";
      c.check_keys(ls[i], p, {"direction", "color", "intensity"});
      Light l;
      Eigen::Vector3d d = c.vec3(c.req(ls[i], p, "direction"), p + "direction");
      if (d.norm() == 0) c.bad(p + "direction", "must be non-zero");
      l.direction = d.normalized().cast<float>();
      l.color = c.color(ls[i], p, "color", l.color) * float(c.num(ls[i], p, "intensity", 1.0));
      sc.lights.push_back(l);
    }
  } else {
    sc.lights.push_back(
        Light{Eigen::Vector3f(-0.4f, -0.3f, -1.0f).normalized(), Eigen::Vector3f::Constant(0.8f)});
  }
  sc.ambient = c.color(j, "", "ambient", sc.ambient);
  if (j.contains("background")) {
    const json& b = j["background"];
    c.check_keys(b, "background.", {"type", "color", "color2"});
    std::string t = c.str(b, "background.", "type", "color");
    if (t == "color") sc.background.type = BackgroundType::color;
    else if (t == "transparent") sc.background.type = BackgroundType::transparent;
    else if (t == "gradient") sc.background.type = BackgroundType::gradient;
    else c.bad("background.type", "'" + t + "' is not color|transparent|gradient");
    sc.background.color = c.color(b, "background.", "color", sc.background.color);
    sc.background.color2 = c.color(b, "background.", "color2", sc.background.color2);
  }
  sc.intrinsics = parse_intrinsics(c, j.contains("camera") ? j["camera"] : json::object(), "camera.");
  sc.views = parse_rig(c, j.contains("views") ? j["views"] : json::object(), "views.", false);
  if (j.contains("stereo")) sc.stereo = parse_rig(c, j["stereo"], "stereo.", true);
  if (j.contains("projector")) sc.projector = parse_projector(c, j["projector"]);
  return sc;
}

Scene load_scene(const std::string& path) {
  return parse_scene(read_text(path), path, fs::path(path).parent_path().string());
}

void set_resolution(Scene& s, int width, int height) {
  io::Intrinsics& k = s.intrinsics;
  if (width < 1 || height < 1 || width > 8192 || height > 8192)
    throw Error(strf("invalid resolution %dx%d (1..8192)", width, height));
  double sx = double(width) / k.width, sy = double(height) / k.height;
  k.fx *= sx, k.cx *= sx, k.fy *= sy, k.cy *= sy;
  k.width = width, k.height = height;
}

Eigen::Matrix4d look_at(const Eigen::Vector3d& eye, const Eigen::Vector3d& target,
                        const Eigen::Vector3d& up) {
  Eigen::Vector3d z = (target - eye).normalized();
  Eigen::Vector3d x = z.cross(up);
  if (x.norm() < 1e-9) x = z.cross(Eigen::Vector3d::UnitY());
  x.normalize();
  Eigen::Vector3d y = z.cross(x);  // OpenCV: y down
  Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
  m.block<3, 1>(0, 0) = x;
  m.block<3, 1>(0, 1) = y;
  m.block<3, 1>(0, 2) = z;
  m.block<3, 1>(0, 3) = eye;
  return m;
}

std::vector<Eigen::Matrix4d> rig_poses(const Rig& r) {
  std::vector<Eigen::Matrix4d> out;
  auto sph = [&](double az, double el) -> Eigen::Vector3d {
    return r.target +
           r.radius * Eigen::Vector3d(std::cos(el) * std::cos(az), std::cos(el) * std::sin(az), std::sin(el));
  };
  switch (r.type) {
    case Rig::Type::orbit:
      for (int i = 0; i < r.views; ++i)
        out.push_back(look_at(sph(2 * kPi * i / r.views - kPi / 2, r.elevation_deg * kPi / 180), r.target));
      break;
    case Rig::Type::hemisphere: {
      // Fibonacci spiral over the band of sin(elevation) in [min, max].
      double s0 = std::sin(r.min_elevation_deg * kPi / 180), s1 = std::sin(r.max_elevation_deg * kPi / 180);
      double golden = kPi * (3.0 - std::sqrt(5.0));
      for (int i = 0; i < r.views; ++i) {
        double s = s0 + (s1 - s0) * (i + 0.5) / r.views;
        out.push_back(look_at(sph(golden * i, std::asin(s)), r.target));
      }
      break;
    }
    case Rig::Type::stereo: {
      Eigen::Matrix4d left = look_at(r.position, r.target);
      Eigen::Matrix4d right = left;
      right.block<3, 1>(0, 3) += r.baseline * left.block<3, 1>(0, 0);
      out = {left, right};
      break;
    }
    case Rig::Type::path: {
      size_t nk = r.keyframes.size();
      for (int i = 0; i < r.views; ++i) {
        double u = r.views == 1 ? 0 : double(i) / (r.views - 1) * double(nk - 1);
        size_t k = std::min(size_t(u), nk - 2);
        double f = u - double(k);
        Eigen::Vector3d p = (1 - f) * r.keyframes[k].first + f * r.keyframes[k + 1].first;
        Eigen::Vector3d t = (1 - f) * r.keyframes[k].second + f * r.keyframes[k + 1].second;
        out.push_back(look_at(p, t));
      }
      break;
    }
  }
  return out;
}

}  // namespace px::scene
