#pragma once
// Output files are written to "<path>.tmp-<pid>" and renamed into place, so a
// failure never leaves a half-written result behind.
#include <filesystem>
#include <fstream>
#include <functional>
#include <string>
#include <vector>

namespace px {

void write_atomic(const std::filesystem::path& path,
                  const std::function<void(const std::filesystem::path& tmp)>& write);

// Closes a stream a write_atomic callback wrote: a failed write, flush or
// close (a full disk) is an Error naming `name`, so that write_atomic never
// renames an empty or short file into place.
void close_checked(std::ofstream& f, const std::string& name);

// Writes n bytes to `path` (a temporary), every write and the close checked
// as above.
void write_bytes(const std::filesystem::path& path, const void* data, size_t n, const std::string& name);

// Whole file as bytes; throws px::Error naming the file when unreadable.
std::vector<uint8_t> read_file(const std::filesystem::path& path);
std::string read_text(const std::filesystem::path& path);

// Paths matching a shell glob such as "DIR/left*.jpg", sorted; error if none.
std::vector<std::filesystem::path> glob_paths(const std::string& pattern);

}  // namespace px
