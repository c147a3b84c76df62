#pragma once
// The synthetic scene model: triangle meshes in world space (+Z up, metres),
// materials, Lambert lights, an optional pattern projector, a background and
// camera rigs. Parsed from the scene JSON documented in docs/formats.md
// ("Scenes and datasets").
#include <Eigen/Core>
#include <optional>
#include <string>
#include <vector>

#include "core/image.h"
#include "io/cameras.h"

namespace px::scene {

enum class MaterialType : uint32_t {
  constant = 0,
  texture = 1,
  checker = 2,
  noise = 3,
  bricks = 4,
  speckle = 5
};

struct Material {
  std::string name;
  MaterialType type = MaterialType::noise;
  Eigen::Vector3f color{0.8f, 0.8f, 0.8f};   // base / first colour (linear 0..1)
  Eigen::Vector3f color2{0.2f, 0.2f, 0.2f};  // second colour of patterns
  float scale = 8.0f;                        // pattern repeats per uv unit
  float detail = 0.35f;                      // amount of fine multiplicative noise (stereo texture)
  int texture = -1;                          // index into Scene::textures (type texture)
};

struct Vertex {
  Eigen::Vector3f p, n;  // world position, world unit normal
  Eigen::Vector2f uv;
};

// One triangle list per object; every object is its own instance id (1-based,
// 0 = background).
struct Object {
  std::string name;
  std::vector<Vertex> vertices;
  std::vector<uint32_t> indices;  // 3 per triangle
  int material = 0;
  std::vector<int> tri_material;  // per triangle (glTF primitives); empty = `material`
};

struct Light {
  Eigen::Vector3f direction{0, 0, -1};  // direction the light travels (towards the scene)
  Eigen::Vector3f color{1, 1, 1};       // colour * intensity
};

// A pinhole projector (distortion-free): a surface point it sees directly gets
// albedo * color * pattern(projector pixel) * cos(angle to the projector); a
// point hidden from it (shadow) gets nothing. No distance falloff, so the
// pattern's contrast does not depend on range.
struct Projector {
  Eigen::Matrix4d c2w = Eigen::Matrix4d::Identity();  // projector-to-world, OpenCV axes
  io::Intrinsics intrinsics;                          // pattern pixels (centres at integer + 0.5)
  ImageF pattern;                  // 1 channel, 0..1, intrinsics' size; empty = uniform white
  Eigen::Vector3f color{1, 1, 1};  // colour * intensity
};

enum class BackgroundType { color, transparent, gradient };
struct Background {
  BackgroundType type = BackgroundType::color;
  Eigen::Vector3f color{0.5f, 0.6f, 0.7f};   // color; gradient: horizon
  Eigen::Vector3f color2{0.2f, 0.3f, 0.6f};  // gradient: zenith
};

// A camera rig expands into views (camera-to-world in OpenCV axes).
struct Rig {
  enum class Type { orbit, hemisphere, stereo, path } type = Type::orbit;
  int views = 24;
  Eigen::Vector3d target = Eigen::Vector3d::Zero();
  double radius = 4.0;
  double elevation_deg = 30.0;                                // orbit: fixed elevation
  double min_elevation_deg = 10.0, max_elevation_deg = 80.0;  // hemisphere
  // stereo: left camera position, looking at target; right = left + baseline * x_cam.
  Eigen::Vector3d position{0, -4, 1};
  double baseline = 0.1;
  // path: keyframes (position, target), linearly interpolated over `views`.
  std::vector<std::pair<Eigen::Vector3d, Eigen::Vector3d>> keyframes;
};

struct Scene {
  std::string name, description, source;  // source: file it came from
  std::vector<Material> materials;
  std::vector<ImageU8> textures;  // RGBA8
  std::vector<Object> objects;
  std::vector<Light> lights;
  Eigen::Vector3f ambient{0.3f, 0.3f, 0.3f};
  std::optional<Projector> projector;
  Background background;
  io::Intrinsics intrinsics;  // the camera (all views share it)
  Rig views;                  // multi-view rig (`scene render`)
  std::optional<Rig> stereo;  // stereo rig (`scene stereo`)
  int supersample = 2;        // colour only; ground-truth channels use the pixel centre

  size_t triangle_count() const;
};

// Parses scene JSON text; `source` names it in errors and `base_dir` resolves
// relative mesh/texture paths. Throws px::Error "SOURCE: FIELD: what".
Scene parse_scene(const std::string& text, const std::string& source, const std::string& base_dir);
Scene load_scene(const std::string& path);

// Changes the image size, keeping the field of view (intrinsics scale).
void set_resolution(Scene& s, int width, int height);

// The views of a rig: camera-to-world matrices, OpenCV axes, world up = +Z.
std::vector<Eigen::Matrix4d> rig_poses(const Rig& rig);
// Camera-to-world for a camera at `eye` looking at `target` (OpenCV axes).
Eigen::Matrix4d look_at(const Eigen::Vector3d& eye, const Eigen::Vector3d& target,
                        const Eigen::Vector3d& up = Eigen::Vector3d::UnitZ());

// Shipped scenes (scenes/*.json embedded at build time).
struct ShippedScene {
  const char* name;
  const char* file;
  const char* text;
};
std::vector<ShippedScene> shipped_scenes();
// "tabletop" or a path: shipped name first, then a file.
Scene load_scene_or_shipped(const std::string& name_or_path);

}  // namespace px::scene
