px_add_shaders(scene raster.comp resolve.comp)

# The shipped scenes (scenes/*.json) are embedded so `parallax demo` and
# `parallax scene list` work from any folder.
file(GLOB PX_SCENE_FILES CONFIGURE_DEPENDS ${CMAKE_SOURCE_DIR}/scenes/*.json)
list(SORT PX_SCENE_FILES)
set(PX_SCENES_CPP ${CMAKE_CURRENT_BINARY_DIR}/shipped_scenes.cpp)
add_custom_command(
  OUTPUT ${PX_SCENES_CPP}
  COMMAND ${CMAKE_COMMAND} -DOUT=${PX_SCENES_CPP} "-DINPUTS=${PX_SCENE_FILES}" -P ${CMAKE_SOURCE_DIR}/cmake/PxEmbedText.cmake
  DEPENDS ${PX_SCENE_FILES} ${CMAKE_SOURCE_DIR}/cmake/PxEmbedText.cmake
  COMMENT "Embedding shipped scenes"
  VERBATIM)

add_library(px_scene STATIC scene.cpp primitives.cpp shipped.cpp gltf_loader.cpp renderer.cpp dataset.cpp ${PX_SCENES_CPP})
target_link_libraries(px_scene PUBLIC px_io px_gpu px_geometry Eigen3::Eigen PRIVATE nlohmann_json::nlohmann_json TinyGLTF::TinyGLTF)
target_compile_definitions(px_scene PRIVATE PX_SCENES_DIR="${CMAKE_SOURCE_DIR}/scenes")
