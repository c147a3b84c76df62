add_library(px_calib STATIC chessboard.cpp calibrate.cpp rectify.cpp)
target_link_libraries(px_calib PUBLIC px_geometry px_core)
