# Structure from motion. Kernels in shaders/sfm; Ceres for bundle adjustment,
# SQLite for COLMAP databases, Exiv2 for EXIF, libav* for video frames.
add_library(px_sfm STATIC types.cpp solvers.cpp two_view.cpp absolute_pose.cpp)
target_link_libraries(px_sfm PUBLIC px_io px_gpu px_geometry Eigen3::Eigen)
