px_add_shaders(stereo gray.comp prep.comp cost.comp sgm.comp sgm_lines.comp wta.comp)

add_library(px_stereo STATIC stereo.cpp reference.cpp geometry.cpp demo.cpp)
target_link_libraries(px_stereo PUBLIC px_gpu px_io)
