# Peer benchmarks live behind `parallax bench ...`; peers found here are optional.

# Point clouds: Open3D runs through bench/points_open3d.py when python3-open3d
# is importable at run time; nothing here links against a peer.
add_library(px_bench_points STATIC points_bench.cpp)
target_link_libraries(px_bench_points PUBLIC px_points nlohmann_json::nlohmann_json)
target_include_directories(px_bench_points PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_definitions(px_bench_points PRIVATE PX_BENCH_DIR="${CMAKE_CURRENT_SOURCE_DIR}")
# Standalone runner until the CLI builds on this branch: bench_points DIR [reps] [--json]
add_executable(bench_points bench_points_main.cpp)
target_link_libraries(bench_points PRIVATE px_bench_points)
