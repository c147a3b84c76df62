add_library(px_calib STATIC chessboard.cpp calibrate.cpp rectify.cpp calib_io.cpp pipeline.cpp)
target_link_libraries(px_calib PUBLIC px_geometry px_io px_core PRIVATE nlohmann_json::nlohmann_json)
