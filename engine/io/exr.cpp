// EXR through OpenEXR: float channels. Readers map R,G,B,A (or Y, or the
// file's channels in name order) to 1-4 interleaved channels.
#include <ImfChannelList.h>
#include <ImfFrameBuffer.h>
#include <ImfHeader.h>
#include <ImfIO.h>
#include <ImfInputFile.h>
#include <ImfOutputFile.h>

#include <cstring>
#include <filesystem>
#include <vector>

#include "core/error.h"
#include "core/fs.h"
#include "core/limits.h"
#include "io/image_io.h"

namespace px::io {
namespace {

// OpenEXR writes its offset table from OutputFile's destructor, which
// swallows errors; encoding to memory and writing the bytes with checks
// catches a full disk.
class MemoryStream : public Imf::OStream {
 public:
  MemoryStream() : Imf::OStream("memory") {}
  void write(const char c[], int n) override {
    if (pos_ + size_t(n) > bytes.size()) bytes.resize(pos_ + size_t(n));
    std::memcpy(bytes.data() + pos_, c, size_t(n));
    pos_ += size_t(n);
  }
  uint64_t tellp() override { return pos_; }
  void seekp(uint64_t pos) override { pos_ = size_t(pos); }
  std::vector<char> bytes;

 private:
  size_t pos_ = 0;
};

}  // namespace

ImageF read_exr(const std::string& path) {
  if (!std::filesystem::exists(path)) fail(path, "cannot open file");
  try {
    Imf::InputFile file(path.c_str());
    Imath::Box2i dw = file.header().dataWindow();
    const int64_t w64 = int64_t(dw.max.x) - dw.min.x + 1, h64 = int64_t(dw.max.y) - dw.min.y + 1;
    limits::check_image_size(path, "dataWindow", w64, h64);
    const int w = int(w64), h = int(h64);
    const Imf::ChannelList& cl = file.header().channels();
    std::vector<std::string> names;
    for (const char* want : {"R", "G", "B"})
      if (cl.findChannel(want)) names.push_back(want);
    if (names.empty() && cl.findChannel("Y")) names.push_back("Y");
    if (!names.empty() && cl.findChannel("A")) names.push_back("A");
    if (names.empty())
      for (auto it = cl.begin(); it != cl.end() && names.size() < 4; ++it) names.push_back(it.name());
    if (names.empty()) fail(path, "channels: none");
    int c = int(names.size());
    ImageF im(w, h, c);
    Imf::FrameBuffer fb;
    char* base =
        reinterpret_cast<char*>(im.data()) - (size_t(dw.min.x) + size_t(dw.min.y) * w) * c * sizeof(float);
    for (int i = 0; i < c; ++i)
      fb.insert(names[i],
                Imf::Slice(Imf::FLOAT, base + i * sizeof(float), sizeof(float) * c, sizeof(float) * c * w));
    file.setFrameBuffer(fb);
    file.readPixels(dw.min.y, dw.max.y);
    return im;
  } catch (const Error&) {
    throw;
  } catch (const std::exception& e) {
    fail(path, std::string("cannot read EXR: ") + e.what());
  }
}

void write_exr(const std::string& path, const ImageF& im) {
  static const char* kNames[4][4] = {{"Y"}, {"Y", "A"}, {"R", "G", "B"}, {"R", "G", "B", "A"}};
  int c = im.channels();
  if (c < 1 || c > 4) fail(path, "channels: EXR writer takes 1-4");
  MemoryStream out;
  {
    try {
      Imf::Header header(im.width(), im.height());
      header.compression() = Imf::ZIP_COMPRESSION;
      for (int i = 0; i < c; ++i) header.channels().insert(kNames[c - 1][i], Imf::Channel(Imf::FLOAT));
      Imf::OutputFile file(out, header);
      Imf::FrameBuffer fb;
      char* base = const_cast<char*>(reinterpret_cast<const char*>(im.data()));
      for (int i = 0; i < c; ++i)
        fb.insert(kNames[c - 1][i], Imf::Slice(Imf::FLOAT, base + i * sizeof(float), sizeof(float) * c,
                                               sizeof(float) * im.stride()));
      file.setFrameBuffer(fb);
      file.writePixels(im.height());
    } catch (const std::exception& e) {
      fail(path, std::string("cannot write EXR: ") + e.what());
    }
  }
  write_atomic(path, [&](const std::filesystem::path& tmp) {
    write_bytes(tmp, out.bytes.data(), out.bytes.size(), path);
  });
}

}  // namespace px::io
