// `parallax info [--json]`: the Vulkan devices, the chosen one and its features.
#include <nlohmann/json.hpp>

#include <cstdio>

#include "commands.h"
#include "core/log.h"
#include "gpu/context.h"

namespace px::cli {
namespace {

nlohmann::json features_json(const gpu::Features& f) {
  using nlohmann::json;
  return json{
      {"name", f.name},
      {"driver", f.driver},
      {"type", f.type},
      {"vendor_id", f.vendor_id},
      {"device_id", f.device_id},
      {"api_version", strf("%u.%u.%u", VK_API_VERSION_MAJOR(f.api_version),
                           VK_API_VERSION_MINOR(f.api_version), VK_API_VERSION_PATCH(f.api_version))},
      {"lavapipe", f.is_lavapipe},
      {"subgroup_size", f.subgroup_size},
      {"subgroup_size_range", {f.min_subgroup_size, f.max_subgroup_size}},
      {"subgroup_size_control", f.subgroup_size_control},
      {"subgroup_ops",
       {{"basic", bool(f.subgroup_ops & VK_SUBGROUP_FEATURE_BASIC_BIT)},
        {"vote", bool(f.subgroup_ops & VK_SUBGROUP_FEATURE_VOTE_BIT)},
        {"arithmetic", bool(f.subgroup_ops & VK_SUBGROUP_FEATURE_ARITHMETIC_BIT)},
        {"ballot", bool(f.subgroup_ops & VK_SUBGROUP_FEATURE_BALLOT_BIT)},
        {"shuffle", bool(f.subgroup_ops & VK_SUBGROUP_FEATURE_SHUFFLE_BIT)},
        {"clustered", bool(f.subgroup_ops & VK_SUBGROUP_FEATURE_CLUSTERED_BIT)},
        {"quad", bool(f.subgroup_ops & VK_SUBGROUP_FEATURE_QUAD_BIT)}}},
      {"float_atomic_add", f.float_atomic_add},
      {"shared_float_atomic_add", f.shared_float_atomic_add},
      {"int64", f.int64},
      {"int64_atomics", f.int64_atomics},
      {"float16", f.float16},
      {"storage16", f.storage16},
      {"max_storage_buffer_range", f.max_storage_buffer_range},
      {"max_allocation", f.max_allocation},
      {"device_local_bytes", f.device_local_bytes},
      {"max_workgroup_count", {f.max_workgroup_count[0], f.max_workgroup_count[1], f.max_workgroup_count[2]}},
      {"max_workgroup_size", {f.max_workgroup_size[0], f.max_workgroup_size[1], f.max_workgroup_size[2]}},
      {"max_workgroup_invocations", f.max_invocations},
      {"max_shared_memory", f.max_shared_memory},
      {"max_push_constants", f.max_push_constants},
      {"timestamps", f.timestamps},
      {"timestamp_period_ns", f.timestamp_period_ns},
      {"host_visible_device_memory", f.host_visible_device_memory}};
}

}  // namespace

void add_info(Families& fam) {
  auto* cmd = fam.app.add_subcommand("info", "List Vulkan devices, the chosen one and its features");
  auto json_out = std::make_shared<bool>(false);
  cmd->add_flag("--json", *json_out, "Machine-readable output on stdout");
  cmd->callback([json_out] {
    auto devs = gpu::list_devices();
    gpu::Context& ctx = gpu::default_context();
    if (*json_out) {
      nlohmann::json j;
      j["version"] = PX_VERSION;
      j["devices"] = nlohmann::json::array();
      for (auto& d : devs)
        j["devices"].push_back({{"index", d.index}, {"name", d.features.name}, {"type", d.features.type}});
      j["chosen"] = features_json(ctx.features());
      j["chosen"]["index"] = ctx.device_index();
      j["validation"] = ctx.validation();
      std::printf("%s\n", j.dump(2).c_str());
      return;
    }
    std::printf("parallax %s\nVulkan devices:\n", PX_VERSION);
    for (auto& d : devs)
      std::printf("  %c %u: %s (%s)\n", d.index == ctx.device_index() ? '*' : ' ', d.index,
                  d.features.name.c_str(), d.features.type.c_str());
    const gpu::Features& f = ctx.features();
    std::printf("chosen: %s\n  driver: %s\n", f.name.c_str(), f.driver.c_str());
    std::printf("  subgroup size: %u (range %u..%u, size control %s)\n", f.subgroup_size, f.min_subgroup_size,
                f.max_subgroup_size, f.subgroup_size_control ? "yes" : "no");
    std::printf("  float atomics: add %s, shared add %s\n", f.float_atomic_add ? "yes" : "no",
                f.shared_float_atomic_add ? "yes" : "no");
    std::printf("  max storage buffer range: %llu bytes, max allocation: %llu bytes\n",
                (unsigned long long)f.max_storage_buffer_range, (unsigned long long)f.max_allocation);
    std::printf("  max workgroups: %u x %u x %u, shared memory: %u bytes, push constants: %u bytes\n",
                f.max_workgroup_count[0], f.max_workgroup_count[1], f.max_workgroup_count[2],
                f.max_shared_memory, f.max_push_constants);
    std::printf("  timestamps: %s (%.3f ns/tick), validation: %s\n", f.timestamps ? "yes" : "no",
                f.timestamp_period_ns, ctx.validation() ? "on" : "off");
  });
}

}  // namespace px::cli
