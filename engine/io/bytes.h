#pragma once
// Bounds-checked little/big-endian reads over a byte buffer for the binary
// parsers (internal to px_io). Every read past the end throws px::Error
// naming the file and the field being read.
#include <bit>
#include <cstdint>
#include <cstring>
#include <string>
#include <vector>

#include "core/error.h"
#include "core/log.h"

namespace px::io::detail {

struct Reader {
  const uint8_t* data;
  size_t size;
  size_t pos = 0;
  std::string file;
  bool big_endian = false;

  void need(size_t n, const char* what) const {
    if (pos > size || size - pos < n)
      fail(file, strf("%s: truncated (need %zu bytes at offset %zu, file has %zu)", what, n, pos, size));
  }
  void seek(size_t p, const char* what) {
    if (p > size) fail(file, strf("%s: offset %zu is past the end (%zu bytes)", what, p, size));
    pos = p;
  }
  void skip(size_t n, const char* what) {
    need(n, what);
    pos += n;
  }
  template <class T>
  T get(const char* what) {
    need(sizeof(T), what);
    T v;
    std::memcpy(&v, data + pos, sizeof(T));
    pos += sizeof(T);
    if (big_endian) v = swap(v);
    return v;
  }
  template <class T>
  T get_at(size_t at, const char* what) {
    size_t save = pos;
    seek(at, what);
    T v = get<T>(what);
    pos = save;
    return v;
  }
  std::string str(size_t n, const char* what) {
    need(n, what);
    std::string s(reinterpret_cast<const char*>(data + pos), n);
    pos += n;
    auto z = s.find('\0');
    if (z != std::string::npos) s.resize(z);
    return s;
  }

  template <class T>
  static T swap(T v) {
    if constexpr (sizeof(T) == 1) {
      return v;
    } else {
      uint8_t b[sizeof(T)];
      std::memcpy(b, &v, sizeof(T));
      for (size_t i = 0; i < sizeof(T) / 2; ++i) std::swap(b[i], b[sizeof(T) - 1 - i]);
      std::memcpy(&v, b, sizeof(T));
      return v;
    }
  }
};

// Appends little-endian values for the writers.
struct Writer {
  std::vector<uint8_t> buf;
  template <class T>
  void put(T v) {
    uint8_t b[sizeof(T)];
    std::memcpy(b, &v, sizeof(T));
    buf.insert(buf.end(), b, b + sizeof(T));
  }
  void put_str(const std::string& s, size_t n) {  // zero-padded fixed width
    for (size_t i = 0; i < n; ++i) buf.push_back(i < s.size() ? uint8_t(s[i]) : 0);
  }
  template <class T>
  void put_at(size_t at, T v) {
    std::memcpy(buf.data() + at, &v, sizeof(T));
  }
};

void save_bytes(const std::string& path, const std::vector<uint8_t>& bytes);

}  // namespace px::io::detail
