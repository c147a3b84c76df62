# libFuzzer targets, one per px_io parser (PX_FUZZ=ON, clang++, with
# PX_SANITIZE=address,undefined,fuzzer-no-link so the libraries are
# instrumented). scripts/fuzz.sh TARGET SECONDS configures, builds and runs one.
set(PX_FUZZ_TARGETS ply pcd las e57 png jpg pgm pfm exr transforms colmap_text colmap_bin)
foreach(t ${PX_FUZZ_TARGETS})
  add_executable(fuzz_${t} fuzz_io.cpp)
  target_compile_definitions(fuzz_${t} PRIVATE PX_FUZZ_TARGET="${t}")
  target_link_libraries(fuzz_${t} PRIVATE px_io)
  target_link_options(fuzz_${t} PRIVATE -fsanitize=fuzzer)
endforeach()
