# Structure from motion. Kernels in shaders/sfm; Ceres for bundle adjustment,
# SQLite for COLMAP databases, Exiv2 for EXIF, libav* for video frames.
find_package(Ceres REQUIRED)
add_library(px_sfm STATIC types.cpp bundle.cpp tracks.cpp mapper.cpp evaluate.cpp)
target_link_libraries(px_sfm PUBLIC px_io px_gpu px_geometry Eigen3::Eigen PRIVATE Ceres::ceres)
