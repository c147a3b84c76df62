// Shared Catch2 main. `--px-dataset` marks a test that needs ../shared/data:
// it exits 77 (ctest SKIP_RETURN_CODE) with a message when the folder is absent.
#define CATCH_CONFIG_RUNNER
#include <catch2/catch.hpp>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <vector>

#include "test_util.h"

// engine/gpu's, where the test links it (a weak reference: null otherwise).
namespace px::gpu {
[[gnu::weak]] int64_t default_context_validation_errors();
}

int main(int argc, char** argv) {
  // Tests are deterministic only on lavapipe: choose it unless told otherwise.
  setenv("PX_DEVICE", "lavapipe", 0);
  std::vector<char*> args;
  bool dataset = false;
  for (int i = 0; i < argc; ++i) {
    if (!std::strcmp(argv[i], "--px-dataset")) dataset = true;
    else args.push_back(argv[i]);
  }
  if (dataset && !std::filesystem::is_directory(px::test::data_dir())) {
    std::printf("SKIP: dataset folder %s is absent\n", px::test::data_dir().c_str());
    return 77;
  }
  int rc = Catch::Session().run(int(args.size()), args.data());
  // After every test, in whatever order they ran: the default context (if a
  // test created one) must have seen no validation errors.
  if (px::gpu::default_context_validation_errors) {
    const int64_t errors = px::gpu::default_context_validation_errors();
    if (errors > 0) {
      std::fprintf(stderr, "FAILED: the Vulkan validation layers reported %lld errors (PX_VALIDATION=1)\n",
                   (long long)errors);
      if (rc == 0) rc = 1;
    }
  }
  return rc;
}
