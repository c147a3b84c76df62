// tinygltf's implementation lives in engine/io/mesh_io.cpp (the GLB writer),
// built without its own stb: stb_image is implemented in
// engine/io/image_io.cpp, and images are decoded here through a callback that
// calls the already-linked stbi API.
#include "scene/gltf_loader.h"

#include <Eigen/Geometry>
#include <cmath>
#include <cstring>
#include <functional>

#include <algorithm>
#include <string_view>
#include "core/error.h"
#include "core/fs.h"

#define TINYGLTF_NO_STB_IMAGE
#define TINYGLTF_NO_STB_IMAGE_WRITE
#define TINYGLTF_NO_EXTERNAL_IMAGE
#include <tiny_gltf.h>

#include <stb/stb_image.h>  // declarations only

namespace px::scene {
namespace {

bool load_image(tinygltf::Image* img, const int, std::string* err, std::string*, int, int,
                const unsigned char* bytes, int size, void*) {
  int w = 0, h = 0, c = 0;
  unsigned char* px = stbi_load_from_memory(bytes, size, &w, &h, &c, 4);
  if (!px) {
    if (err) *err += std::string("image decode failed: ") + stbi_failure_reason();
    return false;
  }
  img->width = w, img->height = h, img->component = 4, img->bits = 8;
  img->pixel_type = TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE;
  img->image.assign(px, px + size_t(w) * h * 4);
  stbi_image_free(px);
  return true;
}

struct Reader {
  const tinygltf::Model& m;
  std::string path;
  // Float vector accessor (n components), or normalised integer types.
  std::vector<float> floats(int acc_index, int n, const char* what) const {
    if (acc_index < 0 || acc_index >= int(m.accessors.size()))
      fail(path, std::string(what) + ": bad accessor");
    const auto& a = m.accessors[size_t(acc_index)];
    int comps = tinygltf::GetNumComponentsInType(uint32_t(a.type));
    if (comps != n) fail(path, std::string(what) + ": expected " + std::to_string(n) + " components");
    if (a.bufferView < 0) fail(path, std::string(what) + ": sparse/empty accessors are not supported");
    const auto& bv = m.bufferViews[size_t(a.bufferView)];
    const auto& buf = m.buffers[size_t(bv.buffer)];
    int csize = tinygltf::GetComponentSizeInBytes(uint32_t(a.componentType));
    size_t stride = bv.byteStride ? bv.byteStride : size_t(csize * n);
    size_t off = bv.byteOffset + a.byteOffset;
    if (a.count && off + stride * (a.count - 1) + size_t(csize * n) > buf.data.size())
      fail(path, std::string(what) + ": accessor runs past its buffer");
    std::vector<float> out(a.count * size_t(n));
    for (size_t i = 0; i < a.count; ++i)
      for (int k = 0; k < n; ++k) {
        const unsigned char* p = buf.data.data() + off + i * stride + size_t(k * csize);
        float v = 0;
        switch (a.componentType) {
          case TINYGLTF_COMPONENT_TYPE_FLOAT:
            std::memcpy(&v, p, 4);
            break;
          case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE:
            v = *p / 255.f;
            break;
          case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: {
            uint16_t s;
            std::memcpy(&s, p, 2);
            v = s / 65535.f;
            break;
          }
          default:
            fail(path, std::string(what) + ": unsupported component type");
        }
        out[i * size_t(n) + size_t(k)] = v;
      }
    return out;
  }
  std::vector<uint32_t> indices(int acc_index) const {
    const auto& a = m.accessors.at(size_t(acc_index));
    if (a.bufferView < 0) fail(path, "indices: empty accessor");
    const auto& bv = m.bufferViews[size_t(a.bufferView)];
    const auto& buf = m.buffers[size_t(bv.buffer)];
    int csize = tinygltf::GetComponentSizeInBytes(uint32_t(a.componentType));
    size_t stride = bv.byteStride ? bv.byteStride : size_t(csize);
    size_t off = bv.byteOffset + a.byteOffset;
    if (a.count && off + stride * (a.count - 1) + size_t(csize) > buf.data.size())
      fail(path, "indices: accessor runs past its buffer");
    std::vector<uint32_t> out(a.count);
    for (size_t i = 0; i < a.count; ++i) {
      const unsigned char* p = buf.data.data() + off + i * stride;
      if (csize == 1) out[i] = *p;
      else if (csize == 2) {
        uint16_t s;
        std::memcpy(&s, p, 2);
        out[i] = s;
      } else std::memcpy(&out[i], p, 4);
    }
    return out;
  }
};

Eigen::Matrix4d node_matrix(const tinygltf::Node& n) {
  Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
  if (n.matrix.size() == 16) {
    for (int c = 0; c < 4; ++c)
      for (int r = 0; r < 4; ++r) m(r, c) = n.matrix[size_t(c * 4 + r)];
    return m;
  }
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity(), R = T, S = T;
  if (n.translation.size() == 3)
    T.topRightCorner<3, 1>() = Eigen::Vector3d(n.translation[0], n.translation[1], n.translation[2]);
  if (n.rotation.size() == 4)
    R.topLeftCorner<3, 3>() = Eigen::Quaterniond(n.rotation[3], n.rotation[0], n.rotation[1], n.rotation[2])
                                  .normalized()
                                  .toRotationMatrix();
  if (n.scale.size() == 3) S.diagonal().head<3>() = Eigen::Vector3d(n.scale[0], n.scale[1], n.scale[2]);
  return T * R * S;
}

}  // namespace

GltfMesh load_gltf(const std::string& path) {
  {
    // tinygltf has no Draco decoder and fails on such files with an obscure
    // accessor error: name the real cause instead.
    std::vector<uint8_t> bytes = read_file(path);
    std::string_view head(reinterpret_cast<const char*>(bytes.data()),
                          std::min<size_t>(bytes.size(), 1 << 20));
    if (head.find("\"KHR_draco_mesh_compression\"") != std::string_view::npos)
      fail(path, "meshes: KHR_draco_mesh_compression is not supported (decompress the file first)");
  }
  tinygltf::TinyGLTF loader;
  loader.SetImageLoader(load_image, nullptr);
  tinygltf::Model model;
  std::string err, warn;
  bool glb =
      path.size() >= 4 && (path.substr(path.size() - 4) == ".glb" || path.substr(path.size() - 4) == ".GLB");
  bool ok = glb ? loader.LoadBinaryFromFile(&model, &err, &warn, path)
                : loader.LoadASCIIFromFile(&model, &err, &warn, path);
  if (!ok) fail(path, "glTF: " + (err.empty() ? std::string("cannot load") : err));
  for (const std::string& e : model.extensionsRequired)
    if (e == "KHR_draco_mesh_compression")
      fail(path, "extensionsRequired: KHR_draco_mesh_compression is not supported");
  for (const auto& mesh : model.meshes)
    for (const auto& prim : mesh.primitives)
      if (prim.extensions.count("KHR_draco_mesh_compression"))
        fail(path, "meshes: KHR_draco_mesh_compression is not supported (decompress the file first)");
  Reader rd{model, path};
  GltfMesh out;
  for (size_t i = 0; i < model.materials.size(); ++i) {
    const auto& gm = model.materials[i];
    GltfMaterial mm;
    mm.name = gm.name.empty() ? "material" + std::to_string(i) : gm.name;
    const auto& f = gm.pbrMetallicRoughness.baseColorFactor;
    if (f.size() >= 3) mm.base_color = Eigen::Vector3f(float(f[0]), float(f[1]), float(f[2]));
    int ti = gm.pbrMetallicRoughness.baseColorTexture.index;
    if (ti >= 0 && ti < int(model.textures.size())) {
      int src = model.textures[size_t(ti)].source;
      if (src >= 0 && src < int(model.images.size()) && !model.images[size_t(src)].image.empty()) {
        const auto& im = model.images[size_t(src)];
        mm.texture = ImageU8(im.width, im.height, 4);
        std::memcpy(mm.texture.data(), im.image.data(), size_t(im.width) * im.height * 4);
      }
    }
    out.materials.push_back(std::move(mm));
  }
  int default_mat = -1;
  // glTF +Y up -> +Z up.
  Eigen::Matrix4d yup = Eigen::Matrix4d::Identity();
  yup.topLeftCorner<3, 3>() << 1, 0, 0, 0, 0, -1, 0, 1, 0;
  std::function<void(int, const Eigen::Matrix4d&)> visit = [&](int ni, const Eigen::Matrix4d& parent) {
    const auto& node = model.nodes.at(size_t(ni));
    Eigen::Matrix4d M = parent * node_matrix(node);
    if (node.mesh >= 0) {
      Eigen::Matrix3d N = M.topLeftCorner<3, 3>().inverse().transpose();
      const auto& mesh = model.meshes.at(size_t(node.mesh));
      for (const auto& prim : mesh.primitives) {
        if (prim.mode != TINYGLTF_MODE_TRIANGLES && prim.mode != -1) continue;
        auto pit = prim.attributes.find("POSITION");
        if (pit == prim.attributes.end()) fail(path, "mesh '" + mesh.name + "': POSITION: missing");
        std::vector<float> P = rd.floats(pit->second, 3, "POSITION");
        size_t nv = P.size() / 3;
        std::vector<float> Nn, UV;
        if (auto it = prim.attributes.find("NORMAL"); it != prim.attributes.end())
          Nn = rd.floats(it->second, 3, "NORMAL");
        if (auto it = prim.attributes.find("TEXCOORD_0"); it != prim.attributes.end())
          UV = rd.floats(it->second, 2, "TEXCOORD_0");
        std::vector<uint32_t> idx;
        if (prim.indices >= 0) idx = rd.indices(prim.indices);
        else {
          idx.resize(nv);
          for (size_t k = 0; k < nv; ++k) idx[k] = uint32_t(k);
        }
        uint32_t base = uint32_t(out.vertices.size());
        for (size_t k = 0; k < nv; ++k) {
          Vertex v;
          Eigen::Vector4d q = M * Eigen::Vector4d(P[3 * k], P[3 * k + 1], P[3 * k + 2], 1);
          v.p = q.head<3>().cast<float>();
          v.n = Eigen::Vector3f::Zero();
          if (!Nn.empty())
            v.n = (N * Eigen::Vector3d(Nn[3 * k], Nn[3 * k + 1], Nn[3 * k + 2])).normalized().cast<float>();
          v.uv = UV.empty() ? Eigen::Vector2f::Zero() : Eigen::Vector2f(UV[2 * k], UV[2 * k + 1]);
          out.vertices.push_back(v);
        }
        int mat = prim.material;
        if (mat < 0 || mat >= int(out.materials.size())) {
          if (default_mat < 0) {
            default_mat = int(out.materials.size());
            out.materials.push_back(GltfMaterial{"default", Eigen::Vector3f::Constant(0.8f), {}});
          }
          mat = default_mat;
        }
        for (size_t t = 0; t + 2 < idx.size(); t += 3) {
          uint32_t a = idx[t], b = idx[t + 1], c = idx[t + 2];
          if (a >= nv || b >= nv || c >= nv) fail(path, "mesh '" + mesh.name + "': indices: out of range");
          out.indices.insert(out.indices.end(), {base + a, base + b, base + c});
          out.tri_material.push_back(mat);
          if (Nn.empty()) {  // flat normals from the face when the file has none
            Eigen::Vector3f fn = (out.vertices[base + b].p - out.vertices[base + a].p)
                                     .cross(out.vertices[base + c].p - out.vertices[base + a].p);
            for (uint32_t q : {a, b, c}) out.vertices[base + q].n += fn;
          }
        }
        if (Nn.empty())
          for (size_t k = 0; k < nv; ++k) out.vertices[base + k].n.normalize();
      }
    }
    for (int ch : node.children) visit(ch, M);
  };
  int sc = model.defaultScene >= 0 ? model.defaultScene : 0;
  if (model.scenes.empty()) {
    for (size_t n = 0; n < model.nodes.size(); ++n) visit(int(n), yup);
  } else {
    for (int n : model.scenes.at(size_t(sc)).nodes) visit(n, yup);
  }
  if (out.indices.empty()) fail(path, "meshes: no triangles in the default scene");
  return out;
}

}  // namespace px::scene
