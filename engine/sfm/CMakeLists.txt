# Structure from motion. Kernels in shaders/sfm; Ceres for bundle adjustment,
# SQLite for COLMAP databases, Exiv2 for EXIF, libav* for video frames.
px_add_shaders(sfm sift_resample.comp sift_blur.comp sift_extrema.comp sift_refine.comp sift_orient.comp
               sift_descriptor.comp match_nn.comp)
add_library(px_sfm STATIC types.cpp sift.cpp sift_reference.cpp matching.cpp)
target_link_libraries(px_sfm PUBLIC px_io px_gpu px_geometry Eigen3::Eigen)
