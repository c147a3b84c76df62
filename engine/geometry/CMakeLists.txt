add_library(px_geometry STATIC camera.cpp orbit.cpp)
target_link_libraries(px_geometry PUBLIC px_core Eigen3::Eigen)
