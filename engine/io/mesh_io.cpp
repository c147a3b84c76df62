// Mesh writers beside PLY: Wavefront OBJ and binary glTF. This is the one TU
// with TINYGLTF_IMPLEMENTATION (engine/scene's loader uses it through px_io),
// built without tinygltf's own stb: scene/gltf_loader.cpp decodes images
// through a callback into the already-linked stbi.
#include <algorithm>
#include <cmath>
#include <cstring>
#include <fstream>

#include "core/error.h"
#include "core/fs.h"
#include "core/log.h"
#include "io/points_io.h"

#define TINYGLTF_IMPLEMENTATION
#define TINYGLTF_NO_STB_IMAGE
#define TINYGLTF_NO_STB_IMAGE_WRITE
#define TINYGLTF_NO_EXTERNAL_IMAGE
#include <tiny_gltf.h>

namespace px::io {
namespace {

void check_mesh(const std::string& path, const PointCloud& m) {
  m.validate(path);
  if (m.triangles.empty()) fail(path, "faces: the cloud has no triangles (not a mesh)");
  for (size_t i = 0; i < m.size(); ++i)
    if (!m.positions[i].allFinite()) fail(path, strf("positions: vertex %zu is not finite", i));
}

void write_obj(const std::string& path, const PointCloud& m) {
  write_atomic(path, [&](const std::filesystem::path& tmp) {
    std::ofstream f(tmp);
    if (!f) fail(path, "cannot open for writing");
    f << "# parallax mesh: " << m.size() << " vertices, " << m.triangles.size() << " triangles\n";
    char line[160];
    for (size_t i = 0; i < m.size(); ++i) {
      const auto& p = m.positions[i];
      // Vertex colours as the common "v x y z r g b" extension (MeshLab, Open3D, Blender read it).
      if (m.has_colors())
        std::snprintf(line, sizeof line, "v %.17g %.17g %.17g %.6g %.6g %.6g\n", p.x(), p.y(), p.z(),
                      double(m.colors[i].x()), double(m.colors[i].y()), double(m.colors[i].z()));
      else std::snprintf(line, sizeof line, "v %.17g %.17g %.17g\n", p.x(), p.y(), p.z());
      f << line;
    }
    for (const auto& n : m.normals) {
      std::snprintf(line, sizeof line, "vn %.9g %.9g %.9g\n", double(n.x()), double(n.y()), double(n.z()));
      f << line;
    }
    for (const auto& t : m.triangles) {
      if (m.has_normals())
        f << "f " << t[0] + 1 << "//" << t[0] + 1 << ' ' << t[1] + 1 << "//" << t[1] + 1 << ' ' << t[2] + 1
          << "//" << t[2] + 1 << '\n';
      else f << "f " << t[0] + 1 << ' ' << t[1] + 1 << ' ' << t[2] + 1 << '\n';
    }
    close_checked(f, path);
  });
}

// glTF is +Y up, Parallax +Z up (docs/formats.md): (x, y, z) -> (x, z, -y),
// the inverse of the loader's turn. Positions are float relative to the
// bounds centre, which the node's (double) translation adds back, so
// georeferenced meshes keep their precision.
void write_glb(const std::string& path, const PointCloud& m) {
  auto [lo, hi] = m.bounds();
  const Eigen::Vector3d c = 0.5 * (lo + hi);
  auto turn = [](const Eigen::Vector3d& v) { return Eigen::Vector3d(v.x(), v.z(), -v.y()); };
  tinygltf::Model g;
  g.asset.version = "2.0";
  g.asset.generator = "parallax";
  tinygltf::Buffer buf;
  auto append = [&](const void* data, size_t bytes) {
    size_t at = buf.data.size();
    buf.data.resize(at + bytes);
    std::memcpy(buf.data.data() + at, data, bytes);
    while (buf.data.size() % 4) buf.data.push_back(0);
    return at;
  };
  auto add_view = [&](size_t offset, size_t bytes, int target) {
    tinygltf::BufferView v;
    v.buffer = 0, v.byteOffset = offset, v.byteLength = bytes, v.target = target;
    g.bufferViews.push_back(v);
    return int(g.bufferViews.size() - 1);
  };
  auto add_accessor = [&](int view, int comp, size_t count, int type, bool normalized = false) {
    tinygltf::Accessor a;
    a.bufferView = view, a.componentType = comp, a.count = count, a.type = type, a.normalized = normalized;
    g.accessors.push_back(a);
    return int(g.accessors.size() - 1);
  };
  std::vector<float> pos(3 * m.size());
  Eigen::Vector3d pmin = Eigen::Vector3d::Constant(1e300), pmax = -pmin;
  for (size_t i = 0; i < m.size(); ++i) {
    const Eigen::Vector3d q = turn(m.positions[i] - c);
    for (int k = 0; k < 3; ++k) pos[3 * i + k] = float(q[k]);
    pmin = pmin.cwiseMin(q.cast<float>().cast<double>());
    pmax = pmax.cwiseMax(q.cast<float>().cast<double>());
  }
  tinygltf::Primitive prim;
  prim.mode = TINYGLTF_MODE_TRIANGLES;
  {
    int v = add_view(append(pos.data(), pos.size() * 4), pos.size() * 4, TINYGLTF_TARGET_ARRAY_BUFFER);
    int a = add_accessor(v, TINYGLTF_COMPONENT_TYPE_FLOAT, m.size(), TINYGLTF_TYPE_VEC3);
    g.accessors[size_t(a)].minValues = {pmin.x(), pmin.y(), pmin.z()};
    g.accessors[size_t(a)].maxValues = {pmax.x(), pmax.y(), pmax.z()};
    prim.attributes["POSITION"] = a;
  }
  if (m.has_normals()) {
    std::vector<float> nrm(3 * m.size());
    for (size_t i = 0; i < m.size(); ++i) {
      Eigen::Vector3d n = turn(m.normals[i].cast<double>());
      n = n.norm() > 0 ? n.normalized() : Eigen::Vector3d(0, 1, 0);  // glTF requires unit normals
      for (int k = 0; k < 3; ++k) nrm[3 * i + k] = float(n[k]);
    }
    int v = add_view(append(nrm.data(), nrm.size() * 4), nrm.size() * 4, TINYGLTF_TARGET_ARRAY_BUFFER);
    prim.attributes["NORMAL"] = add_accessor(v, TINYGLTF_COMPONENT_TYPE_FLOAT, m.size(), TINYGLTF_TYPE_VEC3);
  }
  if (m.has_colors()) {
    std::vector<uint8_t> col(4 * m.size());
    for (size_t i = 0; i < m.size(); ++i) {
      for (int k = 0; k < 3; ++k)
        col[4 * i + k] = uint8_t(std::lround(std::clamp(m.colors[i][k], 0.f, 1.f) * 255.f));
      col[4 * i + 3] = 255;
    }
    int v = add_view(append(col.data(), col.size()), col.size(), TINYGLTF_TARGET_ARRAY_BUFFER);
    prim.attributes["COLOR_0"] =
        add_accessor(v, TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE, m.size(), TINYGLTF_TYPE_VEC4, true);
  }
  {
    const size_t bytes = m.triangles.size() * 12;
    int v = add_view(append(m.triangles.data(), bytes), bytes, TINYGLTF_TARGET_ELEMENT_ARRAY_BUFFER);
    prim.indices =
        add_accessor(v, TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT, 3 * m.triangles.size(), TINYGLTF_TYPE_SCALAR);
  }
  g.buffers.push_back(std::move(buf));
  tinygltf::Mesh mesh;
  mesh.primitives.push_back(prim);
  g.meshes.push_back(mesh);
  tinygltf::Node node;
  node.mesh = 0;
  const Eigen::Vector3d tc = turn(c);
  node.translation = {tc.x(), tc.y(), tc.z()};
  g.nodes.push_back(node);
  tinygltf::Scene scene;
  scene.nodes = {0};
  g.scenes.push_back(scene);
  g.defaultScene = 0;
  write_atomic(path, [&](const std::filesystem::path& tmp) {
    std::ofstream f(tmp, std::ios::binary);
    if (!f) fail(path, "cannot open for writing");
    tinygltf::TinyGLTF w;
    if (!w.WriteGltfSceneToStream(&g, f, false, true)) fail(path, "write failed");
    close_checked(f, path);
  });
}

}  // namespace

std::string mesh_format_of(const std::string& path) {
  std::string e = std::filesystem::path(path).extension().string();
  std::transform(e.begin(), e.end(), e.begin(), [](unsigned char ch) { return std::tolower(ch); });
  if (e == ".ply" || e == ".obj" || e == ".glb") return e.substr(1);
  fail(path, "unknown mesh extension (expected .ply .obj .glb)");
}

void write_mesh(const std::string& path, const PointCloud& mesh) {
  const std::string f = mesh_format_of(path);
  check_mesh(path, mesh);
  if (f == "ply") return write_ply(path, mesh);
  if (f == "obj") return write_obj(path, mesh);
  write_glb(path, mesh);
}

}  // namespace px::io
