#pragma once
// glTF 2.0 / GLB meshes via tinygltf: triangles of the default scene with
// node transforms applied, converted from glTF's +Y up to Parallax's +Z up
// ((x, y, z) -> (x, -z, y)), with base-colour factors and textures.
#include <string>
#include <vector>

#include "core/image.h"
#include "scene/scene.h"

namespace px::scene {

struct GltfMaterial {
  std::string name;
  Eigen::Vector3f base_color{1, 1, 1};
  ImageU8 texture;  // RGBA8, empty when none
};

struct GltfMesh {
  std::vector<Vertex> vertices;  // object space, +Z up
  std::vector<uint32_t> indices;
  std::vector<int> tri_material;  // index into materials, per triangle
  std::vector<GltfMaterial> materials;
};

// Throws px::Error naming the file (and the accessor or field) on bad input.
GltfMesh load_gltf(const std::string& path);

}  // namespace px::scene
