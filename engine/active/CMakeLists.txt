add_library(px_active STATIC structured_light.cpp tof.cpp)
target_link_libraries(px_active PUBLIC px_geometry px_core)
