#pragma once
// Error types shared by every module.
//   px::Error     bad user input (file, field, size): the CLI prints it and exits 2.
//   px::GpuError  a failed Vulkan call (engine/gpu): exit 1.
//   px::InternalError  a programmer error (a kernel whose SPIR-V disagrees
//                 with its declaration, a broken invariant): exit 70, "please report".
// Anything else escaping to the CLI is an internal failure: exit 1.
#include <stdexcept>
#include <string>

namespace px {

class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

class InternalError : public std::logic_error {
 public:
  using std::logic_error::logic_error;
};

// "FILE: FIELD: what" - the shape every parser uses, so messages read alike.
[[noreturn]] inline void fail(const std::string& where, const std::string& what) {
  throw Error(where + ": " + what);
}

// Options structs call this from check(): names the field and the rule it broke.
inline void check_option(bool ok, const char* option, const std::string& rule) {
  if (!ok) throw Error(std::string("invalid option ") + option + ": " + rule);
}

}  // namespace px
