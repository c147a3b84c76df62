# Structure from motion. Kernels in shaders/sfm; Ceres for bundle adjustment,
# SQLite for COLMAP databases, Exiv2 for EXIF, libav* for video frames.
# The pkg-config targets are GLOBAL so the tests can build their fixtures with them.
find_package(Ceres REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(SQLITE3 REQUIRED IMPORTED_TARGET GLOBAL sqlite3)
pkg_check_modules(EXIV2 REQUIRED IMPORTED_TARGET GLOBAL exiv2)
pkg_check_modules(LIBAV REQUIRED IMPORTED_TARGET GLOBAL libavformat libavcodec libswscale libavutil)
px_add_shaders(sfm sift_resample.comp sift_blur.comp sift_extrema.comp sift_refine.comp sift_orient.comp
               sift_descriptor.comp match_nn.comp)
add_library(px_sfm STATIC types.cpp image_set.cpp video.cpp database.cpp model_io.cpp sift.cpp sift_reference.cpp
            matching.cpp solvers.cpp epnp.cpp two_view.cpp absolute_pose.cpp bundle.cpp tracks.cpp mapper.cpp evaluate.cpp
            preview.cpp pipeline.cpp retrieval.cpp undistort.cpp model_tracks.cpp rotation_averaging.cpp global_mapper.cpp)
target_link_libraries(px_sfm PUBLIC px_io px_gpu px_geometry Eigen3::Eigen
                      PRIVATE Ceres::ceres nlohmann_json::nlohmann_json PkgConfig::SQLITE3 PkgConfig::EXIV2 PkgConfig::LIBAV)
