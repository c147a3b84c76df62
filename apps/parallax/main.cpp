// parallax: the command-line front end. Exit codes: 0 ok, 2 bad input
// (px::Error or a usage error), 1 internal failure.
#include <cstdio>
#include <exception>
#include <string>

#include "checks.h"
#include "commands.h"
#include "core/error.h"
#include "core/log.h"
#include "core/signals.h"
#include "gpu/context.h"

int main(int argc, char** argv) {
  px::install_signal_handlers();  // temporaries removed, training loops checkpoint and stop
  CLI::App app{"Parallax: GPU-compute 3D reconstruction on Vulkan"};
  app.set_version_flag("--version", std::string("parallax ") + PX_VERSION);
  app.require_subcommand(1);
  px::cli::Globals g;
  app.add_option("--device", g.device, "GPU by name substring or index (also $PX_DEVICE)");
  app.add_flag("-q,--quiet", g.quiet, "No progress or info on stderr");
  app.add_flag("-v,--verbose", g.verbose, "Debug logging");
  app.parse_complete_callback([&] {
    if (g.quiet) px::log::set_level(px::log::Level::warn);
    if (g.verbose) px::log::set_level(px::log::Level::debug);
    if (!g.device.empty()) px::gpu::set_default_device(g.device);
    px::cli::check_parsed(app);  // NaN, negative counts, outputs: before any command starts
  });
  CLI::App* bench = app.add_subcommand("bench", "Benchmarks: ours against peers, in the same run");
  bench->require_subcommand(1);
  px::cli::Families f{app, *bench, g};
  px::cli::add_info(f);
  px::cli::add_gpu_bench(f);
  px::cli::add_eval(f);
  px::cli::add_scene(f);
  px::cli::add_splat(f);
  px::cli::add_demo(f);
  px::cli::add_calib(f);
  px::cli::add_active(f);
  px::cli::add_points(f);
  px::cli::add_stereo(f);
  px::cli::add_nerf(f);
  px::cli::add_sfm(f);
  px::cli::add_sfm_bench(f);
  // Usage errors are one line, as data errors: "parallax: nerf train: --steps: ... (see --help)".
  app.failure_message([](const CLI::App* a, const CLI::Error& e) {
    std::string where = "parallax:", what = e.what();
    const CLI::App* last = a;
    for (auto subs = a->get_subcommands(); !subs.empty(); subs = subs[0]->get_subcommands()) {
      last = subs[0];
      where += " " + last->get_name();
    }
    // A mistyped command is left over where a subcommand was required: name it.
    const auto left = last->remaining();
    const auto verbs = last->get_subcommands([](const CLI::App*) { return true; });
    if (!left.empty() && !verbs.empty() && e.get_name() == "RequiredError") {
      what = "unknown command '" + left[0] + "' (one of:";
      for (const CLI::App* v : verbs) what += " " + v->get_name();
      what += ")";
    }
    return where + (where.back() == ':' ? " " : ": ") + what + " (see --help)\n";
  });
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    int rc = app.exit(e);
    return rc == 0 ? 0 : 2;
  } catch (const px::Error& e) {
    std::fprintf(stderr, "parallax: %s\n", e.what());
    return 2;
  } catch (const px::Interrupted& e) {
    return 128 + e.signal();  // the work so far is saved (the command said where)
  } catch (const px::InternalError& e) {
    std::fprintf(stderr, "parallax: internal error (please report): %s\n", e.what());
    return 70;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "parallax: internal error: %s\n", e.what());
    return 1;
  }
  return 0;
}
