px_add_shaders(active sl_decode.comp tof_decode.comp tof_flying.comp)
add_library(px_active STATIC structured_light.cpp tof.cpp decode_gpu.cpp)
target_link_libraries(px_active PUBLIC px_geometry px_gpu px_core)
