add_library(px_io STATIC image_io.cpp exr.cpp cameras.cpp)
target_link_libraries(px_io PUBLIC px_core Eigen3::Eigen PRIVATE OpenEXR::OpenEXR nlohmann_json::nlohmann_json)
