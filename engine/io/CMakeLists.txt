add_library(px_io STATIC image_io.cpp exr.cpp)
target_link_libraries(px_io PUBLIC px_core PRIVATE OpenEXR::OpenEXR)
