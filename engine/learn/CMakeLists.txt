px_add_shaders(learn adam.comp)
add_library(px_learn STATIC adam.cpp metrics.cpp)
target_link_libraries(px_learn PUBLIC px_gpu px_io)
