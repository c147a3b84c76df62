px_add_shaders(calib rectify.comp)
add_library(px_calib STATIC chessboard.cpp calibrate.cpp rectify.cpp rectify_gpu.cpp calib_io.cpp pipeline.cpp)
target_link_libraries(px_calib PUBLIC px_geometry px_io px_gpu px_core PRIVATE nlohmann_json::nlohmann_json)
