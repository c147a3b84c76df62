#pragma once
// Rules every command's options share, so that no command needs its own ifs:
//   - check_parsed(), run once after parsing (main.cpp): a number option never
//     takes NaN or infinity, an unsigned one never a negative (CLI11 wraps it);
//     an output (--out, --error-maps, a positional OUT) must be creatable and
//     must not name an input (--resume may name --out: it continues that
//     run). All are bad input (exit 2) before any work.
//   - the validators below: ranges named by the option; NaN fails every one.
#include <CLI/CLI.hpp>
#include <filesystem>
#include <string>
#include <utility>
#include <vector>

namespace px::cli {

void check_parsed(const CLI::App& app);

// An output path `out` given by `option`: its folder must exist or be
// creatable (no file on the way, not read-only), and it must not be one of
// `inputs` (option, path). Throws px::Error.
void check_output(const std::string& option, const std::filesystem::path& out,
                  const std::vector<std::pair<std::string, std::string>>& inputs);

CLI::Validator in_range(double lo, double hi);  // lo <= x <= hi
CLI::Validator at_least(double lo);             // x >= lo
CLI::Validator above(double lo);                // x > lo

}  // namespace px::cli
