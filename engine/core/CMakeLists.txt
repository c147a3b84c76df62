add_library(px_core STATIC colormap.cpp fs.cpp limits.cpp log.cpp progress.cpp signals.cpp)
target_include_directories(px_core PUBLIC ${CMAKE_SOURCE_DIR}/engine ${CMAKE_SOURCE_DIR}/shaders)
target_link_libraries(px_core PUBLIC Threads::Threads)
