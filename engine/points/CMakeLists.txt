add_library(px_points STATIC kdtree.cpp filters.cpp normals.cpp registration.cpp ndt.cpp features.cpp tsdf.cpp)
target_link_libraries(px_points PUBLIC px_io Eigen3::Eigen Threads::Threads)
