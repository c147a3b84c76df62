#include <filesystem>

#include "core/error.h"
#include "scene/scene.h"

namespace px::scene {

Scene load_scene_or_shipped(const std::string& name_or_path) {
  namespace fs = std::filesystem;
  if (!fs::exists(name_or_path)) {
    for (const ShippedScene& s : shipped_scenes())
      if (name_or_path == s.name || name_or_path == s.file)
        // Relative assets of shipped scenes resolve against the source tree.
        return parse_scene(s.text, std::string("scenes/") + s.file, PX_SCENES_DIR);
  }
  if (!fs::exists(name_or_path)) {
    std::string names;
    for (const ShippedScene& s : shipped_scenes()) names += std::string(names.empty() ? "" : ", ") + s.name;
    fail(name_or_path, "scene: no such file and not a shipped scene (" + names + ")");
  }
  return load_scene(name_or_path);
}

}  // namespace px::scene
