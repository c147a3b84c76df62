// Reads ../shared/data/scenes/gltf (label `dataset`; skips when absent). Both
// samples there are Draco-compressed, which tinygltf cannot decode: they must
// fail with a clear px::Error, never crash.
#include <catch2/catch.hpp>

#include "core/error.h"
#include "scene/scene.h"
#include "test_util.h"

using namespace px;

TEST_CASE("Draco-compressed glTF samples give a clear error", "[scene][gltf][dataset]") {
  std::string dir = test::data("scenes/gltf");
  for (std::string file : {"Box.glb", "BoxTextured.glb"}) {
    INFO(file);
    std::string text = R"({"objects": [{"shape": "mesh", "file": ")" + file + R"("}]})";
    CHECK_THROWS_WITH(scene::parse_scene(text, "inline.json", dir),
                      Catch::Contains(file) && Catch::Contains("KHR_draco_mesh_compression"));
  }
}
