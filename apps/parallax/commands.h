#pragma once
// Each command family lives in its own cmd_<family>.cpp and registers itself
// here. Bench and demo are shared parents that modules add subcommands and
// stages to.
#include <CLI/CLI.hpp>
#include <string>

namespace px::cli {

struct Globals {
  std::string device;  // --device NAME|INDEX (else $PX_DEVICE, else best)
  bool quiet = false;
  bool verbose = false;
};

struct Families {
  CLI::App& app;    // `parallax`
  CLI::App& bench;  // `parallax bench`
  Globals& g;
};

void add_info(Families& f);
void add_gpu_bench(Families& f);
void add_demo(Families& f);
void add_eval(Families& f);
void add_nerf(Families& f);

}  // namespace px::cli
