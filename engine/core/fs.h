#pragma once
// Output files are written to "<path>.tmp-<pid>" and renamed into place, so a
// failure never leaves a half-written result behind.
#include <filesystem>
#include <functional>
#include <string>
#include <vector>

namespace px {

void write_atomic(const std::filesystem::path& path,
                  const std::function<void(const std::filesystem::path& tmp)>& write);

// Whole file as bytes; throws px::Error naming the file when unreadable.
std::vector<uint8_t> read_file(const std::filesystem::path& path);
std::string read_text(const std::filesystem::path& path);

// Paths matching a shell glob such as "DIR/left*.jpg", sorted; error if none.
std::vector<std::filesystem::path> glob_paths(const std::string& pattern);

}  // namespace px
