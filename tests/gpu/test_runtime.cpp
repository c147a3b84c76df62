#include <catch2/catch.hpp>

#include <cstdlib>
#include <filesystem>

#include "core/error.h"
#include "gpu/context.h"
#include "gpu/gpu_interface.h"
#include "gpu/kernel.h"
#include "gpu/registry.h"
#include "gpu/spirv_reflect.h"
#include "gpu/stream.h"
#include "test_util.h"

using namespace px;
using namespace px::gpu;

TEST_CASE("Tests run on lavapipe with its features queried", "[gpu]") {
  Context& ctx = default_context();
  const Features& f = ctx.features();
  REQUIRE(f.is_lavapipe);
  REQUIRE(f.subgroup_size >= 4);
  // The *_sg16 ctest entries rerun the kernels at llvmpipe's 512-bit width:
  // they must really get subgroups of 16 (PX_EXPECT_SUBGROUP, tests/CMakeLists.txt).
  if (const char* want = std::getenv("PX_EXPECT_SUBGROUP"))
    REQUIRE(f.subgroup_size == uint32_t(std::atoi(want)));
  REQUIRE(f.max_storage_buffer_range >= (64u << 20));
  REQUIRE(f.max_workgroup_count[0] >= 65535);
  REQUIRE(f.max_shared_memory >= 16384);
  REQUIRE(f.timestamps);
}

TEST_CASE("Every embedded kernel reflects cleanly and names are unique and sorted", "[gpu]") {
  auto table = embedded_kernels();
  REQUIRE(table.size() >= 5);
  for (size_t i = 0; i < table.size(); ++i) {
    INFO(table[i].name);
    if (i) REQUIRE(std::string(table[i - 1].name) < table[i].name);
    Reflection r = reflect_spirv({table[i].words, table[i].count}, table[i].name);
    // Set 0 only, bindings dense from 0: the host binds buffers by position.
    for (size_t b = 0; b < r.bindings.size(); ++b) {
      REQUIRE(r.bindings[b].set == 0);
      REQUIRE(r.bindings[b].binding == b);
      REQUIRE(r.bindings[b].storage);
    }
    REQUIRE(r.push_size <= 128);  // the Vulkan minimum for maxPushConstantsSize
  }
}

TEST_CASE("Kernel creation checks the host declaration against reflection", "[gpu]") {
  Context& ctx = default_context();
  // The declaration works; a wrong push size, binding count or workgroup size
  // is an internal error naming the kernel.
  REQUIRE_NOTHROW(ctx.kernel(shaderio::kScan));
  KernelDesc d = describe(shaderio::kScan);
  auto wrong = [&](auto edit) {
    KernelDesc w = d;
    edit(w);
    return w;
  };
  REQUIRE_THROWS_AS(ctx.kernel(wrong([](KernelDesc& w) { w.push_size -= 8; })), InternalError);
  REQUIRE_THROWS_WITH(ctx.kernel(wrong([](KernelDesc& w) { w.push_size -= 8; })),
                      Catch::Contains("push constants"));
  REQUIRE_THROWS_WITH(ctx.kernel(wrong([](KernelDesc& w) { w.buffers = 2; })), Catch::Contains("bindings"));
  REQUIRE_THROWS_WITH(ctx.kernel(wrong([](KernelDesc& w) { w.local[0] = 128; })),
                      Catch::Contains("workgroup size"));
  REQUIRE_THROWS_WITH(ctx.kernel(wrong([](KernelDesc& w) { w.local[0] = 0; })),
                      Catch::Contains("specialised"));
  REQUIRE_THROWS_WITH(ctx.kernel(wrong([](KernelDesc& w) { w.name = "gpu/nonexistent"; })),
                      Catch::Contains("not embedded"));
  // And the check itself, on a synthetic reflection with two bindings.
  Reflection r;
  r.bindings = {{0, 0, true}, {0, 2, true}};
  r.push_size = 16;
  KernelDesc x{"x", 2, 16, {}, 0, {1, 1, 1}};
  REQUIRE_THROWS_WITH(check_interface(r, x), Catch::Contains("bindings"));
  r.bindings[1].binding = 1;
  REQUIRE_NOTHROW(check_interface(r, x));
}

TEST_CASE("A specialised workgroup size is reflected and applied", "[gpu]") {
  Context& ctx = default_context();
  uint32_t sg = ctx.features().subgroup_size;
  auto k = ctx.kernel(shaderio::kRadixScan, {{PX_SPEC_WG, sg}}, sg);
  REQUIRE(k->reflection().local_size_spec[0] == PX_SPEC_WG);
  REQUIRE(k->reflection().local_size_spec[1] == -1);
  REQUIRE(k->local_size()[0] == sg);
  REQUIRE(ctx.kernel(shaderio::kReduce)->local_size()[0] == PX_REDUCE_WG);
}

TEST_CASE("Reflection rejects malformed SPIR-V", "[gpu]") {
  std::vector<uint32_t> junk = {0x07230203u, 0x00010500u, 0, 100, 0, 0x00ff0011u};
  REQUIRE_THROWS_AS(reflect_spirv(junk, "junk"), Error);
  std::vector<uint32_t> bad_magic = {1, 2, 3, 4, 5};
  REQUIRE_THROWS_WITH(reflect_spirv(bad_magic, "junk"), Catch::Contains("magic"));
}

TEST_CASE("Buffers are move-only RAII with range-checked access", "[gpu]") {
  Context& ctx = default_context();
  Buffer a(ctx, 64);
  REQUIRE(a.valid());
  Buffer b = std::move(a);
  REQUIRE(!a.valid());
  REQUIRE(b.size() == 64);
  std::vector<uint32_t> v(16, 7);
  b.upload(v);
  REQUIRE(b.download<uint32_t>(16) == v);
  REQUIRE_THROWS_AS(b.upload(v, 1), Error);
  REQUIRE_THROWS_AS(b.download<uint32_t>(17), Error);
  REQUIRE_THROWS_AS(b.addr<uint32_t>(10, 7), Error);
  REQUIRE(b.addr<uint32_t>(4) == b.address() + 16);
  for (Memory m : {Memory::upload, Memory::readback}) {
    Buffer h(ctx, 32, m);
    REQUIRE(h.host_visible());
  }
}

TEST_CASE("Stream fill and copy match a CPU reference, with stage timings", "[gpu]") {
  Context& ctx = default_context();
  for (uint64_t n : {1ull, 7ull, 1023ull, 65537ull}) {
    Buffer a(ctx, n * 4), b(ctx, (n + 3) * 4);
    Stream s(ctx);
    s.stage("fill");
    s.fill(a, 0xdeadbeefu);
    s.fill(b, 5u);
    s.stage("copy");
    s.copy(a, b, n * 4, 0, 12);
    s.submit_and_wait();
    auto got = b.download<uint32_t>(n + 3);
    std::vector<uint32_t> want(n + 3, 0xdeadbeefu);
    want[0] = want[1] = want[2] = 5u;
    REQUIRE(got == want);
    auto t = s.timings();
    REQUIRE(t.size() == 2);
    REQUIRE(t[0].first == "fill");
    REQUIRE(t[1].first == "copy");
    REQUIRE(t[0].second >= 0);
  }
  Buffer small(ctx, 16);
  Stream s(ctx);
  REQUIRE_THROWS_AS(s.copy(small, small, 32), Error);
  REQUIRE_THROWS_AS(s.fill(small, 0, 2, 4), Error);
}

TEST_CASE("Dispatch refuses mismatched buffers; items give the group count", "[gpu]") {
  // (A push constant of the wrong type does not compile: TypedKernel<P>.)
  Context& ctx = default_context();
  auto k = ctx.kernel(shaderio::kScan);
  Stream s(ctx);
  Buffer b(ctx, 16);
  REQUIRE_THROWS_AS(s.dispatch(k, 1, {Bind(b)}, shaderio::ScanPush{}), InternalError);
  REQUIRE_THROWS_WITH(s.dispatch(k, 1, {Bind(b)}, shaderio::ScanPush{}), Catch::Contains("buffers"));
  // Zero items dispatch nothing (a kernel would otherwise run one group).
  auto probe = ctx.kernel(shaderio::kMemProbe, {{PX_SPEC_PROBE_MODE, 3}});
  REQUIRE(probe->local_size()[0] == PX_MEM_PROBE_WG);
  Buffer a(ctx, 4096 * 4), c(ctx, 16);
  s.fill(a, 0);
  s.dispatch(probe, 0, {c, a},
             shaderio::GpuMemProbePush{.addr4 = c.address(), .addr1 = a.address(), .n = 4096});  // no-op
  s.submit_and_wait();
  REQUIRE(a.download<uint32_t>(4096) == std::vector<uint32_t>(4096, 0));
}

TEST_CASE("grid_1d splits large dispatches within device limits", "[gpu]") {
  Context& ctx = default_context();
  Groups g = grid_1d(ctx, 100000);
  REQUIRE(g.x <= 65535);
  REQUIRE(uint64_t(g.x) * g.y >= 100000);
  REQUIRE(grid_1d(ctx, 5).x == 5);
}

TEST_CASE("The pipeline cache is written to disk and reloaded", "[gpu]") {
  auto dir = test::scratch("pcache");
  const char* old = std::getenv("PX_PIPELINE_CACHE");
  std::string saved = old ? old : "";
  setenv("PX_PIPELINE_CACHE", dir.c_str(), 1);
  {
    Context ctx;
    ctx.kernel(shaderio::kReduce, {{PX_SPEC_REDUCE_OP, 2}});
  }
  size_t files = 0;
  uintmax_t bytes = 0;
  for (auto& e : std::filesystem::directory_iterator(dir)) {
    ++files;
    bytes = e.file_size();
  }
  REQUIRE(files == 1);
  REQUIRE(bytes > 0);
  {
    Context ctx;  // loads the blob; creation must still succeed
    REQUIRE_NOTHROW(ctx.kernel(shaderio::kReduce, {{PX_SPEC_REDUCE_OP, 2}}));
  }
  if (old) setenv("PX_PIPELINE_CACHE", saved.c_str(), 1);
  else unsetenv("PX_PIPELINE_CACHE");
  std::filesystem::remove_all(dir);
}

TEST_CASE("Device selection by name, index and errors", "[gpu]") {
  auto devs = list_devices();
  REQUIRE(!devs.empty());
  REQUIRE_THROWS_WITH(Context("no-such-gpu-xyz"), Catch::Contains("no such Vulkan device"));
  Context by_index(std::to_string(default_context().device_index()));
  REQUIRE(by_index.features().name == default_context().features().name);
}
