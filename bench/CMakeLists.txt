# Peer benchmarks live behind `parallax bench ...`; peers found here are optional.

# Point clouds: Open3D runs through bench/points_open3d.py when python3-open3d
# is importable at run time; nothing here links against a peer.
add_library(px_bench_points STATIC points_bench.cpp)
target_link_libraries(px_bench_points PUBLIC px_points nlohmann_json::nlohmann_json)
target_include_directories(px_bench_points PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_definitions(px_bench_points PRIVATE PX_BENCH_DIR="${CMAKE_CURRENT_SOURCE_DIR}")
find_package(OpenCV QUIET COMPONENTS core calib3d)
if(OpenCV_FOUND)
  message(STATUS "bench: OpenCV ${OpenCV_VERSION} found: parallax bench stereo compares against StereoSGBM/StereoBM")
  add_library(px_bench_opencv STATIC opencv_stereo.cpp)
  target_include_directories(px_bench_opencv PUBLIC ${CMAKE_CURRENT_SOURCE_DIR} PRIVATE ${OpenCV_INCLUDE_DIRS})
  target_link_libraries(px_bench_opencv PUBLIC px_core PRIVATE ${OpenCV_LIBS})
  target_compile_definitions(px_bench_opencv INTERFACE PX_HAVE_OPENCV=1)
  target_link_libraries(parallax PRIVATE px_bench_opencv)
else()
  message(STATUS "bench: OpenCV not found: parallax bench stereo measures ours only")
endif()
