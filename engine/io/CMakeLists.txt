add_library(px_io STATIC image_io.cpp exr.cpp cameras.cpp point_cloud.cpp ply.cpp pcd.cpp las.cpp e57.cpp mesh_io.cpp video.cpp)
target_link_libraries(px_io PUBLIC px_core Eigen3::Eigen
                      PRIVATE OpenEXR::OpenEXR nlohmann_json::nlohmann_json tinyxml2::tinyxml2 lzf TinyGLTF::TinyGLTF ZLIB::ZLIB PkgConfig::LIBAV)
# Debian installs lzf.h under liblzf/.
target_include_directories(px_io PRIVATE /usr/include/liblzf)
