add_executable(parallax main.cpp cmd_info.cpp cmd_gpu_bench.cpp cmd_demo.cpp cmd_eval.cpp cmd_nerf.cpp)
target_link_libraries(parallax PRIVATE px_gpu px_io px_learn px_nerf CLI11::CLI11 nlohmann_json::nlohmann_json)
# The binary sits at the top of the build tree, where the README runs it.
set_target_properties(parallax PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})
